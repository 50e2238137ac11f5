//! The service's CBOR payload reader (`POST /api/v1/operations` with `Content-Type:
//! application/cbor`, MQTT CBOR payloads) on arbitrary bytes: never a panic, and every
//! accepted operation, written again by `cbor::encode` (typed float64 arrays), reads
//! back to the same operation (bit for bit).
#![no_main]

use doorwatch_server::cbor::encode;
use doorwatch_server::payload::{Encoding, PayloadLimits, parse_operation_as};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let limits = PayloadLimits {
        max_body_bytes: 1 << 20,
        ..PayloadLimits::default()
    };
    let Ok(op) = parse_operation_as(data, Encoding::Cbor, &limits) else {
        return;
    };
    let again = encode::operation(&op);
    let back = parse_operation_as(&again, Encoding::Cbor, &limits).expect("re-encoded operation");
    assert_eq!(back, op);
});
