//! The payload parser: one operation in the JSON or the CBOR form of the interchange
//! format (the body of `POST /api/v1/operations` and of an MQTT message), strictly
//! checked.
//!
//! The entry points, [`parse_operation`] (JSON) and [`parse_operation_as`] (JSON or
//! CBOR, [`Encoding`]), never panic on any input: they either return an [`Operation`]
//! that passed [`Operation::validate`] or a [`PayloadError`] naming the problem — the
//! path of the offending value (`strokes.open.current_a[17]`), the line and column (JSON)
//! or the byte offset (CBOR), and what was expected.

use doorwatch::Operation;
use doorwatch::dataset::{DatasetError, Direction, parse_operation_json};

/// Why a payload was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PayloadError {
    /// The body is empty.
    #[error("the body is empty; expected one operation (a JSON object or a CBOR map)")]
    Empty,
    /// The body is larger than the configured limit.
    #[error("the body has {size} bytes, more than the limit of {limit} bytes (see --max-body)")]
    TooLarge {
        /// Size of the body, bytes (or a lower bound).
        size: usize,
        /// The limit, bytes.
        limit: usize,
    },
    /// Not JSON, or JSON that does not have the shape of an operation (a missing stroke,
    /// a string where a number is expected, an unknown field, …).
    #[error("bad JSON{}: {message}", at(*.line, *.column))]
    Json {
        /// 1-based line of the error, when known.
        line: Option<usize>,
        /// 1-based column of the error, when known.
        column: Option<usize>,
        /// What is wrong, starting with the JSON path of the offending value when known
        /// (`strokes.open.current_a[17]: invalid type: …`).
        message: String,
    },
    /// Not CBOR, or CBOR that does not have the shape of an operation (an unknown field,
    /// a tag other than the RFC 8746 float arrays on a sample column, a typed array whose
    /// length is not a multiple of its element size, trailing bytes, …).
    #[error("bad CBOR at byte {offset}: {message}")]
    Cbor {
        /// Byte offset of the offending item.
        offset: usize,
        /// What is wrong, starting with the path of the offending value when known.
        message: String,
    },
    /// Well-formed JSON or CBOR of the right shape that breaks a rule of the format (unequal
    /// column lengths, too few samples, time not increasing, empty ids, …).
    #[error("invalid operation: {message}")]
    Invalid {
        /// What is wrong (names the operation).
        message: String,
    },
}

fn at(line: Option<usize>, column: Option<usize>) -> String {
    match (line, column) {
        (Some(l), Some(c)) => format!(" at line {l}, column {c}"),
        (Some(l), None) => format!(" at line {l}"),
        _ => String::new(),
    }
}

impl PayloadError {
    /// A short machine-readable code: `empty`, `too_large`, `bad_json`, `bad_cbor`,
    /// `invalid`.
    pub fn code(&self) -> &'static str {
        match self {
            PayloadError::Empty => "empty",
            PayloadError::TooLarge { .. } => "too_large",
            PayloadError::Json { .. } => "bad_json",
            PayloadError::Cbor { .. } => "bad_cbor",
            PayloadError::Invalid { .. } => "invalid",
        }
    }
}

/// The form of a payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Encoding {
    /// JSON (`application/json`), the default.
    #[default]
    Json,
    /// CBOR, RFC 8949 (`application/cbor`), see [`crate::cbor`].
    Cbor,
}

