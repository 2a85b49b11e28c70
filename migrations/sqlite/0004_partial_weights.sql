-- A cancelled training keeps the weights after its last finished episode, marked partial.
ALTER TABLE weights ADD COLUMN partial INTEGER NOT NULL DEFAULT 0;
