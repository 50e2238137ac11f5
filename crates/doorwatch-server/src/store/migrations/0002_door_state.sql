-- Version 2: per-door state, maintenance events and alarms as records.
--
-- operations: when the operation started and at what ambient temperature (format
-- version 2), what the door's state said with its diagnosis, the alarm it belongs to,
-- and whether it arrived late (started before the door's latest applied operation).
ALTER TABLE operations ADD COLUMN started_ms INTEGER;
ALTER TABLE operations ADD COLUMN ambient_c REAL;
ALTER TABLE operations ADD COLUMN door_report TEXT;
ALTER TABLE operations ADD COLUMN alarm_id INTEGER;
ALTER TABLE operations ADD COLUMN late INTEGER NOT NULL DEFAULT 0;
CREATE INDEX operations_by_door_start ON operations (door_id, started_ms, seq);

-- doors: the latest verdict is the one of the latest start (receive time when absent).
ALTER TABLE doors ADD COLUMN last_at_ms INTEGER;
UPDATE doors SET last_at_ms = last_received_ms;

-- A door's state (`doorwatch::door::DoorState`, JSON, versioned by `version`) and the
-- report of its latest applied operation, written in the transaction that stores the
-- operation.
CREATE TABLE door_state (
    door_id     TEXT PRIMARY KEY,
    version     INTEGER NOT NULL,
    state       TEXT    NOT NULL,
    report      TEXT,
    updated_seq INTEGER NOT NULL
);

CREATE TABLE door_events (
    event_id    INTEGER PRIMARY KEY AUTOINCREMENT,
    door_id     TEXT    NOT NULL,
    kind        TEXT    NOT NULL CHECK (kind IN ('maintenance', 'replacement', 'inspection')),
    at_ms       INTEGER NOT NULL,
    note        TEXT,
    by          TEXT,
    received_ms INTEGER NOT NULL,
    recommissioned INTEGER NOT NULL
);
CREATE INDEX door_events_by_door ON door_events (door_id, at_ms);

CREATE TABLE alarms (
    alarm_id        INTEGER PRIMARY KEY AUTOINCREMENT,
    door_id         TEXT    NOT NULL,
    opened_seq      INTEGER NOT NULL,
    opened_ms       INTEGER NOT NULL,
    class           TEXT    NOT NULL,
    spe             REAL,
    t2              REAL,
    phi             REAL,
    health_index    REAL,
    trend           REAL,
    trend_alarm     INTEGER NOT NULL,
    state           TEXT    NOT NULL CHECK (state IN ('open', 'acknowledged', 'closed')),
    faults          INTEGER NOT NULL,
    last_seq        INTEGER NOT NULL,
    last_ms         INTEGER NOT NULL,
    acknowledged_by TEXT,
    acknowledged_ms INTEGER,
    closed_by       TEXT,
    closed_ms       INTEGER,
    finding         TEXT,
    note            TEXT
);
CREATE INDEX alarms_by_door ON alarms (door_id, alarm_id);
CREATE INDEX alarms_by_state ON alarms (state, alarm_id);

-- The fault operations before this version become closed-less history: one open alarm
-- per door that had a fault, so nothing that was shown as an alarm disappears.
INSERT INTO alarms (door_id, opened_seq, opened_ms, class, spe, t2, phi, trend_alarm, state,
                    faults, last_seq, last_ms)
SELECT o.door_id, o.seq, o.received_ms, o.class, o.spe, o.t2, o.phi, 0, 'open',
       (SELECT count(*) FROM operations f WHERE f.door_id = o.door_id AND f.verdict = 'fault'),
       (SELECT max(seq) FROM operations f WHERE f.door_id = o.door_id AND f.verdict = 'fault'),
       (SELECT max(received_ms) FROM operations f WHERE f.door_id = o.door_id AND f.verdict = 'fault')
FROM operations o
WHERE o.verdict = 'fault'
  AND o.seq = (SELECT min(seq) FROM operations f WHERE f.door_id = o.door_id AND f.verdict = 'fault');
UPDATE operations SET alarm_id = (SELECT a.alarm_id FROM alarms a WHERE a.door_id = operations.door_id)
WHERE verdict = 'fault';
