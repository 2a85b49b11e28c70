-- The work each unit has done, in its job's progress measure ((episode, evaluation) pairs of a
-- shard, or a training's episodes). Whoever computes a unit raises it as it goes (the
-- heartbeat, every stored batch, the done mark), never lowers it, and a job's holder folds the
-- sum into the job's progress: so a cluster's progress counts its helpers' work, live.
-- Units stored before this column count 0 until the holder passes them.
ALTER TABLE units ADD COLUMN progress INTEGER NOT NULL DEFAULT 0;
