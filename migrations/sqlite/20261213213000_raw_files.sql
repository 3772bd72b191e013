-- Raw measurement files of a campaign (issue 9: raw CMM data to TCP positions), kept
-- verbatim so the preprocessing jobs (sphere_fit, register, reduce, drift) can be rerun on
-- exactly what was measured. Validated at upload with the `kinematics::measure` reader of
-- their kind; `raw` is the last column for the same reason as in measurement_sets.
--
-- kind: leds (LED paths for the sphere fit), marks (probed reference marks), raw (50 Hz
-- bursts to reduce), reference (the fixed reference LED for the drift), frame (the nominal
-- frame JSON of the marks).
CREATE TABLE raw_files (
    id          INTEGER PRIMARY KEY,
    campaign_id INTEGER NOT NULL REFERENCES campaigns (id) ON DELETE CASCADE,
    kind        TEXT    NOT NULL
                CHECK (kind IN ('leds', 'marks', 'raw', 'reference', 'frame')),
    filename    TEXT,
    -- points (leds), marks, samples (raw), readings (reference), nominal marks (frame)
    records     INTEGER NOT NULL,
    size_bytes  INTEGER NOT NULL,
    uploaded_by TEXT    NOT NULL,
    created_at  TEXT    NOT NULL,
    raw         TEXT    NOT NULL
);
CREATE INDEX raw_files_campaign ON raw_files (campaign_id, id);

-- The raw files a job read: a file used by a job cannot be deleted on its own (its result
-- keeps the data it came from), as with job_inputs.
CREATE TABLE job_raw_inputs (
    job_id      INTEGER NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    raw_file_id INTEGER NOT NULL REFERENCES raw_files (id),
    PRIMARY KEY (job_id, raw_file_id)
);
CREATE INDEX job_raw_inputs_file ON job_raw_inputs (raw_file_id);
