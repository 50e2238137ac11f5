-- Version 5 (PostgreSQL): kept samples are compressed. `samples.codec` says how
-- `samples.data` is laid out (src/store/codec.rs): 0 = little-endian f64 columns (every
-- row written before this migration), 1 = byte planes of the bit-pattern differences in
-- one LZ4 block (lossless). Added to the partitioned table, so to every partition.
ALTER TABLE samples ADD COLUMN codec BIGINT NOT NULL DEFAULT 0;
