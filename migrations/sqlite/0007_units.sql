-- A long evaluation is also split into units of episodes, aligned shards that idle workers
-- compute ahead of the job's holder under a lease of their own; the holder folds them in order.
-- 'holder': a helper failed on it, so only the job's holder computes it.
CREATE TABLE units (
    id               INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id           INTEGER NOT NULL REFERENCES jobs (id),
    start            INTEGER NOT NULL,
    stop             INTEGER NOT NULL,
    status           TEXT    NOT NULL DEFAULT 'queued' CHECK (status IN ('queued', 'running', 'done', 'holder')),
    worker_id        INTEGER REFERENCES workers (id),
    lease_token      TEXT,
    lease_expires_at TEXT,
    UNIQUE (job_id, start)
);
CREATE INDEX units_by_status ON units (status, job_id, start);
