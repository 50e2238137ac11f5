//! The vector half of the fast paths of the CSV readers (the stroke reader and the
//! table reader): 64 bytes at a time, compares classify every byte into bit masks
//! ([`classify`], SSE2 on x86-64, a scalar loop elsewhere), and bit operations on those
//! masks read the shape of a plain decimal field ([`Field`]), whose digits
//! [`decimal`](super::super::decimal) then converts exactly.

use super::super::decimal;

/// One field of a row on the fast path: `[s, e)` in the window's row coordinates.
#[derive(Clone, Copy)]
pub(crate) struct Field {
    pub(crate) ok: bool,
    neg: bool,
    /// End of the integer digits (exclusive).
    int_end: usize,
    int_len: usize,
    end: usize,
    frac_len: usize,
}

impl Field {
    /// Reads the shape of the field `[s, e)` from the masks: an optional minus at `s`, at
    /// most one point with at least one digit on each side, 1–8 integer and at most 16
    /// fraction digits, 19 in all (every other byte is already known to be a digit).
    #[inline(always)]
    pub(crate) fn new(m: &Classes, s: usize, e: usize) -> Field {
        let neg = (m.minus >> s) & 1 == 1;
        let q = s + usize::from(neg);
        let bits = ((1u64 << e) - 1) & !((1u64 << q) - 1);
        let dots = m.dots & bits;
        let has_dot = dots != 0;
        let dot = dots.trailing_zeros() as usize;
        let int_len = if has_dot { dot - q } else { e - q };
        let frac_len = if has_dot { e - dot - 1 } else { 0 };
        let ok = (dots & dots.wrapping_sub(1) == 0)
            & (1..=8).contains(&int_len)
            & (frac_len <= 16)
            & (!has_dot | (frac_len >= 1))
            & (int_len + frac_len <= 19);
        Field {
            ok,
            neg,
            int_end: q + int_len,
            int_len,
            end: e,
            frac_len,
        }
    }

    /// The field's value, exact; `None` in the rare case left to the general reader.
    /// `word(at)` is the little-endian eight-byte word ending at row offset `at` (the
    /// offset may wrap below zero: any value is fine there, those bytes are masked out).
    /// `flat` converts with [`decimal::to_f64_flat`] instead of [`decimal::to_f64`]: for
    /// a column whose 16- and 17-digit values alternate at random.
    #[inline(always)]
    pub(crate) fn value(self, word: impl Fn(usize) -> u64, flat: bool) -> Option<f64> {
        let w = decimal::mantissa(
            word(self.int_end),
            self.int_len,
            word(self.end.wrapping_sub(8)),
            word(self.end),
            self.frac_len,
        );
        let v = if flat {
            decimal::to_f64_flat(w, self.frac_len)?
        } else {
            decimal::to_f64(w, self.frac_len)?
        };
        Some(if self.neg { -v } else { v })
    }
}

/// Bit masks over a 64-byte window (bit `i` for byte `i`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Classes {
    /// `,` or `\n`.
    pub(crate) seps: u64,
    /// `\n`.
    pub(crate) newlines: u64,
    /// `.`.
    pub(crate) dots: u64,
    /// `-`.
    pub(crate) minus: u64,
    /// A digit, `,`, `\n`, `.` or `-`.
    pub(crate) allowed: u64,
}

/// Classifies the bytes of a 64-byte window.
#[inline(always)]
pub(crate) fn classify(w: &[u8; 64]) -> Classes {
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    {
        classify_sse2(w)
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
    {
        classify_scalar(w)
    }
}

/// [`classify`] with SSE2 (part of every x86-64 processor): per 16 bytes, five compares
/// and a digit test (`b − '0' ≤ 9` unsigned, as `min(b − '0', 9) = b − '0'`).
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
#[inline(always)]
fn classify_sse2(w: &[u8; 64]) -> Classes {
    use std::arch::x86_64::{
        _mm_cmpeq_epi8, _mm_loadu_si128, _mm_min_epu8, _mm_movemask_epi8, _mm_or_si128,
        _mm_set1_epi8, _mm_sub_epi8,
    };
    let mut c = Classes::default();
    // SAFETY: SSE2 is enabled (the cfg above), and `w` is 64 bytes long, so the 16 bytes
    // at 16·k (k < 4) are inside it; the load has no alignment requirement.
    unsafe {
        let splat = |x: u8| _mm_set1_epi8(x as i8);
        let (comma, newline, point, minus) = (splat(b','), splat(b'\n'), splat(b'.'), splat(b'-'));
        let (zero, nine) = (splat(b'0'), splat(9));
        let bits = |v| u64::from(_mm_movemask_epi8(v) as u16);
        for k in 0..4 {
            let v = _mm_loadu_si128(w.as_ptr().add(16 * k).cast());
            let nl = _mm_cmpeq_epi8(v, newline);
            let sep = _mm_or_si128(_mm_cmpeq_epi8(v, comma), nl);
            let dot = _mm_cmpeq_epi8(v, point);
            let neg = _mm_cmpeq_epi8(v, minus);
            let d = _mm_sub_epi8(v, zero);
            let digit = _mm_cmpeq_epi8(_mm_min_epu8(d, nine), d);
            let allowed = _mm_or_si128(_mm_or_si128(digit, sep), _mm_or_si128(dot, neg));
            let sh = 16 * k;
            c.seps |= bits(sep) << sh;
            c.newlines |= bits(nl) << sh;
            c.dots |= bits(dot) << sh;
            c.minus |= bits(neg) << sh;
            c.allowed |= bits(allowed) << sh;
        }
    }
    c
}

/// [`classify`] one byte at a time (other architectures; the reference in tests).
#[cfg_attr(all(target_arch = "x86_64", target_feature = "sse2"), allow(dead_code))]
pub(crate) fn classify_scalar(w: &[u8; 64]) -> Classes {
    let mut c = Classes::default();
    for (i, &x) in w.iter().enumerate() {
        let bit = |y: bool| u64::from(y) << i;
        c.seps |= bit(x == b',' || x == b'\n');
        c.newlines |= bit(x == b'\n');
        c.dots |= bit(x == b'.');
        c.minus |= bit(x == b'-');
        c.allowed |= bit(x.is_ascii_digit() || matches!(x, b',' | b'\n' | b'.' | b'-'));
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::decimal::tests::Mix;

    #[test]
    fn classify_matches_the_scalar_reference() {
        let mut g = Mix(9);
        const BYTES: &[u8] = b"0123456789,.-\n\r+eE x;\"/:\xff\xfa\x2f\x3a\x00";
        for _ in 0..20_000 {
            let mut w = [0u8; 64];
            for x in &mut w {
                *x = if g.next().is_multiple_of(8) {
                    g.next() as u8
                } else {
                    BYTES[(g.next() % BYTES.len() as u64) as usize]
                };
            }
            assert_eq!(classify(&w), classify_scalar(&w));
        }
    }
}
