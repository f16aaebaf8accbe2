//! Scenario files (RON): robots, formation, desired trajectory, gains, timing.
//!
//! See the README's "Scenario format" for every field with its unit and default.

use formation_core::{
    CentralizedController, CommandLimits, ControlMode, DesiredTrajectory, FormationMap, Gains,
    ParameterError, PathTrajectory, PerComponent, Profile, RobotModel, SimConfig, Simulator,
    Telemetry,
};
use formations::{AnyFormation, FormationSpec};
use robots::{
    KinematicUnicycle, Omnidirectional, RobotFile, Theta, TimeConstants, Unicycle, preset,
};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The scenario of the paper's Section V, embedded in the binary.
pub const PAPER_SCENARIO: &str = include_str!("../../scenarios/paper.ron");

/// A robot's initial state: output point `h = (x, y)` [m], heading ψ [rad], velocities.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    /// x of h [m].
    pub x: f64,
    /// y of h [m].
    pub y: f64,
    /// Heading ψ [rad]. Default 0.
    #[serde(default)]
    pub psi: f64,
    /// Forward velocity u [m/s]. Default 0 (at rest).
    #[serde(default)]
    pub u: f64,
    /// Angular velocity ω [rad/s]. Default 0.
    #[serde(default)]
    pub w: f64,
}

/// A robot model as written in a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ModelSpec {
    /// The dynamic unicycle (7): `preset` names a published θ (see `formation robots`),
    /// or `file` a robot preset file (RON, e.g. written by `formation identify --out`;
    /// a relative path is taken from the scenario file's folder), or `theta` gives
    /// θ₁..θ₆ directly; `a` [m] is the output point's offset (≠ 0).
    Unicycle {
        /// A preset name.
        #[serde(default)]
        preset: Option<String>,
        /// A robot preset file (RON, [`RobotFile`]); exclusive with `preset`.
        #[serde(default)]
        file: Option<String>,
        /// θ₁..θ₆ (overrides the preset's or the file's), six numbers.
        #[serde(default)]
        theta: Option<Vec<f64>>,
        /// Offset a [m] of the output point ahead of the axle.
        a: f64,
    },
    /// An omnidirectional robot whose velocity loop is a first-order lag
    /// ([`Omnidirectional`]): time constants `tau: (u: .., v: .., w: ..)` [s], output offset
    /// `a` [m] (default 0), heading set-point `heading` [rad] (default 0) held with gain
    /// `heading_gain` [1/s] (default 1).
    Omnidirectional {
        /// Time constants τ_u, τ_v, τ_ω [s].
        tau: TimeConstants,
        /// Offset a [m] of the output point ahead of the centre. Default 0.
        #[serde(default)]
        a: f64,
        /// Heading set-point ψ_d [rad]. Default 0.
        #[serde(default)]
        heading: f64,
        /// Heading gain k_ψ [1/s]. Default 1.
        #[serde(default = "one")]
        heading_gain: f64,
    },
    /// The kinematic unicycle ([`KinematicUnicycle`]): velocities follow commands
    /// instantly; `a` [m] is the output point's offset (≠ 0). Its limits keep their usual
    /// meaning (speeds `u_max`, `w_max`; accelerations `du_max`, `dw_max`); the speed
    /// bounds act inside the model and are dropped with `saturate: false`.
    KinematicUnicycle {
        /// Offset a [m] of the output point ahead of the axle.
        a: f64,
    },
}

fn one() -> f64 {
    1.0
}

/// One robot of the scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotEntry {
    /// The model.
    pub model: ModelSpec,
    /// Initial state.
    pub initial: Initial,
    /// Command limits for this robot (overrides the scenario's and the preset's).
    #[serde(default)]
    pub limits: Option<CommandLimits>,
}

/// A desired formation trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum DesiredSpec {
    /// One profile per component of z¹, in the formation's order.
    PerComponent(Vec<Profile>),
    /// The formation's reference point (components `reference`, `reference + 1`, e.g.
    /// `x1, y1` of a chain or `cx, cy` of centroid-and-spread) follows `path` (Line,
    /// Circle, Lemniscate, Waypoints); `shape` gives the other components in order.
    Path {
        /// The reference point's path.
        path: formation_core::Path,
        /// Index of the reference point's x component (0-based). Default 0.
        #[serde(default)]
        reference: usize,
        /// Profiles of the other components, in the formation's order.
        shape: Vec<Profile>,
    },
}

/// Bounds to judge the errors after the settle time against (the paper's claim).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Largest |error| of distance and position components [m].
    pub length: f64,
    /// Largest |error| of angle components [rad].
    pub angle: f64,
}

