//! The `samples.data` blob and its `samples.codec`: both strokes' columns (open: time,
//! current, voltage, angle; then close), lossless, bit for bit.
//!
//! - codec 0 ([`Codec::RawF64`], databases written before migration 5): the eight
//!   columns as little-endian `f64`, 32 bytes per sample.
//! - codec 1 ([`Codec::DeltaShuffleLz4`], written since): each column's IEEE-754 bit
//!   patterns as wrapping differences of consecutive values (the first from 0), the
//!   differences split into their eight little-endian byte planes (plane `k` holds byte
//!   `k` of every difference of the column), the planes of all eight columns in that
//!   order compressed as one LZ4 block (no size prefix: the size is `32 (open_n +
//!   close_n)`). Sensor columns change little from one sample to the next and an ADC's
//!   values have short mantissas, so the high planes are nearly constant: on simulated
//!   strokes at 256 µs a 800 kB operation takes about 100 kB (docs/scaling.md). A
//!   column of full-entropy noise still round-trips, it just compresses little (1.05×
//!   for standard normal f64 values).
//!
//! The codec is chosen by the encoder and stored beside the blob, so old rows stay
//! readable after the migration and a reader refuses a codec it does not know.

use doorwatch::{Stroke, Strokes};

/// How a `samples.data` blob is laid out (the `samples.codec` column).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Codec {
    /// Little-endian `f64` columns (codec 0).
    RawF64,
    /// Byte planes of the bit-pattern differences, one LZ4 block (codec 1).
    DeltaShuffleLz4,
}

impl Codec {
    /// The number stored in `samples.codec`.
    pub fn id(self) -> i64 {
        match self {
            Codec::RawF64 => 0,
            Codec::DeltaShuffleLz4 => 1,
        }
    }

    /// The codec stored as `id`.
    pub fn from_id(id: i64) -> Result<Codec, String> {
        match id {
            0 => Ok(Codec::RawF64),
            1 => Ok(Codec::DeltaShuffleLz4),
            _ => Err(format!(
                "samples codec {id} is unknown (this doorwatch reads codecs 0 and 1)"
            )),
        }
    }
}

/// One operation's samples as stored: the codec, the two strokes' lengths, the blob.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredSamples {
    /// `samples.codec`.
    pub codec: i64,
    /// Samples in the open stroke.
    pub open_n: i64,
    /// Samples in the close stroke.
    pub close_n: i64,
    /// `samples.data`.
    pub data: Vec<u8>,
}

impl StoredSamples {
    /// The samples of a row read with `LEFT JOIN samples` (`open_n, close_n, data,
    /// codec`): `None` when the operation was stored without them.
    pub fn from_columns(
        open_n: Option<i64>,
        close_n: Option<i64>,
        data: Option<Vec<u8>>,
        codec: Option<i64>,
    ) -> Option<StoredSamples> {
        Some(StoredSamples {
            codec: codec?,
            open_n: open_n?,
            close_n: close_n?,
            data: data?,
        })
    }

    /// Encodes both strokes with the current codec ([`Codec::DeltaShuffleLz4`]).
    pub fn encode(s: &Strokes) -> StoredSamples {
        StoredSamples {
            codec: Codec::DeltaShuffleLz4.id(),
            open_n: len_i64(s.open.len()),
            close_n: len_i64(s.close.len()),
            data: lz4_flex::block::compress(&planes(s)),
        }
    }

    /// The strokes back, bit for bit; a message for a blob that does not decode to its
    /// stated lengths.
    pub fn strokes(&self) -> Result<Strokes, String> {
        let (Ok(open_n), Ok(close_n)) =
            (usize::try_from(self.open_n), usize::try_from(self.close_n))
        else {
            return Err(format!(
                "samples counts {} + {} are negative",
                self.open_n, self.close_n
            ));
        };
        let n = open_n
            .checked_add(close_n)
            .ok_or_else(|| format!("samples counts {open_n} + {close_n} overflow"))?;
        let want = n
            .checked_mul(32)
            .ok_or_else(|| format!("{n} samples overflow the blob size"))?;
        match Codec::from_id(self.codec)? {
            Codec::RawF64 => {
                if self.data.len() != want {
                    return Err(format!(
                        "samples blob has {} bytes, {want} expected for {open_n} + {close_n} samples",
                        self.data.len()
                    ));
                }
                let mut vals = self
                    .data
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]));
                Ok(columns(open_n, close_n, |n| {
                    vals.by_ref().take(n).collect()
                }))
            }
            Codec::DeltaShuffleLz4 => {
                // The blob cannot expand to more than 255 bytes per byte: a count that
                // would needs a bigger blob, so a corrupt count allocates nothing large.
                if want / 255 > self.data.len() {
                    return Err(format!(
                        "samples blob of {} bytes cannot hold {open_n} + {close_n} samples",
                        self.data.len()
                    ));
                }
                let mut buf = vec![0u8; want];
                let got = lz4_flex::block::decompress_into(&self.data, &mut buf)
                    .map_err(|e| format!("samples blob does not decompress: {e}"))?;
                if got != want {
                    return Err(format!(
                        "samples blob decompresses to {got} bytes, {want} expected for {open_n} + {close_n} samples"
                    ));
                }
                let mut at = 0;
                Ok(columns(open_n, close_n, |n| {
                    let col = unplane(&buf[at..at + 8 * n], n);
                    at += 8 * n;
                    col
                }))
            }
        }
    }
}

