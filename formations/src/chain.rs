//! The n-robot chain: robot 1 absolute, robot `i+1` by its distance and bearing from
//! robot `i`. It generalizes the paper's pair (39)-(41) link by link.
//!
//! # Math
//! ```text
//! z¹ = φ₁(ξ) = [x1, y1, d1_2, θ1_2, d2_3, θ2_3, …, d(n−1)_n, θ(n−1)_n]
//! d_i_{i+1} = |h^i − h^{i+1}|,   θ_i_{i+1} = f_ζ(x_i − x_{i+1}, y_i − y_{i+1})        (40)
//! φ₁⁻¹:  x_{i+1} = x_i − d cos θ,   y_{i+1} = y_i − d sin θ                        (39)
//! ```
//! so `h^{i+1} = h¹ − Σ_{k≤i} d_k (cos θ_k, sin θ_k)`. `J̄` is block lower-triangular
//! (each robot depends on the links before it); `J̄ r` and `J̄̇(z)z²` are prefix sums of
//! per-link terms ([`LinkState::acceleration`]), so the controller step (31) is O(n)
//! with no matrix. For `n = 2` the map is the paper's (39)-(41) with the components in
//! the order `[x1, y1, d12, θc]`.
//!
//! Units: positions and distances in m, bearings in rad on the branch `[ζ, ζ + 2π)`.
//!
//! # Domain and singular set
//! `det J̄ = ± Π d_i_{i+1}`: the map is singular where two *consecutive* robots' points
//! coincide. `forward` rejects a link shorter than [`MIN_DISTANCE`](crate::MIN_DISTANCE)
//! ([`FormationError::Coincident`]) and non-finite input; `inverse` rejects a
//! non-positive or non-finite distance ([`FormationError::OutOfDomain`]). Bearings jump
//! by 2π where `h^i − h^{i+1}` crosses the direction ζ (the branch cut); the controller
//! wraps angle errors, so a chain may cross it. Non-consecutive robots may coincide
//! (the map does not see it), and collinear chains are regular points.

use crate::links::{self, Topology};
use formation_core::{Component, FormationError, FormationMap, ParameterError, Real, Workspace};

pub use crate::links::LinkState;

/// The n-robot chain formation (module docs give the map).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chain {
    n: usize,
    zeta: f64,
}

impl Chain {
    /// A chain of `n ≥ 2` robots with bearing branch start ζ \[rad\].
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

macro_rules! link_formation {
    ($ty:ty, $top:expr) => {
        impl FormationMap for $ty {
            fn robot_count(&self) -> usize {
                self.n
            }
            fn components(&self) -> Vec<Component> {
                links::components($top, self.n, self.zeta)
            }
            /// Each robot `j ≥ 2` with the robot its link hangs on: `[p(j), j]`.
            fn links(&self) -> Vec<[usize; 2]> {
                links::pairs($top, self.n)
            }
            fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
                links::forward($top, self.n, self.zeta, xi, z)
            }
            fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
                links::inverse($top, self.n, z, xi)
            }
            /// The domain of the inverse without evaluating it: `z` finite, every link
            /// distance > 0, `xi` of length `2n` (the checks of `inverse`, in its order).
            fn check_inverse(&self, z: &[f64], xi: &mut [f64]) -> Result<(), FormationError> {
                links::check_inverse(self.n, z, xi)
            }
            /// Hand-written, O(n): `ḋ = (Δx Δẋ + Δy Δẏ)/d`, `θ̇ = (Δx Δẏ − Δy Δẋ)/d²` per link.
            fn state(
                &self,
                xi: &[f64],
                xi_dot: &[f64],
                z1: &mut [f64],
                z2: &mut [f64],
                _ws: &mut Workspace,
            ) -> Result<(), FormationError> {
                links::state($top, self.n, self.zeta, xi, xi_dot, z1, z2)
            }
            /// Hand-written, O(n).
            fn jbar_mul(
                &self,
                z1: &[f64],
                r: &[f64],
                out: &mut [f64],
                _ws: &mut Workspace,
            ) -> Result<(), FormationError> {
                links::jbar_mul($top, self.n, z1, r, out)
            }
            /// Hand-written, O(n).
            fn jbar_dot_z2(
                &self,
                z1: &[f64],
                z2: &[f64],
                out: &mut [f64],
                _ws: &mut Workspace,
            ) -> Result<(), FormationError> {
                links::acceleration($top, self.n, z1, z2, None, out)
            }
            /// Hand-written and fused, O(n): one pass over the links.
            fn acceleration(
                &self,
                z1: &[f64],
                z2: &[f64],
                r: &[f64],
                mu: &mut [f64],
                _ws: &mut Workspace,
            ) -> Result<(), FormationError> {
                links::acceleration($top, self.n, z1, z2, Some(r), mu)
            }
        }
    };
}
pub(crate) use link_formation;

link_formation!(Chain, Topology::Chain);
