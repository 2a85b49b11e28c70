//! Weight vectors and training logs. A training job stores run 0; a study stores one run per
//! training it does.

use crate::domain::params::TrainParams;
use crate::domain::UnitId;
use serde::Serialize;
use serde_json::Value;

use super::db::{args, position, Arg, Db, DbRow, Dialect, Tx};
use super::writes::{lease_cleared, leased, mark_done, mark_succeeded, set_leased_progress, Lease};
use super::{Store, StoreError};
use crate::domain::{JobId, WeightsId};
use crate::engine::q::QWeights;
use crate::engine::q::{ModelSummary, QModel};
use crate::engine::training::EpisodeLog;

/// A stored weight vector: what every listing shows ([`WeightsHead`]), and its Q-function.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WeightsRecord {
    #[serde(flatten)]
    pub head: WeightsHead,
    /// The learned Q-function of every learner but the paper's.
    pub q: Option<QModel>,
}

impl std::ops::Deref for WeightsRecord {
    type Target = WeightsHead;

    fn deref(&self) -> &WeightsHead {
        &self.head
    }
}

/// A stored weight vector without its Q-function's parameters: what a listing reads, so that
/// its size does not grow with the networks (a [256, 256, 256, 256] one is 4 MB of JSON).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WeightsHead {
    pub id: WeightsId,
    pub job_id: JobId,
    /// Which training of its job (0 for a training job).
    #[serde(skip)]
    pub run: u32,
    /// The paper's linear weights (zeros when `q` holds a network).
    pub w: [f64; 4],
    /// The Q-function's family, shape and size.
    pub model: ModelSummary,
    pub params: Value,
    pub converged: bool,
    /// The weights of a cancelled training, after its last finished episode.
    pub partial: bool,
    pub episodes: u64,
    pub last_delta_w: f64,
    /// Seconds the training computed (None in rows stored before it was recorded).
    pub seconds: Option<f64>,
    pub summary: Value,
    pub created_at: String,
}

impl WeightsRecord {
    /// What M-1 plays with these weights.
    pub fn model(&self) -> QModel {
        self.q.clone().unwrap_or_else(|| QWeights(self.w).into())
    }
}

impl WeightsHead {
    /// The training that made these weights, typed: its parameters as stored, checked.
    pub fn training(&self) -> Result<TrainParams, StoreError> {
        serde_json::from_value(self.params.clone())
            .map_err(|e| StoreError::Corrupt(format!("weights {}: training parameters: {e}", self.id)))
    }
}

/// The columns of a [`WeightsHead`] (`with_q`: and of its Q-function).
fn weights_columns(d: &Dialect, with_q: bool) -> String {
    format!(
        "id, job_id, run, w, {}model, params, converged, partial, episodes, last_delta_w, seconds, summary, {}",
        if with_q { "q, " } else { "" },
        (d.timestamp_text)("created_at")
    )
}

/// A row's Q-function (the paper's learner has none).
fn q_from_row(row: &DbRow, id: WeightsId) -> Result<Option<QModel>, StoreError> {
    row.json_opt("q")?
        .map(serde_json::from_value)
        .transpose()
        .map_err(|e| StoreError::Corrupt(format!("weights {id}: column q: {e}")))
}

/// A row's head; `model` is None in rows stored before summaries were (the caller reads it
/// off the Q-function). Every fault names the row.
fn head_from_row(row: &DbRow) -> Result<(WeightsHead, Option<ModelSummary>), StoreError> {
    let id = WeightsId(row.get("id")?);
    let read = || -> Result<_, StoreError> {
        let model = row.json_opt("model")?.map(serde_json::from_value::<ModelSummary>).transpose()?;
        let head = WeightsHead {
            id,
            job_id: JobId(row.get("job_id")?),
            run: row.count("run")? as u32,
            w: row.json("w", format!("weights {id}"))?,
            model: model.clone().unwrap_or_else(|| QModel::from(QWeights([0.0; 4])).summary()),
            params: row.json("params", format!("weights {id}"))?,
            converged: row.get("converged")?,
            partial: row.get("partial")?,
            episodes: row.count("episodes")?,
            last_delta_w: row.get("last_delta_w")?,
            seconds: row.get("seconds")?,
            summary: row.json("summary", format!("weights {id}"))?,
            created_at: row.get("created_at")?,
        };
        Ok((head, model))
    };
    read().map_err(|e| match e {
        StoreError::Corrupt(_) => e,
        other if other.is_unavailable() => other,
        other => StoreError::Corrupt(format!("weights {id}: {other}")),
    })
}

