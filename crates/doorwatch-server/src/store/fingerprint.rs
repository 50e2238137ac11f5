//! Content fingerprints of operations: how an idempotent retry is told from a different
//! operation that reuses an id.

use doorwatch::Operation;

/// A 64-bit FNV-1a fingerprint of an operation's content (ids, profile, label, every
/// sample's bits): equal operations, equal fingerprints. Tells an idempotent retry from
/// a different operation that reuses an id.
pub fn fingerprint(op: &Operation) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(op.operation_id.as_bytes());
    eat(&[0xff]);
    eat(op.door_id.as_bytes());
    eat(&[0xff]);
    eat(&op.profile_s.to_bits().to_le_bytes());
    match &op.label {
        None => eat(&[0]),
        Some(l) => {
            eat(&[1]);
            eat(l.as_bytes());
            eat(&[0xff]);
        }
    }
    for s in [&op.strokes.open, &op.strokes.close] {
        eat(&(s.len() as u64).to_le_bytes());
        for col in [&s.time_s, &s.current_a, &s.voltage_v, &s.angle_rad] {
            for v in col {
                eat(&v.to_bits().to_le_bytes());
            }
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::testutil::op;

    #[test]
    fn fingerprints_tell_content_apart() {
        let a = op("1");
        let mut b = a.clone();
        assert_eq!(fingerprint(&a), fingerprint(&b));
        b.strokes.close.current_a[3] = f64::from_bits(b.strokes.close.current_a[3].to_bits() + 1);
        assert_ne!(fingerprint(&a), fingerprint(&b));
        let mut c = a.clone();
        c.label = Some(String::new());
        assert_ne!(fingerprint(&a), fingerprint(&c));
    }
}