fn len_i64(n: usize) -> i64 {
    // A stroke in memory has fewer than 2^63 samples.
    i64::try_from(n).unwrap_or(i64::MAX)
}

/// The two strokes' columns in stored order, each read by `col(n)`.
fn columns(open_n: usize, close_n: usize, mut col: impl FnMut(usize) -> Vec<f64>) -> Strokes {
    let mut stroke = |n: usize| Stroke {
        time_s: col(n),
        current_a: col(n),
        voltage_v: col(n),
        angle_rad: col(n),
    };
    let open = stroke(open_n);
    let close = stroke(close_n);
    Strokes { open, close }
}

/// Codec 1 before compression: every column's difference planes, in stored order. Sized
/// by the columns themselves (a stroke's columns have equal lengths once parsed; if not,
/// the blob fails its length check when read, as codec 0's did).
fn planes(s: &Strokes) -> Vec<u8> {
    let cols =
        [&s.open, &s.close].map(|st| [&st.time_s, &st.current_a, &st.voltage_v, &st.angle_rad]);
    let total: usize = cols.iter().flatten().map(|c| 8 * c.len()).sum();
    let mut out = vec![0u8; total];
    let mut at = 0;
    for stroke in &cols {
        for col in stroke {
            let m = col.len();
            let dst = &mut out[at..at + 8 * m];
            let mut prev = 0u64;
            for (i, v) in col.iter().enumerate() {
                let bits = v.to_bits();
                let d = bits.wrapping_sub(prev).to_le_bytes();
                prev = bits;
                for (k, b) in d.into_iter().enumerate() {
                    dst[k * m + i] = b;
                }
            }
            at += 8 * m;
        }
    }
    out
}

