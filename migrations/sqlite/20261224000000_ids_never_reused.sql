-- Ids are never reused. SQLite gives a new row one more than the largest id in the table, so
-- after the newest campaign is purged the next one took its id, and with it the purged
-- campaign's audit entries; a job that names a calibration job by id could come to name
-- another job. The largest id ever deleted is kept here, per table, and the server's inserts
-- start above it (`db::next_id`). PostgreSQL's identity sequences never go back, so there
-- the table stays empty.
CREATE TABLE id_high_water (
    name    TEXT    PRIMARY KEY,
    last_id INTEGER NOT NULL
);

-- The purges already done: their ids are in the audit log.
INSERT INTO id_high_water (name, last_id)
    SELECT 'campaigns', MAX(campaign_id) FROM audit_log HAVING COUNT(*) > 0;

CREATE TRIGGER campaigns_high_water AFTER DELETE ON campaigns BEGIN
    INSERT INTO id_high_water (name, last_id) VALUES ('campaigns', OLD.id)
        ON CONFLICT (name) DO UPDATE SET last_id = MAX(last_id, excluded.last_id);
END;
CREATE TRIGGER jobs_high_water AFTER DELETE ON jobs BEGIN
    INSERT INTO id_high_water (name, last_id) VALUES ('jobs', OLD.id)
        ON CONFLICT (name) DO UPDATE SET last_id = MAX(last_id, excluded.last_id);
END;
CREATE TRIGGER measurement_sets_high_water AFTER DELETE ON measurement_sets BEGIN
    INSERT INTO id_high_water (name, last_id) VALUES ('measurement_sets', OLD.id)
        ON CONFLICT (name) DO UPDATE SET last_id = MAX(last_id, excluded.last_id);
END;
CREATE TRIGGER raw_files_high_water AFTER DELETE ON raw_files BEGIN
    INSERT INTO id_high_water (name, last_id) VALUES ('raw_files', OLD.id)
        ON CONFLICT (name) DO UPDATE SET last_id = MAX(last_id, excluded.last_id);
END;
