//! The scenario's `safety` field: the safety filter between the formation law (31) and
//! the robots, the robots' bodies and the obstacles; its checks before a run and the
//! stage it puts into the simulator and the control loop.
//!
//! ```ron
//! safety: Some((
//!     filter: Cbf((accel_max: 1.0, hold_margin: true, right_hand_bias: 0.3)), // or Off
//!     obstacles: [
//!         Circle(center: (2.0, 0.0), radius: 0.3),
//!         Wall(start: (0.0, 1.5), end: (6.0, 1.5)),
//!         Polygon(points: [(3.0, -2.0), (4.0, -2.0), (4.0, -1.2)]),
//!     ],
//!     radius: Some(0.267),        // every robot's body radius [m] (else its preset's footprint)
//!     radii: None,                // or one radius per robot
//!     deadlock: (speed: 0.02, error: 0.1, time: 3.0),
//! )),
//! ```
//!
//! With `filter: Off` nothing changes in the commands (they are bit for bit those of a
//! scenario without `safety`), but the bodies and obstacles are checked before the run,
//! measured during it (`summary.json`'s `safety`) and drawn: the "filter off" half of a
//! comparison.
//!
//! # A user's own filter, named in the scenario file
//! What `filter:` holds is a [`FilterSource`]: the built-in [`FilterSpec`] by default. A
//! crate with its own [`SafetyFilter`] writes a spec enum for it, implements
//! [`FilterSource`] (check the values, naming `safety.filter.<field>`; build the boxed
//! filter) and reads files as `Scenario<F, R, Plugin<FilterSpec, ItsSpec>>` (see
//! [`crate::plugin`]): `filter: Cbf(..)`, `filter: Off` and `filter: ItsVariant(..)` are
//! then all read, checked, run, measured and drawn by the same code (`formation run`,
//! `montecarlo`, `control`, `analyze`; `formation_cli::main_with_filter` is that program).
//!
//! ```
//! use formation_scenario::plugin::Plugin;
//! use formation_scenario::safety::{FilterSource, FilterSpec};
//! use formation_scenario::scenario::{ModelSpec, Scenario};
//! use formation_core::{ParameterError, SafetyFilter};
//! use formations::FormationSpec;
//! # use serde::{Deserialize, Serialize};
//! #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
//! pub enum MyFilter {
//!     #[default]
//!     Nothing,
//! }
//! impl FilterSource for MyFilter {
//!     fn build(&self) -> Result<Option<Box<dyn SafetyFilter>>, ParameterError> {
//!         Ok(None) // a real one returns Some(Box::new(..))
//!     }
//! }
//! type MyScenario = Scenario<FormationSpec, ModelSpec, Plugin<FilterSpec, MyFilter>>;
//! let paper = MyScenario::parse(formation_scenario::scenario::PAPER_SCENARIO, "paper.ron", None);
//! assert!(paper.unwrap().safety.is_none());
//! ```
//!
//! A program may also pass its own boxed filter directly:
//! [`Scenario::build_with_filter`] and [`crate::control::control_loop_with_filter`] take
//! it in place of the one the scenario names.

use crate::scenario::{FormationSource, RobotSource, Scenario};
use formation_core::io::Num;
use formation_core::safety::{Body, DeadlockConfig, Obstacle, SafetyFilter};
use formation_core::{FormationMap, ParameterError, SafetyStage};
use formation_safety::{CbfConfig, CbfFilter};
use serde::{Deserialize, Serialize};

/// Which filter a scenario's `safety` uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum FilterSpec {
    /// The barrier-certificate QP ([`CbfFilter`]) with these settings (all optional).
    Cbf(CbfConfig),
    /// No filter: the commands are unchanged; bodies and obstacles are still checked,
    /// measured and drawn.
    Off,
}

impl Default for FilterSpec {
    fn default() -> Self {
        Self::Cbf(CbfConfig::default())
    }
}

