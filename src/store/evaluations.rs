//! Evaluations and their per-episode outcomes.

use serde_json::Value;
use sqlx::sqlite::SqliteRow;
use sqlx::types::Json;
use sqlx::{QueryBuilder, Row, Sqlite, SqliteConnection};

use super::{insert_rows, mark_succeeded, parse, set_progress, typed_json, Store, StoreError, NOW};
use crate::domain::params::EvaluateParams;
use crate::domain::{EvaluationId, JobId, JobStatus, StudyId, WeightsId};
use crate::engine::dynamics::Outcome;
use crate::engine::evaluation::EpisodeRecord;
use crate::engine::policy::Method;
use crate::engine::stats::{Rate, StatsAccumulator};

/// A stored evaluation with its job's status.
#[derive(Clone, Debug, PartialEq)]
pub struct EvaluationRecord {
    pub id: EvaluationId,
    pub job_id: JobId,
    pub status: JobStatus,
    pub params: EvaluateParams,
    pub methods: Vec<Method>,
    pub weights_id: Option<WeightsId>,
    /// For an evaluation of a study cell: the study, the cell, and the M-1 run.
    pub study_id: Option<StudyId>,
    pub cell: Option<usize>,
    pub m1_run: Option<usize>,
    pub stats: Option<Value>,
    /// Mean decision time per stage by method (JSON), set with `stats`.
    pub decision_time: Option<Value>,
    pub target_dominated: Option<Rate>,
    pub created_at: String,
}

impl EvaluationRecord {
    /// Whether its final statistics are stored.
    pub fn is_complete(&self) -> bool {
        self.stats.is_some() && self.decision_time.is_some()
    }
}

const EVALUATION_COLUMNS: &str = "e.id, e.job_id, j.status, e.params, e.methods, e.weights_id, e.study_id, e.cell, \
     e.m1_run, e.stats, e.decision_time, e.target_dominated, e.created_at";

fn evaluation_from_row(row: &SqliteRow) -> Result<EvaluationRecord, StoreError> {
    let id = EvaluationId(row.try_get("id")?);
    let json_column = |name: &str| -> Result<Option<Value>, StoreError> {
        let text: Option<String> = row.try_get(name)?;
        Ok(text.map(|s| serde_json::from_str(&s)).transpose()?)
    };
    let target_dominated = json_column("target_dominated")?.map(serde_json::from_value).transpose()?;
    Ok(EvaluationRecord {
        id,
        job_id: JobId(row.try_get("job_id")?),
        status: parse(row.try_get::<&str, _>("status")?)?,
        params: typed_json(row, "params", format!("evaluation {id}"))?,
        methods: serde_json::from_str(row.try_get::<&str, _>("methods")?)?,
        weights_id: row.try_get::<Option<i64>, _>("weights_id")?.map(WeightsId),
        study_id: row.try_get::<Option<i64>, _>("study_id")?.map(StudyId),
        cell: row.try_get::<Option<i64>, _>("cell")?.map(|c| c as usize),
        m1_run: row.try_get::<Option<i64>, _>("m1_run")?.map(|r| r as usize),
        stats: json_column("stats")?,
        decision_time: json_column("decision_time")?,
        target_dominated,
        created_at: row.try_get("created_at")?,
    })
}

fn episode_from_row(row: &SqliteRow) -> Result<EpisodeRecord, StoreError> {
    Ok(EpisodeRecord {
        index: row.try_get::<i64, _>("idx")? as u64,
        method: parse(row.try_get::<&str, _>("method")?)?,
        outcome: parse(row.try_get::<&str, _>("outcome")?)?,
        stages: row.try_get::<i64, _>("stages")? as u32,
        final_time: row.try_get("final_time")?,
        decision_ns: row.try_get::<i64, _>("decision_ns")? as u64,
    })
}

/// Where an evaluation of a study cell belongs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellSlot {
    pub study_id: StudyId,
    pub cell: usize,
    pub m1_run: Option<usize>,
}