fn weights_from_row(row: &DbRow) -> Result<WeightsRecord, StoreError> {
    let (mut head, model) = head_from_row(row)?;
    let q = q_from_row(row, head.id)?;
    if model.is_none() {
        head.model = q.clone().unwrap_or_else(|| QWeights(head.w).into()).summary();
    }
    Ok(WeightsRecord { head, q })
}

/// A finished training run, ready to store.
#[derive(Clone, Debug)]
pub struct NewWeights<'a> {
    pub run: u32,
    pub w: [f64; 4],
    pub q: Option<&'a QModel>,
    pub params: &'a Value,
    pub converged: bool,
    pub partial: bool,
    pub episodes: u64,
    pub last_delta_w: f64,
    pub seconds: f64,
    pub summary: &'a Value,
}

/// Refuse a log entry with a number that is not finite (the engine stops a diverging run
/// before it logs one: this guards every other way in).
fn finite_log(job_id: JobId, log: &EpisodeLog) -> Result<(), StoreError> {
    let numbers = [log.episode_return, log.delta_w, log.loss.unwrap_or(0.0)];
    let weights = log.weights.unwrap_or_default();
    if numbers.iter().chain(&weights).all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(StoreError::NotFinite(format!("job {job_id}, training episode {}", log.episode)))
    }
}

fn finite_weights(job_id: JobId, w: &NewWeights<'_>) -> Result<(), StoreError> {
    let model = w.q.map_or(&[][..], |q| q.q.params());
    let scaler = w.q.and_then(|q| q.scaler.as_ref()).map_or(vec![], |s| [s.mean, s.m2].concat());
    let numbers = [w.last_delta_w, w.seconds].into_iter().chain(w.w).chain(model.iter().copied()).chain(scaler);
    if numbers.into_iter().all(f64::is_finite) {
        Ok(())
    } else {
        Err(StoreError::NotFinite(format!("the weights of job {job_id}, run {}", w.run)))
    }
}

async fn insert_log(tx: &mut Tx, job_id: JobId, run: u32, logs: &[EpisodeLog]) -> Result<(), StoreError> {
    logs.iter().try_for_each(|log| finite_log(job_id, log))?;
    let columns = ["job_id", "run", "episode", "outcome", "stages", "ret", "delta_w", "w0", "w1", "w2", "w3", "loss"];
    tx.insert_rows("training_log", &columns, logs, |log| {
        let w = log.weights.map_or([None; 4], |w| w.map(Some));
        args![
            job_id.0,
            i64::from(run),
            log.episode as i64,
            log.outcome.as_str(),
            i64::from(log.stages),
            log.episode_return,
            log.delta_w,
            w[0],
            w[1],
            w[2],
            w[3],
            log.loss,
        ]
    })
    .await
}

async fn insert_weights(tx: &mut Tx, db: &Db, job_id: JobId, w: &NewWeights<'_>) -> Result<WeightsId, StoreError> {
    finite_weights(job_id, w)?;
    let sql = format!(
        "INSERT INTO weights (job_id, run, w, q, model, params, converged, partial, episodes, last_delta_w, seconds, \
         summary, created_at) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, {}) RETURNING id",
        db.dialect().now
    );
    let summary = w.q.map_or_else(|| QModel::from(QWeights(w.w)).summary(), QModel::summary);
    let args = vec![
        job_id.0.into(),
        i64::from(w.run).into(),
        Arg::json(&w.w)?,
        match w.q {
            Some(q) => Arg::json(q)?,
            None => Arg::Json(None),
        },
        Arg::json(&summary)?,
        Arg::json(w.params)?,
        w.converged.into(),
        w.partial.into(),
        (w.episodes as i64).into(),
        w.last_delta_w.into(),
        w.seconds.into(),
        Arg::json(w.summary)?,
    ];
    Ok(WeightsId(tx.fetch_one(&sql, args).await?.get("id")?))
}

