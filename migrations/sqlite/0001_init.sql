-- pegq schema, version 1.
-- Timestamps are RFC 3339 UTC text; JSON columns hold the engine's serde representation.

CREATE TABLE jobs (
    id               INTEGER PRIMARY KEY AUTOINCREMENT,
    kind             TEXT    NOT NULL CHECK (kind IN ('train', 'evaluate')),
    status           TEXT    NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    -- The engine spec with every default resolved.
    params           TEXT    NOT NULL,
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

CREATE TABLE weights (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id       INTEGER NOT NULL UNIQUE REFERENCES jobs (id),
    w            TEXT    NOT NULL,
    params       TEXT    NOT NULL,
    converged    INTEGER NOT NULL,
    episodes     INTEGER NOT NULL,
    last_delta_w REAL    NOT NULL,
    summary      TEXT    NOT NULL,
    created_at   TEXT    NOT NULL
);

CREATE TABLE training_log (
    job_id   INTEGER NOT NULL REFERENCES jobs (id),
    episode  INTEGER NOT NULL,
    outcome  TEXT    NOT NULL,
    stages   INTEGER NOT NULL,
    ret      REAL    NOT NULL,
    delta_w  REAL    NOT NULL,
    PRIMARY KEY (job_id, episode)
) WITHOUT ROWID;

CREATE TABLE evaluations (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id       INTEGER NOT NULL UNIQUE REFERENCES jobs (id),
    params       TEXT    NOT NULL,
    methods      TEXT    NOT NULL,
    pursuers     INTEGER NOT NULL,
    evader_speed REAL    NOT NULL,
    weights_id   INTEGER REFERENCES weights (id),
    -- Final statistics per method (JSON), set when the evaluation completes.
    stats        TEXT,
    created_at   TEXT    NOT NULL
);
CREATE INDEX evaluations_by_setting ON evaluations (pursuers, evader_speed);

CREATE TABLE episodes (
    evaluation_id INTEGER NOT NULL REFERENCES evaluations (id),
    idx           INTEGER NOT NULL,
    method        TEXT    NOT NULL,
    outcome       TEXT    NOT NULL,
    stages        INTEGER NOT NULL,
    final_time    REAL    NOT NULL,
    PRIMARY KEY (evaluation_id, idx, method)
) WITHOUT ROWID;
CREATE INDEX episodes_by_method ON episodes (evaluation_id, method, idx);
