//! The JSON Lines reader on arbitrary bytes.
#![no_main]

use doorwatch::dataset::JsonlReader;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    for op in JsonlReader::new(data, None).flatten() {
        assert_eq!(op.validate(), Ok(()));
    }
});
