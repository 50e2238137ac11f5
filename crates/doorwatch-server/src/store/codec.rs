//! The `samples.data` blob: both strokes as little-endian `f64` columns.

use doorwatch::{Stroke, Strokes};

/// Encodes both strokes as little-endian `f64` columns (open: time, current, voltage,
/// angle; then close), the `samples.data` blob.
pub fn encode_strokes(s: &Strokes) -> Vec<u8> {
    let n = 4 * (s.open.len() + s.close.len());
    let mut out = Vec::with_capacity(8 * n);
    for st in [&s.open, &s.close] {
        for col in [&st.time_s, &st.current_a, &st.voltage_v, &st.angle_rad] {
            for v in col {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    out
}

/// Decodes a `samples.data` blob of `open_n` + `close_n` samples.
pub fn decode_strokes(open_n: usize, close_n: usize, data: &[u8]) -> Result<Strokes, String> {
    let want = 8 * 4 * (open_n + close_n);
    if data.len() != want {
        return Err(format!(
            "samples blob has {} bytes, {want} expected for {open_n} + {close_n} samples",
            data.len()
        ));
    }
    let mut vals = data
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]));
    let mut col = |n: usize| -> Vec<f64> { vals.by_ref().take(n).collect() };
    let mut stroke = |n: usize| Stroke {
        time_s: col(n),
        current_a: col(n),
        voltage_v: col(n),
        angle_rad: col(n),
    };
    let open = stroke(open_n);
    let close = stroke(close_n);
    Ok(Strokes { open, close })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::testutil::op;

    #[test]
    fn samples_round_trip_and_a_bad_blob_is_refused() {
        let o = op("1");
        let blob = encode_strokes(&o.strokes);
        assert_eq!(decode_strokes(60, 60, &blob), Ok(o.strokes.clone()));
        assert!(decode_strokes(60, 59, &blob).is_err());
    }
}
