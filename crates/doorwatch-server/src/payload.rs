//! The payload parser: one operation in the JSON form of the interchange format (the
//! body of `POST /api/v1/operations` and of an MQTT message), strictly checked.
//!
//! The single entry point, [`parse_operation`], never panics on any input: it either
//! returns an [`Operation`] that passed [`Operation::validate`] or a [`PayloadError`]
//! naming the problem — the JSON path of the offending value
//! (`strokes.open.current_a[17]`), the line and column, and what was expected.

use doorwatch::Operation;
use doorwatch::dataset::{DatasetError, parse_operation_json};

/// Why a payload was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PayloadError {
    /// The body is empty.
    #[error("the body is empty; expected one operation as a JSON object")]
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
    /// Well-formed JSON of the right shape that breaks a rule of the format (unequal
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
    /// A short machine-readable code: `empty`, `too_large`, `bad_json`, `invalid`.
    pub fn code(&self) -> &'static str {
        match self {
            PayloadError::Empty => "empty",
            PayloadError::TooLarge { .. } => "too_large",
            PayloadError::Json { .. } => "bad_json",
            PayloadError::Invalid { .. } => "invalid",
        }
    }
}

/// Parses and validates one operation. `limit` is the largest accepted body, bytes.
///
/// The document is read by [`doorwatch::dataset::parse_operation_json`], the same
/// strict reader as the JSON Lines datasets (unknown fields refused at every level,
/// numbers must be numbers, then [`Operation::validate`]: equal column lengths, at
/// least [`Operation::MIN_SAMPLES`] samples per stroke, finite values, strictly
/// increasing time, non-empty ids, positive `profile_s`). The service adds: a size
/// limit, and ids of at most 200 bytes without `/` or control characters (they appear
/// in URLs and MQTT topics).
pub fn parse_operation(bytes: &[u8], limit: usize) -> Result<Operation, PayloadError> {
    if bytes.len() > limit {
        return Err(PayloadError::TooLarge {
            size: bytes.len(),
            limit,
        });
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
    for (name, id) in [("door_id", &op.door_id), ("operation_id", &op.operation_id)] {
        if id.len() > 200 {
            return Err(PayloadError::Invalid {
                message: format!("`{name}` has {} bytes, at most 200 allowed", id.len()),
            });
        }
        if id.chars().any(|c| c.is_control() || c == '/') {
            return Err(PayloadError::Invalid {
                message: format!(
                    "`{name}` `{}` contains `/` or a control character (ids appear in URLs and MQTT topics)",
                    id.escape_debug()
                ),
            });
        }
    }
    Ok(op)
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

    fn parse(v: &serde_json::Value) -> Result<Operation, PayloadError> {
        parse_operation(v.to_string().as_bytes(), 1 << 24)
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
            parse_operation(text.as_bytes(), 1 << 24)
                .unwrap_err()
                .code(),
            "bad_json"
        );
        assert_eq!(
            parse_operation(b"  \n", 100).unwrap_err(),
            PayloadError::Empty
        );
        let e = parse_operation(text.as_bytes(), 100).unwrap_err();
        assert!(matches!(e, PayloadError::TooLarge { limit: 100, .. }));
    }

    #[test]
    fn refuses_slashes_in_ids() {
        let mut v = body(60);
        v["door_id"] = "T01/D1".into();
        assert_eq!(parse(&v).unwrap_err().code(), "invalid");
    }
}
