//! CLI tests, one file per subcommand family (each file owned by the family's author).

mod dataset;
mod estimate;
mod features;
mod fleet;
mod generalise;
mod help;
mod pca;
mod pipeline;
mod roughset;
#[cfg(feature = "server")]
mod serve;
mod simulate;
mod timed;
#[cfg(feature = "server")]
mod tls;
