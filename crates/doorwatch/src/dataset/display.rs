//! Writing an `f64` as text the way Rust's `Display` (`format!("{}", v)`) does — the
//! shortest decimal that reads back to the same bits, laid out without an exponent
//! (`0.000001`, `10000000000000000`, `1`, `-0`, `NaN`, `inf`) — several times faster.
//!
//! The digits come from [`ryu`] (shortest round-trip, the nearest of the shortest), the
//! same digits as the standard library's Grisu/Dragon except at an exact tie — a value
//! exactly halfway between the two nearest shortest decimals (`-145367347398394.125`):
//! ryu rounds the tie to even, the standard library up. A tie needs the exact binary
//! value `m·2^e` (m odd) to have one significant digit more than ryu's shortest form,
//! which is only possible for `e < 0` with `m·5^(−e)` that short ([`exact_digits`]); those few
//! values are written by the standard library. The layout is done here.
//! The tests below check the bytes against `format!("{}")` on random bit patterns of
//! every exponent, subnormals, integers and short decimals.

/// Appends `v` to `out` as `format!("{v}")` would.
pub fn push_f64(out: &mut Vec<u8>, v: f64) {
    if !v.is_finite() {
        out.extend_from_slice(if v.is_nan() {
            b"NaN"
        } else if v > 0.0 {
            b"inf"
        } else {
            b"-inf"
        });
        return;
    }
    let mut buf = ryu::Buffer::new();
    let s = buf.format_finite(v).as_bytes();
    // The common case: ryu wrote the number without an exponent (`0.00012`, `123.25`,
    // `7.0`), which is Display's text once an integer's `.0` is dropped — unless the
    // value is a tie (only possible with 16 or more digits, 17 bytes or more).
    if !s.contains(&b'e')
        && (s.len() < 17 || exact_digits(v).is_none_or(|d| d != significant_digits(s) + 1))
    {
        out.extend_from_slice(s.strip_suffix(b".0").unwrap_or(s));
        return;
    }
    let (neg, s) = match s.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, s),
    };
    // ryu writes `D.DDD`, `DDD.D`, `0.000DDD` or `D.DDDeX` / `DeX`.
    let (mantissa, exp) = match s.iter().position(|&b| b == b'e') {
        Some(p) => (&s[..p], parse_exp(&s[p + 1..])),
        None => (s, 0),
    };
    // The digits without the point, and the point's place counted from their start.
    let mut digits = [0u8; 24];
    let mut len = 0usize;
    let mut point = None;
    for &b in mantissa {
        if b == b'.' {
            point = Some(len);
        } else if len < digits.len() {
            digits[len] = b;
            len += 1;
        }
    }
    let mut point = point.unwrap_or(len) as i64 + exp;
    // Leading zeros move the point; trailing zeros are dropped.
    let lead = digits[..len].iter().take_while(|&&b| b == b'0').count();
    let digits = &digits[lead..len];
    point -= lead as i64;
    let digits = match digits.iter().rposition(|&b| b != b'0') {
        Some(last) => &digits[..=last],
        None => &digits[..0],
    };
    if digits.len() >= 16 && exact_digits(v) == Some(digits.len() + 1) {
        use std::io::Write as _;
        let _ = write!(out, "{v}");
        return;
    }
    if neg {
        out.push(b'-');
    }
    if digits.is_empty() {
        out.push(b'0');
        return;
    }
    let n = digits.len() as i64;
    if point <= 0 {
        out.extend_from_slice(b"0.");
        out.extend(std::iter::repeat_n(b'0', point.unsigned_abs() as usize));
        out.extend_from_slice(digits);
    } else if point >= n {
        out.extend_from_slice(digits);
        out.extend(std::iter::repeat_n(b'0', (point - n) as usize));
    } else {
        let (int, frac) = digits.split_at(point as usize);
        out.extend_from_slice(int);
        out.push(b'.');
        out.extend_from_slice(frac);
    }
}

