-- Version 1: operations, their raw samples, and the per-door state row.
CREATE TABLE operations (
    seq             INTEGER PRIMARY KEY AUTOINCREMENT,
    door_id         TEXT    NOT NULL,
    operation_id    TEXT    NOT NULL,
    received_ms     INTEGER NOT NULL,
    source          TEXT    NOT NULL,
    profile_s       REAL    NOT NULL,
    label           TEXT,
    verdict         TEXT    NOT NULL CHECK (verdict IN ('healthy', 'fault', 'undetermined')),
    class           TEXT    NOT NULL,
    reason          TEXT,
    spe             REAL,
    t2              REAL,
    phi             REAL,
    spe_limit       REAL,
    t2_limit        REAL,
    phi_limit       REAL,
    j_c             REAL,
    alpha_c         REAL,
    beta_c          REAL,
    j_o             REAL,
    alpha_o         REAL,
    beta_o          REAL,
    top_contributor TEXT,
    fingerprint     INTEGER NOT NULL,
    diagnosis       TEXT    NOT NULL,
    UNIQUE (door_id, operation_id)
);
CREATE INDEX operations_by_door ON operations (door_id, seq);
CREATE INDEX operations_by_time ON operations (received_ms);
CREATE INDEX operations_faults ON operations (seq) WHERE verdict = 'fault';
CREATE TABLE samples (
    seq     INTEGER PRIMARY KEY REFERENCES operations (seq) ON DELETE CASCADE,
    open_n  INTEGER NOT NULL,
    close_n INTEGER NOT NULL,
    data    BLOB    NOT NULL
);
CREATE TABLE doors (
    door_id          TEXT PRIMARY KEY,
    train            TEXT    NOT NULL,
    operations       INTEGER NOT NULL,
    healthy          INTEGER NOT NULL,
    fault            INTEGER NOT NULL,
    undetermined     INTEGER NOT NULL,
    last_seq         INTEGER NOT NULL,
    last_operation_id TEXT   NOT NULL,
    last_received_ms INTEGER NOT NULL,
    last_verdict     TEXT    NOT NULL,
    last_class       TEXT    NOT NULL
);