/// A complete scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name, used in messages.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The robots, in the formation's order.
    pub robots: Vec<RobotEntry>,
    /// The formation.
    pub formation: FormationSpec,
    /// The desired trajectory z¹_d(t).
    pub desired: DesiredSpec,
    /// K1 [1/s²].
    pub k1: Gains,
    /// K2 [1/s].
    pub k2: Gains,
    /// Control period T [s].
    pub control_period: f64,
    /// Integration step dt [s]; T must be a multiple of it.
    pub dt: f64,
    /// Simulated duration [s].
    pub duration: f64,
    /// Errors are judged after this time [s].
    pub settle_time: f64,
    /// Sampled (default) or Continuous control.
    #[serde(default)]
    pub control_mode: ControlMode,
    /// Apply command limits (default true).
    #[serde(default = "yes")]
    pub saturate: bool,
    /// Default command limits for every robot (a robot's own `limits` override these).
    #[serde(default)]
    pub limits: Option<CommandLimits>,
    /// Bounds to judge the post-settle errors against.
    #[serde(default)]
    pub bounds: Option<Bounds>,
    /// Folder that relative robot `file` paths are taken from (the scenario file's own
    /// folder when loaded by [`Scenario::load`]; the working directory otherwise).
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
}

fn yes() -> bool {
    true
}

/// Why a scenario could not be loaded.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Malformed RON.
    #[error("{file}:{line}:{col}: {message}")]
    Syntax {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        col: usize,
        /// What is wrong.
        message: String,
    },
    /// A well-formed file with a bad value.
    #[error("{file}: {source}")]
    Invalid {
        /// The file.
        file: String,
        /// The field, its value and the requirement.
        source: ParameterError,
    },
}

/// The built objects of a scenario, ready to simulate.
pub type BuiltSimulator = Simulator<Box<dyn RobotModel>, AnyFormation>;

impl Scenario {
    /// Parses RON text; `file` names the source in messages.
    ///
    /// # Errors
    /// Syntax errors with line:column, then any invalid value with its field.
    pub fn from_ron(text: &str, file: &str) -> Result<Self, ScenarioError> {
        Self::from_ron_in(text, file, None)
    }

    /// Parses RON text whose relative robot `file` paths are taken from `base_dir`.
    ///
    /// # Errors
    /// As [`from_ron`](Self::from_ron).
    pub fn from_ron_in(
        text: &str,
        file: &str,
        base_dir: Option<&Path>,
    ) -> Result<Self, ScenarioError> {
        let mut sc: Scenario = ron::from_str(text).map_err(|e| ScenarioError::Syntax {
            file: file.to_string(),
            line: e.span.start.line,
            col: e.span.start.col,
            message: e.code.to_string(),
        })?;
        sc.base_dir = base_dir.map(Path::to_path_buf);
        sc.validate().map_err(|source| ScenarioError::Invalid {
            file: file.to_string(),
            source,
        })?;
        Ok(sc)
    }

