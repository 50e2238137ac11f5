//! `doorwatch` — condition monitoring of metro passenger doors.
//!
//! A thin binary over the `doorwatch` library (methods) and `doorwatch-server`
//! (service). Each subcommand lives in its own module under `cmd/`.

mod cmd;
mod evaluation;
mod fleet;
mod report;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// doorwatch watches the electric passenger doors of metro trains and says, after every
/// opening and closing, whether a door is healthy and, if not, what is wrong with it.
///
/// The method is the paper's: estimate the door's inertia J, viscous friction α and
/// Coulomb friction β from each stroke's current and encoder angle (linear integral
/// filter + least squares), detect a fault by PCA on the six relative parameter offsets
/// (SPE, T²), and identify it with rough-set rules.
///
/// Start with `doorwatch demo`: it simulates the paper's experiment, trains, diagnoses
/// and prints the paper's Table 7 beside ours.
#[derive(Parser)]
#[command(name = "doorwatch", version, about, long_about, max_term_width = 100)]
struct Cli {
    /// Log verbosity (also settable with RUST_LOG, e.g. RUST_LOG=doorwatch=debug).
    #[arg(long, global = true, default_value = "warn")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the paper's experiment end to end on simulated rig data: simulate, train,
    /// diagnose, evaluate; print Table 7 beside the paper's.
    Demo(cmd::demo::Args),
    /// Simulate door operations on the test rig and write a dataset folder.
    Simulate(cmd::simulate::Args),
    /// Check a dataset folder or JSON Lines file and summarise it (operations, labels,
    /// settings, sample periods, problems).
    Inspect(cmd::inspect::Args),
    /// Convert a dataset between the folder form and the JSON Lines form.
    Convert(cmd::convert::Args),
    /// Estimate J, α, β for every stroke of a dataset (LIF + least squares).
    Estimate(cmd::estimate::Args),
    /// PCA monitoring for any numeric table: fit a model, score new rows.
    #[command(subcommand)]
    Pca(cmd::pca::Command),
    /// Power-change-rate angle features (rough-set condition attributes) per stroke.
    Features(cmd::features::Args),
    /// Rough-set analysis of a decision table: consistency, core, reducts, rules.
    Roughset(cmd::roughset::Args),
    /// Train a diagnosis model from a labelled dataset.
    Train(cmd::train::Args),
    /// Diagnose every operation of a dataset with a trained model.
    Diagnose(cmd::diagnose::Args),
    /// Evaluate a model on a dataset with known answers (the paper's Tables 4 and 7).
    Evaluate(cmd::evaluate::Args),
    /// Fit a model's fleet calibration (temperature, spread between and within doors) from a history.
    Calibrate(cmd::calibrate::Args),
    #[cfg(feature = "server")]
    /// Run the door-health service: HTTP API, dashboard, SQLite history, MQTT ingestion.
    Serve(Box<cmd::serve::Args>),
    #[cfg(feature = "server")]
    /// Send a dataset's operations to a running service (backfill, load generator).
    Replay(cmd::replay::Args),
    #[cfg(feature = "server")]
    /// Export the alarms maintainers closed (their findings) as a labelled training set.
    Export(cmd::export::Args),
    #[cfg(feature = "server")]
    /// Make, list and revoke the service's API tokens.
    #[command(subcommand)]
    Token(cmd::token::Command),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    cmd::common::init_logging(&cli.log);
    let result = match cli.command {
        Command::Demo(a) => cmd::demo::run(a),
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Inspect(a) => cmd::inspect::run(a),
        Command::Convert(a) => cmd::convert::run(a),
        Command::Estimate(a) => cmd::estimate::run(a),
        Command::Pca(c) => cmd::pca::run(c),
        Command::Features(a) => cmd::features::run(a),
        Command::Roughset(a) => cmd::roughset::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Diagnose(a) => cmd::diagnose::run(a),
        Command::Evaluate(a) => cmd::evaluate::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        #[cfg(feature = "server")]
        Command::Serve(a) => cmd::serve::run(*a),
        #[cfg(feature = "server")]
        Command::Replay(a) => cmd::replay::run(a),
        #[cfg(feature = "server")]
        Command::Export(a) => cmd::export::run(a),
        #[cfg(feature = "server")]
        Command::Token(c) => cmd::token::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
