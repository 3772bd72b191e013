-- Users and roles (issue 18). A user is a name, a role and one API token; the token is shown
-- once, when the user is added, and only its Argon2id hash is kept. `token_lookup` is the
-- token's random public prefix, so a request costs one hash verification, not one per user.
-- A revoked user keeps its row (the history names it); `paracal user add` on a revoked name
-- issues a new token and clears `revoked_at`.
CREATE TABLE users (
    id           INTEGER PRIMARY KEY,
    name         TEXT    NOT NULL UNIQUE,
    role         TEXT    NOT NULL CHECK (role IN ('viewer', 'engineer', 'admin')),
    token_lookup TEXT    NOT NULL UNIQUE,
    token_hash   TEXT    NOT NULL,
    created_by   TEXT    NOT NULL,
    created_at   TEXT    NOT NULL,
    revoked_by   TEXT,
    revoked_at   TEXT
);
