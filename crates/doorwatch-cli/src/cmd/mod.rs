//! One module per subcommand.

pub mod common;
pub mod demo;
pub mod diagnose;
pub mod estimate;
pub mod evaluate;
pub mod features;
pub mod pca;
pub mod replay;
pub mod roughset;
pub mod serve;
pub mod simulate;
pub mod train;
