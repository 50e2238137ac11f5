//! Exact conversion of plain decimals, the number half of the stroke reader's fast path.
//!
//! The stroke CSVs written by doorwatch (and by an EDCU export) hold numbers of the form
//! `-?d+(.d+)?`: `0.001`, `-0.009765625`, `6.994952392758524`. The row reader
//! (`stroke_csv`) finds a row's separators, points and signs with vector compares and
//! checks its shape; this module turns a field's digits into the integer mantissa `w`
//! (eight digits per 64-bit load, converted with three multiplies — [`mantissa`]) and
//! `w` with its number of fraction digits `k` into the nearest `f64` of `w / 10^k`
//! ([`to_f64`]):
//!
//! - `w ≤ 2^53`: `w` and `10^k` (`k ≤ 22`) are exact doubles, so one IEEE division is
//!   the correctly rounded quotient (Clinger's fast path).
//! - `w > 2^53` (a 17-digit angle): with `w` normalised to `w' = w · 2^z ∈ [2^63, 2^64)`
//!   and `M_k = ⌊2^(127+e_k) / 5^k⌋` a 128-bit reciprocal of `5^k` (`e_k = ⌈log2 5^k⌉`,
//!   so `M_k ∈ [2^127, 2^128)`), the top 128 bits `H` of `w' · M_k` bound the true
//!   quotient `T = w' · 2^(63+e_k) / 5^k` to `[H, H + 2)`. Rounding `T` to 53 bits is
//!   then decided from `H` unless the bits below the rounding position lie within 2 of a
//!   boundary or of an exact tie — probability about 2^-62 — and then [`to_f64`] returns
//!   `None` so that the caller falls back to the general reader (`fast-float2`).
//!
//! The result is always the correctly rounded double, bit for bit what
//! `str::parse::<f64>` gives; the tests check this on about a million values, among
//! them decimals within 10^-16 of the midpoint between two doubles.

/// `10^k` for `k = 0 … 22`, all exact in `f64`.
const POW10: [f64; 23] = {
    let mut t = [1.0f64; 23];
    let mut k = 1;
    while k < 23 {
        t[k] = t[k - 1] * 10.0;
        k += 1;
    }
    t
};

/// The largest number of fraction digits the reciprocal table covers (`w < 10^19`, so a
/// fraction of more digits has more than 19 significant digits anyway).
const MAX_K: usize = 19;

/// `(M_k, e_k)` for `k = 0 … MAX_K`: `M_k = ⌊2^(127+e_k) / 5^k⌋ ∈ [2^127, 2^128)` with
/// `e_k = ⌈log2 5^k⌉`, computed here by binary long division (entry 0 is unused).
const RECIP: [(u128, u32); MAX_K + 1] = {
    let mut t = [(0u128, 0u32); MAX_K + 1];
    let mut k = 1;
    while k <= MAX_K {
        let d = 5u128.pow(k as u32);
        // e = ⌈log2 d⌉ (d is odd and > 1, never a power of two).
        let e = 128 - (d - 1).leading_zeros();
        // Long division of 2^(127+e) by d, one quotient bit per step: the remainder starts
        // at 1 (the leading bit) and 127 + e bits are shifted in; the quotient has exactly
        // 128 significant bits because 2^(e-1) < d < 2^e.
        let mut r: u128 = 1;
        let mut q: u128 = 0;
        let mut i = 0;
        while i < 127 + e {
            r <<= 1;
            q <<= 1;
            if r >= d {
                r -= d;
                q |= 1;
            }
            i += 1;
        }
        t[k] = (q, e);
        k += 1;
    }
    t
};

const ONES: u64 = 0x0101_0101_0101_0101;

/// `LANES[c]`: the top `c` bytes of a word set (the last `c` characters of an 8-byte load).
const LANES: [u64; 9] = {
    let mut t = [0u64; 9];
    let mut c = 1;
    while c <= 8 {
        t[c] = u64::MAX << (64 - 8 * c);
        c += 1;
    }
    t
};

/// `10^k` for `k = 0 … 16` as integers.
const POW10_U64: [u64; 17] = {
    let mut t = [1u64; 17];
    let mut k = 1;
    while k < 17 {
        t[k] = t[k - 1] * 10;
        k += 1;
    }
    t
};

/// The value of the digits in the top `c` bytes of `v` (`c ≤ 8`; the bytes must be ASCII
/// digits): the other bytes are cleared, so they read as leading zeros.
#[inline(always)]
fn lanes_value(v: u64, c: usize) -> u64 {
    let x = v & (0x0F * ONES) & LANES[c];
    // Byte 0 is the most significant digit: pairs, then quadruples, then all eight.
    let x = x.wrapping_mul(10).wrapping_add(x >> 8);
    let lo = (x & 0x0000_00FF_0000_00FF).wrapping_mul(100 + (1_000_000 << 32));
    let hi = ((x >> 16) & 0x0000_00FF_0000_00FF).wrapping_mul(1 + (10_000 << 32));
    lo.wrapping_add(hi) >> 32
}

