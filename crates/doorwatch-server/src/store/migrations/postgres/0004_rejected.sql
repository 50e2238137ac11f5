-- Version 4 (PostgreSQL): dead letters (bounded by the writer to the newest 10 000).
CREATE TABLE IF NOT EXISTS rejected (
    rejected_id   BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    received_ms   BIGINT NOT NULL,
    origin        TEXT   NOT NULL,
    topic         TEXT,
    topic_door    TEXT,
    door_id       TEXT,
    code          TEXT   NOT NULL,
    message       TEXT   NOT NULL,
    payload_bytes BIGINT NOT NULL,
    payload_head  BYTEA  NOT NULL
);
