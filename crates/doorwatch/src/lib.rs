//! # doorwatch
//!
//! Condition monitoring of the electric passenger doors of metro trains, after
//! *Research on Urban Rail Train Passenger Door System Fault Diagnosis Using PCA and
//! Rough Set* (the "paper"; see `shared/paper/` and its `NOTES.md` for the corrections
//! this crate implements).
//!
//! After every opening and closing of a door, doorwatch says whether the door is healthy
//! and, if not, what is wrong with it. The pipeline has the paper's three stages:
//!
//! 1. [`estimate`] — from each stroke's motor current `i` and encoder angle `θ`, estimate
//!    the door's inertia `J`, viscous friction `α` and Coulomb friction `β` of the model
//!    `J θ'' = Kt i − α θ' − β d` (paper eqs. 4–7) with a linear integral filter (LIF)
//!    and least squares.
//! 2. [`detect`] — PCA monitoring of the six relative parameter offsets (Table 2):
//!    SPE, Hotelling's T² and the combined index φ against their statistical limits
//!    (eqs. 8–17, corrected), with reconstruction-based contributions.
//! 3. [`identify`] — rough-set identification of the fault class from power-change-rate
//!    angle features (eq. 18), discretized by dynamic hierarchical clustering.
//!
//! [`diagnose`] joins the stages into one trained model; [`sim`] is the test rig (a
//! physical door simulator); [`dataset`] reads and writes the interchange format; and
//! [`signal`] holds the shared numerical kernels (LIF, splines). [`batch`] runs a
//! per-operation job over a source on all cores with bounded memory and hands the
//! results to a sequential sink in input order (the fleet runs of the CLI).
//!
//! Every method follows one vocabulary: a *config* struct (serde, documented defaults,
//! validated once by `check()`) that `fit`s into a serialisable *model* which `score`s or
//! `predict`s. Each module has one error enum.

pub mod batch;
pub mod dataset;
pub mod detect;
pub mod diagnose;
pub mod door;
pub mod estimate;
pub mod identify;
pub mod signal;
pub mod sim;

pub use dataset::{Direction, Operation, Stroke, Strokes};
