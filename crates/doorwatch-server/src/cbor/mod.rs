//! The CBOR form (RFC 8949) of one operation: the same fields as the JSON form
//! (`doorwatch::dataset::parse_operation_json`), as a CBOR map with text keys.
//!
//! A sample column is either a plain CBOR array of numbers (integers, half, single or
//! double floats) or an RFC 8746 typed array: a byte string under tag 85 (float32,
//! little-endian), 86 (float64, little-endian), 81 (float32, big-endian) or 82 (float64,
//! big-endian). Any other tag is refused. Definite and indefinite-length maps and arrays
//! are read; text and byte strings must have a definite length. The self-described CBOR
//! tag 55799 may precede the operation, and tag 0 (a date/time string) may wrap
//! `started_at`.
//!
//! The reader is written for this one document shape (no generic value tree): it never
//! panics, never allocates more than the input can fill, and names the byte offset and
//! the path of the offending value (`strokes.open.current_a[17]`) in every error. The
//! rules of the format ([`Operation::validate`]) are checked by the caller.

pub mod encode;

use doorwatch::{Operation, Stroke, Strokes};

/// Why a CBOR document is not an operation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CborError {
    /// Byte offset of the offending item in the document.
    pub offset: usize,
    /// What is wrong, starting with the path of the value when known.
    pub message: String,
}

/// The typed-array tags accepted for a sample column (RFC 8746 §2.1).
pub const TAG_F32_BE: u64 = 81;
/// float64, big-endian.
pub const TAG_F64_BE: u64 = 82;
/// float32, little-endian.
pub const TAG_F32_LE: u64 = 85;
/// float64, little-endian.
pub const TAG_F64_LE: u64 = 86;
/// The self-described CBOR tag (RFC 8949 §3.4.6), allowed before the operation.
pub const TAG_SELF_DESCRIBED: u64 = 55799;

/// True when `bytes` looks like CBOR rather than JSON: its first byte is a CBOR map head
/// (0xa0–0xbb, 0xbf) or the self-described CBOR tag (0xd9 0xd9 0xf7). JSON starts with
/// `{`, whitespace or a byte-order mark, none of which is in these ranges.
pub fn looks_like_cbor(bytes: &[u8]) -> bool {
    match bytes.first() {
        Some(0xa0..=0xbb | 0xbf) => true,
        Some(0xd9) => bytes.get(1..3) == Some(&[0xd9, 0xf7][..]),
        _ => false,
    }
}

/// One data item's head.
#[derive(Debug, Clone, Copy)]
enum Head {
    Unsigned(u64),
    Negative(u64),
    Bytes(Option<u64>),
    Text(Option<u64>),
    Array(Option<u64>),
    Map(Option<u64>),
    Tag(u64),
    Simple(u8),
    Float(f64),
    Break,
}

impl Head {
    fn what(&self) -> String {
        match self {
            Head::Unsigned(_) | Head::Negative(_) => "an integer".into(),
            Head::Bytes(_) => "a byte string".into(),
            Head::Text(_) => "a text string".into(),
            Head::Array(_) => "an array".into(),
            Head::Map(_) => "a map".into(),
            Head::Tag(t) => format!("tag {t}"),
            Head::Simple(20 | 21) => "a boolean".into(),
            Head::Simple(22) => "null".into(),
            Head::Simple(23) => "undefined".into(),
            Head::Simple(s) => format!("simple value {s}"),
            Head::Float(_) => "a float".into(),
            Head::Break => "a break (end of an indefinite-length item)".into(),
        }
    }
}

/// Half-precision float (IEEE 754 binary16) to f64.
fn f16_to_f64(h: u16) -> f64 {
    let exp = i32::from((h >> 10) & 0x1f);
    let mant = f64::from(h & 0x3ff);
    let v = match exp {
        0 => mant * 2f64.powi(-24),
        31 if mant == 0.0 => f64::INFINITY,
        31 => f64::NAN,
        e => (mant + 1024.0) * 2f64.powi(e - 25),
    };
    if h & 0x8000 != 0 { -v } else { v }
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
    path: Vec<String>,
}

type R<T> = Result<T, CborError>;

impl<'a> Reader<'a> {
    fn err<T>(&self, at: usize, message: impl std::fmt::Display) -> R<T> {
        let path = self.path.join(".");
        Err(CborError {
            offset: at,
            message: if path.is_empty() {
                message.to_string()
            } else {
                format!("{path}: {message}")
            },
        })
    }

