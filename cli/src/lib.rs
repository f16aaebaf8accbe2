//! # formation-cli
//!
//! The library behind the `formation` command: scenario files ([`scenario`]) and runs
//! with their outputs ([`run`]), identification from logs ([`identify`]).
#![warn(missing_docs)]

pub mod identify;
pub mod run;
pub mod scenario;

pub use run::{RunError, RunReport, Summary, run_scenario};
pub use scenario::{Scenario, ScenarioError};