    /// Reads and parses a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_ron_in(&text, &file, path.parent())
    }

    /// The embedded paper scenario.
    pub fn paper() -> Self {
        Self::from_ron(PAPER_SCENARIO, "scenarios/paper.ron (embedded)")
            .expect("the embedded paper scenario is valid (checked by tests)")
    }

    /// The formation map.
    pub fn formation_map(&self) -> AnyFormation {
        self.formation.build()
    }

    /// The simulation timing.
    pub fn sim_config(&self) -> SimConfig {
        SimConfig {
            control_period: self.control_period,
            dt: self.dt,
            duration: self.duration,
            mode: self.control_mode,
            saturate: self.saturate,
        }
    }

    /// Checks every value (names the field and the value on failure).
    pub fn validate(&self) -> Result<(), ParameterError> {
        use formation_core::error::{require_finite, require_positive};
        self.formation.validate()?;
        let map = self.formation_map();
        if self.robots.len() != map.robot_count() {
            return Err(ParameterError::new(
                "robots",
                format!("{} robots", self.robots.len()),
                format!(
                    "the formation {:?} is for {} robots",
                    self.formation,
                    map.robot_count()
                ),
            ));
        }
        for (i, r) in self.robots.iter().enumerate() {
            let f = format!("robots[{i}]");
            for (name, v) in [
                ("x", r.initial.x),
                ("y", r.initial.y),
                ("psi", r.initial.psi),
                ("u", r.initial.u),
                ("w", r.initial.w),
            ] {
                require_finite(format!("{f}.initial.{name}"), v)?;
            }
            self.robot(i)?;
        }
        if let Some(l) = &self.limits {
            l.validate("limits.")?;
        }
        let m = map.dim();
        match &self.desired {
            DesiredSpec::PerComponent(p) => {
                if p.len() != m {
                    return Err(ParameterError::new(
                        "desired",
                        format!("{} components", p.len()),
                        format!(
                            "the formation has {m} components ({})",
                            component_names(&map)
                        ),
                    ));
                }
                for (k, prof) in p.iter().enumerate() {
                    prof.validate(&format!("desired[{k}]"))?;
                }
            }
            DesiredSpec::Path {
                path,
                reference,
                shape,
            } => {
                if shape.len() + 2 != m || *reference + 2 > m {
                    return Err(ParameterError::new(
                        "desired",
                        format!(
                            "a path at components {reference}, {} and {} shape profiles",
                            reference + 1,
                            shape.len()
                        ),
                        format!(
                            "the formation has {m} components ({}): the path takes 2, shape the other {}",
                            component_names(&map),
                            m.saturating_sub(2)
                        ),
                    ));
                }
                PathTrajectory::new(path.clone(), *reference, shape.clone())?;
            }
        }
        self.k1.validate("k1", m)?;
        self.k2.validate("k2", m)?;
        self.sim_config().substeps()?;
        require_finite("settle_time", self.settle_time)?;
        if self.settle_time < 0.0 || self.settle_time > self.duration {
            return Err(ParameterError::new(
                "settle_time",
                self.settle_time,
                format!("must lie in [0, duration = {}]", self.duration),
            ));
        }
        if let Some(b) = &self.bounds {
            require_positive("bounds.length", b.length)?;
            require_positive("bounds.angle", b.angle)?;
        }
        self.check_desired_in_domain(&map)
    }

    /// The desired formation must stay in the domain of φ₁⁻¹ (e.g. distances > 0): checked
    /// at every control period before the run (at most 100 000 instants), so a bad
    /// trajectory is a clear error.
    fn check_desired_in_domain(&self, map: &AnyFormation) -> Result<(), ParameterError> {
        let m = map.dim();
        let d = self.desired_trajectory();
        let (mut z1, mut z2, mut z3, mut xi) =
            (vec![0.0; m], vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        // at every control period, or at 100 000 evenly spaced times for very long runs
        let periods = self.sim_config().periods();
        let samples = periods.min(100_000);
        let step = periods as f64 * self.control_period / samples as f64;
        for p in 0..=samples {
            let t = p as f64 * step;
            d.sample(t, &mut z1, &mut z2, &mut z3);
            if let Err(e) = map.inverse(&z1, &mut xi) {
                return Err(ParameterError::new(
                    "desired",
                    format!("z1_d(t = {t:.3} s) = {z1:?}"),
                    format!("the desired formation leaves the formation's domain: {e}"),
                ));
            }
        }
        Ok(())
    }

    /// Builds robot `i` (0-based).
    pub fn robot(&self, i: usize) -> Result<Box<dyn RobotModel>, ParameterError> {
        let e = &self.robots[i];
        let f = format!("robots[{i}].model");
        match &e.model {
            ModelSpec::Unicycle {
                preset: Some(_),
                file: Some(_),
                ..
            } => Err(ParameterError::new(
                f.to_string(),
                "Unicycle with both preset and file",
                "give one of `preset: Some(\"...\")` or `file: Some(\"robot.ron\")`",
            )),
            ModelSpec::Unicycle {
                preset: None,
                file: Some(path),
                theta,
                a,
            } => {
                let full = match &self.base_dir {
                    Some(d) => d.join(path),
                    None => PathBuf::from(path),
                };
                let rf = RobotFile::load(&full).map_err(|err| {
                    ParameterError::new(format!("{f}.file"), format!("{path:?}"), err.to_string())
                })?;
                let th = match theta {
                    Some(t) => Theta(t.as_slice().try_into().map_err(|_| {
                        ParameterError::new(
                            format!("{f}.theta"),
                            format!("{} numbers", t.len()),
                            "θ has six entries θ1..θ6",
                        )
                    })?),
                    None => rf.theta(),
                };
                let limits = e.limits.or(self.limits).or(rf.limits).unwrap_or_default();
                let r = Unicycle::new(th, *a, limits)
                    .map_err(|err| self.prefix_error(i, err))?
                    .named(rf.name.clone());
                Ok(Box::new(r))
            }
            ModelSpec::Omnidirectional {
                tau,
                a,
                heading,
                heading_gain,
            } => {
                let limits = e.limits.or(self.limits).unwrap_or_default();
                let r = Omnidirectional::new(*tau, *a, *heading, *heading_gain, limits)
                    .map_err(|err| self.prefix_error(i, err))?;
                Ok(Box::new(r))
            }
            ModelSpec::KinematicUnicycle { a } => {
                // the speed bounds act inside the model (saturated integrator), so
                // `saturate: false` must remove them here
                let limits = if self.saturate {
                    e.limits.or(self.limits).unwrap_or_default()
                } else {
                    CommandLimits::unbounded()
                };
                let r =
                    KinematicUnicycle::new(*a, limits).map_err(|err| self.prefix_error(i, err))?;
                Ok(Box::new(r))
            }
            ModelSpec::Unicycle {
                preset: name,
                file: None,
                theta,
                a,
            } => {
                let p = match name {
                    Some(n) => Some(preset(n).ok_or_else(|| {
                        ParameterError::new(
                            format!("{f}.preset"),
                            format!("{n:?}"),
                            "unknown preset (`formation robots` lists them)",
                        )
                    })?),
                    None => None,
                };
                let th = match (theta, p) {
                    (Some(t), _) => Theta(t.as_slice().try_into().map_err(|_| {
                        ParameterError::new(
                            format!("{f}.theta"),
                            format!("{} numbers", t.len()),
                            "θ has six entries θ1..θ6",
                        )
                    })?),
                    (None, Some(p)) => p.theta,
                    (None, None) => {
                        return Err(ParameterError::new(
                            f.clone(),
                            "Unicycle without preset or theta",
                            "give `preset: \"...\"` or `theta: [θ1, ..., θ6]`",
                        ));
                    }
                };
                let limits = e
                    .limits
                    .or(self.limits)
                    .or(p.map(|p| p.limits))
                    .unwrap_or_default();
                let prefix = |err: ParameterError| ParameterError {
                    field: if err.field.starts_with("limits") {
                        format!("robots[{i}].{}", err.field)
                    } else {
                        format!("{f}.{}", err.field)
                    },
                    ..err
                };
                let r = Unicycle::new(th, *a, limits).map_err(prefix)?;
                let r = match name {
                    Some(n) => r.named(n.clone()),
                    None => r,
                };
                Ok(Box::new(r))
            }
        }
    }

    /// Prefixes a robot constructor's error field with `robots[i].` (limits) or
    /// `robots[i].model.` (model parameters).
    fn prefix_error(&self, i: usize, err: ParameterError) -> ParameterError {
        ParameterError {
            field: if err.field.starts_with("limits") {
                format!("robots[{i}].{}", err.field)
            } else {
                format!("robots[{i}].model.{}", err.field)
            },
            ..err
        }
    }

    /// The desired trajectory.
    pub fn desired_trajectory(&self) -> Box<dyn DesiredTrajectory> {
        match &self.desired {
            DesiredSpec::PerComponent(p) => Box::new(PerComponent(p.clone())),
            DesiredSpec::Path {
                path,
                reference,
                shape,
            } => Box::new(
                PathTrajectory::new(path.clone(), *reference, shape.clone())
                    .expect("validated by Scenario::validate"),
            ),
        }
    }

    /// The stacked initial state.
    pub fn initial_state(&self, robots: &[Box<dyn RobotModel>]) -> Vec<f64> {
        let mut out = Vec::new();
        for (r, e) in robots.iter().zip(&self.robots) {
            let start = out.len();
            out.resize(start + r.state_dim(), 0.0);
            let i = e.initial;
            let tel = Telemetry {
                x: i.x,
                y: i.y,
                psi: i.psi,
                u: i.u,
                w: i.w,
            };
            r.state_from_telemetry(&tel, &mut out[start..]);
        }
        out
    }

    /// Builds the simulator and the initial state.
    pub fn build(&self) -> Result<(BuiltSimulator, Vec<f64>), ParameterError> {
        let robots = (0..self.robots.len())
            .map(|i| self.robot(i))
            .collect::<Result<Vec<_>, _>>()?;
        let x0 = self.initial_state(&robots);
        let ctrl = CentralizedController::new(
            robots,
            self.formation_map(),
            self.k1.clone(),
            self.k2.clone(),
            self.desired_trajectory(),
        )?;
        Ok((Simulator::new(ctrl, self.sim_config())?, x0))
    }
}

/// "d12, x1, ..." for messages.
pub fn component_names(map: &impl FormationMap) -> String {
    map.components()
        .iter()
        .map(|c| c.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}