    fn take(&mut self, n: usize) -> R<&'a [u8]> {
        let at = self.pos;
        match at.checked_add(n).and_then(|end| self.b.get(at..end)) {
            Some(s) => {
                self.pos = at + n;
                Ok(s)
            }
            None => self.err(
                at,
                format!(
                    "the document ends early: {n} more bytes needed, {} left",
                    self.b.len().saturating_sub(at)
                ),
            ),
        }
    }

    fn uint(&mut self, info: u8) -> R<Option<u64>> {
        Ok(Some(match info {
            0..=23 => u64::from(info),
            24 => u64::from(self.take(1)?[0]),
            25 => u64::from(u16::from_be_bytes(self.arr::<2>()?)),
            26 => u64::from(u32::from_be_bytes(self.arr::<4>()?)),
            27 => u64::from_be_bytes(self.arr::<8>()?),
            _ => return Ok(None),
        }))
    }

    fn arr<const N: usize>(&mut self) -> R<[u8; N]> {
        let s = self.take(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    fn head(&mut self) -> R<Head> {
        let at = self.pos;
        let ib = self.take(1)?[0];
        let (major, info) = (ib >> 5, ib & 0x1f);
        let reserved = |r: &Self| r.err(at, format!("malformed CBOR: initial byte 0x{ib:02x}"));
        if (28..=30).contains(&info) {
            return reserved(self);
        }
        if major == 7 {
            return Ok(match info {
                0..=23 => Head::Simple(info),
                24 => Head::Simple(self.take(1)?[0]),
                25 => Head::Float(f16_to_f64(u16::from_be_bytes(self.arr::<2>()?))),
                26 => Head::Float(f64::from(f32::from_be_bytes(self.arr::<4>()?))),
                27 => Head::Float(f64::from_be_bytes(self.arr::<8>()?)),
                _ => Head::Break,
            });
        }
        let n = self.uint(info)?;
        Ok(match (major, n) {
            (0, Some(n)) => Head::Unsigned(n),
            (1, Some(n)) => Head::Negative(n),
            (2, n) => Head::Bytes(n),
            (3, n) => Head::Text(n),
            (4, n) => Head::Array(n),
            (5, n) => Head::Map(n),
            (6, Some(t)) => Head::Tag(t),
            _ => return reserved(self),
        })
    }

    /// A definite length as `usize`, no more than the bytes left (each element or byte
    /// takes at least one byte).
    fn length(&self, at: usize, n: u64, what: &str) -> R<usize> {
        let left = self.b.len() - self.pos;
        match usize::try_from(n) {
            Ok(n) if n <= left => Ok(n),
            _ => self.err(
                at,
                format!("{what} of length {n} is longer than the {left} bytes left"),
            ),
        }
    }

    fn text(&mut self) -> R<&'a str> {
        let at = self.pos;
        match self.head()? {
            Head::Text(Some(n)) => {
                let n = self.length(at, n, "a text string")?;
                let s = self.take(n)?;
                match std::str::from_utf8(s) {
                    Ok(t) => Ok(t),
                    Err(e) => self.err(at, format!("a text string that is not UTF-8 ({e})")),
                }
            }
            Head::Text(None) => self.err(
                at,
                "indefinite-length text strings are not accepted; send a definite length",
            ),
            h => self.err(at, format!("invalid type: {}, expected a string", h.what())),
        }
    }

    fn number_from(&self, at: usize, h: Head) -> R<f64> {
        match h {
            Head::Unsigned(n) => Ok(n as f64),
            Head::Negative(n) => Ok(-1.0 - n as f64),
            Head::Float(v) => Ok(v),
            h => self.err(at, format!("invalid type: {}, expected a number", h.what())),
        }
    }

    fn number(&mut self) -> R<f64> {
        let at = self.pos;
        let h = self.head()?;
        self.number_from(at, h)
    }

    /// `null` or `undefined` (consumed) → true; anything else is left unread.
    fn null(&mut self) -> R<bool> {
        if matches!(self.b.get(self.pos), Some(0xf6 | 0xf7)) {
            self.pos += 1;
            return Ok(true);
        }
        Ok(false)
    }

    fn opt_text(&mut self) -> R<Option<&'a str>> {
        if self.null()? {
            return Ok(None);
        }
        self.text().map(Some)
    }

    /// A map's entries: calls `f` with each text key (the reader at its value).
    fn map(&mut self, mut f: impl FnMut(&mut Self, usize, &'a str) -> R<()>) -> R<()> {
        let at = self.pos;
        let n = match self.head()? {
            Head::Map(n) => n,
            h => return self.err(at, format!("invalid type: {}, expected a map", h.what())),
        };
        let mut k = 0u64;
        loop {
            match n {
                Some(n) if k == n => return Ok(()),
                None if self.b.get(self.pos) == Some(&0xff) => {
                    self.pos += 1;
                    return Ok(());
                }
                _ => {}
            }
            let key_at = self.pos;
            let key = self.text().or_else(|e| {
                self.err(
                    key_at,
                    format!("a map key must be a text string ({})", e.message),
                )
            })?;
            f(self, key_at, key)?;
            k += 1;
        }
    }

    /// A sample column: a plain array of numbers or an RFC 8746 typed array.
    fn column(&mut self) -> R<Vec<f64>> {
        let at = self.pos;
        match self.head()? {
            Head::Array(n) => {
                let mut v = Vec::with_capacity(match n {
                    Some(n) => self.length(at, n, "an array")?,
                    None => 0,
                });
                loop {
                    if n.is_some_and(|n| v.len() as u64 == n) {
                        return Ok(v);
                    }
                    // Fast path: a float64 (0xfb and 8 bytes), the common element.
                    if let Some(&[0xfb, b0, b1, b2, b3, b4, b5, b6, b7]) =
                        self.b.get(self.pos..self.pos.saturating_add(9))
                    {
                        v.push(f64::from_be_bytes([b0, b1, b2, b3, b4, b5, b6, b7]));
                        self.pos += 9;
                        continue;
                    }
                    let el = self.pos;
                    let h = self.head()?;
                    if n.is_none() && matches!(h, Head::Break) {
                        return Ok(v);
                    }
                    let x = match h {
                        Head::Unsigned(n) => n as f64,
                        Head::Negative(n) => -1.0 - n as f64,
                        Head::Float(x) => x,
                        h => {
                            return Err(CborError {
                                offset: el,
                                message: format!(
                                    "{}[{}]: invalid type: {}, expected a number",
                                    self.path.join("."),
                                    v.len(),
                                    h.what()
                                ),
                            });
                        }
                    };
                    v.push(x);
                }
            }
            Head::Tag(t @ (TAG_F32_BE | TAG_F64_BE | TAG_F32_LE | TAG_F64_LE)) => {
                let bytes_at = self.pos;
                let n = match self.head()? {
                    Head::Bytes(Some(n)) => self.length(bytes_at, n, "a byte string")?,
                    Head::Bytes(None) => {
                        return self.err(
                            bytes_at,
                            format!(
                                "tag {t}: indefinite-length byte strings are not accepted; send a definite length"
                            ),
                        );
                    }
                    h => {
                        return self.err(
                            bytes_at,
                            format!(
                                "tag {t} (a typed array) must hold a byte string, not {}",
                                h.what()
                            ),
                        );
                    }
                };
                let size = if matches!(t, TAG_F32_BE | TAG_F32_LE) {
                    4
                } else {
                    8
                };
                if n % size != 0 {
                    return self.err(
                        bytes_at,
                        format!(
                            "tag {t}: a typed array of {}-byte floats has {n} bytes, not a multiple of {size}",
                            size
                        ),
                    );
                }
                let s = self.take(n)?;
                Ok(match t {
                    TAG_F64_LE => s
                        .chunks_exact(8)
                        .map(|c| f64::from_le_bytes(c.try_into().unwrap_or_default()))
                        .collect(),
                    TAG_F64_BE => s
                        .chunks_exact(8)
                        .map(|c| f64::from_be_bytes(c.try_into().unwrap_or_default()))
                        .collect(),
                    TAG_F32_LE => s
                        .chunks_exact(4)
                        .map(|c| f64::from(f32::from_le_bytes(c.try_into().unwrap_or_default())))
                        .collect(),
                    _ => s
                        .chunks_exact(4)
                        .map(|c| f64::from(f32::from_be_bytes(c.try_into().unwrap_or_default())))
                        .collect(),
                })
            }
            Head::Tag(t) => self.err(
                at,
                format!(
                    "tag {t} is not accepted for a sample column; send a plain array of numbers \
                     or an RFC 8746 typed array: tag 85 (float32 LE), 86 (float64 LE), 81 \
                     (float32 BE) or 82 (float64 BE)"
                ),
            ),
            h => self.err(
                at,
                format!("invalid type: {}, expected an array of numbers", h.what()),
            ),
        }
    }

    fn stroke(&mut self) -> R<Stroke> {
        const FIELDS: [&str; 4] = ["time_s", "current_a", "voltage_v", "angle_rad"];
        let mut cols: [Option<Vec<f64>>; 4] = Default::default();
        self.map(|r, key_at, key| {
            let Some(i) = FIELDS.iter().position(|f| *f == key) else {
                return r.err(key_at, unknown(key, &FIELDS));
            };
            if cols[i].is_some() {
                return r.err(key_at, format!("duplicate field `{key}`"));
            }
            r.path.push(key.to_string());
            cols[i] = Some(r.column()?);
            r.path.pop();
            Ok(())
        })?;
        let at = self.pos;
        let [t, c, v, a] = cols;
        let get = |r: &Self, x: Option<Vec<f64>>, name: &str| match x {
            Some(x) => Ok(x),
            None => r.err(at, format!("missing field `{name}`")),
        };
        Ok(Stroke {
            time_s: get(self, t, FIELDS[0])?,
            current_a: get(self, c, FIELDS[1])?,
            voltage_v: get(self, v, FIELDS[2])?,
            angle_rad: get(self, a, FIELDS[3])?,
        })
    }

    fn strokes(&mut self) -> R<Strokes> {
        const FIELDS: [&str; 2] = ["open", "close"];
        let (mut open, mut close) = (None, None);
        self.map(|r, key_at, key| {
            let slot = match key {
                "open" => &mut open,
                "close" => &mut close,
                _ => return r.err(key_at, unknown(key, &FIELDS)),
            };
            if slot.is_some() {
                return r.err(key_at, format!("duplicate field `{key}`"));
            }
            r.path.push(key.to_string());
            *slot = Some(r.stroke()?);
            r.path.pop();
            Ok(())
        })?;
        match (open, close) {
            (Some(open), Some(close)) => Ok(Strokes { open, close }),
            (None, _) => self.err(self.pos, "missing field `open`"),
            _ => self.err(self.pos, "missing field `close`"),
        }
    }
}

