//! Evaluations and their per-episode outcomes.

use crate::domain::UnitId;
use serde_json::Value;

use super::db::{args, position, Arg, Db, DbRow, Dialect, Sql, Tx};
use super::writes::{
    count_episodes, insert_episodes, leased, mark_succeeded, raise_progress, set_leased_progress, Lease,
};
use super::{Store, StoreError};
use crate::domain::params::EvaluateParams;
use crate::domain::{EvaluationId, JobId, JobStatus, PolicyId, StudyId, WeightsId};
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
    /// For the evaluation of a policy beside an evaluation job's methods: the policy.
    pub policy_id: Option<PolicyId>,
    /// An evaluation job's paired tests over its methods and policies, set with `stats`.
    pub paired: Option<Value>,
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

pub(super) fn evaluation_columns(d: &Dialect) -> String {
    format!(
        "e.id, e.job_id, j.status, e.params, e.methods, e.weights_id, e.study_id, e.cell, e.m1_run, e.policy_id, \
         e.paired, e.stats, e.decision_time, e.target_dominated, {}",
        (d.timestamp_text)("e.created_at")
    )
}

pub(super) fn evaluation_from_row(row: &DbRow) -> Result<EvaluationRecord, StoreError> {
    let id = EvaluationId(row.get("id")?);
    let target_dominated = row.json_opt("target_dominated")?.map(serde_json::from_value).transpose()?;
    let index =
        |column: &str| -> Result<Option<usize>, StoreError> { Ok(row.get::<Option<i64>>(column)?.map(|v| v as usize)) };
    Ok(EvaluationRecord {
        id,
        job_id: JobId(row.get("job_id")?),
        status: row.parsed("status")?,
        params: row.json("params", format!("evaluation {id}"))?,
        methods: row.json("methods", format!("evaluation {id}"))?,
        weights_id: row.get::<Option<i64>>("weights_id")?.map(WeightsId),
        study_id: row.get::<Option<i64>>("study_id")?.map(StudyId),
        cell: index("cell")?,
        m1_run: index("m1_run")?,
        policy_id: row.get::<Option<i64>>("policy_id")?.map(PolicyId),
        paired: row.json_opt("paired")?,
        stats: row.json_opt("stats")?,
        decision_time: row.json_opt("decision_time")?,
        target_dominated,
        created_at: row.get("created_at")?,
    })
}

