-- Learners beyond the paper's linear one. `q` holds a learned Q-function other than the
-- paper's (a network, or linear weights with options such as input scaling), as
-- engine::q::QModel serializes it; NULL for the paper's learner, whose weights are `w`. A
-- network's row keeps `w` at zeros (the column is NOT NULL), and readers take `q`.
ALTER TABLE weights ADD COLUMN q TEXT;
-- Seconds the training computed (summed over a resumed job's attempts; NULL in rows stored
-- before it was recorded).
ALTER TABLE weights ADD COLUMN seconds REAL;
-- The mean loss of each episode's updates (NULL for the paper's learner, which logs none).
ALTER TABLE training_log ADD COLUMN loss REAL;
