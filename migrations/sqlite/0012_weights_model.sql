-- A summary of each weight vector's Q-function (family, shape, parameter count), so that a
-- listing reads no network's parameters; NULL in rows stored before it was kept.
ALTER TABLE weights ADD COLUMN model TEXT;
