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
    /// Checks the robot count (≥ 2) and ζ (finite); names the field on failure. The
    /// same checks as [`build`](Self::build), which runs them.
    ///
    /// # Errors
    /// As [`build`](Self::build).
    pub fn validate(&self) -> Result<(), ParameterError> {
        self.build().map(drop)
    }

    /// Builds the formation through its validating constructor ([`PaperPair::new`],
    /// [`LeaderDistanceAngle::new`], [`Chain::new`], [`CentroidAndSpread::new`]): the
    /// one place its parameters are checked, so no evaluation checks them again.
    ///
    /// # Errors
    /// Fewer than 2 robots (`formation.robots`) or ζ not finite (`formation.zeta`).
    pub fn build(&self) -> Result<AnyFormation, ParameterError> {
        Ok(match *self {
            FormationSpec::PaperPair { zeta } => AnyFormation::PaperPair(PaperPair::new(zeta)?),
            FormationSpec::LeaderDistanceAngle { robots, zeta } => {
                AnyFormation::LeaderDistanceAngle(LeaderDistanceAngle::new(robots, zeta)?)
            }
            FormationSpec::Chain { robots, zeta } => AnyFormation::Chain(Chain::new(robots, zeta)?),
            FormationSpec::CentroidAndSpread { robots, zeta } => {
                AnyFormation::CentroidAndSpread(CentroidAndSpread::new(robots, zeta)?)
            }
        })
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
    fn links(&self) -> Vec<[usize; 2]> {
        dispatch!(self, f => f.links())
    }
    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
        dispatch!(self, f => f.forward(xi, z))
    }
    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
        dispatch!(self, f => f.inverse(z, xi))
    }
    fn check_inverse(&self, z: &[f64], xi: &mut [f64]) -> Result<(), FormationError> {
        dispatch!(self, f => f.check_inverse(z, xi))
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

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: &str, robots: usize) -> FormationSpec {
        match kind {
            "pair" => FormationSpec::PaperPair { zeta: 0.0 },
            "leader" => FormationSpec::LeaderDistanceAngle { robots, zeta: 0.0 },
            "chain" => FormationSpec::Chain { robots, zeta: 0.0 },
            _ => FormationSpec::CentroidAndSpread { robots, zeta: 0.0 },
        }
    }

    /// Every built-in formation's links are the pairs its map holds: the pair's one
    /// link, the chain's consecutive robots, the leader's star, the centroid-and-spread
    /// outline (closed from robot n back to 1).
    #[test]
    fn links_reflect_each_maps_structure() {
        let links = |kind, n| spec(kind, n).build().unwrap().links();
        assert_eq!(links("pair", 2), vec![[1, 2]]);
        assert_eq!(links("chain", 4), vec![[1, 2], [2, 3], [3, 4]]);
        assert_eq!(links("leader", 4), vec![[1, 2], [1, 3], [1, 4]]);
        assert_eq!(links("centroid", 4), vec![[1, 2], [2, 3], [3, 4], [4, 1]]);
        assert_eq!(links("centroid", 2), vec![[1, 2]]);
        // the link formations: one link per distance component d{p}_{j}
        for kind in ["chain", "leader"] {
            let map = spec(kind, 5).build().unwrap();
            let names: Vec<String> = map
                .links()
                .iter()
                .map(|[p, j]| format!("d{p}_{j}"))
                .collect();
            let distances: Vec<String> = map
                .components()
                .into_iter()
                .map(|c| c.name)
                .filter(|n| n.starts_with('d'))
                .collect();
            assert_eq!(names, distances, "{kind}");
        }
        // every pair is in range and joins two different robots
        for kind in ["pair", "chain", "leader", "centroid"] {
            for n in [2, 3, 7] {
                let map = spec(kind, n).build().unwrap();
                let m = map.robot_count();
                for [i, j] in map.links() {
                    assert!(i != j && (1..=m).contains(&i) && (1..=m).contains(&j));
                }
            }
        }
    }

    /// The constructors are the one check: `build` rejects what `validate` rejects,
    /// naming the field, and accepts the rest.
    #[test]
    fn build_validates_through_the_constructors() {
        for kind in ["leader", "chain", "centroid"] {
            for robots in [0, 1] {
                let e = spec(kind, robots).build().unwrap_err();
                assert_eq!(e.field, "formation.robots");
                assert_eq!(spec(kind, robots).validate().unwrap_err(), e);
            }
            assert_eq!(spec(kind, 2).build().unwrap().robot_count(), 2);
        }
        for zeta in [f64::NAN, f64::INFINITY] {
            for s in [
                FormationSpec::PaperPair { zeta },
                FormationSpec::Chain { robots: 3, zeta },
            ] {
                assert_eq!(s.build().unwrap_err().field, "formation.zeta");
            }
        }
    }

    /// Slices of the wrong length are errors, not panics, for every built-in map
    /// (the robot count itself is not re-checked: the constructor guaranteed it).
    #[test]
    fn wrong_lengths_are_errors() {
        let mut ws = Workspace::new(4);
        for kind in ["pair", "chain", "leader", "centroid"] {
            let map = spec(kind, 2).build().unwrap();
            let ok = [0.3, 0.2, 1.5, -0.4];
            let short = [0.3, 0.2, 1.5];
            let mut out4 = [0.0; 4];
            let mut out3 = [0.0; 3];
            assert!(map.forward(&short, &mut out4).is_err(), "{kind}");
            assert!(map.forward(&ok, &mut out3).is_err(), "{kind}");
            let mut z = [0.0; 4];
            map.forward(&ok, &mut z).unwrap();
            assert!(map.inverse(&short, &mut out4).is_err(), "{kind}");
            assert!(map.inverse(&z, &mut out3).is_err(), "{kind}");
            assert!(
                map.jbar_mul(&z, &short, &mut out4, &mut ws).is_err(),
                "{kind}"
            );
            assert!(
                map.jbar_dot_z2(&z, &short, &mut out4, &mut ws).is_err(),
                "{kind}"
            );
            let (mut z1, mut z2) = ([0.0; 4], [0.0; 4]);
            assert!(
                map.state(&ok, &short, &mut z1, &mut z2, &mut ws).is_err(),
                "{kind}"
            );
        }
    }
}
