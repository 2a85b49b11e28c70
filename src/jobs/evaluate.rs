//! Evaluation jobs: one evaluation, run as a cell of one.

use super::pipeline::{run_cell, target_dominated};
use super::{JobContext, JobEnd, JobError, JobWork};
use crate::domain::params::EvaluateParams;
use crate::engine::study::CellRunner;
use crate::store::{StoreError, UnitPart};

impl JobWork for EvaluateParams {
    async fn run(&self, ctx: &JobContext) -> Result<JobEnd, JobError> {
        let evaluation = ctx
            .store()
            .evaluation_of_job(ctx.job.id)
            .await?
            .ok_or_else(|| JobError::Params("the job has no evaluation row".into()))?;
        let cell = CellRunner::of_evaluators(
            vec![self.evaluator().map_err(|e| JobError::Params(e.to_string()))?.clone()],
            &[],
        )
        .map_err(|e| JobError::Params(e.to_string()))?;
        let Some(dominated) = target_dominated(ctx, &cell, std::slice::from_ref(&evaluation)).await? else {
            return Ok(ctx.end_of_stopped_run());
        };
        let (cell, finished) = run_cell(ctx, cell, vec![evaluation.id], 0, Some(UnitPart::Episodes)).await?;
        if !finished {
            return Ok(ctx.end_of_stopped_run());
        }
        let report = cell.reports(&dominated).remove(0);
        let stats = serde_json::to_value(&report.methods).map_err(StoreError::from)?;
        let decision_time = serde_json::to_value(&report.decision_time_us).map_err(StoreError::from)?;
        ctx.store().complete_evaluation(&ctx.lease, evaluation.id, &stats, &decision_time, self.episodes).await?;
        Ok(JobEnd::Completed)
    }
}