impl Store {
    /// Store a run of a training job's episodes (the last of them `episodes_done` - 1) and,
    /// when given, the job's checkpoint after them (the trainer's state), atomically.
    pub async fn save_training_progress(
        &self,
        lease: &Lease,
        logs: &[EpisodeLog],
        checkpoint: Option<&impl Serialize>,
        episodes_done: u64,
    ) -> Result<(), StoreError> {
        let job_id = lease.job;
        let mut tx = leased(&self.db, lease).await?;
        insert_log(&mut tx, job_id, 0, logs).await?;
        if let Some(checkpoint) = checkpoint {
            tx.execute("UPDATE jobs SET checkpoint = $1 WHERE id = $2", vec![Arg::json(checkpoint)?, job_id.0.into()])
                .await?;
        }
        // A run past its configured episodes (not yet converged) grows its total with it.
        let sql = format!(
            "UPDATE jobs SET progress_done = {max}(progress_done, $1), progress_total = {max}(progress_total, $1) \
             WHERE id = $2",
            max = self.db.dialect().greatest
        );
        tx.execute(&sql, vec![(episodes_done as i64).into(), job_id.0.into()]).await?;
        tx.commit().await
    }

    /// Drop log rows of run `run` from episode `from` on (left by an interrupted study
    /// training, or by hand edits).
    pub async fn truncate_training_log(&self, lease: &Lease, run: u32, from: u64) -> Result<(), StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        let sql = "DELETE FROM training_log WHERE job_id = $1 AND run = $2 AND episode >= $3";
        tx.execute(sql, args![lease.job.0, i64::from(run), from as i64]).await?;
        tx.commit().await
    }

    /// Store a training job's weights and mark the job succeeded, atomically.
    pub async fn complete_training(&self, lease: &Lease, weights: &NewWeights<'_>) -> Result<WeightsId, StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        let id = insert_weights(&mut tx, &self.db, lease.job, weights).await?;
        mark_succeeded(&mut tx, &self.db, lease, weights.episodes).await?;
        tx.commit().await?;
        Ok(id)
    }

    /// Store a cancelled training job's last weights (marked partial) and mark the job
    /// cancelled, atomically.
    pub async fn cancel_training(&self, lease: &Lease, weights: &NewWeights<'_>) -> Result<WeightsId, StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        let id = insert_weights(&mut tx, &self.db, lease.job, weights).await?;
        let sql = format!(
            "UPDATE jobs SET status = 'cancelled', finished_at = {}, {} WHERE id = $1",
            self.db.dialect().now,
            lease_cleared()
        );
        tx.execute(&sql, args![lease.job.0]).await?;
        tx.commit().await?;
        Ok(id)
    }

    /// Store a study's trained run (its weights and log) under `lease`: the job's holder's,
    /// which also sets the job's progress to `progress_done`, or a helper's on the run's unit.
    /// The run's `unit` (if it has one) is marked done in the same transaction.
    pub async fn store_study_training(
        &self,
        lease: &Lease,
        unit: Option<UnitId>,
        weights: &NewWeights<'_>,
        logs: &[EpisodeLog],
        progress_done: u64,
    ) -> Result<WeightsId, StoreError> {
        let job_id = lease.job;
        let mut tx = leased(&self.db, lease).await?;
        tx.execute("DELETE FROM training_log WHERE job_id = $1 AND run = $2", args![job_id.0, i64::from(weights.run)])
            .await?;
        insert_log(&mut tx, job_id, weights.run, logs).await?;
        let id = insert_weights(&mut tx, &self.db, job_id, weights).await?;
        set_leased_progress(&mut tx, &self.db, lease, progress_done).await?;
        if let Some(unit) = unit {
            mark_done(&mut tx, unit, 1).await?;
        }
        tx.commit().await?;
        Ok(id)
    }

    pub async fn weights(&self, id: WeightsId) -> Result<Option<WeightsRecord>, StoreError> {
        let sql = format!("SELECT {} FROM weights WHERE id = $1", weights_columns(self.db.dialect(), true));
        let row = self.db.fetch_optional(&sql, args![id.0]).await?;
        row.as_ref().map(weights_from_row).transpose()
    }

    /// The weights a job stored, by run.
    pub async fn weights_of_job(&self, job_id: JobId) -> Result<Vec<WeightsRecord>, StoreError> {
        let sql =
            format!("SELECT {} FROM weights WHERE job_id = $1 ORDER BY run", weights_columns(self.db.dialect(), true));
        let rows = self.db.fetch_all(&sql, args![job_id.0]).await?;
        rows.iter().map(weights_from_row).collect()
    }

    /// A page of weights, newest first, without their Q-functions' parameters. A row that
    /// cannot be read back (stored by an older version) is its id and why, so that it spoils
    /// only itself.
    pub async fn weights_list(
        &self,
        limit: u32,
        before: Option<WeightsId>,
    ) -> Result<Vec<Result<WeightsHead, (WeightsId, StoreError)>>, StoreError> {
        let sql = format!(
            "SELECT {} FROM weights WHERE id < $1 ORDER BY id DESC LIMIT $2",
            weights_columns(self.db.dialect(), false)
        );
        let rows = self.db.fetch_all(&sql, args![before.map_or(i64::MAX, |b| b.0), i64::from(limit)]).await?;
        let mut page = Vec::with_capacity(rows.len());
        for row in &rows {
            let id = WeightsId(row.get("id")?);
            page.push(match head_from_row(row) {
                Ok((head, Some(_))) => Ok(head),
                // Stored before summaries were: read its model alone, one row at a time.
                Ok((head, None)) => match self.weights(id).await {
                    Ok(Some(record)) => Ok(WeightsHead { model: record.head.model, ..head }),
                    Ok(None) => continue,
                    Err(e) if e.is_unavailable() => return Err(e),
                    Err(e) => Err((id, e)),
                },
                Err(e) if e.is_unavailable() => return Err(e),
                Err(e) => Err((id, e)),
            });
        }
        Ok(page)
    }

    /// Training log of one run of a job, from episode `from`.
    pub async fn training_log(
        &self,
        job_id: JobId,
        run: u32,
        from: u64,
        limit: u32,
    ) -> Result<Vec<EpisodeLog>, StoreError> {
        self.training_log_every(job_id, run, 1, from, limit).await
    }

    /// Every `every`-th episode of one run's training log (episodes divisible by it), from
    /// episode `from`: a picture of a long training reads what it draws, not the whole log.
    pub async fn training_log_every(
        &self,
        job_id: JobId,
        run: u32,
        every: u64,
        from: u64,
        limit: u32,
    ) -> Result<Vec<EpisodeLog>, StoreError> {
        let sql = "SELECT episode, outcome, stages, ret, delta_w, w0, w1, w2, w3, loss FROM training_log \
                   WHERE job_id = $1 AND run = $2 AND episode >= $3 AND episode % $4 = 0 ORDER BY episode LIMIT $5";
        let every = position(every.max(1));
        let args = args![job_id.0, i64::from(run), position(from), every, i64::from(limit)];
        let rows = self.db.fetch_all(sql, args).await?;
        rows.iter()
            .map(|r| {
                Ok(EpisodeLog {
                    episode: r.count("episode")?,
                    outcome: r.parsed("outcome")?,
                    stages: r.count("stages")? as u32,
                    episode_return: r.get("ret")?,
                    delta_w: r.get("delta_w")?,
                    weights: match [r.get("w0")?, r.get("w1")?, r.get("w2")?, r.get("w3")?] {
                        [Some(a), Some(b), Some(c), Some(d)] => Some([a, b, c, d]),
                        _ => None,
                    },
                    loss: r.get("loss")?,
                })
            })
            .collect()
    }
}
