//! # robots
//!
//! Robot models implementing [`formation_core::RobotModel`]:
//! - [`Unicycle`]: the velocity-input dynamic model (7) of De La Cruz & Carelli, with
//!   parameters θ₁..θ₆ ([`Theta`]), from physics by (8)-(9) ([`PhysicalParameters`]),
//!   linearized by (14);
//! - [`presets`](mod@presets): published parameter sets (the paper's Pioneer 3-DX and others), and
//!   robot preset files ([`RobotFile`], RON) such as those `formation identify` writes;
//! - [`identification`]: θ from a velocity log ([`log`]) by filtered least squares on (10);
//!   [`excitation`]: rich command profiles and simulated logs;
//! - [`Omnidirectional`]: a holonomic robot whose velocity loop is a first-order lag;
//! - [`KinematicUnicycle`]: the unicycle whose velocities follow commands instantly,
//!   with a dynamic extension so that it too is linearized to `ḧ = υ`;
//! - [`disturbance`]: the δ terms of (7) ([`DeltaSpec`], [`UnicycleDelta`]) and their η
//!   bound, for robots with the unicycle's state `[x, y, ψ, u, ω]`.
//!
//! The checks every robot model must pass (linearization exact, limits) are
//! `formation_core::testing::robot` (feature `testing` of `formation-core`).
#![warn(missing_docs)]

pub mod any;
pub mod disturbance;
pub mod excitation;
pub mod footprint;
pub mod identification;
pub mod kinematic;
pub mod log;
pub mod omnidirectional;
pub mod presets;
pub mod robot_file;
pub mod unicycle;

pub use any::AnyRobot;
pub use disturbance::{DeltaSpec, UnicycleDelta};
pub use excitation::{Excitation, simulate_log};
pub use footprint::{Footprint, footprint};
pub use identification::{Identification, IdentifyError, IdentifyOptions, identify};
pub use kinematic::KinematicUnicycle;
pub use log::{LogError, VelocityLog};
pub use omnidirectional::{Omnidirectional, TimeConstants};
pub use presets::{Preset, preset, presets};
pub use robot_file::{RobotFile, RobotFileError};
pub use unicycle::{AsUnicycle, PhysicalParameters, Theta, Unicycle, min_offset_for_turn_rate};
