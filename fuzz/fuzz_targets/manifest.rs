//! The manifest parser on arbitrary bytes (also after a valid header), in both modes.
#![no_main]

use doorwatch::dataset::{MANIFEST_HEADER, ReadOptions, parse_manifest};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fn check(data: &[u8]) {
    for opts in [ReadOptions::default(), ReadOptions::skip()] {
        if let Ok(m) = parse_manifest(data, Path::new("manifest.csv"), Path::new("ds"), &opts) {
            for e in &m.entries {
                assert!(!e.operation_id.is_empty() && !e.door_id.is_empty());
                assert!(e.profile_s.is_finite() && e.profile_s > 0.0);
                assert!(e.open.starts_with("ds") && e.close.starts_with("ds"));
                assert_ne!(e.open, e.close);
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    check(data);
    let mut v = Vec::with_capacity(data.len() + 60);
    v.extend_from_slice(MANIFEST_HEADER.as_bytes());
    v.push(b'\n');
    v.extend_from_slice(data);
    check(&v);
});
