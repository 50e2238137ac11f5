-- Version 4 (after the lead's 0003_tokens.sql): dead letters. A message that failed for
-- a reason other than the store (bad JSON, invalid content, a door id that differs from
-- its topic's, an id conflict, a diagnosis error) is kept here and acknowledged, never
-- redelivered forever. Text columns are escaped (control characters as `\n`, `\u{1b}`)
-- and bounded; `payload_head` holds at most the first 1 KiB of the payload. The writer
-- keeps the newest 10 000 rows. `IF NOT EXISTS`: the table does not depend on the
-- position of this file in the migration list.
CREATE TABLE IF NOT EXISTS rejected (
    rejected_id   INTEGER PRIMARY KEY AUTOINCREMENT,
    received_ms   INTEGER NOT NULL,
    origin        TEXT    NOT NULL,
    topic         TEXT,
    topic_door    TEXT,
    door_id       TEXT,
    code          TEXT    NOT NULL,
    message       TEXT    NOT NULL,
    payload_bytes INTEGER NOT NULL,
    payload_head  BLOB    NOT NULL
);