impl Encoding {
    /// The media type: `application/json` or `application/cbor`.
    pub fn media_type(self) -> &'static str {
        match self {
            Encoding::Json => "application/json",
            Encoding::Cbor => "application/cbor",
        }
    }

    /// The encoding a `Content-Type` value names (parameters such as `charset` ignored,
    /// case-insensitive), or `None` for another media type.
    pub fn from_content_type(ct: &str) -> Option<Encoding> {
        let media = ct.split(';').next().unwrap_or("").trim();
        [Encoding::Json, Encoding::Cbor]
            .into_iter()
            .find(|e| media.eq_ignore_ascii_case(e.media_type()))
    }

    /// The encoding of an MQTT message: the MQTT v5 content-type property when it names
    /// JSON or CBOR; otherwise CBOR when the payload starts with a CBOR map head
    /// ([`crate::cbor::looks_like_cbor`]), else JSON.
    pub fn of_message(content_type: Option<&str>, payload: &[u8]) -> Encoding {
        if let Some(e) = content_type.and_then(Encoding::from_content_type) {
            return e;
        }
        if crate::cbor::looks_like_cbor(payload) {
            Encoding::Cbor
        } else {
            Encoding::Json
        }
    }
}

/// What the service accepts beyond the format's own rules ([`parse_operation`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PayloadLimits {
    /// Largest accepted body, bytes.
    pub max_body_bytes: usize,
    /// Most samples per stroke.
    pub max_samples: usize,
}

impl Default for PayloadLimits {
    fn default() -> Self {
        PayloadLimits {
            max_body_bytes: 16 << 20,
            max_samples: MAX_SAMPLES_PER_STROKE,
        }
    }
}

/// Default most samples per stroke: the longest stroke the simulator makes (10 s of
/// pre-roll, motion and standstill) at the finest sample period doorwatch supports
/// (10 µs, `sensors.sample_period_s`): 1,000,000.
pub const MAX_SAMPLES_PER_STROKE: usize = 1_000_000;

/// The accepted range of a stroke's mean sample period, s: 1 µs – 1 s.
pub const SAMPLE_PERIOD_RANGE_S: [f64; 2] = [1e-6, 1.0];

/// Most bytes of an id (`door_id`, `operation_id`) or a label.
pub const MAX_ID_BYTES: usize = 64;

/// Checks an id or label against the safe alphabet: 1 to [`MAX_ID_BYTES`] bytes of ASCII
/// letters, digits and `-_.:`, not `.` or `..` (ids appear in URLs, MQTT topics, logs and
/// file names; no look-alike Unicode, no control characters, no `/`).
pub fn check_id(name: &str, id: &str) -> Result<(), String> {
    if id.is_empty() || id.len() > MAX_ID_BYTES {
        return Err(format!(
            "`{name}` has {} bytes; 1 to {MAX_ID_BYTES} are allowed",
            id.len()
        ));
    }
    if id == "." || id == ".." {
        return Err(format!("`{name}` may not be `{id}`"));
    }
    if let Some(c) = id
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | ':')))
    {
        return Err(format!(
            "`{name}` \"{}\" contains {:?} (U+{:04X}); ids and labels take ASCII letters, \
             digits and `-_.:` only",
            id.escape_default(),
            c,
            c as u32
        ));
    }
    Ok(())
}

/// Parses and validates one operation.
///
/// The document is read by [`doorwatch::dataset::parse_operation_json`], the same
/// strict reader as the JSON Lines datasets (unknown fields refused at every level,
/// numbers must be numbers, then [`Operation::validate`]: equal column lengths, at
/// least [`Operation::MIN_SAMPLES`] samples per stroke, finite values, strictly
/// increasing time, non-empty ids, positive `profile_s`). The service adds: a size
/// limit; ids and the label in the safe alphabet of [`check_id`]; at most
/// `limits.max_samples` samples per stroke; a mean sample period within
/// [`SAMPLE_PERIOD_RANGE_S`] (a crafted period would otherwise reach the estimator's
/// sample counts).
pub fn parse_operation(bytes: &[u8], limits: &PayloadLimits) -> Result<Operation, PayloadError> {
    parse_operation_as(bytes, Encoding::Json, limits)
}