/// What a scenario's `safety.filter` holds: a description that checks its values and
/// builds a [`SafetyFilter`] (or none). The built-in [`FilterSpec`] is the default; a
/// crate with its own filter implements this for its own spec enum and reads files as
/// `Scenario<F, R, ItsSpec>` or, beside the built-ins,
/// `Scenario<F, R, Plugin<FilterSpec, ItsSpec>>` (see the [module documentation](self)
/// and the separation filter in `examples/`).
///
/// # Requirements
/// - [`build`](Self::build) checks every value before using it and names a bad one by
///   its full path (`safety.filter.gain`); it never panics on bad values.
/// - [`Default`] is the filter of `safety: Some(())` (a `filter:` not written).
/// - The filter it builds follows [`SafetyFilter`]'s requirements.
pub trait FilterSource:
    std::fmt::Debug
    + Clone
    + PartialEq
    + Default
    + Serialize
    + serde::de::DeserializeOwned
    + Send
    + Sync
    + 'static
{
    /// Checks the description's values and builds the filter: `None` for no filter (the
    /// commands are then unchanged; bodies and obstacles are still checked and measured).
    ///
    /// # Errors
    /// An invalid value, naming its field (`safety.filter.<field>`).
    fn build(&self) -> Result<Option<Box<dyn SafetyFilter>>, ParameterError>;

    /// The description's name in messages: by default its variant name (the text of its
    /// `Debug` up to the first character that is not part of an identifier: `Cbf`).
    fn name(&self) -> String {
        let text = format!("{self:?}");
        let end = text
            .find(|c: char| !(c.is_alphanumeric() || c == '_'))
            .unwrap_or(text.len());
        text[..end].to_string()
    }
}

impl FilterSource for FilterSpec {
    fn build(&self) -> Result<Option<Box<dyn SafetyFilter>>, ParameterError> {
        match self {
            FilterSpec::Off => Ok(None),
            FilterSpec::Cbf(c) => CbfFilter::new(*c)
                .map(|f| Some(Box::new(f) as Box<dyn SafetyFilter>))
                .map_err(|e| config_error(e, "safety.filter")),
        }
    }
}

/// An obstacle as written in a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ObstacleSpec {
    /// A disc of `radius` \[m\] about `center` \[m\], moving at `velocity` [m/s] (default
    /// fixed).
    Circle {
        /// Centre \[m\].
        center: [f64; 2],
        /// Radius \[m\] ≥ 0.
        radius: f64,
        /// Constant velocity [m/s].
        #[serde(default)]
        velocity: [f64; 2],
    },
    /// A wall: the segment from `start` to `end` \[m\].
    Wall {
        /// One end \[m\].
        start: [f64; 2],
        /// The other end \[m\].
        end: [f64; 2],
    },
    /// A closed polygon given by its corners \[m\] (at least 3), kept out of as its edges.
    Polygon {
        /// The corners, in order.
        points: Vec<[f64; 2]>,
    },
}

/// The scenario's `safety` field (see the [module documentation](self)); `S` is what
/// its `filter:` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, bound = "S: FilterSource")]
pub struct SafetySpec<S = FilterSpec> {
    /// The filter (default `S::default()`: for [`FilterSpec`] `Cbf(())`, its default
    /// settings).
    #[serde(default)]
    pub filter: S,
    /// The obstacles (default none).
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// Every robot's body radius \[m\] (a disc about the axle centre); default: each
    /// robot's published footprint ([`robots::footprint()`]).
    #[serde(default)]
    pub radius: Option<f64>,
    /// One body radius \[m\] per robot (overrides `radius`).
    #[serde(default)]
    pub radii: Option<Vec<f64>>,
    /// When a stall is reported as a deadlock.
    #[serde(default)]
    pub deadlock: DeadlockConfig,
}

fn config_error(e: formation_core::SafetyError, prefix: &str) -> ParameterError {
    match e {
        formation_core::SafetyError::Config {
            field,
            value,
            reason,
        } => ParameterError::new(format!("{prefix}.{field}"), Num(value), reason),
        other => ParameterError::new(prefix.to_string(), "", other.to_string()),
    }
}

