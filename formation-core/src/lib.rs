//! # formation-core
//!
//! Traits and engine for the inverse-dynamics centralized formation controller of
//! De La Cruz & Carelli, "Dynamic Modeling and Centralized Formation Control of Mobile
//! Robots" (IECON 2006). Equation numbers in the docs are the paper's.
//!
//! - [`RobotModel`]: a robot's dynamics, output point `h` and linearizing input (14);
//!   the umbrella of the capability traits [`StateSpace`], [`Dynamics`] (what the
//!   simulator needs), [`OutputLinearization`] (what the controller needs) and
//!   [`TelemetryMap`] (what the control loop and sensors need).
//! - [`FormationMap`]: φ₁ (27), φ₁⁻¹ (28) generic over [`Real`]; J̄ and J̄̇z² derived
//!   exactly by dual numbers, or hand-written.
//! - [`FormationController`] / [`CentralizedController`]: eq. (31) on the stacked
//!   system (26).
//! - [`Simulator`]: sampled-data loop with zero-order hold, RK4, saturation; plant
//!   mismatch, measurement noise and delay, disturbances ([`Disturbance`]; signals and
//!   noise in [`uncertainty`], the unicycle's δ of (7) in the `robots` crate).
//! - [`ControlLoop`]: the controller for real robots, one call per control period; the
//!   simulator's control stage is a `ControlLoop` too, fed the simulated measurements.
//! - [`Actuator`]: the command limits and rate limits both of them apply;
//!   [`integrate`]: the one RK4 step of the simulator, the conformance suite and the
//!   robot tools.
//! - [`analysis`]: A_z (34), Lyapunov P (36) and the ultimate bound (37).
//!
//! Units are SI: metres, seconds, radians.
#![warn(missing_docs)]

pub mod actuator;
pub mod analysis;
pub mod angle;
pub mod control_loop;
pub mod controller;
pub mod error;
pub mod fastmath;
pub mod formation_map;
pub mod integrate;
pub mod io;
pub mod robot_model;
pub mod safety;
pub mod scalar;
pub mod simd;
pub mod simulation;
#[cfg(feature = "testing")]
pub mod testing;
pub mod trajectory;
pub mod uncertainty;

pub use actuator::{Actuator, Elapsed, Proposal};
pub use angle::{
    LANE_ZETA_MAX, angle_on_branch, angle_on_branch_f64, angle_on_branch_lane, component_error,
    component_errors, needs_wrap, wrap_to_pi,
};
pub use control_loop::{ControlLoop, ControlLoopError, LoopConfig, SafetyStage};
pub use controller::{CentralizedController, Fleet, FormationController, Gains};
pub use error::{FormationError, LoadError, ObserverError, ParameterError, SimError, StepError};
pub use formation_map::{Component, ComponentKind, FormationMap, Workspace, derived};
pub use integrate::{RK4_SCRATCH, rk4_step, try_rk4_step};
pub use robot_model::{
    Command, CommandLimits, Dynamics, HELD_RK4_SCRATCH, Output, OutputLinearization, RobotModel,
    StateSpace, Telemetry, TelemetryMap, fleet_derivative_loop, fleet_linearizing_input_loop,
    fleet_outputs_loop, fleet_rk4_step_each, fleet_rk4_step_stacked,
    fleet_state_from_telemetry_loop, fleet_telemetry_loop, rk4_step_held_default,
};
pub use safety::{
    AffineCommandMap, Body, DeadlockConfig, GeometryError, Obstacle, SafetyError, SafetyFilter,
    SafetyInput, SafetyMonitor, SafetyReport, SafetyRobot,
};
pub use scalar::Real;
pub use simulation::{
    ControlMode, Disturbance, NoObserver, Observer, Outcome, SensorNoise, SimConfig, Simulator,
    Snapshot,
};
pub use trajectory::{DesiredTrajectory, Path, PathEval, PathTrajectory, PerComponent, Profile};
pub use uncertainty::{LastValue, NoiseSpec, Signal, UniformNoise};

pub use nalgebra;
pub use num_dual;
