//! The JSON operation parser (the HTTP body) on arbitrary bytes.
#![no_main]

use doorwatch::dataset::parse_operation_json;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(op) = parse_operation_json(data) {
        assert_eq!(op.validate(), Ok(()));
    }
});
