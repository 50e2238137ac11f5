//! Integration tests of the library, one module per family (each owned by its author).

mod dataset;
mod detect;
mod diagnose;
mod door;
mod estimate;
mod identify;
mod sim;
mod timed;
