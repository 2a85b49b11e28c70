-- Measured time the evader spent deciding in each stored episode (sum over its stages), and
-- the per-method mean per stage of a finished evaluation (JSON), so that reading a finished
-- evaluation never aggregates its episodes.
ALTER TABLE episodes ADD COLUMN decision_ns INTEGER NOT NULL DEFAULT 0;
ALTER TABLE evaluations ADD COLUMN decision_time TEXT;