pub(super) async fn insert_evaluation(
    conn: &mut SqliteConnection,
    job_id: JobId,
    params: &EvaluateParams,
    slot: Option<CellSlot>,
) -> Result<EvaluationId, StoreError> {
    let id: i64 = sqlx::query_scalar(&format!(
        "INSERT INTO evaluations (job_id, study_id, cell, m1_run, params, methods, pursuers, evader_speed, weights_id, created_at) \
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, {NOW}) RETURNING id"
    ))
    .bind(job_id.0)
    .bind(slot.map(|s| s.study_id.0))
    .bind(slot.map(|s| s.cell as i64))
    .bind(slot.and_then(|s| s.m1_run).map(|r| r as i64))
    .bind(Json(params))
    .bind(serde_json::to_string(&params.methods)?)
    .bind(params.game.pursuers as i64)
    .bind(params.game.evader_speed)
    .bind(params.weights_id.map(|w| w.0))
    .fetch_one(conn)
    .await?;
    Ok(EvaluationId(id))
}

/// Filters of `GET /v1/evaluations`.
#[derive(Clone, Debug, Default)]
pub struct EvaluationFilter {
    pub method: Option<Method>,
    pub pursuers: Option<u64>,
    pub evader_speed: Option<f64>,
    pub weights_id: Option<WeightsId>,
}

/// Filters of `GET /v1/evaluations/{id}/episodes`.
#[derive(Clone, Debug, Default)]
pub struct EpisodeFilter {
    pub method: Option<Method>,
    pub outcome: Option<Outcome>,
    /// Only episodes after this (index, method) in (index, method) order.
    pub after: Option<(u64, Method)>,
}

/// Per-method totals of an evaluation's stored episodes, aggregated in SQL.
#[derive(Clone, Debug, PartialEq)]
pub struct OutcomeCounts {
    pub method: Method,
    pub totals: StatsAccumulator,
}

async fn set_results(
    conn: &mut SqliteConnection,
    evaluation_id: EvaluationId,
    stats: &Value,
    decision_time: &Value,
) -> Result<(), StoreError> {
    sqlx::query("UPDATE evaluations SET stats = ?, decision_time = ? WHERE id = ?")
        .bind(stats.to_string())
        .bind(decision_time.to_string())
        .bind(evaluation_id.0)
        .execute(conn)
        .await?;
    Ok(())
}

impl Store {
    /// The evaluations of a study cell, created (in one transaction) when missing.
    pub async fn cell_evaluations(
        &self,
        job_id: JobId,
        study_id: StudyId,
        cell: usize,
        evaluations: &[(Option<usize>, EvaluateParams)],
    ) -> Result<Vec<EvaluationRecord>, StoreError> {
        let mut tx = self.pool.begin().await?;
        let mut ids = Vec::new();
        for (m1_run, params) in evaluations {
            let existing: Option<i64> = sqlx::query_scalar(
                "SELECT id FROM evaluations WHERE study_id = ? AND cell = ? AND COALESCE(m1_run, -1) = ?",
            )
            .bind(study_id.0)
            .bind(cell as i64)
            .bind(m1_run.map_or(-1, |r| r as i64))
            .fetch_optional(&mut *tx)
            .await?;
            let id = match existing {
                Some(id) => EvaluationId(id),
                None => {
                    let slot = CellSlot { study_id, cell, m1_run: *m1_run };
                    insert_evaluation(&mut tx, job_id, params, Some(slot)).await?
                }
            };
            ids.push(id);
        }
        tx.commit().await?;
        let mut records = Vec::new();
        for id in ids {
            records.push(self.evaluation(id).await?.ok_or_else(|| StoreError::Corrupt("evaluation vanished".into()))?);
        }
        Ok(records)
    }

