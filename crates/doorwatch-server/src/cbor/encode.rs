//! Writing an operation as CBOR (the form `doorwatch replay --cbor` sends): a map with
//! the JSON form's keys, numbers as float64, sample columns as RFC 8746 typed arrays of
//! float64, little-endian (tag 86) — exact, and read without a per-number parse.

use doorwatch::{Operation, Stroke, Strokes};

/// Appends a head of major type `major` with argument `n`, in its shortest form.
pub fn head(out: &mut Vec<u8>, major: u8, n: u64) {
    let m = major << 5;
    if n < 24 {
        out.push(m | n as u8);
    } else if let Ok(b) = u8::try_from(n) {
        out.extend_from_slice(&[m | 24, b]);
    } else if let Ok(s) = u16::try_from(n) {
        out.push(m | 25);
        out.extend_from_slice(&s.to_be_bytes());
    } else if let Ok(w) = u32::try_from(n) {
        out.push(m | 26);
        out.extend_from_slice(&w.to_be_bytes());
    } else {
        out.push(m | 27);
        out.extend_from_slice(&n.to_be_bytes());
    }
}

/// Appends a text string.
pub fn text(out: &mut Vec<u8>, s: &str) {
    head(out, 3, s.len() as u64);
    out.extend_from_slice(s.as_bytes());
}

/// Appends a float64.
pub fn float(out: &mut Vec<u8>, v: f64) {
    out.push(0xfb);
    out.extend_from_slice(&v.to_be_bytes());
}

/// Appends `null`.
pub fn null(out: &mut Vec<u8>) {
    out.push(0xf6);
}

/// Appends a column as an RFC 8746 typed array of float64, little-endian (tag 86).
pub fn typed_f64(out: &mut Vec<u8>, col: &[f64]) {
    head(out, 6, super::TAG_F64_LE);
    head(out, 2, (col.len() as u64).saturating_mul(8));
    out.reserve(col.len() * 8);
    for v in col {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

fn stroke(out: &mut Vec<u8>, s: &Stroke) {
    head(out, 5, 4);
    for (k, col) in [
        ("time_s", &s.time_s),
        ("current_a", &s.current_a),
        ("voltage_v", &s.voltage_v),
        ("angle_rad", &s.angle_rad),
    ] {
        text(out, k);
        typed_f64(out, col);
    }
}

/// The strokes as a CBOR map `{"open": {...}, "close": {...}}` with typed columns.
pub fn strokes(s: &Strokes) -> Vec<u8> {
    let n = 4 * (s.open.len() + s.close.len());
    let mut out = Vec::with_capacity(8 * n + 128);
    head(&mut out, 5, 2);
    text(&mut out, "open");
    stroke(&mut out, &s.open);
    text(&mut out, "close");
    stroke(&mut out, &s.close);
    out
}

/// The header fields of an operation; `strokes` already encoded by [`strokes`].
pub struct Header<'a> {
    /// `operation_id`.
    pub operation_id: &'a str,
    /// `door_id`.
    pub door_id: &'a str,
    /// `profile_s`.
    pub profile_s: f64,
    /// `label` (written as null when `None`).
    pub label: Option<&'a str>,
    /// `started_at` (left out when `None`).
    pub started_at: Option<jiff::Timestamp>,
    /// `ambient_c` (left out when `None`).
    pub ambient_c: Option<f64>,
}

/// One operation's CBOR document from its header and its pre-encoded strokes.
pub fn operation_with(h: &Header<'_>, strokes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(strokes.len() + 160);
    let n = 5 + u64::from(h.started_at.is_some()) + u64::from(h.ambient_c.is_some());
    head(&mut out, 5, n);
    text(&mut out, "operation_id");
    text(&mut out, h.operation_id);
    text(&mut out, "door_id");
    text(&mut out, h.door_id);
    text(&mut out, "profile_s");
    float(&mut out, h.profile_s);
    text(&mut out, "label");
    match h.label {
        Some(l) => text(&mut out, l),
        None => null(&mut out),
    }
    if let Some(t) = h.started_at {
        text(&mut out, "started_at");
        text(&mut out, &doorwatch::dataset::format_time(t));
    }
    if let Some(a) = h.ambient_c {
        text(&mut out, "ambient_c");
        float(&mut out, a);
    }
    text(&mut out, "strokes");
    out.extend_from_slice(strokes);
    out
}

/// One operation as CBOR (typed float64 columns).
pub fn operation(op: &Operation) -> Vec<u8> {
    operation_with(
        &Header {
            operation_id: &op.operation_id,
            door_id: &op.door_id,
            profile_s: op.profile_s,
            label: op.label.as_deref(),
            started_at: op.started_at,
            ambient_c: op.ambient_c,
        },
        &strokes(&op.strokes),
    )
}
