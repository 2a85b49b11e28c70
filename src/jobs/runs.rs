//! What every part of the runner needs of a study's M-1 training runs: train one whole on
//! the pool, store it (marking its unit done), and read back every run's weights. The study
//! kind (its holder) and units (a helper's run) both sit on this.

use std::sync::Arc;
use std::time::Instant;

use super::memory::Reservation;
use super::{Inner, JobError, RunningJob};
use crate::domain::params::TrainParams;
use crate::domain::study::{M1Run, RunModel, StudyParams};
use crate::domain::{UnitId, WeightsId};
use crate::engine::interrupt;
use crate::engine::q::QModel;
use crate::engine::q::QWeights;
use crate::engine::training::{EpisodeCut, EpisodeLog, Trainer, TrainingSummary};
use crate::store::{Job, Lease, NewWeights, Store, StoreError};

/// Each M-1 run's weights, with the id of the stored vector.
pub(super) type RunWeights = Vec<RunModel>;

/// A study's training run, trained whole.
pub(super) struct TrainedRun {
    pub trainer: Trainer,
    pub log: Vec<EpisodeLog>,
    /// Seconds it computed.
    pub seconds: f64,
}

impl TrainedRun {
    /// What M-1 plays with it.
    pub fn model(&self) -> QModel {
        self.trainer.model().cloned().unwrap_or_else(|| QWeights(self.trainer.state().weights).into())
    }
}

/// Train one of a study's runs whole on the pool; `report` hears the episodes done. None when
/// the job was stopped first (a study keeps no partial training).
pub(super) async fn train_run(
    inner: &Arc<Inner>,
    handles: &Arc<RunningJob>,
    params: &TrainParams,
    report: impl Fn(u64) + Send + Sync + 'static,
) -> Result<Option<TrainedRun>, JobError> {
    let Reservation::Held(memory) = inner.reserve_replay(params.replay.map_or(0, |r| r.bytes()), &handles.stop).await?
    else {
        return Ok(None);
    };
    let spec = params.spec().clone();
    let handles = handles.clone();
    let trained = inner
        .blocking(move |inner| {
            inner.on_pool(|| {
                interrupt::watched(&handles.stop, || {
                    let started = Instant::now();
                    let mut trainer = Trainer::new(&spec).map_err(|e| JobError::Params(e.to_string()))?;
                    let mut log = Vec::new();
                    while !trainer.is_done() {
                        match trainer.train_episode() {
                            Ok(entry) => log.push(entry),
                            Err(EpisodeCut::Stopped) => return Ok(None),
                            Err(EpisodeCut::Diverged(diverged)) => return Err(JobError::Diverged(diverged)),
                        }
                        report(trainer.state().episodes_done.min(spec.episodes));
                    }
                    Ok(Some(TrainedRun { trainer, log, seconds: started.elapsed().as_secs_f64() }))
                })
            })
        })
        .await?;
    drop(memory);
    trained
}

/// Store a trained run under `lease` (marking its unit done), with the job's progress after
/// it (a holder's; a helper leaves the progress alone).
pub(super) async fn store_run(
    store: &Store,
    lease: &Lease,
    unit: Option<UnitId>,
    run: usize,
    params: &TrainParams,
    trained: &TrainedRun,
    progress: u64,
) -> Result<WeightsId, JobError> {
    let TrainedRun { trainer, log, seconds } = trained;
    let state = trainer.state();
    let params_json = serde_json::to_value(params).map_err(StoreError::from)?;
    let summary = serde_json::to_value(TrainingSummary::of(log)).map_err(StoreError::from)?;
    let new = NewWeights {
        run: run as u32,
        w: state.weights,
        q: trainer.model(),
        params: &params_json,
        converged: trainer.converged(),
        partial: false,
        episodes: state.episodes_done,
        last_delta_w: state.last_delta_w.unwrap_or_default(),
        seconds: *seconds,
        summary: &summary,
    };
    Ok(store.store_study_training(lease, unit, &new, log, progress).await?)
}

/// Every M-1 run's weights once all the study's trainings are stored; None before.
pub(super) async fn trained_weights(
    store: &Store,
    study: &StudyParams,
    job: &Job,
) -> Result<Option<RunWeights>, JobError> {
    let stored = store.weights_of_job(job.id).await?;
    let mut weights = Vec::with_capacity(study.m1_runs.len());
    for (run, m1) in study.m1_runs.iter().enumerate() {
        match m1 {
            M1Run::Stored { .. } => weights.extend(m1.stored_model().map(|(id, q)| (Some(id), q))),
            M1Run::Trained { .. } => match stored.iter().find(|r| r.run as usize == run) {
                Some(record) => weights.push((Some(record.id), record.model())),
                None => return Ok(None),
            },
        }
    }
    Ok(Some(weights))
}
