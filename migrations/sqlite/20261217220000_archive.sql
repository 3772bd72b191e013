-- Nothing lost (issue 18): deleting a campaign or a measurement set archives it. The archive
-- marks live in their own tables, so a stored measurement set never changes (and the
-- campaign list never reads past a set's raw file); purging deletes for good, and the audit
-- log keeps what was archived, restored or purged, by whom, even after the purge.
CREATE TABLE archived_campaigns (
    campaign_id INTEGER PRIMARY KEY REFERENCES campaigns (id) ON DELETE CASCADE,
    archived_by TEXT    NOT NULL,
    archived_at TEXT    NOT NULL
);

CREATE TABLE archived_sets (
    set_id      INTEGER PRIMARY KEY REFERENCES measurement_sets (id) ON DELETE CASCADE,
    archived_by TEXT    NOT NULL,
    archived_at TEXT    NOT NULL
);

-- No foreign keys: an entry outlives the object it names.
CREATE TABLE audit_log (
    id          INTEGER PRIMARY KEY,
    at          TEXT    NOT NULL,
    actor       TEXT    NOT NULL,
    action      TEXT    NOT NULL CHECK (action IN ('archive', 'restore', 'purge')),
    object      TEXT    NOT NULL CHECK (object IN ('campaign', 'measurement_set')),
    object_id   INTEGER NOT NULL,
    campaign_id INTEGER NOT NULL,
    detail      TEXT    NOT NULL DEFAULT ''
);
CREATE INDEX audit_log_campaign ON audit_log (campaign_id);
