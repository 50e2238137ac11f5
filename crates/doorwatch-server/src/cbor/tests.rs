use super::encode::{float, head, null, text, typed_f64};
use super::*;

fn op(n: usize) -> Operation {
    let t: Vec<f64> = (0..n).map(|k| k as f64 * 2.56e-4).collect();
    let c: Vec<f64> = (0..n).map(|k| (k as f64 * 0.37).sin() * 1.7).collect();
    let st = Stroke {
        time_s: t.clone(),
        current_a: c.clone(),
        voltage_v: c.iter().map(|x| 24.0 - x).collect(),
        angle_rad: t.iter().map(|x| x * 3.1).collect(),
    };
    Operation {
        operation_id: "17".into(),
        door_id: "T01-D3".into(),
        profile_s: 3.0,
        label: Some("roller".into()),
        started_at: Some(jiff::Timestamp::from_second(1_767_225_600).expect("t")),
        ambient_c: Some(-4.5),
        strokes: Strokes {
            open: st.clone(),
            close: st,
        },
    }
}

/// A document whose columns are written by `col` (the header as `encode` writes it).
fn with_columns(o: &Operation, col: &dyn Fn(&mut Vec<u8>, &[f64])) -> Vec<u8> {
    let mut s = Vec::new();
    head(&mut s, 5, 2);
    for (name, st) in [("open", &o.strokes.open), ("close", &o.strokes.close)] {
        text(&mut s, name);
        head(&mut s, 5, 4);
        for (k, c) in [
            ("time_s", &st.time_s),
            ("current_a", &st.current_a),
            ("voltage_v", &st.voltage_v),
            ("angle_rad", &st.angle_rad),
        ] {
            text(&mut s, k);
            col(&mut s, c);
        }
    }
    let e = encode::Header {
        operation_id: &o.operation_id,
        door_id: &o.door_id,
        profile_s: o.profile_s,
        label: o.label.as_deref(),
        started_at: o.started_at,
        ambient_c: o.ambient_c,
    };
    encode::operation_with(&e, &s)
}

fn err(bytes: &[u8]) -> CborError {
    read_operation(bytes).expect_err("must be refused")
}

#[test]
fn typed_float64_round_trips_exactly() {
    let o = op(60);
    let b = encode::operation(&o);
    assert!(looks_like_cbor(&b));
    assert_eq!(read_operation(&b).expect("read"), o);
    let mut plain = o.clone();
    plain.label = None;
    plain.started_at = None;
    plain.ambient_c = None;
    assert_eq!(
        read_operation(&encode::operation(&plain)).expect("read"),
        plain
    );
}

#[test]
fn plain_arrays_of_doubles_halves_and_integers() {
    let o = op(60);
    let b = with_columns(&o, &|s, c| {
        head(s, 4, c.len() as u64);
        c.iter().for_each(|v| float(s, *v));
    });
    assert_eq!(read_operation(&b).expect("read"), o);
    // Indefinite-length arrays of small integers (0xf9: half floats; 0x20: −1).
    let mut ints = o.clone();
    for st in [&mut ints.strokes.open, &mut ints.strokes.close] {
        for col in [
            &mut st.time_s,
            &mut st.current_a,
            &mut st.voltage_v,
            &mut st.angle_rad,
        ] {
            *col = (0..60).map(|k| f64::from(k) - 1.0).collect();
        }
    }
    let b = with_columns(&ints, &|s, c| {
        s.push(0x9f);
        for v in c {
            if *v < 0.0 {
                s.push(0x20);
            } else if *v == 1.5 {
                s.extend_from_slice(&[0xf9, 0x3e, 0x00]);
            } else {
                head(s, 0, *v as u64);
            }
        }
        s.push(0xff);
    });
    assert_eq!(read_operation(&b).expect("read"), ints);
    assert_eq!(f16_to_f64(0x3e00), 1.5);
    assert_eq!(f16_to_f64(0xc000), -2.0);
    assert_eq!(f16_to_f64(0x0001), 2f64.powi(-24));
    assert!(f16_to_f64(0x7e00).is_nan());
}