    /// Store the target-dominated share of an evaluation (it depends only on the games).
    pub async fn set_target_dominated(&self, evaluation_id: EvaluationId, rate: &Rate) -> Result<(), StoreError> {
        sqlx::query("UPDATE evaluations SET target_dominated = ? WHERE id = ?")
            .bind(Json(rate))
            .bind(evaluation_id.0)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Store one batch of episode outcomes of one or more evaluations and the job's progress
    /// after it, atomically.
    pub async fn store_episodes(
        &self,
        job_id: JobId,
        batches: &[(EvaluationId, &[EpisodeRecord])],
        done: u64,
    ) -> Result<(), StoreError> {
        let mut tx = self.pool.begin().await?;
        for &(evaluation_id, records) in batches {
            let head = "INSERT INTO episodes (evaluation_id, idx, method, outcome, stages, final_time, decision_ns) ";
            insert_rows(&mut tx, head, records, |b, r| {
                b.push_bind(evaluation_id.0)
                    .push_bind(r.index as i64)
                    .push_bind(r.method.as_str())
                    .push_bind(r.outcome.as_str())
                    .push_bind(i64::from(r.stages))
                    .push_bind(r.final_time)
                    .push_bind(r.decision_ns as i64);
            })
            .await?;
        }
        set_progress(&mut tx, job_id, done).await?;
        tx.commit().await?;
        Ok(())
    }

    /// Episodes of an evaluation in (index, method) order, from `after` (exclusive).
    pub async fn episodes(
        &self,
        evaluation_id: EvaluationId,
        filter: &EpisodeFilter,
        limit: u32,
    ) -> Result<Vec<EpisodeRecord>, StoreError> {
        let mut q = QueryBuilder::<Sqlite>::new(
            "SELECT idx, method, outcome, stages, final_time, decision_ns FROM episodes WHERE evaluation_id = ",
        );
        q.push_bind(evaluation_id.0);
        if let Some(method) = filter.method {
            q.push(" AND method = ").push_bind(method.as_str());
        }
        if let Some(outcome) = filter.outcome {
            q.push(" AND outcome = ").push_bind(outcome.as_str());
        }
        if let Some((idx, method)) = filter.after {
            q.push(" AND (idx, method) > (").push_bind(idx as i64).push(", ").push_bind(method.as_str()).push(")");
        }
        q.push(" ORDER BY idx, method LIMIT ").push_bind(i64::from(limit));
        q.build().fetch_all(&self.pool).await?.iter().map(episode_from_row).collect()
    }

    /// Whether episode `index` of `method` is stored.
    pub async fn has_episode(
        &self,
        evaluation_id: EvaluationId,
        index: u64,
        method: Method,
    ) -> Result<bool, StoreError> {
        let found: Option<i64> =
            sqlx::query_scalar("SELECT 1 FROM episodes WHERE evaluation_id = ? AND idx = ? AND method = ?")
                .bind(evaluation_id.0)
                .bind(index as i64)
                .bind(method.as_str())
                .fetch_optional(&self.pool)
                .await?;
        Ok(found.is_some())
    }

    /// Stored episodes with index in `from..to`, in the order the engine folds them (for
    /// resuming an evaluation a page at a time).
    pub async fn episodes_in_range(
        &self,
        evaluation_id: EvaluationId,
        from: u64,
        to: u64,
    ) -> Result<Vec<EpisodeRecord>, StoreError> {
        let rows = sqlx::query(
            "SELECT idx, method, outcome, stages, final_time, decision_ns FROM episodes \
             WHERE evaluation_id = ? AND idx >= ? AND idx < ? ORDER BY idx, method",
        )
        .bind(evaluation_id.0)
        .bind(from as i64)
        .bind(to as i64)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(episode_from_row).collect()
    }

    /// Per-method counts aggregated in SQL (for evaluations still running).
    pub async fn outcome_counts(&self, evaluation_id: EvaluationId) -> Result<Vec<OutcomeCounts>, StoreError> {
        let rows = sqlx::query(
            "SELECT method, COUNT(*) AS n, \
                    SUM(outcome = 'captured') AS captured, SUM(outcome = 'reached') AS reached, \
                    SUM(outcome = 'timeout') AS timeout, SUM(stages) AS stage_sum, \
                    COALESCE(SUM(CASE WHEN outcome = 'reached' THEN final_time END), 0.0) AS success_time_sum, \
                    SUM(decision_ns) AS decision_ns_sum \
             FROM episodes WHERE evaluation_id = ? GROUP BY method ORDER BY method",
        )
        .bind(evaluation_id.0)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(OutcomeCounts {
                    method: parse(r.try_get::<&str, _>("method")?)?,
                    totals: StatsAccumulator {
                        episodes: r.try_get::<i64, _>("n")? as u64,
                        captured: r.try_get::<i64, _>("captured")? as u64,
                        reached: r.try_get::<i64, _>("reached")? as u64,
                        timeout: r.try_get::<i64, _>("timeout")? as u64,
                        stage_sum: r.try_get::<i64, _>("stage_sum")? as u64,
                        success_time_sum: r.try_get("success_time_sum")?,
                        decision_ns_sum: r.try_get::<i64, _>("decision_ns_sum")? as u64,
                    },
                })
            })
            .collect()
    }

    /// Store an evaluation job's final statistics and mark the job succeeded, atomically.
    pub async fn complete_evaluation(
        &self,
        job_id: JobId,
        evaluation_id: EvaluationId,
        stats: &Value,
        decision_time: &Value,
        done: u64,
    ) -> Result<(), StoreError> {
        let mut tx = self.pool.begin().await?;
        set_results(&mut tx, evaluation_id, stats, decision_time).await?;
        mark_succeeded(&mut tx, job_id, done).await?;
        tx.commit().await?;
        Ok(())
    }

    /// Store the final statistics of a study cell's evaluations and the cell's paired tests,
    /// atomically.
    pub async fn complete_cell(
        &self,
        study_id: StudyId,
        cell: usize,
        setting: &Value,
        paired: &Value,
        results: &[(EvaluationId, Value, Value)],
    ) -> Result<(), StoreError> {
        let mut tx = self.pool.begin().await?;
        for (id, stats, decision_time) in results {
            set_results(&mut tx, *id, stats, decision_time).await?;
        }
        sqlx::query("INSERT OR REPLACE INTO study_cells (study_id, cell, setting, paired) VALUES (?, ?, ?, ?)")
            .bind(study_id.0)
            .bind(cell as i64)
            .bind(setting.to_string())
            .bind(paired.to_string())
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    pub async fn evaluation(&self, id: EvaluationId) -> Result<Option<EvaluationRecord>, StoreError> {
        let row = sqlx::query(&format!(
            "SELECT {EVALUATION_COLUMNS} FROM evaluations e JOIN jobs j ON j.id = e.job_id WHERE e.id = ?"
        ))
        .bind(id.0)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(evaluation_from_row).transpose()
    }

    pub async fn evaluations(
        &self,
        filter: &EvaluationFilter,
        limit: u32,
        before: Option<EvaluationId>,
    ) -> Result<Vec<EvaluationRecord>, StoreError> {
        let mut q = QueryBuilder::<Sqlite>::new(format!(
            "SELECT {EVALUATION_COLUMNS} FROM evaluations e JOIN jobs j ON j.id = e.job_id WHERE 1 = 1"
        ));
        if let Some(method) = filter.method {
            q.push(" AND EXISTS (SELECT 1 FROM json_each(e.methods) WHERE value = ")
                .push_bind(method.as_str())
                .push(")");
        }
        if let Some(n) = filter.pursuers {
            q.push(" AND e.pursuers = ").push_bind(n as i64);
        }
        if let Some(v) = filter.evader_speed {
            q.push(" AND e.evader_speed = ").push_bind(v);
        }
        if let Some(w) = filter.weights_id {
            q.push(" AND e.weights_id = ").push_bind(w.0);
        }
        if let Some(before) = before {
            q.push(" AND e.id < ").push_bind(before.0);
        }
        q.push(" ORDER BY e.id DESC LIMIT ").push_bind(i64::from(limit));
        q.build().fetch_all(&self.pool).await?.iter().map(evaluation_from_row).collect()
    }

    /// The evaluation of an evaluation job.
    pub async fn evaluation_of_job(&self, job_id: JobId) -> Result<Option<EvaluationRecord>, StoreError> {
        let row = sqlx::query(&format!(
            "SELECT {EVALUATION_COLUMNS} FROM evaluations e JOIN jobs j ON j.id = e.job_id \
             WHERE e.job_id = ? AND e.study_id IS NULL"
        ))
        .bind(job_id.0)
        .fetch_optional(&self.pool)
        .await?;
        row.as_ref().map(evaluation_from_row).transpose()
    }

    /// Every evaluation of a study, by cell and then base evaluation first.
    pub async fn study_evaluations(&self, study_id: StudyId) -> Result<Vec<EvaluationRecord>, StoreError> {
        let rows = sqlx::query(&format!(
            "SELECT {EVALUATION_COLUMNS} FROM evaluations e JOIN jobs j ON j.id = e.job_id \
             WHERE e.study_id = ? ORDER BY e.cell, COALESCE(e.m1_run, -1)"
        ))
        .bind(study_id.0)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(evaluation_from_row).collect()
    }
}
