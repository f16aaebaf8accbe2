//! # formation-scenario
//!
//! Everything the `formation` command does, as a library: scenario files and their
//! validation ([`scenario`]), open to a user's own formations and robot models
//! (`FormationSource`, `RobotSource`) beside the built-in ones ([`plugin`]), building the simulator and the control loop from a scenario
//! (one builder for both, [`Scenario::centralized_controller`]), runs with their records
//! and metrics ([`run`], [`setup`]), Monte Carlo studies ([`montecarlo`]), the scenario
//! analysis ([`analyze`]) and the JSON-lines control protocol for real robots
//! ([`control`]).
//!
//! It depends on the model crates (`formation-core`, `robots`, `formations`) and on serde,
//! ron, serde_json and rand: no plotting (`formation-plot` draws from the files written
//! here) and no command-line parsing (`formation-cli`).
//!
//! Every output file is written under a temporary name and renamed into place when
//! complete (`formation_core::io::AtomicFile`). A run or a study polls [`interrupt`] once
//! per control period, so an embedding program (the command line installs a signal
//! handler that calls [`interrupt::request`]) can stop it cleanly.
#![warn(missing_docs)]

pub mod analyze;
pub mod control;
pub mod montecarlo;
pub mod plugin;
pub mod run;
pub mod safety;
pub mod scenario;
pub mod setup;
pub mod shard;
pub mod sweep;

pub use run::{RunError, RunReport, Summary, run_scenario};
pub use scenario::{Scenario, ScenarioError};

pub mod interrupt {
    //! A process-wide request to stop runs and studies early, polled once per control
    //! period by the run's recorder and by every Monte Carlo worker.
    //!
    //! Nothing here installs a signal handler: the command line's `interrupt::install`
    //! does, and its handler calls [`request`]. A stopped run writes what it has (a
    //! consistent partial result marked `"completed": false`, error [`MESSAGE`]).
    use std::sync::atomic::{AtomicBool, Ordering};

    static REQUESTED: AtomicBool = AtomicBool::new(false);

    /// The message of a run stopped by a signal.
    pub const MESSAGE: &str = "interrupted by a signal (SIGINT or SIGTERM)";

    /// Whether a stop was requested.
    pub fn requested() -> bool {
        REQUESTED.load(Ordering::SeqCst)
    }

    /// Requests a stop, and says whether one had been requested already.
    pub fn request() -> bool {
        REQUESTED.swap(true, Ordering::SeqCst)
    }

    /// Clears a request.
    pub fn reset() {
        REQUESTED.store(false, Ordering::SeqCst);
    }
}
