//! What a run records for its pictures beyond the trajectory: the [`RunSetup`] written
//! into `summary.json` as `setup`, so that `formation plot DIR` can redraw a run without
//! its scenario.

use crate::scenario::{FormationSource, RobotSource, Scenario};
use formation_core::{FormationMap, ParameterError};
use formations::FormationSpec;
use serde::{Deserialize, Serialize};

/// One robot's limits as plotted. `None` where a limit is absent (infinite).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotSetup {
    /// The robot's model name (e.g. a preset name).
    pub name: String,
    /// Largest |u_ref| [m/s], if limited.
    pub u_max: Option<f64>,
    /// Largest |ω_ref| [rad/s], if limited.
    pub w_max: Option<f64>,
}

/// What a run was, beyond its trajectory: written into `summary.json` as `setup` so that
/// `formation plot DIR` can redraw without the scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSetup {
    /// Control period T \[s\].
    pub control_period: f64,
    /// The formation (to map z¹_d back to each robot's desired point by φ₁⁻¹, eq. 28).
    pub formation: FormationSpec,
    /// Per robot, in the formation's order.
    pub robots: Vec<RobotSetup>,
    /// Robot pairs (1-based) drawn as the formation's links: every distance component
    /// named `d{i}{j}` or `d{i}_{j}`, else a chain 1-2-…-n.
    pub links: Vec<[usize; 2]>,
}

impl RunSetup {
    /// The setup of `scenario`.
    ///
    /// # Errors
    /// An invalid robot (as [`Scenario::robot`]), or a formation that is not built in
    /// (the pictures rebuild the map from its description).
    pub fn from_scenario<F: FormationSource, R: RobotSource>(
        scenario: &Scenario<F, R>,
    ) -> Result<Self, ParameterError> {
        let formation = scenario.formation.builtin().ok_or_else(|| {
            ParameterError::new(
                "formation",
                format!("{:?}", scenario.formation),
                "pictures are drawn for built-in formations only",
            )
        })?;
        let finite = |v: f64| v.is_finite().then_some(v);
        let robots = (0..scenario.robots.len())
            .map(|i| {
                scenario.robot(i).map(|r| RobotSetup {
                    name: r.name().to_string(),
                    u_max: finite(r.limits().u_max).filter(|_| scenario.saturate),
                    w_max: finite(r.limits().w_max).filter(|_| scenario.saturate),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let map = scenario.formation_map();
        let names: Vec<String> = map.components().into_iter().map(|c| c.name).collect();
        Ok(Self {
            control_period: scenario.control_period,
            formation,
            links: links_from_names(&names, map.robot_count()),
            robots,
        })
    }
}

/// Links from component names `d{i}{j}` / `d{i}_{j}` (1-based robots), else a chain.
pub fn links_from_names(names: &[String], robots: usize) -> Vec<[usize; 2]> {
    let mut links = Vec::new();
    for name in names {
        let Some(rest) = name.strip_prefix('d') else {
            continue;
        };
        let pair = if let Some((a, b)) = rest.split_once('_') {
            a.parse().ok().zip(b.parse().ok())
        } else if rest.len() == 2 && rest.chars().all(|c| c.is_ascii_digit()) {
            rest[..1].parse().ok().zip(rest[1..].parse().ok())
        } else {
            None
        };
        if let Some((i, j)) = pair
            && (1..=robots).contains(&i)
            && (1..=robots).contains(&j)
            && i != j
        {
            links.push([i, j]);
        }
    }
    if links.is_empty() {
        links = (1..robots).map(|i| [i, i + 1]).collect();
    }
    links
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_come_from_distance_names_or_a_chain() {
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            links_from_names(&names(&["d12", "x1", "y1", "theta_c"]), 2),
            vec![[1, 2]]
        );
        assert_eq!(
            links_from_names(&names(&["d1_2", "d2_3", "d13", "x1"]), 3),
            vec![[1, 2], [2, 3], [1, 3]]
        );
        // out of range or malformed names do not make links; then a chain
        assert_eq!(
            links_from_names(&names(&["d19", "dx", "d1_1", "x1"]), 3),
            vec![[1, 2], [2, 3]]
        );
    }
}
