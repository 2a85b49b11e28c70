//! Study jobs: M-1's trainings first (each stored whole with its log), then the cells in
//! order, each a [`CellRunner`] over its evaluations, stored batch by batch and finished with
//! its paired tests. Resuming skips what is stored and continues the cell it was in.

use std::sync::atomic::Ordering;

use super::pipeline::{run_cell, target_dominated};
use super::{JobContext, JobEnd, JobError, JobWork};
use crate::domain::study::{paired_tests, M1Run, StudyParams};
use crate::domain::WeightsId;
use crate::engine::policy::QWeights;
use crate::engine::study::CellRunner;
use crate::engine::training::{Trainer, TrainingSummary};
use crate::store::{NewWeights, StoreError};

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
        let stored = ctx.store().weights_of_job(job_id).await?;
        let mut progress = 0u64;
        let mut weights: Vec<(Option<WeightsId>, QWeights)> = Vec::with_capacity(self.m1_runs.len());
        for (run, m1) in self.m1_runs.iter().enumerate() {
            let params = match m1 {
                M1Run::Stored { weights_id, w, .. } => {
                    weights.push((Some(*weights_id), *w));
                    continue;
                }
                M1Run::Trained { params, .. } => params,
            };
            if let Some(record) = stored.iter().find(|r| r.run as usize == run) {
                weights.push((Some(record.id), QWeights(record.w)));
                progress += params.episodes;
                continue;
            }
            ctx.handles.progress.store(progress, Ordering::Relaxed);
            let spec = params.to_spec();
            let inner = ctx.inner.clone();
            let handles = ctx.handles.clone();
            let base = progress;
            let trained = tokio::task::spawn_blocking(move || {
                inner.pool.install(|| {
                    let mut trainer = Trainer::new(&spec)?;
                    let mut log = Vec::new();
                    while !trainer.is_done() {
                        if handles.stop.load(Ordering::Relaxed) {
                            return Ok::<_, crate::engine::params::ParamError>(None);
                        }
                        log.push(trainer.train_episode());
                        let done = trainer.state().episodes_done.min(spec.episodes);
                        handles.progress.store(base + done, Ordering::Relaxed);
                    }
                    Ok(Some((trainer, log)))
                })
            })
            .await
            .map_err(|e| JobError::Engine(e.to_string()))?
            .map_err(params_error)?;
            let Some((trainer, log)) = trained else {
                return Ok(ctx.end_of_stopped_run());
            };
            let state = trainer.state();
            let params_json = serde_json::to_value(params).map_err(StoreError::from)?;
            let summary = serde_json::to_value(TrainingSummary::of(&log)).map_err(StoreError::from)?;
            let new = NewWeights {
                run: run as u32,
                w: state.weights,
                params: &params_json,
                converged: trainer.converged(),
                partial: false,
                episodes: state.episodes_done,
                last_delta_w: state.last_delta_w.unwrap_or_default(),
                summary: &summary,
            };
            progress += params.episodes;
            let id = ctx.store().store_study_training(&ctx.lease, &new, &log, progress).await?;
            ctx.inner.metrics.episodes_simulated.fetch_add(log.len() as u64, Ordering::Relaxed);
            weights.push((Some(id), QWeights(state.weights)));
        }

        for index in 0..self.cells {
            let plan = self.cell(index).map_err(params_error)?;
            let planned = plan.evaluations(&weights).map_err(params_error)?;
            let units = planned.len() as u64 * self.episodes;
            let records = ctx.store().cell_evaluations(&ctx.lease, study.id, index, &planned).await?;
            if records.iter().all(|r| r.is_complete()) {
                progress += units;
                continue;
            }
            let specs: Vec<_> = planned.iter().map(|(_, p)| p.to_spec()).collect();
            let cell = CellRunner::new(&specs).map_err(params_error)?;
            let dominated = target_dominated(ctx, &cell, &records).await?;
            let ids = records.iter().map(|r| r.id).collect();
            let (cell, finished) = run_cell(ctx, cell, ids, progress, false).await?;
            if !finished {
                return Ok(ctx.end_of_stopped_run());
            }
            let reports = cell.reports(&dominated);
            let ids: Vec<_> = records.iter().map(|r| Some(r.id)).collect();
            let stats = reports.iter().map(|r| r.methods.clone()).collect();
            let evaluations = self.cell_evaluations(&planned, &weights, &ids, stats);
            let paired = serde_json::to_value(paired_tests(cell.paired(), &evaluations)).map_err(StoreError::from)?;
            let mut results = Vec::with_capacity(records.len());
            for (record, report) in records.iter().zip(&reports) {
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
