//! # formation-cli
//!
//! The library behind the `formation` command: scenario files ([`scenario`]) and runs
//! with their outputs ([`run`]).
#![warn(missing_docs)]

pub mod analyze;
pub mod montecarlo;
pub mod run;
pub mod scenario;

pub use run::{RunError, RunReport, Summary, run_scenario};
pub use scenario::{Scenario, ScenarioError};