/// [`parse_operation`] of a payload in either encoding: the same fields, rules and
/// limits; the CBOR form is read by [`crate::cbor::read_operation`].
pub fn parse_operation_as(
    bytes: &[u8],
    encoding: Encoding,
    limits: &PayloadLimits,
) -> Result<Operation, PayloadError> {
    let limit = limits.max_body_bytes;
    if bytes.len() > limit {
        return Err(PayloadError::TooLarge {
            size: bytes.len(),
            limit,
        });
    }
    if encoding == Encoding::Cbor {
        if bytes.is_empty() {
            return Err(PayloadError::Empty);
        }
        let op = crate::cbor::read_operation(bytes).map_err(|e| PayloadError::Cbor {
            offset: e.offset,
            message: e.message,
        })?;
        op.validate().map_err(|m| PayloadError::Invalid {
            message: if op.operation_id.is_empty() {
                m
            } else {
                format!("operation `{}`: {m}", op.operation_id)
            },
        })?;
        check_operation(&op, limits).map_err(|message| PayloadError::Invalid { message })?;
        return Ok(op);
    }
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(PayloadError::Empty);
    }
    let op = match parse_operation_json(bytes) {
        Ok(op) => op,
        // `line: None` is the reader's mark of a rule broken by the whole operation.
        Err(DatasetError::Json {
            line: None,
            message,
            ..
        }) => return Err(PayloadError::Invalid { message }),
        Err(e) => {
            let (line, column) = (e.line(), e.column());
            let message = match e {
                DatasetError::Json { message, .. } => message,
                other => other.to_string(),
            };
            return Err(PayloadError::Json {
                line,
                column,
                message,
            });
        }
    };
    check_operation(&op, limits).map_err(|message| PayloadError::Invalid { message })?;
    Ok(op)
}

