//! Weight vectors and training logs. A training job stores run 0; a study stores one run per
//! training it does.

use serde::Serialize;
use serde_json::Value;
use sqlx::sqlite::SqliteRow;
use sqlx::{Row, SqliteConnection};

use super::{insert_rows, mark_succeeded, parse, set_progress, Store, StoreError, NOW};
use crate::domain::{JobId, WeightsId};
use crate::engine::training::{EpisodeLog, TrainerState};

/// A stored weight vector.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WeightsRecord {
    pub id: WeightsId,
    pub job_id: JobId,
    /// Which training of its job (0 for a training job).
    #[serde(skip)]
    pub run: u32,
    pub w: [f64; 4],
    pub params: Value,
    pub converged: bool,
    /// The weights of a cancelled training, after its last finished episode.
    pub partial: bool,
    pub episodes: u64,
    pub last_delta_w: f64,
    pub summary: Value,
    pub created_at: String,
}

impl WeightsRecord {
    /// The training seed in its parameters.
    pub fn train_seed(&self) -> Option<u64> {
        self.params.get("seed").and_then(Value::as_u64)
    }
}

fn weights_from_row(row: &SqliteRow) -> Result<WeightsRecord, StoreError> {
    Ok(WeightsRecord {
        id: WeightsId(row.try_get("id")?),
        job_id: JobId(row.try_get("job_id")?),
        run: row.try_get::<i64, _>("run")? as u32,
        w: serde_json::from_str(row.try_get::<&str, _>("w")?)?,
        params: serde_json::from_str(row.try_get::<&str, _>("params")?)?,
        converged: row.try_get::<i64, _>("converged")? != 0,
        partial: row.try_get::<i64, _>("partial")? != 0,
        episodes: row.try_get::<i64, _>("episodes")? as u64,
        last_delta_w: row.try_get("last_delta_w")?,
        summary: serde_json::from_str(row.try_get::<&str, _>("summary")?)?,
        created_at: row.try_get("created_at")?,
    })
}

/// A finished training run, ready to store.
#[derive(Clone, Debug)]
pub struct NewWeights<'a> {
    pub run: u32,
    pub w: [f64; 4],
    pub params: &'a Value,
    pub converged: bool,
    pub partial: bool,
    pub episodes: u64,
    pub last_delta_w: f64,
    pub summary: &'a Value,
}

async fn insert_log(
    conn: &mut SqliteConnection,
    job_id: JobId,
    run: u32,
    logs: &[EpisodeLog],
) -> Result<(), StoreError> {
    insert_rows(
        conn,
        "INSERT INTO training_log (job_id, run, episode, outcome, stages, ret, delta_w, w0, w1, w2, w3) ",
        logs,
        |b, log| {
            b.push_bind(job_id.0)
                .push_bind(i64::from(run))
                .push_bind(log.episode as i64)
                .push_bind(log.outcome.as_str())
                .push_bind(i64::from(log.stages))
                .push_bind(log.episode_return)
                .push_bind(log.delta_w);
            let w = log.weights.map_or([None; 4], |w| w.map(Some));
            for wi in w {
                b.push_bind(wi);
            }
        },
    )
    .await
}

async fn insert_weights(
    conn: &mut SqliteConnection,
    job_id: JobId,
    w: &NewWeights<'_>,
) -> Result<WeightsId, StoreError> {
    let id: i64 = sqlx::query_scalar(&format!(
        "INSERT INTO weights (job_id, run, w, params, converged, partial, episodes, last_delta_w, summary, created_at) \
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, {NOW}) RETURNING id"
    ))
    .bind(job_id.0)
    .bind(i64::from(w.run))
    .bind(serde_json::to_string(&w.w)?)
    .bind(w.params.to_string())
    .bind(w.converged)
    .bind(w.partial)
    .bind(w.episodes as i64)
    .bind(w.last_delta_w)
    .bind(w.summary.to_string())
    .fetch_one(conn)
    .await?;
    Ok(WeightsId(id))
}

