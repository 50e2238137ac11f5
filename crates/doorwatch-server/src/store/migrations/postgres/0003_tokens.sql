-- Version 3 (PostgreSQL): API tokens. Only the SHA-256 of a token's secret is stored.
CREATE TABLE tokens (
    token_id    TEXT PRIMARY KEY,
    name        TEXT   NOT NULL UNIQUE,
    scopes      TEXT   NOT NULL,
    doors       TEXT,
    secret_hash BYTEA  NOT NULL,
    created_ms  BIGINT NOT NULL,
    revoked_ms  BIGINT
);