impl<S: FilterSource> SafetySpec<S> {
    /// The obstacles as the filter sees them (a polygon as its edges).
    pub fn obstacles(&self) -> Vec<Obstacle> {
        let mut out = Vec::new();
        for o in &self.obstacles {
            match o {
                ObstacleSpec::Circle {
                    center,
                    radius,
                    velocity,
                } => out.push(Obstacle::Circle {
                    center: *center,
                    radius: *radius,
                    velocity: *velocity,
                }),
                ObstacleSpec::Wall { start, end } => out.push(Obstacle::segment(*start, *end)),
                ObstacleSpec::Polygon { points } => {
                    for k in 0..points.len() {
                        out.push(Obstacle::segment(points[k], points[(k + 1) % points.len()]));
                    }
                }
            }
        }
        out
    }

    /// The filter the spec names (`None` for `Off`): [`FilterSource::build`].
    ///
    /// # Errors
    /// An invalid setting, named `safety.filter.<setting>`.
    pub fn filter(&self) -> Result<Option<Box<dyn SafetyFilter>>, ParameterError> {
        self.filter.build()
    }
}

impl<F: FormationSource, R: RobotSource, S: FilterSource> Scenario<F, R, S> {
    /// Robot `i`'s body: its radius (`safety.radii[i]`, `safety.radius`, or its model's
    /// published footprint) and the offset `a` of its output point.
    ///
    /// # Errors
    /// No radius known, a negative or non-finite one (naming the field and value), or an
    /// invalid robot.
    pub fn body(&self, i: usize) -> Result<Body, ParameterError> {
        let spec = self.safety.as_ref();
        let (field, radius) = match (
            spec.and_then(|s| s.radii.as_ref()),
            spec.and_then(|s| s.radius),
        ) {
            (Some(radii), _) => {
                let r = radii.get(i).copied().ok_or_else(|| {
                    ParameterError::new(
                        "safety.radii",
                        format!("{} radii", radii.len()),
                        format!(
                            "one per robot: the scenario has {} robots",
                            self.robots.len()
                        ),
                    )
                })?;
                (format!("safety.radii[{i}]"), r)
            }
            (None, Some(r)) => ("safety.radius".to_string(), r),
            (None, None) => {
                let r = self.robots[i].model.footprint().ok_or_else(|| {
                    ParameterError::new(
                        format!("robots[{i}].model"),
                        "no published footprint",
                        "give the body radius as `safety: Some((radius: Some(0.25)))` or `radii`",
                    )
                })?;
                (format!("robots[{i}].model (footprint)"), r)
            }
        };
        let offset = self.built_robot(i)?.offset().unwrap_or(0.0);
        Body::new(radius, offset).map_err(|e| {
            ParameterError::new(
                field,
                Num(radius),
                format!("{} (a body radius is finite and ≥ 0)", e),
            )
        })
    }

    /// Checks the `safety` field before a run: the filter's settings, every body, the
    /// obstacles, that no two robots (no robot and obstacle) overlap at t = 0 and that
    /// the desired formation's robots do not overlap at the settle time and at the end
    /// (distances between output points against `D_ij = r_i + r_j + |a_i| + |a_j|`).
    ///
    /// # Errors
    /// The first problem, naming the field or the robots and the values.
    pub fn validate_safety(&self, map: &F::Map) -> Result<(), ParameterError> {
        let Some(spec) = &self.safety else {
            return Ok(());
        };
        let filter = spec.filter()?;
        spec.deadlock
            .validate()
            .map_err(|e| config_error(e, "safety"))?;
        if self.control_mode == formation_core::ControlMode::Continuous && filter.is_some() {
            return Err(ParameterError::new(
                "safety.filter",
                spec.filter.name(),
                "the safety filter runs once per control period: it needs `control_mode: Sampled`",
            ));
        }
        for (k, o) in spec.obstacles.iter().enumerate() {
            if let ObstacleSpec::Polygon { points } = o
                && points.len() < 3
            {
                return Err(ParameterError::new(
                    format!("safety.obstacles[{k}]"),
                    format!("{} points", points.len()),
                    "a polygon has at least 3 corners",
                ));
            }
        }
        let obstacles = spec.obstacles();
        for (k, o) in obstacles.iter().enumerate() {
            o.validate(k + 1).map_err(|e| {
                ParameterError::new("safety.obstacles", format!("{o:?}"), e.to_string())
            })?;
        }
        let bodies = (0..self.robots.len())
            .map(|i| self.body(i))
            .collect::<Result<Vec<_>, _>>()?;
        // at t = 0: the initial output points
        let h: Vec<[f64; 2]> = self
            .robots
            .iter()
            .map(|r| [r.initial.x, r.initial.y])
            .collect();
        check_points(&h, &bodies, &obstacles, "at t = 0")
            .map_err(|m| ParameterError::new("robots[..].initial", "overlap", m))?;
        // the desired formation at rest
        let m = map.dim();
        let d = self.desired_trajectory();
        let (mut z1, mut z2, mut z3) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        let mut xi = vec![0.0; 2 * self.robots.len()];
        for t in [self.settle_time.min(self.duration), self.duration] {
            d.sample(t, &mut z1, &mut z2, &mut z3);
            if map.inverse(&z1, &mut xi).is_err() {
                continue; // the domain check reports it
            }
            let h: Vec<[f64; 2]> = xi.chunks(2).map(|c| [c[0], c[1]]).collect();
            check_points(
                &h,
                &bodies,
                &[],
                &format!("in the desired formation at t = {} s", Num(t)),
            )
            .map_err(|msg| ParameterError::new("desired", "overlap", msg))?;
        }
        Ok(())
    }