/// The number of significant digits of the exact decimal expansion of the finite `v`
/// when a tie is possible, else `None`. `v` lies exactly halfway between two decimals of
/// `n` significant digits when its expansion has `n + 1` (the last a 5). With `v = m·2^e`,
/// `m` odd: for `e ≥ 0` (an integer) a tie needs `m` divisible by a power of five times
/// a number of `n` digits, impossible for the `n ≥ 16` where two shortest candidates can
/// both read back (shorter forms are unique); for `e < 0` the expansion is `m·5^(−e)`
/// shifted, whose digits are counted exactly in `u128` (beyond `−e = 28` it has more
/// than 20 digits: no tie).
fn exact_digits(v: f64) -> Option<usize> {
    const POW5: [u128; 29] = {
        let mut p = [1u128; 29];
        let mut i = 1;
        while i < 29 {
            p[i] = p[i - 1] * 5;
            i += 1;
        }
        p
    };
    let bits = v.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i64;
    let frac = bits & ((1u64 << 52) - 1);
    let (mut m, mut e) = if biased == 0 {
        (frac, -1074i64)
    } else {
        (frac | (1u64 << 52), biased - 1075)
    };
    if m == 0 {
        return None;
    }
    let tz = m.trailing_zeros();
    m >>= tz;
    e += i64::from(tz);
    if e >= 0 {
        return None;
    }
    let pow5 = POW5.get(e.unsigned_abs() as usize)?;
    let exact = u128::from(m) * pow5;
    Some(exact.checked_ilog10().map_or(1, |d| d as usize + 1))
}

/// The significant digits of ryu's positional text (`-0.00123` → 3, `120.5` → 4).
fn significant_digits(s: &[u8]) -> usize {
    let digits = s.iter().filter(|b| b.is_ascii_digit());
    let lead = digits.clone().take_while(|&&b| b == b'0').count();
    let mut n = digits.count() - lead;
    // Trailing zeros of the fraction (`7.0`) are not significant either.
    if s.contains(&b'.') {
        n -= s.iter().rev().take_while(|&&b| b == b'0').count().min(n);
    }
    n
}

/// The exponent ryu wrote (`-7`, `16`, `308`).
fn parse_exp(s: &[u8]) -> i64 {
    let (neg, s) = match s.split_first() {
        Some((b'-', rest)) => (true, rest),
        _ => (false, s),
    };
    let e = s
        .iter()
        .fold(0i64, |e, &b| e * 10 + i64::from(b.wrapping_sub(b'0')));
    if neg { -e } else { e }
}

#[cfg(test)]
mod tests {
    use super::push_f64;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn check(v: f64) {
        let mut out = Vec::new();
        push_f64(&mut out, v);
        assert_eq!(
            std::str::from_utf8(&out).ok(),
            Some(format!("{v}").as_str()),
            "bits {:#018x}",
            v.to_bits()
        );
    }

    #[test]
    fn the_text_is_that_of_display() {
        for v in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            1e-7,
            1.5e-7,
            1e15,
            1e16,
            1.2345e16,
            123456789012345680.0,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            5e-324,
            -5e-324,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.30000000000000004,
            9007199254740993.0,
        ] {
            check(v);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        // Random bit patterns: every exponent, subnormals, NaNs.
        for _ in 0..200_000 {
            check(f64::from_bits(rng.random()));
        }
        // Values of the size doorwatch writes, integers, short decimals, powers of ten.
        for _ in 0..200_000 {
            let e: i32 = rng.random_range(-12..18);
            check(rng.random_range(-1.0..1.0) * 10f64.powi(e));
            check(f64::from(rng.random_range(-1_000_000i32..1_000_000)));
            check(f64::from(rng.random_range(-100_000i32..100_000)) / 1000.0);
        }
        // Exact ties between two shortest candidates (`m / 2^f` with 17–18 digits).
        let mut ties = 0;
        for _ in 0..200_000 {
            let m = rng.random_range(1u64 << 50..1u64 << 53) | 1;
            let f = rng.random_range(1..6);
            let v = m as f64 / f64::from(1u32 << f);
            ties += usize::from(matches!(super::exact_digits(v), Some(17 | 18)));
            check(v);
            check(-v);
        }
        assert!(ties > 10_000, "{ties} ties");
        check(f64::from_bits(0xc2e0_86bf_2350_df44)); // -145367347398394.125
        for e in -324..=308 {
            check(10f64.powi(e));
            check(format!("1e{e}").parse().unwrap_or(0.0));
        }
    }
}
