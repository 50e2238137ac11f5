//! The package's exception and the conversion of library errors into it.

use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

create_exception!(
    _doorwatch,
    DoorwatchError,
    PyValueError,
    "An error of the doorwatch library (bad data, a bad model file, a bad setting); \
     the message is the library's."
);

/// A library error's full message: the error and its `source()` chain, joined with
/// `: ` (a cause already in the message is not repeated).
pub fn message(e: &dyn std::error::Error) -> String {
    let mut msg = e.to_string();
    let mut src = e.source();
    while let Some(s) = src {
        let t = s.to_string();
        if !msg.contains(&t) {
            msg.push_str(": ");
            msg.push_str(&t);
        }
        src = s.source();
    }
    msg
}

/// Any library error as a `DoorwatchError` with its full message.
pub fn lib_err(e: impl std::error::Error) -> PyErr {
    DoorwatchError::new_err(message(&e))
}
