-- PostgreSQL twin of ../sqlite/20261224000000_ids_never_reused.sql. Identity sequences never
-- give an id twice, so the table stays empty here; it exists so that both engines have the
-- same tables.
CREATE TABLE id_high_water (
    name    TEXT   PRIMARY KEY,
    last_id BIGINT NOT NULL
);