/// The service's own rules on a parsed operation (see [`parse_operation`]).
fn check_operation(op: &Operation, limits: &PayloadLimits) -> Result<(), String> {
    check_id("door_id", &op.door_id)?;
    check_id("operation_id", &op.operation_id)?;
    if let Some(label) = &op.label {
        check_id("label", label)?;
    }
    for d in [Direction::Open, Direction::Close] {
        let st = op.strokes.get(d);
        let n = st.time_s.len();
        if n > limits.max_samples {
            return Err(format!(
                "the {d} stroke has {n} samples, at most {} allowed (see --max-samples)",
                limits.max_samples
            ));
        }
        // n ≥ MIN_SAMPLES ≥ 2 and the time strictly increasing: validated by the reader.
        let ts = (st.time_s[n - 1] - st.time_s[0]) / (n - 1) as f64;
        let [lo, hi] = SAMPLE_PERIOD_RANGE_S;
        if !(ts >= lo && ts <= hi) {
            return Err(format!(
                "the {d} stroke's mean sample period {ts:e} s is outside {lo:e} – {hi:e} s"
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(n: usize) -> serde_json::Value {
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
        let stroke =
            serde_json::json!({"time_s": t, "current_a": t, "voltage_v": t, "angle_rad": t});
        serde_json::json!({"operation_id": "1", "door_id": "T01-D1", "profile_s": 3.0,
            "strokes": {"open": stroke, "close": stroke}})
    }

    fn small(max_body_bytes: usize) -> PayloadLimits {
        PayloadLimits {
            max_body_bytes,
            ..PayloadLimits::default()
        }
    }

    fn parse(v: &serde_json::Value) -> Result<Operation, PayloadError> {
        parse_operation(v.to_string().as_bytes(), &PayloadLimits::default())
    }

    #[test]
    fn accepts_a_valid_operation_without_label() {
        let op = parse(&body(60)).expect("valid");
        assert_eq!(op.strokes.open.len(), 60);
        assert_eq!(op.label, None);
    }

    #[test]
    fn names_the_path_of_a_non_numeric_sample() {
        let mut v = body(60);
        v["strokes"]["open"]["current_a"][17] = "abc".into();
        let e = parse(&v).unwrap_err();
        assert_eq!(e.code(), "bad_json");
        let msg = e.to_string();
        assert!(msg.contains("strokes.open.current_a[17]"), "{msg}");
        assert!(msg.contains("at line 1, column"), "{msg}");
    }

    #[test]
    fn names_a_missing_stroke() {
        let mut v = body(60);
        v["strokes"].as_object_mut().unwrap().remove("close");
        let msg = parse(&v).unwrap_err().to_string();
        assert!(msg.contains("missing field `close`"), "{msg}");
        assert!(msg.contains("strokes"), "{msg}");
    }

    #[test]
    fn refuses_mismatched_lengths_and_short_strokes() {
        let mut v = body(60);
        v["strokes"]["close"]["angle_rad"]
            .as_array_mut()
            .unwrap()
            .pop();
        let msg = parse(&v).unwrap_err().to_string();
        assert!(
            msg.contains("close stroke") && msg.contains("`angle_rad` has 59"),
            "{msg}"
        );
        let msg = parse(&body(10)).unwrap_err().to_string();
        assert!(msg.contains("10 samples, at least 50"), "{msg}");
    }

    #[test]
    fn refuses_trailing_garbage_empty_and_oversize() {
        let mut text = body(60).to_string();
        text.push_str(" {}");
        assert_eq!(
            parse_operation(text.as_bytes(), &PayloadLimits::default())
                .unwrap_err()
                .code(),
            "bad_json"
        );
        assert_eq!(
            parse_operation(b"  \n", &small(100)).unwrap_err(),
            PayloadError::Empty
        );
        let e = parse_operation(text.as_bytes(), &small(100)).unwrap_err();
        assert!(matches!(e, PayloadError::TooLarge { limit: 100, .. }));
    }

    #[test]
    fn refuses_slashes_in_ids() {
        let mut v = body(60);
        v["door_id"] = "T01/D1".into();
        assert_eq!(parse(&v).unwrap_err().code(), "invalid");
    }

    #[test]
    fn ids_and_labels_take_the_safe_alphabet_only() {
        for good in ["T01-D1", "a.b:c_d", "x", &"a".repeat(64)] {
            assert!(check_id("door_id", good).is_ok(), "{good}");
        }
        for bad in [
            "",
            ".",
            "..",
            "T01\nD1",
            "T01 D1",
            "T01\u{2010}D1", // a Unicode hyphen that looks like `-`
            "\u{422}01-D1",  // a Cyrillic `Т`
            "a/b",
            &"a".repeat(65),
        ] {
            let e = check_id("door_id", bad).unwrap_err();
            assert!(!e.contains('\n'), "{e}");
            let mut v = body(60);
            v["door_id"] = bad.into();
            assert_eq!(parse(&v).unwrap_err().code(), "invalid", "{bad:?}");
        }
        let mut v = body(60);
        v["label"] = "x".repeat(65).into();
        let msg = parse(&v).unwrap_err().to_string();
        assert!(msg.contains("`label` has 65 bytes"), "{msg}");
    }

    #[test]
    fn the_sample_period_and_count_are_bounded() {
        // The crafted period that overflowed the estimator: 4,097 samples 2^-70 s apart.
        let ts = 5.421010862427521e-22;
        let t: Vec<f64> = (0..4097).map(|k| k as f64 * ts).collect();
        let stroke =
            serde_json::json!({"time_s": t, "current_a": t, "voltage_v": t, "angle_rad": t});
        let mut v = body(60);
        v["strokes"]["open"] = stroke;
        let msg = parse(&v).unwrap_err().to_string();
        assert!(
            msg.contains("period 5.421010862427521e-22 s is outside"),
            "{msg}"
        );
        let limits = PayloadLimits {
            max_samples: 59,
            ..PayloadLimits::default()
        };
        let msg = parse_operation(body(60).to_string().as_bytes(), &limits)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("60 samples, at most 59"), "{msg}");
    }
}