    /// The safety stage of the scenario's `safety` field with `filter`, or `None` without
    /// `safety` or with `filter: Off` (and no `filter` given).
    ///
    /// # Errors
    /// As [`validate_safety`](Self::validate_safety)'s bodies and filter settings.
    pub fn safety_stage(
        &self,
        filter: Option<Box<dyn SafetyFilter>>,
    ) -> Result<Option<SafetyStage>, ParameterError> {
        let Some(spec) = &self.safety else {
            return Ok(None);
        };
        let Some(filter) = (match filter {
            Some(f) => Some(f),
            None => spec.filter()?,
        }) else {
            return Ok(None);
        };
        let bodies = (0..self.robots.len())
            .map(|i| self.body(i))
            .collect::<Result<Vec<_>, _>>()?;
        SafetyStage::new(filter, bodies, spec.obstacles(), spec.deadlock)
            .map(Some)
            .map_err(|e| ParameterError::new("safety", "", e.to_string()))
    }

    /// As [`build`](Self::build) with `filter` in place of the filter the scenario's
    /// `safety` names (a program's own [`SafetyFilter`]; the scenario needs a `safety`
    /// field for the bodies and obstacles).
    ///
    /// # Errors
    /// As [`build`](Self::build); no `safety` field.
    pub fn build_with_filter(
        &self,
        filter: Box<dyn SafetyFilter>,
    ) -> Result<(crate::scenario::BuiltSimulator<F::Map>, Vec<f64>), ParameterError> {
        if self.safety.is_none() {
            return Err(ParameterError::new(
                "safety",
                "None",
                "a filter needs the scenario's `safety` field (bodies, obstacles)",
            ));
        }
        self.build_inner(Some(filter))
    }
}

/// Checks that no two of the output points `h` (and no point and obstacle) are closer
/// than the filter keeps them; the message names both, 1-based.
fn check_points(
    h: &[[f64; 2]],
    bodies: &[Body],
    obstacles: &[Obstacle],
    when: &str,
) -> Result<(), String> {
    use formation_core::nalgebra::Vector2;
    use formation_core::safety::pair_distance;
    for i in 0..h.len() {
        let hi = Vector2::from(h[i]);
        for j in i + 1..h.len() {
            let distance = (hi - Vector2::from(h[j])).norm();
            let required = pair_distance(&bodies[i], &bodies[j]);
            if distance < required {
                return Err(format!(
                    "robots {} and {} overlap {when}: their output points are {distance:.3} m apart, closer than the {required:.3} m (r_i + r_j + |a_i| + |a_j|) the safety filter keeps",
                    i + 1,
                    j + 1
                ));
            }
        }
        for (k, o) in obstacles.iter().enumerate() {
            let distance = o.nearest(hi).distance;
            let required = o.required_distance(&bodies[i]);
            if distance < required {
                return Err(format!(
                    "robot {} overlaps obstacle {} {when}: its output point is {distance:.3} m from it, closer than the {required:.3} m (R + r + |a|) the safety filter keeps",
                    i + 1,
                    k + 1
                ));
            }
        }
    }
    Ok(())
}
