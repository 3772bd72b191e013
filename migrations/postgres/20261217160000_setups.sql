-- PostgreSQL twin of ../sqlite/20261217160000_setups.sql: the same tables, columns, keys and checks
-- (db.rs: BIGINT for INTEGER, DOUBLE PRECISION for REAL, identity ids for rowids; the
-- test `both_engines_migrate_to_the_same_schema` compares the two).
-- The optional DATA.md columns of instrument setups and per-row uncertainty (issue 15): the
-- setup label (each setup has its own base frame) and the standard uncertainty of the
-- measured position per axis, mm. NULL where the file has none.
ALTER TABLE measurements ADD COLUMN setup TEXT;
ALTER TABLE measurements ADD COLUMN sx_mm DOUBLE PRECISION;
ALTER TABLE measurements ADD COLUMN sy_mm DOUBLE PRECISION;
ALTER TABLE measurements ADD COLUMN sz_mm DOUBLE PRECISION;
