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

/// Any displayable library error as a `DoorwatchError` with its full message (the
/// error's `source()` chain is joined with `: `).
pub fn lib_err(e: impl std::error::Error) -> PyErr {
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
    DoorwatchError::new_err(msg)
}
