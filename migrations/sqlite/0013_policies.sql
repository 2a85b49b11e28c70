-- ONNX evaders uploaded by users (POST /v1/policies): the model's bytes as uploaded, what the
-- upload checked (decode, pursuers, shapes, parameters) and its measured decision time.
-- Names label results (policy:NAME), so each names one model.
CREATE TABLE policies (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    name        TEXT    NOT NULL UNIQUE,
    decode      TEXT    NOT NULL,
    pursuers    INTEGER NOT NULL,
    -- JSON: input and output shapes, parameter count, decision time.
    summary     TEXT    NOT NULL,
    size_bytes  INTEGER NOT NULL,
    sha256      TEXT    NOT NULL,
    model       BLOB    NOT NULL,
    created_at  TEXT    NOT NULL
);

-- An evaluation that plays a policy beside another's methods (the same job, the same games):
-- the policy it plays. The job's own evaluation keeps the paired tests of all of them.
ALTER TABLE evaluations ADD COLUMN policy_id INTEGER REFERENCES policies (id);
ALTER TABLE evaluations ADD COLUMN paired TEXT;

-- A cell of a study holds one evaluation per policy beside its base and M-1 evaluations.
DROP INDEX evaluations_by_cell;
CREATE UNIQUE INDEX evaluations_by_cell ON evaluations (study_id, cell, COALESCE(m1_run, -1), COALESCE(policy_id, -1))
    WHERE study_id IS NOT NULL;
