-- A name a user gives a job when submitting it (shown and searched by the job list).
ALTER TABLE jobs ADD COLUMN name TEXT;
-- The parameters exactly as submitted (before defaults and resolution), for "rerun with
-- changes"; NULL for jobs stored before it was kept.
ALTER TABLE jobs ADD COLUMN input TEXT;