/// The mantissa `int · 10^frac_len + frac` of a field of `int_len` (1 … 8) integer and
/// `frac_len` (0 … 16) fraction digits, from three little-endian eight-byte words: the
/// one ending with the last integer digit, and the two ending 8 bytes before and at the
/// field's end (only the digits' bytes are used; they must be ASCII digits).
#[inline(always)]
pub fn mantissa(int_word: u64, int_len: usize, hi_word: u64, lo_word: u64, frac_len: usize) -> u64 {
    let (clo, chi) = (frac_len.min(8), frac_len.clamp(8, 16) - 8);
    let int = lanes_value(int_word, int_len.min(8));
    let hi = lanes_value(hi_word, chi);
    let lo = lanes_value(lo_word, clo);
    int.wrapping_mul(POW10_U64[frac_len.min(16)])
        .wrapping_add(hi.wrapping_mul(100_000_000))
        .wrapping_add(lo)
}

/// The nearest double to `w / 10^k` (`k ≤ 19`; ties to even), or `None` in the rare case
/// the fast methods cannot decide (see the module documentation).
#[inline(always)]
pub fn to_f64(w: u64, k: usize) -> Option<f64> {
    if w <= 1 << 53 {
        Some(w as f64 / *POW10.get(k)?)
    } else if k == 0 {
        Some(w as f64) // integer to float rounds to nearest, ties to even
    } else {
        long_quotient(w, k)
    }
}

/// The correctly rounded `w / 10^k` for `2^53 < w < 2^64`, `1 ≤ k ≤ MAX_K`, from the
/// 128-bit reciprocal of `5^k`; `None` in the (rare) case the truncated product cannot
/// decide the rounding.
#[inline]
fn long_quotient(w: u64, k: usize) -> Option<f64> {
    let (v, decided) = long_parts(w, k);
    decided.then_some(v)
}

/// [`to_f64`] without a branch on the size of `w` (both quotients are computed and one is
/// chosen), for a column where mantissas above and below 2^53 alternate at random, as
/// 16- and 17-digit angles do: there the branch of [`to_f64`] is mispredicted half the
/// time, which costs more than the second quotient.
#[inline(always)]
pub fn to_f64_flat(w: u64, k: usize) -> Option<f64> {
    let small = w <= 1 << 53;
    let by_division = w as f64 / POW10[k.min(22)];
    // On small mantissas the long quotient's inputs are replaced by valid dummies.
    let (by_product, decided) = long_parts(if small { 1 << 63 } else { w }, k.clamp(1, MAX_K));
    let v = if small { by_division } else { by_product };
    (small | (decided & (1..=MAX_K).contains(&k))).then_some(v)
}

