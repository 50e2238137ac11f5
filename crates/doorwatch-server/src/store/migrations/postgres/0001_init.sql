-- Version 1 (PostgreSQL): operations, their raw samples, and the per-door summary row.
--
-- `operations` and `samples` are partitioned by `received_ms` (one partition a UTC day,
-- `operations_pYYYYMMDD`, made ahead by the service; rows outside every day partition go
-- to the DEFAULT one), so that retention drops whole partitions. A unique constraint on
-- a partitioned table must contain the partition key, so idempotency on
-- (door_id, operation_id) is the primary key of the small unpartitioned
-- `operation_keys`, which points at the operation's (seq, received_ms).
CREATE SEQUENCE operations_seq;
CREATE TABLE operations (
    seq             BIGINT  NOT NULL,
    door_id         TEXT    NOT NULL,
    operation_id    TEXT    NOT NULL,
    received_ms     BIGINT  NOT NULL,
    source          TEXT    NOT NULL,
    profile_s       DOUBLE PRECISION NOT NULL,
    label           TEXT,
    verdict         TEXT    NOT NULL CHECK (verdict IN ('healthy', 'fault', 'undetermined')),
    class           TEXT    NOT NULL,
    reason          TEXT,
    spe             DOUBLE PRECISION,
    t2              DOUBLE PRECISION,
    phi             DOUBLE PRECISION,
    spe_limit       DOUBLE PRECISION,
    t2_limit        DOUBLE PRECISION,
    phi_limit       DOUBLE PRECISION,
    j_c             DOUBLE PRECISION,
    alpha_c         DOUBLE PRECISION,
    beta_c          DOUBLE PRECISION,
    j_o             DOUBLE PRECISION,
    alpha_o         DOUBLE PRECISION,
    beta_o          DOUBLE PRECISION,
    top_contributor TEXT,
    fingerprint     BIGINT  NOT NULL,
    diagnosis       TEXT    NOT NULL,
    PRIMARY KEY (seq, received_ms)
) PARTITION BY RANGE (received_ms);
CREATE TABLE operations_default PARTITION OF operations DEFAULT;
CREATE INDEX operations_by_door ON operations (door_id, seq);
CREATE INDEX operations_faults ON operations (seq) WHERE verdict = 'fault';
CREATE TABLE operation_keys (
    door_id      TEXT   NOT NULL,
    operation_id TEXT   NOT NULL,
    seq          BIGINT NOT NULL,
    received_ms  BIGINT NOT NULL,
    PRIMARY KEY (door_id, operation_id)
);
CREATE INDEX operation_keys_by_time ON operation_keys (received_ms);
CREATE TABLE samples (
    seq         BIGINT NOT NULL,
    received_ms BIGINT NOT NULL,
    open_n      BIGINT NOT NULL,
    close_n     BIGINT NOT NULL,
    data        BYTEA  NOT NULL,
    PRIMARY KEY (seq, received_ms)
) PARTITION BY RANGE (received_ms);
CREATE TABLE samples_default PARTITION OF samples DEFAULT;
CREATE TABLE doors (
    door_id           TEXT PRIMARY KEY,
    train             TEXT    NOT NULL,
    operations        BIGINT  NOT NULL,
    healthy           BIGINT  NOT NULL,
    fault             BIGINT  NOT NULL,
    undetermined      BIGINT  NOT NULL,
    last_seq          BIGINT  NOT NULL,
    last_operation_id TEXT    NOT NULL,
    last_received_ms  BIGINT  NOT NULL,
    last_verdict      TEXT    NOT NULL,
    last_class        TEXT    NOT NULL
);
