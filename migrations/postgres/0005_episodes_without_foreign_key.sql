-- Episode rows are the bulk of what a cluster writes, and PostgreSQL checks a foreign key by a
-- trigger per row: with it, a COPY of episodes took 2.6 times as long (4.07 s against 1.58 s
-- for 600,000 rows on the development machine). Every episode row is written by the store in
-- a transaction that first checked the lease of the job that owns its evaluation (or of a
-- unit of that job), and evaluations are never deleted, so the key adds no protection there.
ALTER TABLE episodes DROP CONSTRAINT episodes_evaluation_id_fkey;
