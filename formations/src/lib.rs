//! # formations
//!
//! Built-in formation maps implementing [`formation_core::FormationMap`], each for any
//! number of robots `n ≥ 2` except the paper's pair:
//! - [`PaperPair`]: the two-robot map (39)-(41) of De La Cruz & Carelli,
//!   `z¹ = [d12, x1, y1, θc]`.
//! - [`LeaderDistanceAngle`]: robot 1 absolute, every other robot by distance and
//!   bearing from robot 1.
//! - [`Chain`]: robot 1 absolute, robot `i+1` by distance and bearing from robot `i`.
//! - [`CentroidAndSpread`]: centroid, heading, spread and shape coordinates.
//!
//! Each module documents its map, inverse, domain and singular set. Chain and
//! leader–distance–angle override the derived Jacobians with hand-written O(n) ones
//! (the derived ones stay callable as [`formation_core::derived`]); centroid-and-spread
//! uses the exact dual-number defaults, which are O(n) because the map is.
//!
//! [`AnyFormation`] selects one at run time (scenario files).
#![warn(missing_docs)]
// Domain checks are written `!(d >= MIN)` on purpose: they reject NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod any;
pub mod centroid_and_spread;
pub mod chain;
pub mod leader_distance_angle;
mod links;
pub mod paper_pair;

pub use any::{AnyFormation, FormationSpec};
pub use centroid_and_spread::CentroidAndSpread;
pub use chain::{Chain, LinkState};
pub use leader_distance_angle::LeaderDistanceAngle;
pub use paper_pair::PaperPair;

/// The smallest distance between two robots' points that the built-in maps accept \[m\].
/// Below it bearings are numerically meaningless and `det J̄` (∝ distance) vanishes.
pub const MIN_DISTANCE: f64 = 1e-6;
