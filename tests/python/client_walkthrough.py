"""The README walkthrough through the client openapi-python-client generates from
api/openapi.yaml: train, evaluate the weights, run a small study, and read the rates, the study
cells, the pictures and episodes.csv. Prints what it read as JSON for the Rust test to compare
with the server's own answers. Usage: client_walkthrough.py BASE_URL"""

import csv
import io
import json
import sys
import time

from pegq_client import Client
from pegq_client.api.default import (
    create_job,
    get_episodes_csv,
    get_evaluation,
    get_job,
    get_rates_svg,
    get_study,
    get_study_csv,
    get_training_log_csv,
    get_weights,
    health,
)
from pegq_client.models import (
    ErrorBody,
    EvaluateJobRequest,
    EvaluateJobRequestKind,
    EvaluateParams,
    EvaluateResult,
    Job,
    JobStatus,
    Method,
    Outcome,
    StudyJobRequest,
    StudyJobRequestKind,
    StudyParams,
    StudyParamsVary,
    StudyResult,
    TrainJobRequest,
    TrainJobRequestKind,
    TrainParams,
    TrainResult,
)

client = Client(base_url=sys.argv[1], raise_on_unexpected_status=True, timeout=60.0)


def submit(request) -> Job:
    job = create_job.sync(client=client, body=request)
    assert isinstance(job, Job), f"the job was refused: {job}"
    assert job.status == JobStatus.QUEUED or job.status == JobStatus.RUNNING, job.status
    return job


def finished(job: Job) -> Job:
    deadline = time.monotonic() + 300
    while job.status in (JobStatus.QUEUED, JobStatus.RUNNING):
        assert time.monotonic() < deadline, f"job {job.id} did not finish"
        time.sleep(0.05)
        job = get_job.sync(job.id, client=client)
    assert job.status == JobStatus.SUCCEEDED, f"job {job.id}: {job.status} {job.error}"
    return job


assert health.sync(client=client).status == "ok"

# Train M-1 (a short run of the paper's learner).
train = finished(submit(TrainJobRequest(kind=TrainJobRequestKind.TRAIN, params=TrainParams(episodes=300, seed=1))))
assert isinstance(train.result, TrainResult)
weights = get_weights.sync(train.result.weights_id, client=client)
assert len(weights.w) == 4
log = list(csv.DictReader(io.StringIO(get_training_log_csv.sync(weights.id, client=client))))
assert len(log) == weights.episodes and float(log[-1]["w0"]) == weights.w[0]

# Evaluate it against M-2 on the same games.
evaluate = finished(
    submit(
        EvaluateJobRequest(
            kind=EvaluateJobRequestKind.EVALUATE,
            params=EvaluateParams(
                methods=[Method.M1, Method.M2], weights_id=weights.id, pursuers=3, grid=5, episodes=400, seed=7
            ),
        )
    )
)
assert isinstance(evaluate.result, EvaluateResult)
evaluation = get_evaluation.sync(evaluate.result.evaluation_id, client=client)
rates = {
    m: {o: getattr(evaluation.methods[m], o).rate for o in ("captured", "reached", "timeout")}
    for m in evaluation.methods.additional_keys
}
svg = get_rates_svg.sync(evaluation.id, client=client)
assert svg.lstrip().startswith("<svg") or svg.lstrip().startswith("<?xml"), svg[:80]

# Every game in one request, one row per game with both methods side by side.
text = get_episodes_csv.sync(evaluation.id, client=client)
games = list(csv.DictReader(io.StringIO(text)))
assert len(games) == 400
for m, by_outcome in rates.items():
    captured = sum(1 for g in games if g[f"{m}_outcome"] == "captured")
    assert captured == evaluation.methods[m].captured.count, (m, captured)
lost = get_episodes_csv.sync(evaluation.id, client=client, method="m1", outcome=Outcome.CAPTURED)
assert len(lost.splitlines()) - 1 == evaluation.methods["m1"].captured.count

# A bad request comes back as the documented error body, naming the field.
refused = create_job.sync(
    client=client,
    body=EvaluateJobRequest(kind=EvaluateJobRequestKind.EVALUATE, params=EvaluateParams(episodes=0)),
)
assert isinstance(refused, ErrorBody) and refused.error.field == "episodes", refused

# A small study: two settings of the number of pursuers, M-2 against seek.
vary = StudyParamsVary()
vary["pursuers"] = [2, 3]
study_job = finished(
    submit(
        StudyJobRequest(
            kind=StudyJobRequestKind.STUDY,
            params=StudyParams(name="client", methods=[Method.M2, Method.SEEK], episodes=100, vary=vary),
        )
    )
)
assert isinstance(study_job.result, StudyResult)
study = get_study.sync(study_job.result.study_id, client=client)
cells = [
    {
        "setting": cell.setting.to_dict(),
        "captured": {m: cell.methods[m].captured.rate for m in cell.methods.additional_keys},
    }
    for cell in study.cells
]
cells_csv = list(csv.DictReader(io.StringIO(get_study_csv.sync(study.id, client=client))))
assert len(cells_csv) == 2 * 2

json.dump(
    {
        "weights_id": weights.id,
        "w": weights.w,
        "evaluation_id": evaluation.id,
        "rates": rates,
        "games": len(games),
        "study_id": study.id,
        "cells": cells,
    },
    sys.stdout,
)
