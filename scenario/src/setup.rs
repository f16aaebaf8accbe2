//! What a run records for its pictures beyond the trajectory: the [`RunSetup`] written
//! into `summary.json` as `setup`, so that `formation plot DIR` can redraw any run, a
//! user's formation included, without its scenario and without knowing the formation's
//! type. The desired positions φ₁⁻¹(z¹_d(t)) (28) are columns of `trajectory.csv`
//! (`x{i}_des, y{i}_des`, see [`crate::run::desired_header`]); the links come from
//! [`FormationMap::links`].

use crate::scenario::{FilterSource, FormationSource, RobotSource, Scenario};
use formation_core::{FormationMap, ParameterError};
use formations::FormationSpec;
use serde::{Deserialize, Deserializer, Serialize};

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
    /// The formation's description when it is a built-in one, else `None` (`null`).
    /// Informative only: the pictures draw the desired paths from the `x{i}_des,
    /// y{i}_des` columns of `trajectory.csv`, never by rebuilding the map. Read
    /// leniently: a description this version does not know (a user's formation, a newer
    /// variant) reads as `None` rather than failing the summary.
    #[serde(default, deserialize_with = "known_formation")]
    pub formation: Option<FormationSpec>,
    /// Per robot, in the formation's order.
    pub robots: Vec<RobotSetup>,
    /// Robot pairs (1-based) drawn as the formation's links: the map's
    /// [`FormationMap::links`].
    pub links: Vec<[usize; 2]>,
}

/// `setup.formation` as a [`FormationSpec`] if it is one, else `None`.
fn known_formation<'de, D: Deserializer<'de>>(d: D) -> Result<Option<FormationSpec>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Known {
        Spec(FormationSpec),
        Other(serde::de::IgnoredAny),
    }
    Ok(match Option::<Known>::deserialize(d)? {
        Some(Known::Spec(f)) => Some(f),
        Some(Known::Other(_)) | None => None,
    })
}

impl RunSetup {
    /// The setup of `scenario`, for any formation source (a user's own formation too).
    ///
    /// # Errors
    /// An invalid formation description or robot (as [`Scenario::robot`]).
    pub fn from_scenario<F: FormationSource, R: RobotSource, S: FilterSource>(
        scenario: &Scenario<F, R, S>,
    ) -> Result<Self, ParameterError> {
        scenario.formation.validate()?;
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
        Ok(Self {
            control_period: scenario.control_period,
            formation: scenario.formation.builtin(),
            links: scenario.formation_map().links(),
            robots,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Summaries of earlier versions (a built-in `formation`) read as before; an unknown
    /// description and a missing one read as `None`; the other fields are kept.
    #[test]
    fn setup_reads_any_formation_description() {
        let with = |formation: &str| {
            format!(
                r#"{{"control_period": 0.1, {formation} "robots": [], "links": [[1, 2], [2, 1]]}}"#
            )
        };
        let old: RunSetup =
            serde_json::from_str(&with(r#""formation": {"PaperPair": {"zeta": 0.0}},"#)).unwrap();
        assert_eq!(old.formation, Some(FormationSpec::PaperPair { zeta: 0.0 }));
        assert_eq!(old.links, vec![[1, 2], [2, 1]]);
        for other in [
            r#""formation": {"Diamond": {"side": 1.0}},"#,
            r#""formation": "Triangle","#,
            r#""formation": null,"#,
            "",
        ] {
            let s: RunSetup = serde_json::from_str(&with(other)).unwrap();
            assert_eq!(s.formation, None, "{other}");
            assert_eq!(s.control_period, 0.1);
            assert_eq!(s.links, vec![[1, 2], [2, 1]]);
        }
        // and a setup written now reads back whole
        let json = serde_json::to_string(&old).unwrap();
        assert_eq!(serde_json::from_str::<RunSetup>(&json).unwrap(), old);
    }

    /// A scenario put together in code with an invalid formation is an error naming the
    /// field, from the setup and from the builder of the controller, never a panic.
    #[test]
    fn an_invalid_formation_is_an_error() {
        let mut sc = Scenario::paper();
        sc.formation = FormationSpec::Chain {
            robots: 1,
            zeta: 0.0,
        };
        let e = RunSetup::from_scenario(&sc).unwrap_err();
        assert_eq!(e.field, "formation.robots");
        let e = sc.centralized_controller().err().unwrap();
        assert_eq!(e.field, "formation.robots");
        assert!(sc.build().is_err());
    }

    /// The setup of a built-in scenario keeps its description and takes the links from
    /// the map (the paper's pair: one link).
    #[test]
    fn setup_of_the_paper_scenario() {
        let s = RunSetup::from_scenario(&Scenario::paper()).unwrap();
        assert_eq!(s.formation, Some(FormationSpec::PaperPair { zeta: 0.0 }));
        assert_eq!(s.links, vec![[1, 2]]);
        assert_eq!(s.robots.len(), 2);
    }
}