/// The long quotient and whether it is decided; `w ≥ 1`, `1 ≤ k ≤ MAX_K` (other inputs
/// give "undecided").
#[inline(always)]
fn long_parts(w: u64, k: usize) -> (f64, bool) {
    let Some(&(m, e)) = RECIP.get(k) else {
        return (0.0, false);
    };
    if w == 0 || k == 0 {
        return (0.0, false);
    }
    let z = w.leading_zeros();
    let wn = w << z; // in [2^63, 2^64)
    let (mhi, mlo) = ((m >> 64) as u64, m as u64);
    // h = ⌊wn·M / 2^64⌋ exactly (wn·mhi is an integer, so the floor is that of
    // wn·mlo/2^64), and the true quotient T = wn·2^(63+e)/5^k lies in [h, h + 2);
    // h ∈ [2^126, 2^128), so its high word holds 63 or 64 significant bits.
    let h = u128::from(wn) * u128::from(mhi) + ((u128::from(wn) * u128::from(mlo)) >> 64);
    let (hi, lo) = ((h >> 64) as u64, h as u64);
    let sh = 10 - hi.leading_zeros(); // keep 54 bits: 53 and the rounding bit
    let mask = (1u64 << sh) - 1;
    let below = hi & mask;
    let m54 = hi >> sh;
    let round = m54 & 1;
    // T's bits below the rounding bit are (below, lo) + [0, 2): undecided when that may
    // carry into the rounding bit, or when it may be exactly zero with the rounding bit
    // set (a tie, which goes to even).
    let undecided = (below == mask && lo >= u64::MAX - 1) | (round == 1 && below == 0 && lo == 0);
    let mant = (m54 >> 1) + round; // may be 2^53 after rounding up: still exact
    // value = mant · 2^(sh+65) / 2^(63+e) / 2^k / 2^z; the power of two is normal.
    let p2 = sh as i32 + 65 - 63 - e as i32 - k as i32 - z as i32;
    (
        mant as f64 * f64::from_bits(((1023 + p2) as u64) << 52),
        !undecided,
    )
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A small deterministic generator (SplitMix64), for this module's tests and the
    /// stroke reader's.
    pub(crate) struct Mix(pub(crate) u64);
    impl Mix {
        pub(crate) fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        /// Uniform in [0, 1).
        pub(crate) fn unit(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Converts the plain decimal `s` (`-?d+(.d+)?`, at most 19 digits, at most 8 integer
    /// and 16 fraction digits) with [`mantissa`] and [`to_f64`], as the row reader does,
    /// and checks the result against `str::parse` and fast-float2 bit for bit. Returns
    /// whether the fast path decided (it may leave rare near-boundary values).
    fn check(s: &str) -> bool {
        let (neg, body) = match s.strip_prefix('-') {
            Some(r) => (true, r),
            None => (false, s),
        };
        let (int, frac) = body.split_once('.').unwrap_or((body, ""));
        assert!((1..=8).contains(&int.len()) && frac.len() <= 16, "{s}");
        // As in a file: 16 bytes of other fields before, more after.
        let text = format!("0,0,0,0,0,0,0,0,{s},0,0,0,0,0,0,0,0\n");
        let q = 16 + usize::from(neg);
        let int_end = q + int.len();
        let end = 16 + s.len();
        let t = text.as_bytes();
        let word = |at: usize| u64::from_le_bytes(t[at - 8..at].try_into().unwrap());
        let w = mantissa(
            word(int_end),
            int.len(),
            word(end - 8),
            word(end),
            frac.len(),
        );
        let want: f64 = s.parse().unwrap();
        let ff: f64 = fast_float2::parse(s).unwrap();
        assert_eq!(want.to_bits(), ff.to_bits(), "{s}");
        assert_eq!(w, format!("{int}{frac}").parse::<u64>().unwrap(), "{s}");
        match to_f64(w, frac.len()) {
            Some(v) => {
                let v = if neg { -v } else { v };
                assert_eq!(v.to_bits(), want.to_bits(), "{s}: got {v:e}, want {want:e}");
                true
            }
            None => false,
        }
    }

    #[test]
    fn reciprocals_are_normalised() {
        for (k, &(m, e)) in RECIP.iter().enumerate().skip(1) {
            assert_eq!(m.leading_zeros(), 0, "k = {k}");
            let d = 5u128.pow(k as u32);
            assert!(d < 1u128 << e && d > 1u128 << (e - 1));
        }
        // 2^(127+3)/5 = 2^130 / 5 = 0xCCCC…CC.CC…, so M_1 = 0xCCCC…CC.
        assert_eq!(RECIP[1].0, 0xCCCC_CCCC_CCCC_CCCC_CCCC_CCCC_CCCC_CCCC);
    }

    #[test]
    fn stroke_file_values() {
        for s in [
            "0.001",
            "-0.0",
            "0.0",
            "1",
            "-7",
            "110",
            "12345678",
            "0.029296875",
            "-0.0244140625",
            "6.994952392758524",
            "6.9949523927585241",
            "-119.59988008907979",
            "12345678.12345678901",
            "0.1234567890123456",
            "99999999.99999999999",
        ] {
            assert!(check(s), "{s}");
        }
        assert_eq!(
            to_f64(0, 1).map(|v| (-v).to_bits()),
            Some((-0.0f64).to_bits())
        );
        assert_eq!(to_f64(5, 23), None);
    }

    #[test]
    fn agrees_with_std_on_shortest_representations() {
        let mut g = Mix(1);
        let (mut accepted, mut tried) = (0, 0);
        for i in 0..400_000 {
            let x = match i % 3 {
                // The stroke files' range: angles of many turns, currents, times.
                0 => g.unit() * 300.0,
                1 => (g.unit() - 0.5) * 20.0,
                _ => (g.next() % 100_000) as f64 * 0.001,
            };
            let s = format!("{x}");
            let frac = s.split_once('.').map_or(0, |(_, f)| f.len());
            if frac > 16 {
                continue; // left to the general reader
            }
            tried += 1;
            accepted += usize::from(check(&s));
        }
        assert!(
            tried > 390_000 && accepted == tried,
            "{accepted} of {tried}"
        );
    }

    #[test]
    fn agrees_with_std_on_random_digit_strings() {
        let mut g = Mix(2);
        let (mut accepted, mut tried) = (0, 0);
        for _ in 0..400_000 {
            let int_len = 1 + (g.next() % 8) as usize;
            let frac_len = (g.next() % 17) as usize;
            if int_len + frac_len > 19 {
                continue;
            }
            let digit = |g: &mut Mix| char::from(b'0' + (g.next() % 10) as u8);
            let mut s: String = (0..int_len).map(|_| digit(&mut g)).collect();
            if frac_len > 0 {
                s.push('.');
                s.extend((0..frac_len).map(|_| digit(&mut g)));
            }
            if g.next().is_multiple_of(2) {
                s.insert(0, '-');
            }
            tried += 1;
            accepted += usize::from(check(&s));
        }
        assert!(
            tried > 300_000 && accepted == tried,
            "{accepted} of {tried}"
        );
    }

    /// The exact decimal digits of `x` with `frac` fraction digits (Rust prints them
    /// exactly), as a digit vector without the point.
    fn exact_digits(x: f64, frac: usize) -> Vec<u8> {
        format!("{x:.frac$}")
            .bytes()
            .filter(u8::is_ascii_digit)
            .map(|c| c - b'0')
            .collect()
    }

    #[test]
    fn near_ties_round_correctly() {
        // Decimals a hair either side of the midpoint of two neighbouring doubles — the
        // hardest inputs for rounding — with the widest mantissas of the form (up to 8
        // integer and 16 fraction digits, 17–19 digits in all). Exact ties cannot occur
        // in this form above 2^53 (such a midpoint needs more than 16 fraction digits or
        // more than 8 integer digits), but the code refuses them anyway.
        let mut g = Mix(3);
        let frac = 64;
        let (mut long, mut decided) = (0, 0);
        for _ in 0..60_000 {
            let scale = [1.0, 10.0, 1e3, 1e5, 1e7][(g.next() % 5) as usize];
            let x = (1.0 + g.unit()) * scale;
            let y = x.next_up();
            let (dx, dy) = (exact_digits(x, frac), exact_digits(y, frac));
            assert_eq!(dx.len(), dy.len());
            // mid = (x + y) / 2, digit by digit (one more digit than the inputs).
            let mut sum = vec![0u8; dx.len() + 1];
            let mut carry = 0;
            for i in (0..dx.len()).rev() {
                let d = dx[i] + dy[i] + carry;
                sum[i + 1] = d % 10;
                carry = d / 10;
            }
            sum[0] = carry;
            sum.push(0);
            let mut rem = 0;
            let mid: Vec<u8> = sum
                .iter()
                .map(|&d| {
                    let v = rem * 10 + d;
                    rem = v % 2;
                    v / 2
                })
                .collect();
            // mid has frac + 1 fraction digits.
            let int_len = mid.len() - (frac + 1);
            let int: String = mid[..int_len]
                .iter()
                .map(|d| char::from(b'0' + d))
                .collect();
            let int = int.trim_start_matches('0');
            let int = if int.is_empty() { "0" } else { int };
            for keep in [14usize, 15, 16] {
                if int.len() + keep > 19 || int.len() > 8 {
                    continue;
                }
                let f: String = mid[int_len..int_len + keep]
                    .iter()
                    .map(|d| char::from(b'0' + d))
                    .collect();
                let down = format!("{int}.{f}");
                // The next decimal up at that many digits: the other side of the midpoint.
                let up_w: u128 = format!("{int}{f}").parse::<u128>().unwrap() + 1;
                let up_s = format!("{up_w:0>width$}", width = int.len() + keep);
                let (ui, uf) = up_s.split_at(up_s.len() - keep);
                let up = format!("{}.{uf}", if ui.is_empty() { "0" } else { ui });
                for s in [down, up] {
                    if s.split_once('.').is_some_and(|(i, _)| i.len() > 8) {
                        continue;
                    }
                    let ok = check(&s);
                    decided += usize::from(ok);
                    long += usize::from(s.bytes().filter(u8::is_ascii_digit).count() >= 17);
                }
            }
        }
        assert!(
            long > 50_000 && decided > long,
            "{decided} decided, {long} long"
        );
    }

    #[test]
    fn wide_mantissas_at_every_fraction_length() {
        for k in 1..=16 {
            for m in [
                (1u64 << 53) + 1,
                (1u64 << 53) + 7,
                9_999_999_999_999_999_999,
            ] {
                let s = format!("{m}");
                let (a, b) = s.split_at(s.len() - k);
                if a.is_empty() || a.len() > 8 {
                    continue;
                }
                assert!(check(&format!("{a}.{b}")), "{a}.{b}");
            }
        }
    }
}