/// One column of `n` values from its eight difference planes.
fn unplane(p: &[u8], n: usize) -> Vec<f64> {
    let mut prev = 0u64;
    (0..n)
        .map(|i| {
            let d = u64::from_le_bytes(std::array::from_fn(|k| p[k * n + i]));
            prev = prev.wrapping_add(d);
            f64::from_bits(prev)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::testutil::op;

    fn raw(s: &Strokes) -> Vec<u8> {
        let mut out = Vec::new();
        for st in [&s.open, &s.close] {
            for col in [&st.time_s, &st.current_a, &st.voltage_v, &st.angle_rad] {
                for v in col {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        out
    }

    fn bits(s: &Strokes) -> Vec<u64> {
        raw(s)
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap_or_default()))
            .collect()
    }

    /// A stroke of arbitrary bit patterns (NaN payloads, infinities, -0, subnormals).
    fn noise(n: usize, seed: u64) -> Stroke {
        let mut x = seed | 1;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            f64::from_bits(x)
        };
        let mut col = |k: usize| -> Vec<f64> {
            (0..n)
                .map(|i| match (i + k) % 11 {
                    0 => f64::NAN,
                    1 => f64::from_bits(0x7ff8_dead_beef_0001),
                    2 => -0.0,
                    3 => f64::NEG_INFINITY,
                    4 => f64::from_bits(1),
                    _ => next(),
                })
                .collect()
        };
        Stroke {
            time_s: col(0),
            current_a: col(1),
            voltage_v: col(2),
            angle_rad: col(3),
        }
    }

    #[test]
    fn every_bit_pattern_round_trips_and_both_codecs_read() {
        let cases = [
            op("1").strokes,
            Strokes {
                open: noise(1000, 7),
                close: noise(333, 9),
            },
            Strokes {
                open: noise(0, 1),
                close: noise(5, 3),
            },
            Strokes {
                open: noise(0, 1),
                close: noise(0, 1),
            },
            // Constant columns: LZ4's ratio at its limit (< 255).
            Strokes {
                open: Stroke {
                    time_s: vec![0.0; 50_000],
                    current_a: vec![0.0; 50_000],
                    voltage_v: vec![1.0; 50_000],
                    angle_rad: vec![-2.5; 50_000],
                },
                close: noise(0, 1),
            },
        ];
        for s in &cases {
            let enc = StoredSamples::encode(s);
            assert_eq!(enc.codec, 1);
            assert_eq!(bits(&enc.strokes().expect("decodes")), bits(s));
            let old = StoredSamples {
                codec: 0,
                data: raw(s),
                ..enc.clone()
            };
            assert_eq!(bits(&old.strokes().expect("decodes")), bits(s));
        }
    }

    #[test]
    fn a_stroke_with_unequal_columns_encodes_without_panic_and_reads_as_corrupt() {
        let mut s = op("1").strokes;
        s.open.current_a.push(1.0);
        let enc = StoredSamples::encode(&s);
        let e = enc.strokes().expect_err("refused");
        assert!(e.starts_with("samples blob"), "{e}");
    }

    #[test]
    fn numpy_and_lz4_blobs_decode_to_the_same_columns() {
        // Written by tests/fixtures/samples/make.py (numpy, the lz4 package's HC mode).
        let blob = |codec: i64, data: &[u8]| StoredSamples {
            codec,
            open_n: 700,
            close_n: 450,
            data: data.to_vec(),
        };
        let old = blob(0, include_bytes!("../../tests/fixtures/samples/codec0.bin"));
        let new = blob(1, include_bytes!("../../tests/fixtures/samples/codec1.bin"));
        let (old, new) = (
            old.strokes().expect("codec 0"),
            new.strokes().expect("codec 1"),
        );
        assert_eq!(bits(&new), bits(&old));
        assert_eq!(old.close.current_a[3].to_bits(), 0x7ff8_dead_beef_0001);
        assert_eq!(
            bits(&StoredSamples::encode(&old).strokes().expect("ours")),
            bits(&old)
        );
    }

    #[test]
    fn smooth_quantised_columns_compress() {
        let n = 12_500;
        let q = |v: f64, lsb: f64| (v / lsb).round() * lsb;
        let col = |f: &dyn Fn(f64) -> f64| -> Vec<f64> { (0..n).map(|i| f(i as f64)).collect() };
        let st = Stroke {
            time_s: col(&|i| i * 256e-6),
            current_a: col(&|i| q((i / 900.0).sin() * 3.0, 10.0 / 1024.0)),
            voltage_v: col(&|i| q((i / 1300.0).cos() * 40.0, 100.0 / 2048.0)),
            angle_rad: col(&|i| q(i / 40.0, std::f64::consts::TAU / 1024.0)),
        };
        let s = Strokes {
            open: st.clone(),
            close: st,
        };
        let enc = StoredSamples::encode(&s);
        assert_eq!(bits(&enc.strokes().expect("decodes")), bits(&s));
        let ratio = (32 * 2 * n) as f64 / enc.data.len() as f64;
        assert!(ratio > 3.0, "compression ratio {ratio:.2}");
    }

    #[test]
    fn a_bad_blob_count_or_codec_is_refused_with_a_message() {
        let s = op("1").strokes;
        let enc = StoredSamples::encode(&s);
        let with = |f: &dyn Fn(&mut StoredSamples)| {
            let mut b = enc.clone();
            f(&mut b);
            b.strokes().expect_err("refused")
        };
        assert!(with(&|b| b.close_n -= 1).contains("expected"));
        assert!(with(&|b| b.open_n = -1).contains("negative"));
        assert!(with(&|b| b.open_n = i64::MAX).contains("overflow"));
        assert!(with(&|b| b.open_n = 1 << 40).contains("cannot hold"));
        assert!(with(&|b| b.codec = 7).contains("codec 7 is unknown"));
        assert!(with(&|b| b.codec = 0).contains("bytes"));
        for cut in [0, 1, enc.data.len() / 2, enc.data.len() - 1] {
            let mut b = enc.clone();
            b.data.truncate(cut);
            assert!(b.strokes().is_err(), "cut at {cut}");
        }
        // Every one-byte corruption either fails or decodes to the stated size.
        for i in 0..enc.data.len() {
            let mut b = enc.clone();
            b.data[i] ^= 0x5a;
            if let Ok(st) = b.strokes() {
                assert_eq!(st.open.len(), s.open.len());
            }
        }
    }
}
