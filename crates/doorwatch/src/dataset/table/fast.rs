//! The table reader's fast path: rows of any length and number of columns, read from
//! the bit masks of a 128-byte window that slides along the body 64 bytes at a time.

use super::Role;
use super::blocks::{Classes, Field, classify};

/// The masks of the 128 bytes `[base, base + 128)` of the text (bit `i` for byte
/// `base + i`), two classified blocks.
pub(super) struct Window {
    base: usize,
    valid: bool,
    seps: u128,
    newlines: u128,
    dots: u128,
    minus: u128,
    allowed: u128,
}

/// The 64 bytes at `at` as a block, if the text has them.
#[inline(always)]
fn block(b: &[u8], at: usize) -> Option<Classes> {
    let w: &[u8; 64] = b.get(at..at.checked_add(64)?)?.try_into().ok()?;
    Some(classify(w))
}

/// The little-endian eight-byte word ending at byte `end` of `b`; bytes before the
/// start of `b` read as zeros, and past its end the word is 0 (those bytes are outside
/// any field, and masked out anyway).
#[inline(always)]
fn word_ending_at(b: &[u8], end: usize) -> u64 {
    if let Some(w) = end.checked_sub(8).and_then(|s| b.get(s..end)) {
        return u64::from_le_bytes(w.try_into().unwrap_or([0; 8]));
    }
    match b.get(..end) {
        Some(head) if head.len() < 8 => {
            let mut w = [0u8; 8];
            w[8 - head.len()..].copy_from_slice(head);
            u64::from_le_bytes(w)
        }
        _ => 0,
    }
}

impl Window {
    /// A window not yet over any bytes.
    pub(super) fn new() -> Window {
        Window {
            base: 0,
            valid: false,
            seps: 0,
            newlines: 0,
            dots: 0,
            minus: 0,
            allowed: 0,
        }
    }

    /// Puts the window over `[base, base + 128)` with `base ≤ pos < base + 64`: slides
    /// by one block when `pos` is in the second one, else classifies two blocks at `pos`.
    /// `false` when fewer than 128 bytes are left from the new base.
    #[inline(always)]
    fn seek(&mut self, b: &[u8], pos: usize) -> bool {
        let off = pos.wrapping_sub(self.base);
        if self.valid && off < 64 {
            return true;
        }
        if self.valid && off < 128 {
            let Some(hi) = block(b, self.base + 128) else {
                return false;
            };
            self.base += 64;
            let up = |lo: u128, hi: u64| (lo >> 64) | (u128::from(hi) << 64);
            self.seps = up(self.seps, hi.seps);
            self.newlines = up(self.newlines, hi.newlines);
            self.dots = up(self.dots, hi.dots);
            self.minus = up(self.minus, hi.minus);
            self.allowed = up(self.allowed, hi.allowed);
            return true;
        }
        let (Some(lo), Some(hi)) = (block(b, pos), block(b, pos.saturating_add(64))) else {
            return false;
        };
        let join = |lo: u64, hi: u64| u128::from(lo) | (u128::from(hi) << 64);
        self.base = pos;
        self.valid = true;
        self.seps = join(lo.seps, hi.seps);
        self.newlines = join(lo.newlines, hi.newlines);
        self.dots = join(lo.dots, hi.dots);
        self.minus = join(lo.minus, hi.minus);
        self.allowed = join(lo.allowed, hi.allowed);
        true
    }

    /// The masks of the 64 bytes from window offset `s < 64`.
    #[inline(always)]
    fn from(&self, s: usize) -> Classes {
        Classes {
            seps: (self.seps >> s) as u64,
            newlines: (self.newlines >> s) as u64,
            dots: (self.dots >> s) as u64,
            minus: (self.minus >> s) as u64,
            allowed: (self.allowed >> s) as u64,
        }
    }

    /// Reads the row at byte `pos` of the text `b`: each numeric cell into
    /// `values[k]`, each text cell's range into `texts[k]`. Returns the offset of the
    /// next row, or `None` for anything but `roles.len()` fields ended by `,` and a final
    /// `\n` (or `\r\n`) whose numeric cells are plain decimals `-?d{1,8}(.d{1,16})?` of
    /// at most 19 digits, with 128 bytes of text from each field's block on — then the
    /// general path reads the row, or says what is wrong with it. The cells of a row
    /// declined half-way are overwritten by the general path.
    #[inline(always)]
    pub(super) fn row(
        &mut self,
        b: &[u8],
        pos: usize,
        roles: &[Role],
        values: &mut [f64],
        texts: &mut [(usize, usize)],
    ) -> Option<usize> {
        let last = roles.len().checked_sub(1)?;
        let mut p = pos;
        for (col, &role) in roles.iter().enumerate() {
            if !self.seek(b, p) {
                return None;
            }
            let m = self.from(p - self.base);
            if m.seps == 0 {
                return None; // a field of 64 bytes or more
            }
            let e = m.seps.trailing_zeros() as usize;
            let newline = (m.newlines >> e) & 1 == 1;
            if newline != (col == last) {
                return None; // too few or too many fields, or an empty line
            }
            // The cell without the `\r` of a `\r\n` ending.
            let cr = newline && e > 0 && b.get(p + e - 1) == Some(&b'\r');
            let end = e - usize::from(cr);
            // A row of one field may be a blank line, which the general path handles.
            if last == 0
                && std::str::from_utf8(b.get(p..p + end)?).is_ok_and(|c| c.trim().is_empty())
            {
                return None;
            }
            match role {
                Role::Skip => {}
                Role::Text(k) => *texts.get_mut(k)? = (p, p + end),
                Role::Number(k) => {
                    // Only digits, points and a minus sign at the start.
                    let span = (1u64 << end) - 1;
                    if (span & !m.allowed) | (span & m.minus & !1) != 0 {
                        return None;
                    }
                    let f = Field::new(&m, 0, end);
                    if !f.ok {
                        return None;
                    }
                    let v = f.value(|at| word_ending_at(b, p.wrapping_add(at)), false)?;
                    *values.get_mut(k)? = v;
                }
            }
            p += e + 1;
        }
        Some(p)
    }
}
