-- pegq schema, version 3: typed job specs, studies, and several trainings and evaluations per
-- job (a study trains M-1 once per training seed and evader speed, and stores every cell as
-- evaluations).
--
-- SQLite cannot change a CHECK or UNIQUE constraint in place, so every table is rebuilt. A
-- rename rewrites the foreign keys that point at the renamed table, so the old tables are
-- renamed together (they keep pointing at each other), the new ones are created under the
-- old names, the rows are copied, and the old tables are dropped children first: no foreign
-- key is ever left dangling, with enforcement on.

DROP INDEX jobs_by_status;
DROP INDEX evaluations_by_setting;
DROP INDEX episodes_by_method;
ALTER TABLE episodes RENAME TO episodes_v1;
ALTER TABLE evaluations RENAME TO evaluations_v1;
ALTER TABLE training_log RENAME TO training_log_v1;
ALTER TABLE weights RENAME TO weights_v1;
ALTER TABLE jobs RENAME TO jobs_v1;

CREATE TABLE jobs (
    id               INTEGER PRIMARY KEY AUTOINCREMENT,
    kind             TEXT    NOT NULL CHECK (kind IN ('train', 'evaluate', 'study')),
    status           TEXT    NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    -- The typed job spec {"kind": ..., "params": {...}} with every default resolved; `kind`
    -- repeats its tag so the queue can be filtered by kind.
    spec             TEXT    NOT NULL CHECK (json_extract(spec, '$.kind') = kind),
    progress_done    INTEGER NOT NULL DEFAULT 0,
    progress_total   INTEGER NOT NULL,
    error            TEXT,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    -- Training: the trainer state at the last stored episode (JSON), for resumption.
    checkpoint       TEXT,
    created_at       TEXT    NOT NULL,
    started_at       TEXT,
    finished_at      TEXT
);
CREATE INDEX jobs_by_status ON jobs (status, id);

CREATE TABLE studies (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id     INTEGER NOT NULL UNIQUE REFERENCES jobs (id),
    name       TEXT    NOT NULL,
    created_at TEXT    NOT NULL
);

-- A learned weight vector: run 0 of a training job, or the run-th training of a study.
CREATE TABLE weights (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id       INTEGER NOT NULL REFERENCES jobs (id),
    run          INTEGER NOT NULL DEFAULT 0,
    w            TEXT    NOT NULL,
    params       TEXT    NOT NULL,
    converged    INTEGER NOT NULL,
    episodes     INTEGER NOT NULL,
    last_delta_w REAL    NOT NULL,
    summary      TEXT    NOT NULL,
    created_at   TEXT    NOT NULL,
    UNIQUE (job_id, run)
);

CREATE TABLE training_log (
    job_id   INTEGER NOT NULL REFERENCES jobs (id),
    run      INTEGER NOT NULL DEFAULT 0,
    episode  INTEGER NOT NULL,
    outcome  TEXT    NOT NULL,
    stages   INTEGER NOT NULL,
    ret      REAL    NOT NULL,
    delta_w  REAL    NOT NULL,
    PRIMARY KEY (job_id, run, episode)
) WITHOUT ROWID;

CREATE TABLE evaluations (
    id               INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id           INTEGER NOT NULL REFERENCES jobs (id),
    -- Set on the evaluations of a study cell: the cell, and for an M-1 evaluation the index of
    -- its weights among the study's (NULL for the evaluation of the methods without weights).
    study_id         INTEGER REFERENCES studies (id),
    cell             INTEGER,
    m1_run           INTEGER,
    params           TEXT    NOT NULL,
    methods          TEXT    NOT NULL,
    pursuers         INTEGER NOT NULL,
    evader_speed     REAL    NOT NULL,
    weights_id       INTEGER REFERENCES weights (id),
    -- Final statistics per method (JSON), set when the evaluation completes.
    stats            TEXT,
    decision_time    TEXT,
    -- {"count","rate","ci95"} of the games that start target-dominated, set when the job starts.
    target_dominated TEXT,
    created_at       TEXT    NOT NULL
);
CREATE INDEX evaluations_by_job ON evaluations (job_id);
CREATE INDEX evaluations_by_setting ON evaluations (pursuers, evader_speed);
CREATE UNIQUE INDEX evaluations_by_cell ON evaluations (study_id, cell, COALESCE(m1_run, -1))
    WHERE study_id IS NOT NULL;

CREATE TABLE episodes (
    evaluation_id INTEGER NOT NULL REFERENCES evaluations (id),
    idx           INTEGER NOT NULL,
    method        TEXT    NOT NULL,
    outcome       TEXT    NOT NULL,
    stages        INTEGER NOT NULL,
    final_time    REAL    NOT NULL,
    decision_ns   INTEGER NOT NULL DEFAULT 0,
    PRIMARY KEY (evaluation_id, idx, method)
) WITHOUT ROWID;
CREATE INDEX episodes_by_method ON episodes (evaluation_id, method, idx);

-- A finished study cell: its setting and its paired tests (JSON).
CREATE TABLE study_cells (
    study_id INTEGER NOT NULL REFERENCES studies (id),
    cell     INTEGER NOT NULL,
    setting  TEXT    NOT NULL,
    paired   TEXT    NOT NULL,
    PRIMARY KEY (study_id, cell)
) WITHOUT ROWID;

INSERT INTO jobs (id, kind, status, spec, progress_done, progress_total, error, cancel_requested, checkpoint,
                  created_at, started_at, finished_at)
    SELECT id, kind, status, json_object('kind', kind, 'params', json(params)), progress_done, progress_total,
           error, cancel_requested, checkpoint, created_at, started_at, finished_at
    FROM jobs_v1;
INSERT INTO weights (id, job_id, run, w, params, converged, episodes, last_delta_w, summary, created_at)
    SELECT id, job_id, 0, w, params, converged, episodes, last_delta_w, summary, created_at FROM weights_v1;
INSERT INTO training_log (job_id, run, episode, outcome, stages, ret, delta_w)
    SELECT job_id, 0, episode, outcome, stages, ret, delta_w FROM training_log_v1;
INSERT INTO evaluations (id, job_id, params, methods, pursuers, evader_speed, weights_id, stats, decision_time,
                         created_at)
    SELECT id, job_id, params, methods, pursuers, evader_speed, weights_id, stats, decision_time, created_at
    FROM evaluations_v1;
INSERT INTO episodes (evaluation_id, idx, method, outcome, stages, final_time, decision_ns)
    SELECT evaluation_id, idx, method, outcome, stages, final_time, decision_ns FROM episodes_v1;

DROP TABLE episodes_v1;
DROP TABLE evaluations_v1;
DROP TABLE training_log_v1;
DROP TABLE weights_v1;
DROP TABLE jobs_v1;
