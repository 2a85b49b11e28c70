//! The cell of evaluations an evaluation job plays: its own, then one per ONNX policy it
//! names, on the same games. Built the same way by its holder and by any helper.

use std::sync::Arc;

use super::JobError;
use crate::domain::params::EvaluateParams;
use crate::domain::policy::PlayedPolicy;
use crate::domain::study::PolicyModels;
use crate::domain::JobId;
use crate::engine::evaluation::Evaluator;
use crate::engine::policy::onnx::OnnxModel;
use crate::engine::study::CellRunner;
use crate::store::{EvaluationRecord, Store};

/// The cell an evaluation job plays: its own evaluation first, then one per policy, each
/// policy's model read from the store (so a worker of another process plays it the same).
pub(super) async fn evaluation_cell(
    store: &Store,
    job_id: JobId,
    params: &EvaluateParams,
) -> Result<(CellRunner, Vec<EvaluationRecord>), JobError> {
    let own = store
        .evaluation_of_job(job_id)
        .await?
        .ok_or_else(|| JobError::Params("the job has no evaluation row".into()))?;
    let of_policies = store.policy_evaluations_of_job(job_id).await?;
    if of_policies.len() != params.policies.len() {
        return Err(JobError::Params(format!(
            "the job names {} policies but stored {} evaluations of them",
            params.policies.len(),
            of_policies.len()
        )));
    }
    let models = read_policy_models(store, &params.policies).await?;
    let mut evaluators = vec![params.evaluator().map_err(params_error)?.clone()];
    for (k, played) in params.policies.iter().enumerate() {
        let model = models[&played.id].clone();
        evaluators.push(Evaluator::with_external(params.of_policy(k).spec(), Some(model)).map_err(params_error)?);
    }
    let cell = CellRunner::of_evaluators(evaluators, &[]).map_err(params_error)?;
    Ok((cell, std::iter::once(own).chain(of_policies).collect()))
}

/// The models of `policies`, read from the store (so a worker of another process plays them
/// the same) and checked off the runtime.
pub(super) async fn read_policy_models(store: &Store, policies: &[PlayedPolicy]) -> Result<PolicyModels, JobError> {
    let mut models = PolicyModels::new();
    for played in policies {
        let missing = || JobError::Params(format!("policy {} ({}) is no longer stored", played.id, played.name));
        let policy = store.policy(played.id).await?.ok_or_else(missing)?;
        let bytes = store.policy_model(played.id).await?.ok_or_else(missing)?;
        // Reading a model is CPU work: off the runtime.
        let model = tokio::task::spawn_blocking(move || {
            OnnxModel::from_bytes(&bytes, policy.decode, Some(policy.pursuers))
                .map_err(|e| format!("policy {} ({}): {e}", policy.id, policy.name))
        })
        .await
        .map_err(|e| JobError::Engine(e.to_string()))?
        .map_err(JobError::Params)?;
        models.insert(played.id, Arc::new(model));
    }
    Ok(models)
}

fn params_error(e: impl std::fmt::Display) -> JobError {
    JobError::Params(e.to_string())
}