#[test]
fn typed_float32_in_both_byte_orders_and_float64_big_endian() {
    let mut o = op(60);
    for st in [&mut o.strokes.open, &mut o.strokes.close] {
        for col in [
            &mut st.time_s,
            &mut st.current_a,
            &mut st.voltage_v,
            &mut st.angle_rad,
        ] {
            col.iter_mut().for_each(|v| *v = f64::from(*v as f32));
        }
    }
    for (tag, be) in [(TAG_F32_LE, false), (TAG_F32_BE, true)] {
        let b = with_columns(&o, &|s, c| {
            head(s, 6, tag);
            head(s, 2, 4 * c.len() as u64);
            for v in c {
                let x = *v as f32;
                s.extend_from_slice(&if be { x.to_be_bytes() } else { x.to_le_bytes() });
            }
        });
        assert_eq!(read_operation(&b).expect("read"), o, "tag {tag}");
    }
    let o = op(60);
    let b = with_columns(&o, &|s, c| {
        head(s, 6, TAG_F64_BE);
        head(s, 2, 8 * c.len() as u64);
        c.iter().for_each(|v| s.extend_from_slice(&v.to_be_bytes()));
    });
    assert_eq!(read_operation(&b).expect("read"), o);
}

#[test]
fn refuses_other_tags_and_ragged_typed_arrays() {
    let o = op(60);
    let b = with_columns(&o, &|s, c| {
        head(s, 6, 84); // uint64 LE typed array: not a float array
        head(s, 2, 8 * c.len() as u64);
        c.iter().for_each(|v| s.extend_from_slice(&v.to_le_bytes()));
    });
    let e = err(&b);
    assert!(
        e.message
            .starts_with("strokes.open.time_s: tag 84 is not accepted"),
        "{e:?}"
    );
    let b = with_columns(&o, &|s, c| {
        head(s, 6, TAG_F64_LE);
        head(s, 2, 8 * c.len() as u64 - 3);
        c.iter()
            .for_each(|v| s.extend_from_slice(&v.to_le_bytes()[..]));
    });
    let e = err(&b);
    assert!(e.message.contains("not a multiple of 8"), "{e:?}");
    let b = with_columns(&o, &|s, c| {
        head(s, 6, TAG_F64_LE);
        typed_f64(s, c); // a typed array inside a typed-array tag
    });
    assert!(err(&b).message.contains("must hold a byte string"));
}

#[test]
fn names_the_path_and_offset_of_a_bad_sample() {
    let mut s = Vec::new();
    head(&mut s, 5, 1);
    text(&mut s, "open");
    head(&mut s, 5, 1);
    text(&mut s, "current_a");
    head(&mut s, 4, 20);
    (0..17).for_each(|_| float(&mut s, 1.0));
    let at = s.len();
    text(&mut s, "abc");
    let doc = encode::operation_with(
        &encode::Header {
            operation_id: "1",
            door_id: "T01-D1",
            profile_s: 3.0,
            label: None,
            started_at: None,
            ambient_c: None,
        },
        &s,
    );
    let e = err(&doc);
    assert_eq!(
        e.message,
        "strokes.open.current_a[17]: invalid type: a text string, expected a number"
    );
    assert_eq!(e.offset, doc.len() - s.len() + at);
}

#[test]
fn refuses_unknown_duplicate_and_missing_fields_and_trailing_bytes() {
    let o = op(60);
    let good = encode::operation(&o);
    let mut doc = Vec::new();
    head(&mut doc, 5, 1);
    text(&mut doc, "lable");
    null(&mut doc);
    let e = err(&doc);
    assert!(e.message.starts_with("unknown field `lable`"), "{e:?}");
    let mut doc = good.clone();
    doc[0] += 1; // one more entry than written: the key is missing at the end
    assert!(err(&doc).message.contains("ends early"));
    doc.extend_from_slice(&good[1..]); // the same fields again
    assert!(err(&doc).message.contains("duplicate field `operation_id`"));
    let mut doc = Vec::new();
    head(&mut doc, 5, 1);
    text(&mut doc, "door_id");
    text(&mut doc, "T01-D1");
    assert!(err(&doc).message.contains("missing field `operation_id`"));
    let mut doc = good.clone();
    doc.push(0x00);
    let e = err(&doc);
    assert!(e.message.contains("1 trailing bytes"), "{e:?}");
    assert_eq!(e.offset, good.len());
    // Not a map at all; a JSON body.
    assert!(err(b"{\"a\":1}").message.contains("looks like JSON"));
    assert!(
        err(&[0x81, 0x01])
            .message
            .contains("an array, expected a map")
    );
}

#[test]
fn every_truncation_and_byte_flip_is_an_error_not_a_panic() {
    let good = encode::operation(&op(50));
    for n in 0..good.len() {
        assert!(read_operation(&good[..n]).is_err(), "prefix {n}");
    }
    // Deterministic flips across the header and the first columns.
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    for _ in 0..4000 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let mut d = good.clone();
        let i = (x % 700) as usize % d.len();
        d[i] = (x >> 32) as u8;
        let _ = read_operation(&d);
    }
}

