-- Measured time the evader spent deciding in each stored episode (sum over its stages).
ALTER TABLE episodes ADD COLUMN decision_ns INTEGER NOT NULL DEFAULT 0;
