-- The weights after each training episode, for the training curves (NULL in logs stored
-- before they were recorded).
ALTER TABLE training_log ADD COLUMN w0 REAL;
ALTER TABLE training_log ADD COLUMN w1 REAL;
ALTER TABLE training_log ADD COLUMN w2 REAL;
ALTER TABLE training_log ADD COLUMN w3 REAL;
