-- A study is split into units too: one per M-1 training run (`part` = the run) and shards of
-- each cell's episodes (`part` = the cell). An evaluation job's shards are kind 'episodes'.
ALTER TABLE units
    ADD COLUMN kind TEXT   NOT NULL DEFAULT 'episodes' CHECK (kind IN ('episodes', 'training', 'cell')),
    ADD COLUMN part BIGINT NOT NULL DEFAULT 0;
ALTER TABLE units DROP CONSTRAINT units_job_id_start_key;
ALTER TABLE units ADD CONSTRAINT units_job_part_start_key UNIQUE (job_id, kind, part, start);
DROP INDEX units_by_status;
CREATE INDEX units_by_status ON units (status, job_id, id);
