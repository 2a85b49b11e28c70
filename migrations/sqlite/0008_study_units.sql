-- A study is split into units too: one per M-1 training run (`part` = the run) and shards of
-- each cell's episodes (`part` = the cell). An evaluation job's shards are kind 'episodes'.
-- SQLite cannot change a table's constraints in place, so the table is rebuilt.
CREATE TABLE units_by_part (
    id               INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id           INTEGER NOT NULL REFERENCES jobs (id),
    kind             TEXT    NOT NULL DEFAULT 'episodes' CHECK (kind IN ('episodes', 'training', 'cell')),
    part             INTEGER NOT NULL DEFAULT 0,
    start            INTEGER NOT NULL,
    stop             INTEGER NOT NULL,
    status           TEXT    NOT NULL DEFAULT 'queued' CHECK (status IN ('queued', 'running', 'done', 'holder')),
    worker_id        INTEGER REFERENCES workers (id),
    lease_token      TEXT,
    lease_expires_at TEXT,
    UNIQUE (job_id, kind, part, start)
);
INSERT INTO units_by_part (id, job_id, start, stop, status, worker_id, lease_token, lease_expires_at)
    SELECT id, job_id, start, stop, status, worker_id, lease_token, lease_expires_at FROM units;
DROP TABLE units;
ALTER TABLE units_by_part RENAME TO units;
CREATE INDEX units_by_status ON units (status, job_id, id);
