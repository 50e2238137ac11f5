-- Version 3: API tokens (issue 16). Only the SHA-256 of a token's secret is stored; the
-- token's text is shown once, by `doorwatch token create`.
CREATE TABLE tokens (
    token_id    TEXT PRIMARY KEY,          -- 16 hex digits, the token's public part
    name        TEXT    NOT NULL UNIQUE,   -- logged with every use
    scopes      TEXT    NOT NULL,          -- `ingest,read,maintain,admin` (a subset)
    doors       TEXT,                      -- door-id patterns an ingest token may write
    secret_hash BLOB    NOT NULL,          -- SHA-256 of the secret
    created_ms  INTEGER NOT NULL,
    revoked_ms  INTEGER
);