fn unknown(key: &str, fields: &[&str]) -> String {
    let list: Vec<String> = fields.iter().map(|f| format!("`{f}`")).collect();
    format!(
        "unknown field `{}`, expected one of {}",
        key.escape_default(),
        list.join(", ")
    )
}

/// Reads one operation from CBOR. The fields and their types are those of the JSON form
/// (unknown and duplicate fields refused; `label`, `started_at`, `ambient_c` may be
/// missing or null; an empty `label` means unknown); trailing bytes are refused. Does
/// not apply [`Operation::validate`].
pub fn read_operation(bytes: &[u8]) -> Result<Operation, CborError> {
    const FIELDS: [&str; 7] = [
        "operation_id",
        "door_id",
        "profile_s",
        "label",
        "started_at",
        "ambient_c",
        "strokes",
    ];
    let mut r = Reader {
        b: bytes,
        pos: 0,
        path: Vec::new(),
    };
    if let Some(k) = bytes.iter().position(|b| !b.is_ascii_whitespace())
        && bytes[k] == b'{'
    {
        return r.err(
            k,
            "this looks like JSON, not CBOR; send JSON with `Content-Type: application/json`",
        );
    }
    if bytes.starts_with(&[0xd9, 0xd9, 0xf7]) {
        r.pos = 3;
    }
    let mut seen = [false; 7];
    let mut op = Operation::default();
    let mut strokes = None;
    r.map(|r, key_at, key| {
        let Some(i) = FIELDS.iter().position(|f| *f == key) else {
            return r.err(key_at, unknown(key, &FIELDS));
        };
        if seen[i] {
            return r.err(key_at, format!("duplicate field `{key}`"));
        }
        seen[i] = true;
        r.path.push(key.to_string());
        match i {
            0 => op.operation_id = r.text()?.to_string(),
            1 => op.door_id = r.text()?.to_string(),
            2 => op.profile_s = r.number()?,
            3 => op.label = r.opt_text()?.filter(|l| !l.is_empty()).map(str::to_string),
            4 => {
                if r.b.get(r.pos) == Some(&0xc0) {
                    r.pos += 1; // tag 0: a date/time string
                }
                let at = r.pos;
                op.started_at = match r.opt_text()? {
                    None => None,
                    Some(s) => match doorwatch::dataset::parse_time(s) {
                        Ok(t) => Some(t),
                        Err(e) => return r.err(at, e),
                    },
                };
            }
            5 => op.ambient_c = if r.null()? { None } else { Some(r.number()?) },
            _ => strokes = Some(r.strokes()?),
        }
        r.path.pop();
        Ok(())
    })?;
    for (i, name) in FIELDS.iter().enumerate() {
        if !seen[i] && matches!(i, 0 | 1 | 2 | 6) {
            return r.err(r.pos, format!("missing field `{name}`"));
        }
    }
    if r.pos != bytes.len() {
        return r.err(
            r.pos,
            format!("{} trailing bytes after the operation", bytes.len() - r.pos),
        );
    }
    op.strokes = strokes.unwrap_or_default();
    Ok(op)
}

#[cfg(test)]
mod tests;
