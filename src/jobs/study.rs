//! Study jobs: M-1's trainings first (each stored whole with its log), then the cells in
//! order, each a [`CellRunner`] over its evaluations, stored batch by batch and finished with
//! its paired tests. Resuming skips what is stored and continues the cell it was in.
//!
//! A study's trainings and its cells' shards are units: idle workers train runs and compute
//! shards ahead of the holder (`shard.rs`), and the holder uses what they stored.

use std::sync::atomic::Ordering;

use super::evaluation_cell::read_policy_models;
use super::pipeline::{run_cell, target_dominated};
use super::runs::{store_run, train_run, RunWeights};
use super::shard::{compute_ahead, Ahead};
use super::{JobContext, JobEnd, JobError, JobWork};
use crate::domain::params::TrainParams;
use crate::domain::study::{M1Run, RunModel, StudyParams};
use crate::store::{StoreError, UnitPart, UnitState};

fn params_error(e: impl std::fmt::Display) -> JobError {
    JobError::Params(e.to_string())
}

impl JobWork for StudyParams {
    async fn run(&self, ctx: &JobContext) -> Result<JobEnd, JobError> {
        let job_id = ctx.job.id;
        let study = ctx
            .store()
            .study_of_job(job_id)
            .await?
            .ok_or_else(|| JobError::Params("the job has no study row".into()))?;
        let mut progress = 0u64;
        let mut weights: RunWeights = Vec::with_capacity(self.m1_runs.len());
        for (run, m1) in self.m1_runs.iter().enumerate() {
            let params = match m1 {
                M1Run::Stored { .. } => {
                    weights.extend(m1.stored_model().map(|(id, q)| (Some(id), q)));
                    continue;
                }
                M1Run::Trained { params, .. } => params,
            };
            let Some(trained) = holder_run(ctx, run, params, progress).await? else {
                return Ok(ctx.end_of_stopped_run());
            };
            weights.push(trained);
            progress += params.episodes;
            ctx.handles.progress.fetch_max(progress, Ordering::Relaxed);
        }

        let models = read_policy_models(ctx.store(), &self.policies).await?;
        for index in 0..self.cells {
            let plan = self.cell(index).map_err(params_error)?;
            let planned = plan.evaluations(&weights).map_err(params_error)?;
            let units = planned.len() as u64 * self.episodes;
            let records = ctx.store().cell_evaluations(&ctx.lease, study.id, index, &planned).await?;
            if records.iter().all(|r| r.is_complete()) {
                progress += units;
                continue;
            }
            let cell = self.cell_runner(&planned, &models).map_err(params_error)?;
            let Some(dominated) = target_dominated(ctx, &cell, &records).await? else {
                return Ok(ctx.end_of_stopped_run());
            };
            let ids = records.iter().map(|r| r.id).collect();
            let (cell, finished) = run_cell(ctx, cell, ids, progress, Some(UnitPart::Cell(index))).await?;
            if !finished {
                return Ok(ctx.end_of_stopped_run());
            }
            let ids: Vec<_> = records.iter().map(|r| Some(r.id)).collect();
            let finished = self.finish_cell(&cell, &dominated, &planned, &weights, &ids);
            let paired = serde_json::to_value(&finished.paired).map_err(StoreError::from)?;
            let mut results = Vec::with_capacity(records.len());
            for (record, report) in records.iter().zip(&finished.reports) {
                results.push((
                    record.id,
                    serde_json::to_value(&report.methods).map_err(StoreError::from)?,
                    serde_json::to_value(&report.decision_time_us).map_err(StoreError::from)?,
                ));
            }
            let setting = serde_json::Value::Object(plan.setting.clone());
            ctx.store().complete_cell(&ctx.lease, study.id, index, &setting, &paired, &results).await?;
            progress += units;
        }
        ctx.store().complete_job(&ctx.lease, progress).await?;
        Ok(JobEnd::Completed)
    }
}

/// The holder's M-1 training run `run`: what is stored of it, else trained here (when its
/// unit is free) or by a helper (while this holder computes ahead). None when stopped.
async fn holder_run(
    ctx: &JobContext,
    run: usize,
    params: &TrainParams,
    progress: u64,
) -> Result<Option<RunModel>, JobError> {
    let mut seen_done = false;
    loop {
        let stored = ctx.store().weights_of_job(ctx.job.id).await?;
        if let Some(record) = stored.iter().find(|r| r.run as usize == run) {
            return Ok(Some((Some(record.id), record.model())));
        }
        if ctx.handles.stop.load(Ordering::SeqCst) {
            return Ok(None);
        }
        let unit = match ctx.store().holder_unit(&ctx.lease, UnitPart::Training(run), 0).await? {
            // A study stored before it had units trains here.
            UnitState::None => None,
            UnitState::Mine(unit) => Some(unit.id),
            // A helper stored the run (with its done mark, at once) since the look above:
            // look again, once.
            UnitState::Done(_) if !seen_done => {
                seen_done = true;
                continue;
            }
            UnitState::Done(unit) => {
                return Err(JobError::Params(format!("unit {} of run {run} is done but stored no weights", unit.id)))
            }
            UnitState::Busy(busy) => {
                match compute_ahead(ctx, &busy, None).await? {
                    Ahead::Stopped => return Ok(None),
                    Ahead::Went => {}
                    // Nothing is folded here: a shard computed ahead is stored before it goes.
                    Ahead::Storing(storing) => storing.stored().await?,
                }
                continue;
            }
        };
        let handles = ctx.handles.clone();
        let report = move |done| {
            handles.progress.fetch_max(progress + done, Ordering::Relaxed);
        };
        let Some(trained) = train_run(&ctx.inner, &ctx.handles, params, report).await? else {
            return Ok(None);
        };
        let done = progress + params.episodes;
        let id = store_run(ctx.store(), &ctx.lease, unit, run, params, &trained, done).await?;
        ctx.inner.count_episodes(trained.log.len() as u64);
        return Ok(Some((Some(id), trained.model())));
    }
}