fn episode_from_row(row: &DbRow) -> Result<EpisodeRecord, StoreError> {
    Ok(EpisodeRecord {
        index: row.count("idx")?,
        method: row.parsed("method")?,
        outcome: row.parsed("outcome")?,
        stages: row.count("stages")? as u32,
        final_time: row.get("final_time")?,
        decision_ns: row.count("decision_ns")?,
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
    tx: &mut Tx,
    db: &Db,
    job_id: JobId,
    params: &EvaluateParams,
    slot: Option<CellSlot>,
    policy: Option<PolicyId>,
) -> Result<EvaluationId, StoreError> {
    let sql = format!(
        "INSERT INTO evaluations (job_id, study_id, cell, m1_run, params, methods, pursuers, evader_speed, weights_id, \
         policy_id, created_at) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, {}) RETURNING id",
        db.dialect().now
    );
    let args = vec![
        job_id.0.into(),
        slot.map(|s| s.study_id.0).into(),
        slot.map(|s| s.cell as i64).into(),
        slot.and_then(|s| s.m1_run).map(|r| r as i64).into(),
        Arg::json(params)?,
        Arg::json(&params.methods)?,
        (params.game.pursuers as i64).into(),
        params.game.evader_speed.into(),
        params.weights_id.map(|w| w.0).into(),
        policy.map(|p| p.0).into(),
    ];
    Ok(EvaluationId(tx.fetch_one(&sql, args).await?.get("id")?))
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
    tx: &mut Tx,
    evaluation_id: EvaluationId,
    stats: &Value,
    decision_time: &Value,
) -> Result<(), StoreError> {
    let sql = "UPDATE evaluations SET stats = $1, decision_time = $2 WHERE id = $3";
    tx.execute(sql, vec![Arg::json(stats)?, Arg::json(decision_time)?, evaluation_id.0.into()]).await?;
    Ok(())
}

impl Store {
    /// The evaluations of a study cell, created (in one transaction) when missing, under the
    /// job's lease or a helper's on one of the cell's units.
    pub async fn cell_evaluations(
        &self,
        lease: &Lease,
        study_id: StudyId,
        cell: usize,
        evaluations: &[(Option<usize>, EvaluateParams)],
    ) -> Result<Vec<EvaluationRecord>, StoreError> {
        let job_id = lease.job;
        let mut tx = leased(&self.db, lease).await?;
        // The holder and helpers may create a cell's evaluations at the same time: the study's
        // row lock makes the second wait and then find the first one's rows.
        tx.execute("UPDATE studies SET name = name WHERE id = $1", args![study_id.0]).await?;
        let mut ids = Vec::new();
        for (m1_run, params) in evaluations {
            let policy = params.played_policy().map(|p| p.id);
            let existing = tx
                .fetch_optional(
                    "SELECT id FROM evaluations WHERE study_id = $1 AND cell = $2 AND COALESCE(m1_run, -1) = $3 \
                     AND COALESCE(policy_id, -1) = $4",
                    args![study_id.0, cell as i64, m1_run.map_or(-1, |r| r as i64), policy.map_or(-1, |p| p.0)],
                )
                .await?;
            let id = match existing {
                Some(row) => EvaluationId(row.get("id")?),
                None => {
                    let slot = CellSlot { study_id, cell, m1_run: *m1_run };
                    insert_evaluation(&mut tx, &self.db, job_id, params, Some(slot), policy).await?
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
    pub async fn set_target_dominated(
        &self,
        lease: &Lease,
        evaluation_id: EvaluationId,
        rate: &Rate,
    ) -> Result<(), StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        let sql = "UPDATE evaluations SET target_dominated = $1 WHERE id = $2";
        tx.execute(sql, vec![Arg::json(rate)?, evaluation_id.0.into()]).await?;
        tx.commit().await
    }

    /// Store one batch of episode outcomes of one or more evaluations and the job's progress
    /// after it, atomically; with `unit`, also raise the work recorded for the unit the batch
    /// belongs to (its id, its work so far). A helper's `done` is not written
    /// ([`set_leased_progress`]).
    pub async fn store_episodes(
        &self,
        lease: &Lease,
        batches: &[(EvaluationId, &[EpisodeRecord])],
        done: u64,
        unit: Option<(UnitId, u64)>,
    ) -> Result<(), StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        let stored: usize = batches.iter().map(|b| b.1.len()).sum();
        count_episodes(&mut tx, lease, stored as u64).await?;
        for &(evaluation_id, records) in batches {
            insert_episodes(&mut tx, evaluation_id, records).await?;
        }
        set_leased_progress(&mut tx, &self.db, lease, done).await?;
        if let Some((unit, work)) = unit {
            raise_progress(&mut tx, unit, work).await?;
        }
        tx.commit().await
    }

    /// Episodes of an evaluation in (index, method) order, from `after` (exclusive).
    pub async fn episodes(
        &self,
        evaluation_id: EvaluationId,
        filter: &EpisodeFilter,
        limit: u32,
    ) -> Result<Vec<EpisodeRecord>, StoreError> {
        let mut q = Sql::new(
            "SELECT idx, method, outcome, stages, final_time, decision_ns FROM episodes WHERE evaluation_id = ",
        );
        q.bind(evaluation_id.0);
        if let Some(method) = filter.method {
            q.push(" AND method = ").bind(method.as_str());
        }
        if let Some(outcome) = filter.outcome {
            q.push(" AND outcome = ").bind(outcome.as_str());
        }
        if let Some((idx, method)) = filter.after {
            q.push(" AND (idx, method) > (").bind(idx as i64).push(", ").bind(method.as_str()).push(")");
        }
        q.push(" ORDER BY idx, method LIMIT ").bind(i64::from(limit));
        self.db.run(&q).await?.iter().map(episode_from_row).collect()
    }

    /// Whether episode `index` of `method` is stored.
    pub async fn has_episode(
        &self,
        evaluation_id: EvaluationId,
        index: u64,
        method: Method,
    ) -> Result<bool, StoreError> {
        let sql = "SELECT 1 AS found FROM episodes WHERE evaluation_id = $1 AND idx = $2 AND method = $3";
        Ok(self.db.fetch_optional(sql, args![evaluation_id.0, position(index), method.as_str()]).await?.is_some())
    }

    /// Stored episodes with index in `from..to`, in the order the engine folds them (for
    /// resuming an evaluation a page at a time).
    pub async fn episodes_in_range(
        &self,
        evaluation_id: EvaluationId,
        from: u64,
        to: u64,
    ) -> Result<Vec<EpisodeRecord>, StoreError> {
        let sql = "SELECT idx, method, outcome, stages, final_time, decision_ns FROM episodes \
                   WHERE evaluation_id = $1 AND idx >= $2 AND idx < $3 ORDER BY idx, method";
        let rows = self.db.fetch_all(sql, args![evaluation_id.0, position(from), position(to)]).await?;
        rows.iter().map(episode_from_row).collect()
    }

    /// Stored episodes with index in `from..to` of each of `evaluation_ids` (in that order),
    /// each in the order the engine folds them: what a cell's evaluations stored, read in one
    /// statement, so from one snapshot. Read one evaluation at a time, a helper's unit that
    /// commits between two reads would show the cell's evaluations storing different episodes.
    pub async fn cell_episodes_in_range(
        &self,
        evaluation_ids: &[EvaluationId],
        from: u64,
        to: u64,
    ) -> Result<Vec<Vec<EpisodeRecord>>, StoreError> {
        let mut pages: Vec<Vec<EpisodeRecord>> = vec![Vec::new(); evaluation_ids.len()];
        if evaluation_ids.is_empty() {
            return Ok(pages);
        }
        let mut q = Sql::new(
            "SELECT evaluation_id, idx, method, outcome, stages, final_time, decision_ns FROM episodes WHERE idx >= ",
        );
        q.bind(position(from)).push(" AND idx < ").bind(position(to)).push(" AND evaluation_id IN (");
        for (i, id) in evaluation_ids.iter().enumerate() {
            if i > 0 {
                q.push(", ");
            }
            q.bind(id.0);
        }
        q.push(") ORDER BY evaluation_id, idx, method");
        for row in self.db.run(&q).await? {
            let id = EvaluationId(row.get("evaluation_id")?);
            // A cell names an evaluation once; should it name one twice, both get its rows.
            for (page, _) in pages.iter_mut().zip(evaluation_ids).filter(|(_, &wanted)| wanted == id) {
                page.push(episode_from_row(&row)?);
            }
        }
        Ok(pages)
    }

    /// Per-method counts aggregated in SQL (for evaluations still running).
    pub async fn outcome_counts(&self, evaluation_id: EvaluationId) -> Result<Vec<OutcomeCounts>, StoreError> {
        // Sums are cast back to bigint: PostgreSQL sums bigints as numeric.
        let sql = "SELECT method, COUNT(*) AS n, \
                    CAST(SUM(CASE WHEN outcome = 'captured' THEN 1 ELSE 0 END) AS BIGINT) AS captured, \
                    CAST(SUM(CASE WHEN outcome = 'reached' THEN 1 ELSE 0 END) AS BIGINT) AS reached, \
                    CAST(SUM(CASE WHEN outcome = 'timeout' THEN 1 ELSE 0 END) AS BIGINT) AS timeout, \
                    CAST(SUM(CASE WHEN outcome = 'invalid' THEN 1 ELSE 0 END) AS BIGINT) AS invalid, \
                    CAST(SUM(stages) AS BIGINT) AS stage_sum, \
                    CAST(COALESCE(SUM(CASE WHEN outcome = 'reached' THEN final_time END), 0.0) AS DOUBLE PRECISION) AS success_time_sum, \
                    CAST(SUM(decision_ns) AS BIGINT) AS decision_ns_sum \
             FROM episodes WHERE evaluation_id = $1 GROUP BY method ORDER BY method";
        let rows = self.db.fetch_all(sql, args![evaluation_id.0]).await?;
        rows.iter()
            .map(|r| {
                Ok(OutcomeCounts {
                    method: r.parsed("method")?,
                    totals: StatsAccumulator {
                        episodes: r.count("n")?,
                        captured: r.count("captured")?,
                        reached: r.count("reached")?,
                        timeout: r.count("timeout")?,
                        invalid: r.count("invalid")?,
                        stage_sum: r.count("stage_sum")?,
                        success_time_sum: r.get("success_time_sum")?,
                        decision_ns_sum: r.count("decision_ns_sum")?,
                    },
                })
            })
            .collect()
    }

    /// Store an evaluation job's final statistics and mark the job succeeded, atomically.
    /// Store the final statistics of an evaluation job's evaluations (its own first, then its
    /// policies', as `(id, stats, decision time)`) and its paired tests, and mark it succeeded,
    /// atomically.
    pub async fn complete_evaluation(
        &self,
        lease: &Lease,
        results: &[(EvaluationId, Value, Value)],
        paired: &Value,
        done: u64,
    ) -> Result<(), StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        for (id, stats, decision_time) in results {
            set_results(&mut tx, *id, stats, decision_time).await?;
        }
        if let Some((own, _, _)) = results.first() {
            tx.execute("UPDATE evaluations SET paired = $1 WHERE id = $2", vec![Arg::json(paired)?, own.0.into()])
                .await?;
        }
        mark_succeeded(&mut tx, &self.db, lease, done).await?;
        tx.commit().await
    }

    /// Store the final statistics of a study cell's evaluations and the cell's paired tests,
    /// atomically.
    pub async fn complete_cell(
        &self,
        lease: &Lease,
        study_id: StudyId,
        cell: usize,
        setting: &Value,
        paired: &Value,
        results: &[(EvaluationId, Value, Value)],
    ) -> Result<(), StoreError> {
        let mut tx = leased(&self.db, lease).await?;
        for (id, stats, decision_time) in results {
            set_results(&mut tx, *id, stats, decision_time).await?;
        }
        let sql = "INSERT INTO study_cells (study_id, cell, setting, paired) VALUES ($1, $2, $3, $4) \
                   ON CONFLICT (study_id, cell) DO UPDATE SET setting = excluded.setting, paired = excluded.paired";
        tx.execute(sql, vec![study_id.0.into(), (cell as i64).into(), Arg::json(setting)?, Arg::json(paired)?]).await?;
        tx.commit().await
    }

    pub async fn evaluation(&self, id: EvaluationId) -> Result<Option<EvaluationRecord>, StoreError> {
        let sql = format!(
            "SELECT {} FROM evaluations e JOIN jobs j ON j.id = e.job_id WHERE e.id = $1",
            evaluation_columns(self.db.dialect())
        );
        let row = self.db.fetch_optional(&sql, args![id.0]).await?;
        row.as_ref().map(evaluation_from_row).transpose()
    }

    pub async fn evaluations(
        &self,
        filter: &EvaluationFilter,
        limit: u32,
        before: Option<EvaluationId>,
    ) -> Result<Vec<EvaluationRecord>, StoreError> {
        let d = self.db.dialect();
        let mut q = Sql::new(format!(
            "SELECT {} FROM evaluations e JOIN jobs j ON j.id = e.job_id WHERE 1 = 1",
            evaluation_columns(d)
        ));
        if let Some(method) = filter.method {
            q.args.push(method.as_str().into());
            let param = format!("${}", q.args.len());
            q.push(" AND ").push(&(d.array_contains)("e.methods", &param));
        }
        if let Some(n) = filter.pursuers {
            q.push(" AND e.pursuers = ").bind(n as i64);
        }
        if let Some(v) = filter.evader_speed {
            q.push(" AND e.evader_speed = ").bind(v);
        }
        if let Some(w) = filter.weights_id {
            q.push(" AND e.weights_id = ").bind(w.0);
        }
        if let Some(before) = before {
            q.push(" AND e.id < ").bind(before.0);
        }
        q.push(" ORDER BY e.id DESC LIMIT ").bind(i64::from(limit));
        self.db.run(&q).await?.iter().map(evaluation_from_row).collect()
    }

    /// The evaluation of an evaluation job.
    pub async fn evaluation_of_job(&self, job_id: JobId) -> Result<Option<EvaluationRecord>, StoreError> {
        let sql = format!(
            "SELECT {} FROM evaluations e JOIN jobs j ON j.id = e.job_id \
             WHERE e.job_id = $1 AND e.study_id IS NULL AND e.policy_id IS NULL",
            evaluation_columns(self.db.dialect())
        );
        let row = self.db.fetch_optional(&sql, args![job_id.0]).await?;
        row.as_ref().map(evaluation_from_row).transpose()
    }

    /// Every evaluation of a study, by cell, in the cell's order: the base evaluation, M-1's
    /// runs, then the policies' (in the study's order, which is the order they were stored).
    pub async fn study_evaluations(&self, study_id: StudyId) -> Result<Vec<EvaluationRecord>, StoreError> {
        let sql = format!(
            "SELECT {} FROM evaluations e JOIN jobs j ON j.id = e.job_id \
             WHERE e.study_id = $1 ORDER BY e.cell, e.policy_id IS NOT NULL, COALESCE(e.m1_run, -1), e.id",
            evaluation_columns(self.db.dialect())
        );
        let rows = self.db.fetch_all(&sql, args![study_id.0]).await?;
        rows.iter().map(evaluation_from_row).collect()
    }
}
