//! Run-time selection of a built-in formation (for scenario files).

use crate::{CentroidAndSpread, Chain, LeaderDistanceAngle, PaperPair};
use formation_core::{Component, FormationError, FormationMap, ParameterError, Real, Workspace};
use serde::{Deserialize, Serialize};

/// A formation as written in a scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum FormationSpec {
    /// The paper's two-robot map (39)-(41), `z¹ = [d12, x1, y1, θc]`.
    PaperPair {
        /// Branch start ζ \[rad\] of θc. Default 0 (the paper's).
        #[serde(default)]
        zeta: f64,
    },
    /// [`LeaderDistanceAngle`]: `z¹ = [x1, y1, d1_2, θ1_2, …, d1_n, θ1_n]`.
    LeaderDistanceAngle {
        /// Number of robots n ≥ 2.
        robots: usize,
        /// Branch start ζ \[rad\] of the bearings. Default 0.
        #[serde(default)]
        zeta: f64,
    },
    /// [`Chain`]: `z¹ = [x1, y1, d1_2, θ1_2, d2_3, θ2_3, …]`.
    Chain {
        /// Number of robots n ≥ 2.
        robots: usize,
        /// Branch start ζ \[rad\] of the bearings. Default 0.
        #[serde(default)]
        zeta: f64,
    },
    /// [`CentroidAndSpread`]: `z¹ = [cx, cy, heading, spread, q2x, q2y, …]`.
    CentroidAndSpread {
        /// Number of robots n ≥ 2.
        robots: usize,
        /// Branch start ζ \[rad\] of the heading. Default 0.
        #[serde(default)]
        zeta: f64,
    },
}

impl FormationSpec {
    /// Checks the robot count (≥ 2) and ζ (finite); names the field on failure.
    pub fn validate(&self) -> Result<(), ParameterError> {
        match *self {
            FormationSpec::PaperPair { zeta } => {
                formation_core::error::require_finite("formation.zeta", zeta)
            }
            FormationSpec::LeaderDistanceAngle { robots, zeta }
            | FormationSpec::Chain { robots, zeta }
            | FormationSpec::CentroidAndSpread { robots, zeta } => {
                if robots < 2 {
                    return Err(ParameterError::new(
                        "formation.robots",
                        robots,
                        "a formation needs at least 2 robots",
                    ));
                }
                formation_core::error::require_finite("formation.zeta", zeta)
            }
        }
    }

    /// Builds the formation. Call [`validate`](Self::validate) first: an unvalidated
    /// robot count below 2 builds a formation that `FormationController::new` rejects.
    pub fn build(&self) -> AnyFormation {
        match *self {
            FormationSpec::PaperPair { zeta } => AnyFormation::PaperPair(PaperPair { zeta }),
            FormationSpec::LeaderDistanceAngle { robots, zeta } => {
                AnyFormation::LeaderDistanceAngle(LeaderDistanceAngle::unchecked(robots, zeta))
            }
            FormationSpec::Chain { robots, zeta } => {
                AnyFormation::Chain(Chain::unchecked(robots, zeta))
            }
            FormationSpec::CentroidAndSpread { robots, zeta } => {
                AnyFormation::CentroidAndSpread(CentroidAndSpread::unchecked(robots, zeta))
            }
        }
    }
}

/// One of the built-in formations, dispatching statically per variant.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyFormation {
    /// See [`PaperPair`].
    PaperPair(PaperPair),
    /// See [`LeaderDistanceAngle`].
    LeaderDistanceAngle(LeaderDistanceAngle),
    /// See [`Chain`].
    Chain(Chain),
    /// See [`CentroidAndSpread`].
    CentroidAndSpread(CentroidAndSpread),
}

macro_rules! dispatch {
    ($self:ident, $f:ident => $e:expr) => {
        match $self {
            AnyFormation::PaperPair($f) => $e,
            AnyFormation::LeaderDistanceAngle($f) => $e,
            AnyFormation::Chain($f) => $e,
            AnyFormation::CentroidAndSpread($f) => $e,
        }
    };
}

impl FormationMap for AnyFormation {
    fn robot_count(&self) -> usize {
        dispatch!(self, f => f.robot_count())
    }
    fn components(&self) -> Vec<Component> {
        dispatch!(self, f => f.components())
    }
    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
        dispatch!(self, f => f.forward(xi, z))
    }
    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
        dispatch!(self, f => f.inverse(z, xi))
    }
    fn state(
        &self,
        xi: &[f64],
        xi_dot: &[f64],
        z1: &mut [f64],
        z2: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        dispatch!(self, f => f.state(xi, xi_dot, z1, z2, ws))
    }
    fn jbar_mul(
        &self,
        z1: &[f64],
        r: &[f64],
        out: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        dispatch!(self, f => f.jbar_mul(z1, r, out, ws))
    }
    fn jbar_dot_z2(
        &self,
        z1: &[f64],
        z2: &[f64],
        out: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        dispatch!(self, f => f.jbar_dot_z2(z1, z2, out, ws))
    }
    fn acceleration(
        &self,
        z1: &[f64],
        z2: &[f64],
        r: &[f64],
        mu: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        dispatch!(self, f => f.acceleration(z1, z2, r, mu, ws))
    }
}
