-- A job interrupted by a crash, a kill or a shutdown is queued again (issue 18); `attempts`
-- counts its starts, so that a job which itself brings the server down is failed after its
-- third start instead of taking it down forever.
ALTER TABLE jobs ADD COLUMN attempts INTEGER NOT NULL DEFAULT 0;
