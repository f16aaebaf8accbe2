//! Leader–distance–angle: robot 1's point absolute, every other robot by its distance
//! and bearing from robot 1 (a "star" of links around the leader).
//!
//! # Math
//! ```text
//! z¹ = φ₁(ξ) = [x1, y1, d1_2, θ1_2, d1_3, θ1_3, …, d1_n, θ1_n]
//! d1_j = |h¹ − h^j|,   θ1_j = f_ζ(x1 − x_j, y1 − y_j)                               (40)
//! φ₁⁻¹:  x_j = x1 − d1_j cos θ1_j,   y_j = y1 − d1_j sin θ1_j                       (39)
//! ```
//! For `n = 2` this is the paper's map (39)-(41) with the components in the order
//! `[x1, y1, d12, θc]`. Each follower depends only on the leader and its own link, so
//! `J̄ r` and `J̄̇(z)z²` are O(n) ([`LinkState::acceleration`](crate::LinkState::acceleration)
//! per link, added to the leader's).
//!
//! Units: positions and distances in m, bearings in rad on the branch `[ζ, ζ + 2π)`.
//!
//! # Domain and singular set
//! `det J̄ = ± Π_j d1_j`: singular where a follower's point coincides with the leader's.
//! `forward` rejects a distance below [`MIN_DISTANCE`](crate::MIN_DISTANCE)
//! ([`FormationError::Coincident`]) and non-finite input; `inverse` rejects a
//! non-positive or non-finite distance. Bearings jump by 2π across the direction ζ.
//! Two followers may coincide with each other (the map does not see it).

use crate::chain::link_formation;
use crate::links::{self, Topology};
use formation_core::{Component, FormationError, FormationMap, ParameterError, Real, Workspace};

/// The leader–distance–angle formation of `n` robots (module docs give the map).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderDistanceAngle {
    n: usize,
    zeta: f64,
}

impl LeaderDistanceAngle {
    /// A formation of `n ≥ 2` robots around robot 1 with bearing branch start ζ \[rad\].
    ///
    /// The one place the parameters are checked: every evaluation relies on `n ≥ 2`
    /// and does not check it again.
    ///
    /// # Errors
    /// `n < 2` or ζ not finite ([`ParameterError`] naming `formation.robots` or
    /// `formation.zeta`).
    pub fn new(n: usize, zeta: f64) -> Result<Self, ParameterError> {
        links::validate(n, zeta)?;
        Ok(Self { n, zeta })
    }
    /// ζ \[rad\].
    pub fn zeta(&self) -> f64 {
        self.zeta
    }
}

link_formation!(LeaderDistanceAngle, Topology::Star);
