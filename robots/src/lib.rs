//! # robots
//!
//! Robot models implementing [`formation_core::RobotModel`]:
//! - [`Unicycle`]: the velocity-input dynamic model (7) of De La Cruz & Carelli, with
//!   parameters θ₁..θ₆ ([`Theta`]), from physics by (8)-(9) ([`PhysicalParameters`]),
//!   linearized by (14);
//! - [`presets`]: published parameter sets (the paper's Pioneer 3-DX and others).
#![warn(missing_docs)]

pub mod presets;
pub mod unicycle;

pub use presets::{Preset, preset, presets};
pub use unicycle::{PhysicalParameters, Theta, Unicycle, min_offset_for_turn_rate};