impl Store {
    /// Store a run of a training job's episodes and the trainer state after them, atomically.
    pub async fn save_training_progress(
        &self,
        job_id: JobId,
        logs: &[EpisodeLog],
        state: &TrainerState,
    ) -> Result<(), StoreError> {
        let mut tx = self.pool.begin().await?;
        insert_log(&mut tx, job_id, 0, logs).await?;
        // A run past its configured episodes (not yet converged) grows its total with it.
        sqlx::query("UPDATE jobs SET checkpoint = ?1, progress_done = ?2, progress_total = MAX(progress_total, ?2) WHERE id = ?3")
            .bind(serde_json::to_string(state)?)
            .bind(state.episodes_done as i64)
            .bind(job_id.0)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Drop log rows of run `run` from episode `from` on (left by an interrupted study
    /// training, or by hand edits).
    pub async fn truncate_training_log(&self, job_id: JobId, run: u32, from: u64) -> Result<(), StoreError> {
        sqlx::query("DELETE FROM training_log WHERE job_id = ? AND run = ? AND episode >= ?")
            .bind(job_id.0)
            .bind(i64::from(run))
            .bind(from as i64)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Store a training job's weights and mark the job succeeded, atomically.
    pub async fn complete_training(&self, job_id: JobId, weights: &NewWeights<'_>) -> Result<WeightsId, StoreError> {
        let mut tx = self.pool.begin().await?;
        let id = insert_weights(&mut tx, job_id, weights).await?;
        mark_succeeded(&mut tx, job_id, weights.episodes).await?;
        tx.commit().await?;
        Ok(id)
    }

    /// Store a cancelled training job's last weights (marked partial) and mark the job
    /// cancelled, atomically.
    pub async fn cancel_training(&self, job_id: JobId, weights: &NewWeights<'_>) -> Result<WeightsId, StoreError> {
        let mut tx = self.pool.begin().await?;
        let id = insert_weights(&mut tx, job_id, weights).await?;
        sqlx::query(&format!("UPDATE jobs SET status = 'cancelled', finished_at = {NOW} WHERE id = ?"))
            .bind(job_id.0)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(id)
    }

    /// Store one whole training of a study (weights and log) and the study's progress,
    /// atomically.
    pub async fn store_study_training(
        &self,
        job_id: JobId,
        weights: &NewWeights<'_>,
        logs: &[EpisodeLog],
        progress_done: u64,
    ) -> Result<WeightsId, StoreError> {
        let mut tx = self.pool.begin().await?;
        sqlx::query("DELETE FROM training_log WHERE job_id = ? AND run = ?")
            .bind(job_id.0)
            .bind(i64::from(weights.run))
            .execute(&mut *tx)
            .await?;
        insert_log(&mut tx, job_id, weights.run, logs).await?;
        let id = insert_weights(&mut tx, job_id, weights).await?;
        set_progress(&mut tx, job_id, progress_done).await?;
        tx.commit().await?;
        Ok(id)
    }

    pub async fn weights(&self, id: WeightsId) -> Result<Option<WeightsRecord>, StoreError> {
        let row = sqlx::query("SELECT * FROM weights WHERE id = ?").bind(id.0).fetch_optional(&self.pool).await?;
        row.as_ref().map(weights_from_row).transpose()
    }

    /// The weights a job stored, by run.
    pub async fn weights_of_job(&self, job_id: JobId) -> Result<Vec<WeightsRecord>, StoreError> {
        let rows = sqlx::query("SELECT * FROM weights WHERE job_id = ? ORDER BY run")
            .bind(job_id.0)
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(weights_from_row).collect()
    }

    pub async fn weights_list(&self, limit: u32, before: Option<WeightsId>) -> Result<Vec<WeightsRecord>, StoreError> {
        let rows = sqlx::query("SELECT * FROM weights WHERE id < ? ORDER BY id DESC LIMIT ?")
            .bind(before.map_or(i64::MAX, |b| b.0))
            .bind(i64::from(limit))
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(weights_from_row).collect()
    }

    /// Training log of one run of a job, from episode `from`.
    pub async fn training_log(
        &self,
        job_id: JobId,
        run: u32,
        from: u64,
        limit: u32,
    ) -> Result<Vec<EpisodeLog>, StoreError> {
        let rows = sqlx::query(
            "SELECT episode, outcome, stages, ret, delta_w, w0, w1, w2, w3 FROM training_log \
             WHERE job_id = ? AND run = ? AND episode >= ? ORDER BY episode LIMIT ?",
        )
        .bind(job_id.0)
        .bind(i64::from(run))
        .bind(from as i64)
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(EpisodeLog {
                    episode: r.try_get::<i64, _>("episode")? as u64,
                    outcome: parse(r.try_get::<&str, _>("outcome")?)?,
                    stages: r.try_get::<i64, _>("stages")? as u32,
                    episode_return: r.try_get("ret")?,
                    delta_w: r.try_get("delta_w")?,
                    weights: match [r.try_get("w0")?, r.try_get("w1")?, r.try_get("w2")?, r.try_get("w3")?] {
                        [Some(a), Some(b), Some(c), Some(d)] => Some([a, b, c, d]),
                        _ => None,
                    },
                })
            })
            .collect()
    }
}
