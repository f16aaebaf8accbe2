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
pub use scenario::{Scenario, ScenarioError};
