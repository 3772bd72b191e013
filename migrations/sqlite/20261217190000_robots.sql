-- Serial robots of one's own (issue 17): the robot description a lab posts, by name, as
-- checked JSON beside the file as it was sent. A stored robot never changes; jobs copy the
-- description into their parameters.
CREATE TABLE robots (
    id          INTEGER PRIMARY KEY,
    name        TEXT    NOT NULL UNIQUE,
    description TEXT    NOT NULL,
    source_text TEXT    NOT NULL,
    created_by  TEXT    NOT NULL,
    created_at  TEXT    NOT NULL
);
