//! One operation ready to send: the header fields kept, the strokes (most of the bytes)
//! serialised once, as JSON or as CBOR with typed float64 arrays (`replay --cbor`).

use super::ReplayError;
use crate::payload::Encoding;
use doorwatch::Operation;
use serde::Serialize;
use serde_json::value::RawValue;

/// One operation ready to send: the header fields and the strokes serialised once.
pub struct Prepared {
    pub(super) door_id: String,
    operation_id: String,
    profile_s: f64,
    label: Option<String>,
    started_at: Option<jiff::Timestamp>,
    ambient_c: Option<f64>,
    strokes: Strokes,
}

enum Strokes {
    Json(Box<RawValue>),
    Cbor(Vec<u8>),
}

#[derive(Serialize)]
struct Body<'a> {
    operation_id: &'a str,
    door_id: &'a str,
    profile_s: f64,
    label: &'a Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    started_at: Option<jiff::Timestamp>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ambient_c: Option<f64>,
    strokes: &'a RawValue,
}

impl Prepared {
    /// Serialises the strokes of `op` once, as JSON.
    pub fn new(op: &Operation) -> Result<Prepared, ReplayError> {
        Self::with_encoding(op, Encoding::Json)
    }

    /// Serialises the strokes of `op` once, as JSON or as CBOR (RFC 8746 typed arrays of
    /// float64, little-endian: tag 86).
    pub fn with_encoding(op: &Operation, encoding: Encoding) -> Result<Prepared, ReplayError> {
        let strokes = match encoding {
            Encoding::Json => Strokes::Json(
                serde_json::value::to_raw_value(&op.strokes)
                    .map_err(|e| ReplayError::Serialise(op.operation_id.clone(), e.to_string()))?,
            ),
            Encoding::Cbor => Strokes::Cbor(crate::cbor::encode::strokes(&op.strokes)),
        };
        Ok(Prepared {
            door_id: op.door_id.clone(),
            operation_id: op.operation_id.clone(),
            profile_s: op.profile_s,
            label: op.label.clone(),
            started_at: op.started_at,
            ambient_c: op.ambient_c.filter(|v| v.is_finite()),
            strokes,
        })
    }

    /// The encoding of [`Prepared::body`].
    pub fn encoding(&self) -> Encoding {
        match self.strokes {
            Strokes::Json(_) => Encoding::Json,
            Strokes::Cbor(_) => Encoding::Cbor,
        }
    }

    pub(super) fn id(&self, copy: usize) -> String {
        if copy == 0 {
            self.operation_id.clone()
        } else {
            format!("{}.r{copy}", self.operation_id)
        }
    }

    pub(super) fn body(&self, id: &str) -> Vec<u8> {
        match &self.strokes {
            Strokes::Json(strokes) => serde_json::to_vec(&Body {
                operation_id: id,
                door_id: &self.door_id,
                profile_s: self.profile_s,
                label: &self.label,
                started_at: self.started_at,
                ambient_c: self.ambient_c,
                strokes,
            })
            .unwrap_or_default(),
            Strokes::Cbor(strokes) => crate::cbor::encode::operation_with(
                &crate::cbor::encode::Header {
                    operation_id: id,
                    door_id: &self.door_id,
                    profile_s: self.profile_s,
                    label: self.label.as_deref(),
                    started_at: self.started_at,
                    ambient_c: self.ambient_c,
                },
                strokes,
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn copies_get_new_ids_and_the_same_strokes() {
        let op = Operation {
            operation_id: "5".into(),
            door_id: "T01-D1".into(),
            profile_s: 3.0,
            ..Operation::default()
        };
        let p = Prepared::new(&op).expect("prepare");
        let back: Operation = serde_json::from_slice(&p.body(&p.id(2))).expect("json");
        assert_eq!(back.operation_id, "5.r2");
        assert_eq!(back.strokes, op.strokes);
        assert_eq!(p.id(0), "5");
        assert_eq!((back.started_at, back.ambient_c), (None, None));
        let mut timed = op.clone();
        timed.started_at = Some(jiff::Timestamp::from_second(1_767_225_600).expect("t"));
        timed.ambient_c = Some(-3.5);
        let p = Prepared::new(&timed).expect("prepare");
        let back: Operation = serde_json::from_slice(&p.body(&p.id(0))).expect("json");
        assert_eq!(
            (back.started_at, back.ambient_c),
            (timed.started_at, timed.ambient_c),
            "the start time and the ambient temperature are sent"
        );
    }

    #[test]
    fn cbor_bodies_read_back_as_the_operation() {
        let t: Vec<f64> = (0..50).map(|k| f64::from(k) * 1e-3).collect();
        let st = doorwatch::Stroke {
            time_s: t.clone(),
            current_a: t.iter().map(|x| x.sin()).collect(),
            voltage_v: t.clone(),
            angle_rad: t,
        };
        let op = Operation {
            operation_id: "5".into(),
            door_id: "T01-D1".into(),
            profile_s: 3.0,
            label: Some("nut".into()),
            started_at: Some(jiff::Timestamp::from_second(1_767_225_600).expect("t")),
            ambient_c: Some(-3.5),
            strokes: doorwatch::Strokes {
                open: st.clone(),
                close: st,
            },
        };
        let p = Prepared::with_encoding(&op, Encoding::Cbor).expect("prepare");
        assert_eq!(p.encoding(), Encoding::Cbor);
        let body = p.body(&p.id(3));
        // Typed float64 arrays: tag 86 (0xd8 0x56) once per column.
        assert_eq!(body.windows(2).filter(|w| w == &[0xd8, 0x56]).count(), 8);
        let back = crate::cbor::read_operation(&body).expect("cbor");
        assert_eq!(back.operation_id, "5.r3");
        assert_eq!(
            Operation {
                operation_id: "5".into(),
                ..back
            },
            op
        );
    }
}
