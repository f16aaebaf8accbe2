//! # formations
//!
//! Built-in formation maps implementing [`formation_core::FormationMap`]:
//! - [`PaperPair`]: the two-robot map (39)-(41) of De La Cruz & Carelli,
//!   `z¹ = [d12, x1, y1, θc]`.
//!
//! [`AnyFormation`] selects one at run time (scenario files).
#![warn(missing_docs)]

pub mod any;
pub mod paper_pair;

pub use any::{AnyFormation, FormationSpec};
pub use paper_pair::PaperPair;

/// The smallest distance between two robots' points that the built-in maps accept [m].
/// Below it bearings are numerically meaningless and `det J̄` (∝ distance) vanishes.
pub const MIN_DISTANCE: f64 = 1e-6;
