-- Version 2 (PostgreSQL): per-door state, maintenance events and alarms as records (the
-- SQLite file's version 2; no PostgreSQL history older than this version exists, so
-- there is nothing to carry over).
ALTER TABLE operations ADD COLUMN started_ms BIGINT;
ALTER TABLE operations ADD COLUMN ambient_c DOUBLE PRECISION;
ALTER TABLE operations ADD COLUMN door_report TEXT;
ALTER TABLE operations ADD COLUMN alarm_id BIGINT;
ALTER TABLE operations ADD COLUMN late BOOLEAN NOT NULL DEFAULT false;
CREATE INDEX operations_by_door_start ON operations (door_id, started_ms, seq);
CREATE INDEX operations_by_alarm ON operations (alarm_id) WHERE alarm_id IS NOT NULL;

ALTER TABLE doors ADD COLUMN last_at_ms BIGINT;

-- A door's state (`doorwatch::door::DoorState`, JSON, versioned by `version`), written
-- under the door's advisory lock in the transaction that stores the operation.
CREATE TABLE door_state (
    door_id     TEXT PRIMARY KEY,
    version     BIGINT NOT NULL,
    state       TEXT   NOT NULL,
    report      TEXT,
    updated_seq BIGINT NOT NULL
);

CREATE TABLE door_events (
    event_id       BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    door_id        TEXT    NOT NULL,
    kind           TEXT    NOT NULL CHECK (kind IN ('maintenance', 'replacement', 'inspection')),
    at_ms          BIGINT  NOT NULL,
    note           TEXT,
    by             TEXT,
    received_ms    BIGINT  NOT NULL,
    recommissioned BOOLEAN NOT NULL
);
CREATE INDEX door_events_by_door ON door_events (door_id, at_ms);

CREATE TABLE alarms (
    alarm_id        BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    door_id         TEXT    NOT NULL,
    opened_seq      BIGINT  NOT NULL,
    opened_ms       BIGINT  NOT NULL,
    class           TEXT    NOT NULL,
    spe             DOUBLE PRECISION,
    t2              DOUBLE PRECISION,
    phi             DOUBLE PRECISION,
    health_index    DOUBLE PRECISION,
    trend           DOUBLE PRECISION,
    trend_alarm     BOOLEAN NOT NULL,
    state           TEXT    NOT NULL CHECK (state IN ('open', 'acknowledged', 'closed')),
    faults          BIGINT  NOT NULL,
    last_seq        BIGINT  NOT NULL,
    last_ms         BIGINT  NOT NULL,
    acknowledged_by TEXT,
    acknowledged_ms BIGINT,
    closed_by       TEXT,
    closed_ms       BIGINT,
    finding         TEXT,
    note            TEXT
);
CREATE INDEX alarms_by_door ON alarms (door_id, alarm_id);
CREATE INDEX alarms_by_state ON alarms (state, alarm_id);