#[test]
fn huge_declared_lengths_are_refused_before_allocating() {
    for doc in [
        // {"strokes": [2^63 elements]}
        &[
            0xa1, 0x67, b's', b't', b'r', b'o', b'k', b'e', b's', 0xbb, 0x7f, 0xff, 0xff, 0xff,
            0xff, 0xff, 0xff, 0xff,
        ][..],
        // {"operation_id": text of 2^32 bytes}
        &[
            0xa1, 0x6c, b'o', b'p', b'e', b'r', b'a', b't', b'i', b'o', b'n', b'_', b'i', b'd',
            0x7a, 0xff, 0xff, 0xff, 0xff,
        ][..],
    ] {
        assert!(read_operation(doc).is_err());
    }
    let mut s = Vec::new();
    head(&mut s, 5, 1);
    text(&mut s, "strokes");
    head(&mut s, 5, 1);
    text(&mut s, "open");
    head(&mut s, 5, 1);
    text(&mut s, "time_s");
    head(&mut s, 4, u64::MAX);
    let e = err(&s);
    assert!(e.message.contains("longer than the 0 bytes left"), "{e:?}");
}

#[test]
fn sniffs_cbor_map_heads_only() {
    for b in [&[0xa0][..], &[0xbb], &[0xbf], &[0xd9, 0xd9, 0xf7, 0xa1]] {
        assert!(looks_like_cbor(b), "{b:?}");
    }
    for b in [
        &b"{"[..],
        b" {",
        b"\xef\xbb\xbf{",
        &[0x9f],
        &[0xd9, 0x01],
        b"",
    ] {
        assert!(!looks_like_cbor(b), "{b:?}");
    }
}

/// The fixtures written by an independent encoder (Python's cbor2,
/// `tests/fixtures/cbor/make.py`) give exactly the JSON reader's operation.
#[test]
fn cbor2_fixtures_equal_the_json_reading() {
    use crate::payload::{Encoding, PayloadLimits, parse_operation, parse_operation_as};
    macro_rules! fixture {
        ($name:literal) => {
            include_bytes!(concat!("../../tests/fixtures/cbor/", $name)).as_slice()
        };
    }
    let limits = PayloadLimits::default();
    let json64 = parse_operation(fixture!("op.json"), &limits).expect("op.json");
    let json32 = parse_operation(fixture!("op32.json"), &limits).expect("op32.json");
    assert_eq!(json64.started_at.map(|t| t.subsec_millisecond()), Some(250));
    for (name, bytes, want) in [
        ("plain_f64", fixture!("plain_f64.cbor"), &json64),
        ("plain_canonical", fixture!("plain_canonical.cbor"), &json64),
        ("typed_f64_le", fixture!("typed_f64_le.cbor"), &json64),
        ("typed_f64_be", fixture!("typed_f64_be.cbor"), &json64),
        ("self_described", fixture!("self_described.cbor"), &json64),
        ("typed_f32_le", fixture!("typed_f32_le.cbor"), &json32),
        ("typed_f32_be", fixture!("typed_f32_be.cbor"), &json32),
    ] {
        let got = parse_operation_as(bytes, Encoding::Cbor, &limits)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(&got, want, "{name}");
        // Bit-exact, not merely equal (−0.0 == 0.0).
        let bits = |o: &Operation| -> Vec<u64> {
            [&o.strokes.open, &o.strokes.close]
                .iter()
                .flat_map(|s| [&s.time_s, &s.current_a, &s.voltage_v, &s.angle_rad])
                .flat_map(|c| c.iter().map(|v| v.to_bits()))
                .collect()
        };
        assert_eq!(bits(&got), bits(want), "{name}");
    }
    // Our own writer reads back the same.
    let ours = encode::operation(&json64);
    assert_eq!(read_operation(&ours).expect("ours"), json64);
    let e = parse_operation_as(fixture!("bad_tag.cbor"), Encoding::Cbor, &limits).unwrap_err();
    assert_eq!(e.code(), "bad_cbor");
    let msg = e.to_string();
    assert!(
        msg.contains("strokes.open.voltage_v: tag 84 is not accepted"),
        "{msg}"
    );
    let msg = parse_operation_as(fixture!("bad_length.cbor"), Encoding::Cbor, &limits)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("strokes.close.angle_rad: tag 86")
            && msg.contains("476 bytes, not a multiple of 8"),
        "{msg}"
    );
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 2000, ..Default::default() })]
    /// Arbitrary bytes, and arbitrary bytes after a valid operation's first 40: an error
    /// or an operation, never a panic.
    #[test]
    fn arbitrary_bytes_never_panic(tail in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..256)) {
        let _ = read_operation(&tail);
        let mut d = encode::operation(&op(50))[..40].to_vec();
        d.extend_from_slice(&tail);
        let _ = read_operation(&d);
    }
}
