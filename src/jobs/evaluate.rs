//! Evaluation jobs: one evaluation, and one per ONNX policy it names (on the same games), run
//! as a cell of them so that every method and policy is compared on the same games.

use super::evaluation_cell::evaluation_cell;
use super::pipeline::{run_cell, target_dominated};
use super::{JobContext, JobEnd, JobError, JobWork};
use crate::domain::params::EvaluateParams;
use crate::domain::study::evaluation_paired_tests;
use crate::store::{StoreError, UnitPart};

impl JobWork for EvaluateParams {
    async fn run(&self, ctx: &JobContext) -> Result<JobEnd, JobError> {
        let (cell, evaluations) = evaluation_cell(ctx.store(), ctx.job.id, self).await?;
        let Some(dominated) = target_dominated(ctx, &cell, &evaluations).await? else {
            return Ok(ctx.end_of_stopped_run());
        };
        let ids = evaluations.iter().map(|e| e.id).collect();
        let (cell, finished) = run_cell(ctx, cell, ids, 0, Some(UnitPart::Episodes)).await?;
        if !finished {
            return Ok(ctx.end_of_stopped_run());
        }
        let mut results = Vec::with_capacity(evaluations.len());
        for (e, report) in evaluations.iter().zip(cell.reports(&dominated)) {
            let stats = serde_json::to_value(&report.methods).map_err(StoreError::from)?;
            let decision_time = serde_json::to_value(&report.decision_time_us).map_err(StoreError::from)?;
            results.push((e.id, stats, decision_time));
        }
        let paired =
            serde_json::to_value(evaluation_paired_tests(cell.paired(), &self.policies)).map_err(StoreError::from)?;
        let done = self.episodes * self.evaluations();
        ctx.store().complete_evaluation(&ctx.lease, &results, &paired, done).await?;
        Ok(JobEnd::Completed)
    }
}
