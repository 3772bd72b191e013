-- PostgreSQL twin of ../sqlite/20261218010000_job_attempts.sql: the same tables, columns, keys and checks
-- (db.rs: BIGINT for INTEGER, DOUBLE PRECISION for REAL, identity ids for rowids; the
-- test `both_engines_migrate_to_the_same_schema` compares the two).
-- A job interrupted by a crash, a kill or a shutdown is queued again (issue 18); `attempts`
-- counts its starts, so that a job which itself brings the server down is failed after its
-- third start instead of taking it down forever.
ALTER TABLE jobs ADD COLUMN attempts BIGINT NOT NULL DEFAULT 0;
