//! # formation-cli
//!
//! The library behind the `formation` command: scenario files ([`scenario`]) and runs
//! with their outputs ([`run`]), their pictures ([`plot`]), the control loop for
//! real robots over JSON lines ([`control`]), and identification from logs ([`identify`]).
#![warn(missing_docs)]

pub mod analyze;
pub mod bench;
pub mod control;
pub mod identify;
pub mod montecarlo;
pub mod plot;
pub mod run;
pub mod scenario;

pub use run::{RunError, RunReport, Summary, run_scenario};

/// Bad input (a scenario, log or argument that cannot be used): prints `error: {msg}`
/// on stderr and returns exit status 2, the status every command gives for it.
pub fn bad_input(msg: impl std::fmt::Display) -> std::process::ExitCode {
    eprintln!("error: {msg}");
    std::process::ExitCode::from(2)
}
pub use scenario::{Scenario, ScenarioError};
