//! The stroke CSV parser on arbitrary bytes, alone and after a valid header: an error or
//! a stroke that satisfies the format's rules, never a panic.
#![no_main]

use doorwatch::dataset::{Operation, STROKE_HEADER, Stroke, parse_stroke_csv};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let mut s = Stroke::default();
    if parse_stroke_csv(data, Path::new("f.csv"), &mut s).is_ok() {
        assert_eq!(s.validate(Operation::MIN_SAMPLES), Ok(()));
    }
    let mut v = Vec::with_capacity(data.len() + 40);
    v.extend_from_slice(STROKE_HEADER.as_bytes());
    v.push(b'\n');
    v.extend_from_slice(data);
    if parse_stroke_csv(&v, Path::new("f.csv"), &mut s).is_ok() {
        assert_eq!(s.validate(Operation::MIN_SAMPLES), Ok(()));
    }
});
