-- Many processes share the work: each registers as a worker, and a running job is held under a
-- lease (a token and an expiry its worker's heartbeat extends). A job whose lease expired is
-- taken over by another worker from what it stored.
CREATE TABLE workers (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    name         TEXT    NOT NULL,
    host         TEXT    NOT NULL,
    pid          INTEGER NOT NULL,
    threads      INTEGER NOT NULL,
    started_at   TEXT    NOT NULL,
    heartbeat_at TEXT    NOT NULL,
    stopped_at   TEXT,
    -- Counters: jobs this worker finished, and episodes it stored.
    jobs_done    INTEGER NOT NULL DEFAULT 0,
    episodes     INTEGER NOT NULL DEFAULT 0
);

ALTER TABLE jobs ADD COLUMN worker_id INTEGER REFERENCES workers (id);
ALTER TABLE jobs ADD COLUMN lease_token TEXT;
ALTER TABLE jobs ADD COLUMN lease_expires_at TEXT;
