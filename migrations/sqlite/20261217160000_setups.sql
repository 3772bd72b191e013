-- The optional DATA.md columns of instrument setups and per-row uncertainty (issue 15): the
-- setup label (each setup has its own base frame) and the standard uncertainty of the
-- measured position per axis, mm. NULL where the file has none.
ALTER TABLE measurements ADD COLUMN setup TEXT;
ALTER TABLE measurements ADD COLUMN sx_mm REAL;
ALTER TABLE measurements ADD COLUMN sy_mm REAL;
ALTER TABLE measurements ADD COLUMN sz_mm REAL;
