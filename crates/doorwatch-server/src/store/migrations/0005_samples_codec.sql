-- Version 5: kept samples are compressed. `samples.codec` says how `samples.data` is laid
-- out (src/store/codec.rs): 0 = little-endian f64 columns (every row written before this
-- migration), 1 = byte planes of the bit-pattern differences in one LZ4 block (lossless).
ALTER TABLE samples ADD COLUMN codec INTEGER NOT NULL DEFAULT 0;
