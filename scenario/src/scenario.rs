//! Scenario files (RON): robots, formation, desired trajectory, gains, timing.
//!
//! See the README's "Scenario format" for every field with its unit and default.

use formation_core::error::Seconds;
use formation_core::io::Num;
use formation_core::simulation::MAX_DELAY_PERIODS;
use formation_core::{
    CentralizedController, CommandLimits, ControlMode, DesiredTrajectory, FormationMap, Gains,
    NoiseSpec, OutputLinearization, ParameterError, PathTrajectory, PerComponent, Profile,
    RobotModel, SimConfig, Simulator, StateSpace, Telemetry, UniformNoise,
};
use formations::{AnyFormation, FormationSpec};
use robots::{
    AnyRobot, DeltaSpec, KinematicUnicycle, Omnidirectional, RobotFile, Theta, TimeConstants,
    Unicycle, UnicycleDelta, preset,
};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

pub use crate::safety::FilterSource;

/// How far a scenario file is trusted while it is loaded.
///
/// A scenario names other files: robot files (`Unicycle(file: Some("robot.ron"), ..)`).
/// By default (`LoadOptions::default()`) such a path must resolve inside the scenario's
/// own folder: absolute paths, `..` that climbs out of it and symbolic links that point
/// out of it are errors, so a scenario received from elsewhere cannot make the program
/// read (and quote in its messages) any other file the user can read. With
/// `allow_outside_files` any path is followed, and a syntax error in a file outside the
/// folder gives only its line and column, never its text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoadOptions {
    /// Follow robot `file:` paths outside the scenario's folder. Default false.
    pub allow_outside_files: bool,
}

static ALLOW_OUTSIDE_FILES: AtomicBool = AtomicBool::new(false);

impl LoadOptions {
    /// The options [`Scenario::load`], [`Scenario::read`], [`Scenario::parse`] and
    /// [`Scenario::from_ron`] use: [`LoadOptions::default`] unless the program set others
    /// with [`set_process_default`](Self::set_process_default) (the CLI's
    /// `--allow-outside-files`).
    pub fn process_default() -> Self {
        Self {
            allow_outside_files: ALLOW_OUTSIDE_FILES.load(Ordering::Relaxed),
        }
    }

    /// Makes these the options of every later load in this process that does not pass
    /// its own (see [`process_default`](Self::process_default)).
    pub fn set_process_default(self) {
        ALLOW_OUTSIDE_FILES.store(self.allow_outside_files, Ordering::Relaxed);
    }
}

/// The scenario of the paper's Section V, embedded in the binary.
pub const PAPER_SCENARIO: &str = include_str!("../../scenarios/paper.ron");

/// A robot's initial state: output point `h = (x, y)` \[m\], heading ψ \[rad\], velocities.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    /// x of h \[m\].
    pub x: f64,
    /// y of h \[m\].
    pub y: f64,
    /// Heading ψ \[rad\]. Default 0.
    #[serde(default)]
    pub psi: f64,
    /// Forward velocity u [m/s]. Default 0 (at rest).
    #[serde(default)]
    pub u: f64,
    /// Angular velocity ω [rad/s]. Default 0.
    #[serde(default)]
    pub w: f64,
    /// Lateral velocity v [m/s] (omnidirectional robots; unicycles ignore it). Default 0.
    #[serde(default)]
    pub v: f64,
}

/// A robot model as written in a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ModelSpec {
    /// The dynamic unicycle (7): `preset` names a published θ (see `formation robots`),
    /// or `file` a robot preset file (RON, e.g. written by `formation identify --out`;
    /// a relative path is taken from the scenario file's folder), or `theta` gives
    /// θ₁..θ₆ directly; `a` \[m\] is the output point's offset (≠ 0).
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
        /// Offset a \[m\] of the output point ahead of the axle.
        a: f64,
    },
    /// An omnidirectional robot whose velocity loop is a first-order lag
    /// ([`Omnidirectional`]): time constants `tau: (u: .., v: .., w: ..)` \[s\], output offset
    /// `a` \[m\] (default 0), heading set-point `heading` \[rad\] (default 0) held with gain
    /// `heading_gain` [1/s] (default 1).
    Omnidirectional {
        /// Time constants τ_u, τ_v, τ_ω \[s\].
        tau: TimeConstants,
        /// Offset a \[m\] of the output point ahead of the centre. Default 0.
        #[serde(default)]
        a: f64,
        /// Heading set-point ψ_d \[rad\]. Default 0.
        #[serde(default)]
        heading: f64,
        /// Heading gain k_ψ [1/s]. Default 1.
        #[serde(default = "one")]
        heading_gain: f64,
    },
    /// The kinematic unicycle ([`KinematicUnicycle`]): velocities follow commands
    /// instantly; `a` \[m\] is the output point's offset (≠ 0). Its limits keep their usual
    /// meaning (speeds `u_max`, `w_max`; accelerations `du_max`, `dw_max`); the speed
    /// bounds act inside the model and are dropped with `saturate: false`.
    KinematicUnicycle {
        /// Offset a \[m\] of the output point ahead of the axle.
        a: f64,
    },
}

fn one() -> f64 {
    1.0
}

/// One robot of the scenario; `R` is what its `model:` field holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, bound = "R: RobotSource")]
pub struct RobotEntry<R = ModelSpec> {
    /// The model.
    pub model: R,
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
    /// Largest |error| of distance and position components \[m\].
    pub length: f64,
    /// Largest |error| of angle components \[rad\].
    pub angle: f64,
}

/// What a scenario file's `formation:` field holds: a description that validates and
/// builds a [`FormationMap`]. The built-in [`FormationSpec`] is the default; a crate
/// with its own formation implements this for its own spec type and reads files as
/// `Scenario<ItsSpec>` (or, beside the built-ins, `Scenario<Plugin<FormationSpec,
/// ItsSpec>>`, see [`crate::plugin`]), with every other field, check and output
/// unchanged (see the triangle example in `examples/`).
pub trait FormationSource:
    std::fmt::Debug
    + Clone
    + PartialEq
    + Serialize
    + serde::de::DeserializeOwned
    + Send
    + Sync
    + 'static
{
    /// The map it builds.
    type Map: FormationMap + Clone + 'static;
    /// Checks the description's values (naming the field on failure).
    ///
    /// # Errors
    /// An invalid value.
    fn validate(&self) -> Result<(), ParameterError>;
    /// The map (called after [`validate`](Self::validate) succeeded).
    fn build(&self) -> Self::Map;
    /// The built-in description, if this is one: recorded as `setup.formation` in
    /// `summary.json` (the pictures do not need it; they draw from the run's data).
    fn builtin(&self) -> Option<FormationSpec> {
        None
    }
    /// The number of robots the description is for, if known without building the map:
    /// checked against the scenario's `robots` before the map is built, so a huge count
    /// (`robots: 18446744073709551615`) is an error, never a huge allocation.
    fn robot_count(&self) -> Option<usize> {
        None
    }
}

impl FormationSource for FormationSpec {
    type Map = AnyFormation;
    fn validate(&self) -> Result<(), ParameterError> {
        FormationSpec::validate(self)
    }
    /// # Panics
    /// If [`validate`](FormationSource::validate) fails: `build` is called after it
    /// succeeded, and the built-in constructors check the same values.
    fn build(&self) -> AnyFormation {
        FormationSpec::build(self).expect("FormationSource::build is called after validate")
    }
    fn builtin(&self) -> Option<FormationSpec> {
        Some(self.clone())
    }
    fn robot_count(&self) -> Option<usize> {
        Some(match *self {
            FormationSpec::PaperPair { .. } => 2,
            FormationSpec::LeaderDistanceAngle { robots, .. }
            | FormationSpec::Chain { robots, .. }
            | FormationSpec::CentroidAndSpread { robots, .. } => robots,
        })
    }
}

/// A complete scenario; `F` is what its `formation:` field holds, `R` what its robots'
/// `model:` fields hold, `S` what its `safety.filter` holds ([`FilterSource`]).
/// `Scenario` with no parameters is the built-in format.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(
    deny_unknown_fields,
    bound = "F: FormationSource, R: RobotSource, S: FilterSource"
)]
pub struct Scenario<F = FormationSpec, R = ModelSpec, S = crate::safety::FilterSpec> {
    /// Name, used in messages.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The robots, in the formation's order.
    pub robots: Vec<RobotEntry<R>>,
    /// The formation.
    pub formation: F,
    /// The desired trajectory z¹_d(t).
    pub desired: DesiredSpec,
    /// K1 [1/s²].
    pub k1: Gains,
    /// K2 [1/s].
    pub k2: Gains,
    /// Control period T \[s\]: a whole multiple of `dt`, at most `duration`.
    pub control_period: f64,
    /// Integration step dt \[s\].
    pub dt: f64,
    /// Simulated duration \[s\]: a whole multiple of T (never rounded), at most
    /// [`MAX_PERIODS`](formation_core::simulation::MAX_PERIODS) control periods and
    /// [`MAX_STEPS`](formation_core::simulation::MAX_STEPS) integration steps.
    pub duration: f64,
    /// Errors are judged after this time \[s\].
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
    /// folder when loaded by [`Scenario::load`]; the working directory otherwise), and
    /// that they must stay inside unless [`load_options`](Self::load_options) allow more.
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
    /// The trust the scenario was loaded with (robot files outside `base_dir`).
    #[serde(skip)]
    pub load_options: LoadOptions,
    /// Which control law computes the commands (default the paper's `Dynamic`).
    #[serde(default)]
    pub controller: ControllerKind,
    /// Simulated uncertainty: disturbances, plant mismatch, noise, delay (default none).
    #[serde(default)]
    pub uncertainty: Option<Uncertainty>,
    /// Ranges for `formation montecarlo`'s randomized copies (default: none randomized).
    #[serde(default)]
    pub montecarlo: Option<MonteCarloSpec>,
    /// Which control periods `trajectory.csv` holds (default: every one, `Every(1)`).
    /// Thins the file only: the summary's metrics are computed on every period.
    #[serde(default)]
    pub record: Record,
    /// A grid of parameters for `formation montecarlo` to study (default: none; see
    /// [`crate::sweep`]). `formation run` ignores it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<crate::sweep::SweepSpec>,
    /// The safety filter, the robots' bodies and the obstacles (default none: no filter,
    /// nothing measured; see [`crate::safety`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub safety: Option<crate::safety::SafetySpec<S>>,
}

/// Which control periods a run writes to `trajectory.csv` (scenario field `record`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Record {
    /// Every k-th control period (the rows at t = 0, k·T, 2k·T, …) and always the last
    /// one; k ≥ 1. `Every(1)` (the default) writes every period.
    Every(u64),
}

impl Default for Record {
    fn default() -> Self {
        Self::Every(1)
    }
}

impl Record {
    /// The stride k \[control periods\], at least 1.
    pub fn stride(self) -> u64 {
        match self {
            Self::Every(k) => k,
        }
    }

    /// Checks k ≥ 1 (the error names `record` and the value).
    ///
    /// # Errors
    /// k = 0.
    pub fn validate(self) -> Result<(), ParameterError> {
        match self {
            Self::Every(0) => Err(ParameterError::new(
                "record",
                "Every(0)",
                "must be Every(k) with k >= 1 (every k-th control period)",
            )),
            Self::Every(_) => Ok(()),
        }
    }
}

/// What a scenario file's `model:` field holds: a description that checks its values and
/// builds a [`RobotModel`]. The built-in [`ModelSpec`] is the default; a crate with its
/// own robot model implements this for its own spec type and reads files as
/// `Scenario<F, ItsSpec>` (or, beside the built-ins,
/// `Scenario<F, Plugin<ModelSpec, ItsSpec>>`, see [`crate::plugin`]), with every other
/// field, check and output unchanged (see the wheel-speed unicycle in `examples/`).
///
/// # Requirements
/// - [`build`](Self::build) checks every value before using it and names the field of a
///   bad one by its full path in the scenario file ([`RobotContext::field`],
///   [`RobotContext::prefix`]: `robots[1].model.r`); it never panics on bad values.
/// - The model it builds passes `formation_core::testing::robot::check_robot`.
/// - Its limits are the robot's own (`robots[i].limits`), else the scenario's
///   (`limits`), else the model's defaults ([`RobotContext::limits`]).
pub trait RobotSource:
    std::fmt::Debug
    + Clone
    + PartialEq
    + Serialize
    + serde::de::DeserializeOwned
    + Send
    + Sync
    + 'static
{
    /// Checks the description's values and builds robot `ctx.index`.
    ///
    /// # Errors
    /// An invalid value, naming its field.
    fn build(&self, ctx: &RobotContext<'_>) -> Result<BuiltRobot, ParameterError>;

    /// The radius \[m\] of the disc about the axle centre that covers the robot, when its
    /// maker publishes one (the safety filter's default body). Default: none.
    fn footprint(&self) -> Option<f64> {
        None
    }

    /// What `formation robots` prints after the presets about the models this type
    /// describes: how they are written in a scenario, whole lines each ending in a
    /// newline. Default: nothing.
    fn help() -> String {
        String::new()
    }
}

/// A robot built from its `model:` description.
pub enum BuiltRobot {
    /// The dynamic unicycle (7): plant mismatch (`uncertainty.plant`,
    /// `montecarlo.theta_relative`), the δ of (7) (`uncertainty.disturbance`), the
    /// kinematic baseline (`controller: Kinematic`) and the analysis use its θ and `a`.
    Unicycle(Unicycle),
    /// Any other model.
    Other {
        /// The model.
        model: Box<dyn RobotModel>,
        /// For a unicycle-like robot (its output point `h` lies `a` \[m\] ahead of its
        /// wheel axle and turns with its heading, so its ω limit bounds `a`): the offset
        /// `a`, with which `formation analyze` gives the bounds (16) and (25). None for
        /// robots those bounds do not apply to (the analysis then refuses the scenario).
        offset: Option<f64>,
    },
}

impl BuiltRobot {
    /// The model, whatever it is.
    pub fn into_model(self) -> AnyRobot {
        match self {
            BuiltRobot::Unicycle(r) => AnyRobot::from(r),
            BuiltRobot::Other { model, .. } => AnyRobot::Other(model),
        }
    }

    /// The model, borrowed.
    pub fn model(&self) -> &dyn RobotModel {
        match self {
            BuiltRobot::Unicycle(r) => r,
            BuiltRobot::Other { model, .. } => model.as_ref(),
        }
    }

    /// The offset `a` \[m\] of a unicycle-like robot's output point (the `Unicycle`'s, or
    /// the one given with [`BuiltRobot::Other`]).
    pub fn offset(&self) -> Option<f64> {
        match self {
            BuiltRobot::Unicycle(r) => Some(r.a()),
            BuiltRobot::Other { offset, .. } => *offset,
        }
    }
}

/// What a robot's description is built with: its place in the scenario, the limits the
/// scenario gives it, and the scenario's folder and trust for the files it names.
#[derive(Debug, Clone, Copy)]
pub struct RobotContext<'a> {
    /// The robot's index in `robots` (0-based).
    pub index: usize,
    /// `robots[index].limits`, if given.
    pub own_limits: Option<CommandLimits>,
    /// The scenario's `limits`, if given.
    pub scenario_limits: Option<CommandLimits>,
    /// The scenario's `saturate`: whether limits apply at all.
    pub saturate: bool,
    /// The scenario's control period T \[s\].
    pub control_period: f64,
    base_dir: Option<&'a Path>,
    load_options: LoadOptions,
}

impl RobotContext<'_> {
    /// The robot's limits as the scenario gives them: its own, else the scenario's
    /// (None when neither is given: the model's defaults apply).
    pub fn limits(&self) -> Option<CommandLimits> {
        self.own_limits.or(self.scenario_limits)
    }

    /// The full path of the model's field `name` in the scenario file:
    /// `robots[i].model.name`.
    pub fn field(&self, name: &str) -> String {
        format!("robots[{}].model.{name}", self.index)
    }

    /// Prefixes a model constructor's error field with `robots[i].` (a field of
    /// `limits`) or `robots[i].model.` (a model parameter).
    pub fn prefix(&self, err: ParameterError) -> ParameterError {
        let i = self.index;
        ParameterError {
            field: if err.field.starts_with("limits") {
                format!("robots[{i}].{}", err.field)
            } else {
                format!("robots[{i}].model.{}", err.field)
            },
            ..err
        }
    }

    /// Loads the robot file at `path` (relative to the scenario's folder), with the trust
    /// of the scenario's [`LoadOptions`]: inside the folder (after resolving `..` and
    /// symbolic links), or anywhere if allowed, but then without quoting the file's text.
    ///
    /// # Errors
    /// Why the file is refused or cannot be read (without the field: the caller names it).
    pub fn robot_file(&self, path: &str) -> Result<RobotFile, String> {
        let base = self
            .base_dir
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        let base = if base.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            base
        };
        let full = base.join(path);
        let allow = self.load_options.allow_outside_files;
        let canon_base = base.canonicalize();
        let folder = match &canon_base {
            Ok(b) => b.display().to_string(),
            Err(_) => base.display().to_string(),
        };
        let outside = || {
            format!(
                "is outside the scenario's folder {folder}: robot files must be inside it (--allow-outside-files, LoadOptions::allow_outside_files, allow others)"
            )
        };
        // refused before the file system is asked, so the error says nothing about what
        // exists outside the folder
        if !allow && !lexically_inside(Path::new(path)) {
            return Err(outside());
        }
        let inside = match (&canon_base, full.canonicalize()) {
            (Ok(b), Ok(p)) => {
                if p.starts_with(b) && !p.is_file() {
                    return Err(format!("{}: not a regular file", full.display()));
                }
                p.starts_with(b)
            }
            (Err(e), _) if !allow => {
                return Err(format!(
                    "the scenario's folder {folder} cannot be resolved: {e}"
                ));
            }
            (_, Err(e)) if !allow => {
                return Err(format!("{}: cannot read: {e}", full.display()));
            }
            _ => false,
        };
        if inside {
            RobotFile::load(&full).map_err(|e| e.to_string())
        } else if allow {
            RobotFile::load_opaque(&full).map_err(|e| e.to_string())
        } else {
            // a symbolic link out of the folder
            Err(format!("resolves to a file that {}", outside()))
        }
    }
}

/// θ₁..θ₆ from a list written in the scenario at `field`.
fn theta_of(t: &[f64], field: String) -> Result<Theta, ParameterError> {
    Ok(Theta(t.try_into().map_err(|_| {
        ParameterError::new(
            field,
            format!("{} numbers", t.len()),
            "θ has six entries θ1..θ6",
        )
    })?))
}

impl RobotSource for ModelSpec {
    fn build(&self, ctx: &RobotContext<'_>) -> Result<BuiltRobot, ParameterError> {
        let f = format!("robots[{}].model", ctx.index);
        match self {
            ModelSpec::Unicycle {
                preset: Some(_),
                file: Some(_),
                ..
            } => Err(ParameterError::new(
                f,
                "Unicycle with both preset and file",
                "give one of `preset: Some(\"...\")` or `file: Some(\"robot.ron\")`",
            )),
            ModelSpec::Unicycle {
                preset: None,
                file: Some(path),
                theta,
                a,
            } => {
                let rf = ctx.robot_file(path).map_err(|reason| {
                    ParameterError::new(ctx.field("file"), format!("{path:?}"), reason)
                })?;
                let th = match theta {
                    Some(t) => theta_of(t, ctx.field("theta"))?,
                    None => rf.theta(),
                };
                let limits = ctx.limits().or(rf.limits).unwrap_or_default();
                let r = Unicycle::new(th, *a, limits)
                    .map_err(|err| ctx.prefix(err))?
                    .named(rf.name.clone());
                Ok(BuiltRobot::Unicycle(r))
            }
            ModelSpec::Omnidirectional {
                tau,
                a,
                heading,
                heading_gain,
            } => {
                let limits = ctx.limits().unwrap_or_default();
                let r = Omnidirectional::new(*tau, *a, *heading, *heading_gain, limits)
                    .map_err(|err| ctx.prefix(err))?;
                Ok(BuiltRobot::Other {
                    model: Box::new(r),
                    offset: None,
                })
            }
            ModelSpec::KinematicUnicycle { a } => {
                // the speed bounds act inside the model (saturated integrator), so
                // `saturate: false` must remove them here
                let limits = if ctx.saturate {
                    ctx.limits().unwrap_or_default()
                } else {
                    CommandLimits::unbounded()
                };
                let r = KinematicUnicycle::new(*a, limits).map_err(|err| ctx.prefix(err))?;
                Ok(BuiltRobot::Other {
                    model: Box::new(r),
                    offset: None,
                })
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
                            ctx.field("preset"),
                            format!("{n:?}"),
                            "unknown preset (`formation robots` lists them)",
                        )
                    })?),
                    None => None,
                };
                let th = match (theta, p) {
                    (Some(t), _) => theta_of(t, ctx.field("theta"))?,
                    (None, Some(p)) => p.theta,
                    (None, None) => {
                        return Err(ParameterError::new(
                            f,
                            "Unicycle without preset or theta",
                            "give `preset: \"...\"` or `theta: [θ1, ..., θ6]`",
                        ));
                    }
                };
                let limits = ctx.limits().or(p.map(|p| p.limits)).unwrap_or_default();
                let r = Unicycle::new(th, *a, limits).map_err(|err| ctx.prefix(err))?;
                let r = match name {
                    Some(n) => r.named(n.clone()),
                    None => r,
                };
                Ok(BuiltRobot::Unicycle(r))
            }
        }
    }

    fn footprint(&self) -> Option<f64> {
        match self {
            ModelSpec::Unicycle {
                preset: Some(p), ..
            } => robots::footprint(p).map(|f| f.radius),
            _ => None,
        }
    }

    fn help() -> String {
        "Also in scenarios: Unicycle(file: Some(\"robot.ron\"), a: ..) (a file from `formation identify --out`),\n\
         Omnidirectional(tau: (u: .., v: .., w: ..), a: .., heading: .., heading_gain: ..), KinematicUnicycle(a: ..).\n"
            .to_string()
    }
}

/// The control law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ControllerKind {
    /// The paper's controller: (31) with the dynamic compensation (14) using each robot's θ.
    #[default]
    Dynamic,
    /// The kinematic baseline: the same formation law (31) and map, but the robot is
    /// treated as if its velocities followed the commands within one control period T,
    /// i.e. (14) with `θ = [T, T, 0, 1, 0, 1]`: `u_ref = u + T u̇*`, `ω_ref = ω + T ω̇*`
    /// where `[u̇*; ω̇*] = M⁻¹(ψ)(υ − drift)` are the accelerations (31) asks for. No
    /// knowledge of the robot's dynamics; the plant keeps its own θ.
    Kinematic,
}

/// How the plant's θ differs from the θ the controller uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PlantSpec {
    /// Every robot's plant has this θ₁..θ₆ (six numbers).
    Theta(Vec<f64>),
    /// Every robot's plant has this preset's θ.
    Preset(String),
    /// Relative mismatch: `θ_plant,k = θ_k (1 + r_k)` for every robot (six numbers).
    Relative(Vec<f64>),
    /// Relative mismatch per robot (one list of six per robot, in order).
    RelativePerRobot(Vec<Vec<f64>>),
    /// θ₁..θ₆ per robot (one list of six per robot, in order).
    ThetaPerRobot(Vec<Vec<f64>>),
}

/// Simulated uncertainty (all off by default, all seeded).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Uncertainty {
    /// Seed of every random signal and of the noise. Default 0.
    #[serde(default)]
    pub seed: u64,
    /// The δ terms of (7): slip speeds, tool and castor accelerations.
    #[serde(default)]
    pub disturbance: DeltaSpec,
    /// Plant parameters different from the controller's.
    #[serde(default)]
    pub plant: Option<PlantSpec>,
    /// Uniform measurement noise bounds on positions, heading and velocities.
    #[serde(default)]
    pub noise: NoiseSpec,
    /// Measurement delay in whole control periods, at most
    /// [`MAX_DELAY_PERIODS`]. Default 0.
    #[serde(default)]
    pub delay: usize,
}

/// Ranges of the Monte Carlo draws (uniform, independent; all default 0 = fixed).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonteCarloSpec {
    /// Largest offset of each robot's initial x and y \[m\].
    #[serde(default)]
    pub initial_position: f64,
    /// Largest offset of each robot's initial heading \[rad\].
    #[serde(default)]
    pub initial_heading: f64,
    /// Largest relative plant mismatch of each θ_k, per robot (e.g. 0.2 for ±20 %),
    /// composed with the scenario's own `uncertainty.plant`.
    #[serde(default)]
    pub theta_relative: f64,
    /// Disturbance amplitudes are scaled by a factor drawn from `[1 − s, 1 + s]`.
    #[serde(default)]
    pub disturbance_scale: f64,
}

/// True when the relative `path` stays below its starting folder, read as written (no
/// root or prefix, and no `..` that climbs above the start).
fn lexically_inside(path: &Path) -> bool {
    use std::path::Component;
    let mut depth = 0usize;
    for c in path.components() {
        match c {
            Component::Normal(_) => depth += 1,
            Component::CurDir => {}
            Component::ParentDir => match depth.checked_sub(1) {
                Some(d) => depth = d,
                None => return false,
            },
            Component::RootDir | Component::Prefix(_) => return false,
        }
    }
    true
}

/// Entry `i` of a per-robot list of `n` robots, or an error naming `field`.
fn per_robot<'a>(
    v: &'a [Vec<f64>],
    i: usize,
    n: usize,
    field: &str,
) -> Result<&'a [f64], ParameterError> {
    v.get(i).map(Vec::as_slice).ok_or_else(|| {
        ParameterError::new(
            field,
            format!("{} entries", v.len()),
            format!("needs one entry per robot ({n})"),
        )
    })
}

fn yes() -> bool {
    true
}

/// Why a scenario could not be loaded (file, line:column or field and value).
pub type ScenarioError = formation_core::LoadError;

/// The built objects of a scenario, ready to simulate.
/// The robots are [`AnyRobot`]s: a fleet of unicycles runs the unicycle's fleet kernels,
/// any other fleet one call per robot.
pub type BuiltSimulator<M = AnyFormation> = Simulator<AnyRobot, M>;

impl Scenario {
    /// Parses RON text; `file` names the source in messages.
    ///
    /// # Errors
    /// Syntax errors with line:column, then any invalid value with its field.
    pub fn from_ron(text: &str, file: &str) -> Result<Self, ScenarioError> {
        Self::parse(text, file, None)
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
        Self::parse(text, file, base_dir)
    }

    /// Reads and parses a scenario file.
    ///
    /// # Errors
    /// As [`from_ron`](Self::from_ron), or the file cannot be read.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        Self::read(path)
    }

    /// Reads and parses a scenario file with the trust given by `options` (robot files
    /// outside the scenario's folder, see [`LoadOptions`]).
    ///
    /// # Errors
    /// As [`load`](Self::load).
    pub fn load_with(path: &Path, options: LoadOptions) -> Result<Self, ScenarioError> {
        Self::read_with(path, options)
    }

    /// The embedded paper scenario.
    pub fn paper() -> Self {
        Self::from_ron(PAPER_SCENARIO, "scenarios/paper.ron (embedded)")
            .expect("the embedded paper scenario is valid (checked by tests)")
    }
}

impl<F: FormationSource, R: RobotSource, S: FilterSource> Scenario<F, R, S> {
    /// Parses RON text whose `formation:` is an `F`; `file` names the source in
    /// messages, relative robot `file` paths are taken from `base_dir` (else the working
    /// directory). For built-in formations [`Scenario::from_ron_in`] says the same.
    ///
    /// # Errors
    /// Syntax errors with line:column, then any invalid value with its field.
    pub fn parse(text: &str, file: &str, base_dir: Option<&Path>) -> Result<Self, ScenarioError> {
        Self::parse_with(text, file, base_dir, LoadOptions::process_default())
    }

    /// As [`parse`](Self::parse), with the trust given by `options` (robot files outside
    /// `base_dir`, see [`LoadOptions`]).
    ///
    /// # Errors
    /// As [`parse`](Self::parse).
    pub fn parse_with(
        text: &str,
        file: &str,
        base_dir: Option<&Path>,
        options: LoadOptions,
    ) -> Result<Self, ScenarioError> {
        let mut sc: Self = ron::from_str(text).map_err(|e| ScenarioError::Syntax {
            file: file.to_string(),
            line: e.span.start.line,
            col: e.span.start.col,
            message: e.code.to_string(),
        })?;
        sc.base_dir = base_dir.map(Path::to_path_buf);
        sc.load_options = options;
        sc.validate().map_err(|source| ScenarioError::Invalid {
            file: file.to_string(),
            source,
        })?;
        Ok(sc)
    }

    /// Reads and parses a scenario file whose `formation:` is an `F` (for built-in
    /// formations [`Scenario::load`] says the same).
    ///
    /// # Errors
    /// As [`parse`](Self::parse), or the file cannot be read.
    pub fn read(path: &Path) -> Result<Self, ScenarioError> {
        Self::read_with(path, LoadOptions::process_default())
    }

    /// As [`read`](Self::read), with the trust given by `options` (robot files outside
    /// the scenario's folder, see [`LoadOptions`]).
    ///
    /// # Errors
    /// As [`read`](Self::read).
    pub fn read_with(path: &Path, options: LoadOptions) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let text = formation_core::LoadError::read(path)?;
        Self::parse_with(&text, &file, path.parent(), options)
    }

    /// The formation map.
    pub fn formation_map(&self) -> F::Map {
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
        if let Some(n) = self.formation.robot_count()
            && n != self.robots.len()
        {
            return Err(ParameterError::new(
                "robots",
                format!("{} robots", self.robots.len()),
                format!("the formation {:?} is for {n} robots", self.formation),
            ));
        }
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
                ("v", r.initial.v),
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
        self.record.validate()?;
        require_finite("settle_time", self.settle_time)?;
        if self.settle_time < 0.0 || self.settle_time > self.duration {
            return Err(ParameterError::new(
                "settle_time",
                self.settle_time,
                format!("must lie in [0, duration = {}]", Num(self.duration)),
            ));
        }
        if let Some(b) = &self.bounds {
            require_positive("bounds.length", b.length)?;
            require_positive("bounds.angle", b.angle)?;
        }
        if let Some(u) = &self.uncertainty {
            u.disturbance.validate("uncertainty.disturbance")?;
            if !u.disturbance.is_off() {
                // the δ of (7) are defined for the unicycle's state [x, y, ψ, u, ω]
                for i in 0..self.robots.len() {
                    self.unicycle(i).map_err(|e| ParameterError {
                        reason: format!(
                            "uncertainty.disturbance needs Unicycle models: {}",
                            e.reason
                        ),
                        ..e
                    })?;
                }
            }
            u.noise.validate("uncertainty.noise")?;
            if u.delay > MAX_DELAY_PERIODS {
                return Err(ParameterError::new(
                    "uncertainty.delay",
                    u.delay,
                    format!(
                        "must be at most {MAX_DELAY_PERIODS} control periods (MAX_DELAY_PERIODS)"
                    ),
                ));
            }
            if self.control_mode == ControlMode::Continuous && (!u.noise.is_off() || u.delay > 0) {
                return Err(ParameterError::new(
                    "uncertainty",
                    "noise or delay",
                    "measurement noise and delay act per control period: use control_mode: Sampled",
                ));
            }
            if let Some(PlantSpec::RelativePerRobot(v) | PlantSpec::ThetaPerRobot(v)) = &u.plant
                && v.len() != self.robots.len()
            {
                return Err(ParameterError::new(
                    "uncertainty.plant",
                    format!("{} entries", v.len()),
                    format!("needs one entry per robot ({})", self.robots.len()),
                ));
            }
            self.plant_robots()?;
        }
        if self.controller == ControllerKind::Kinematic {
            for i in 0..self.robots.len() {
                self.unicycle(i)?;
            }
        }
        if let Some(mc) = &self.montecarlo {
            for (n, v) in [
                ("initial_position", mc.initial_position),
                ("initial_heading", mc.initial_heading),
                ("theta_relative", mc.theta_relative),
                ("disturbance_scale", mc.disturbance_scale),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(ParameterError::new(
                        format!("montecarlo.{n}"),
                        v,
                        "must be finite and >= 0",
                    ));
                }
            }
            if mc.theta_relative >= 1.0 {
                return Err(ParameterError::new(
                    "montecarlo.theta_relative",
                    mc.theta_relative,
                    "must be < 1 (θ1, θ2 must stay positive)",
                ));
            }
            if let Some(u) = &self.uncertainty {
                // the largest scaled disturbance must stay a valid (finite) signal
                let k = 1.0 + mc.disturbance_scale;
                u.disturbance
                    .scaled(k)
                    .validate("uncertainty.disturbance")
                    .map_err(|e| {
                        ParameterError::new(
                            "montecarlo.disturbance_scale",
                            mc.disturbance_scale,
                            format!("scales the disturbance beyond finite values: {e}"),
                        )
                    })?;
            }
        }
        if let Some(s) = &self.sweep {
            s.grid()?;
        }
        self.check_desired_in_domain(&map)?;
        self.validate_safety(&map)
    }

    /// The desired trajectory and its first two derivatives must be finite, and the
    /// desired formation must stay in the domain of φ₁⁻¹ (e.g. distances > 0), at every
    /// control period (at most one more instant than
    /// [`MAX_PERIODS`](formation_core::simulation::MAX_PERIODS)): checked before the run,
    /// so a bad or overflowing trajectory is a clear error naming the time and the
    /// component.
    fn check_desired_in_domain(&self, map: &F::Map) -> Result<(), ParameterError> {
        let m = map.dim();
        let d = self.desired_trajectory();
        let names = map.components();
        let name = |k: usize| {
            names
                .get(k)
                .map_or_else(|| format!("component {}", k + 1), |c| c.name.clone())
        };
        let (mut z1, mut z2, mut z3, mut xi) =
            (vec![0.0; m], vec![0.0; m], vec![0.0; m], vec![0.0; m]);
        let periods = self.sim_config().periods();
        for p in 0..=periods {
            let t = p as f64 * self.control_period;
            d.sample(t, &mut z1, &mut z2, &mut z3);
            for (what, v) in [("z1_d", &z1), ("dz1_d/dt", &z2), ("d²z1_d/dt²", &z3)] {
                // one vectorized test per period; the scan for the first bad value only then
                if formation_core::error::all_finite(v) {
                    continue;
                }
                if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                    return Err(ParameterError::new(
                        "desired",
                        format!(
                            "{what} of {} = {} at t = {} s",
                            name(k),
                            Num(v[k]),
                            Seconds(t)
                        ),
                        "the desired trajectory and its first two derivatives must be finite at every control period (a value overflowed)",
                    ));
                }
            }
            if let Err(e) = map.check_inverse(&z1, &mut xi) {
                return Err(ParameterError::new(
                    "desired",
                    format!("z1_d(t = {} s) = {z1:?}", Seconds(t)),
                    format!("the desired formation leaves the formation's domain: {e}"),
                ));
            }
        }
        Ok(())
    }

    /// The plant's robots when they differ from the controller's (plant mismatch in
    /// `uncertainty.plant`), else `None`.
    pub fn plant_robots(&self) -> Result<Option<Vec<Unicycle>>, ParameterError> {
        let Some(spec) = self.uncertainty.as_ref().and_then(|u| u.plant.as_ref()) else {
            return Ok(None);
        };
        let mut out = Vec::with_capacity(self.robots.len());
        for i in 0..self.robots.len() {
            let nominal = self.unicycle(i)?;
            let th = nominal.theta().0;
            let f = "uncertainty.plant";
            let six = |v: &[f64], what: &str| -> Result<[f64; 6], ParameterError> {
                v.try_into().map_err(|_| {
                    ParameterError::new(
                        format!("{f}.{what}"),
                        format!("{} numbers", v.len()),
                        "θ has six entries θ1..θ6",
                    )
                })
            };
            let n = self.robots.len();
            let per_robot = |v, what| per_robot(v, i, n, &format!("{f}.{what}"));
            let plant = match spec {
                PlantSpec::Theta(t) => Theta(six(t, "Theta")?),
                PlantSpec::Preset(n) => {
                    preset(n)
                        .ok_or_else(|| {
                            ParameterError::new(
                                format!("{f}.Preset"),
                                format!("{n:?}"),
                                "unknown preset (`formation robots` lists them)",
                            )
                        })?
                        .theta
                }
                PlantSpec::Relative(r) => {
                    let r = six(r, "Relative")?;
                    Theta(std::array::from_fn(|k| th[k] * (1.0 + r[k])))
                }
                PlantSpec::RelativePerRobot(v) => {
                    let r = six(
                        per_robot(v, "RelativePerRobot")?,
                        &format!("RelativePerRobot[{i}]"),
                    )?;
                    Theta(std::array::from_fn(|k| th[k] * (1.0 + r[k])))
                }
                PlantSpec::ThetaPerRobot(v) => Theta(six(
                    per_robot(v, "ThetaPerRobot")?,
                    &format!("ThetaPerRobot[{i}]"),
                )?),
            };
            let field = format!("{f} (robot {})", i + 1);
            plant.validate(&field)?;
            let r = Unicycle::new(plant, nominal.a(), *nominal.limits()).map_err(|e| {
                ParameterError {
                    field: format!("{field}.{}", e.field),
                    ..e
                }
            })?;
            out.push(r.named(format!("{} (plant)", nominal.name())));
        }
        Ok(Some(out))
    }

    /// Builds robot `i` (0-based).
    ///
    /// # Errors
    /// There is no robot `i`, or its description is invalid (naming the field).
    pub fn robot(&self, i: usize) -> Result<AnyRobot, ParameterError> {
        Ok(self.built_robot(i)?.into_model())
    }

    /// Builds robot `i` (0-based) as the concrete dynamic unicycle (7), for plant
    /// mismatch and the kinematic baseline, which change its θ.
    ///
    /// # Errors
    /// As [`robot`](Self::robot), and a robot that is not a `Unicycle`.
    pub fn unicycle(&self, i: usize) -> Result<Unicycle, ParameterError> {
        match self.built_robot(i)? {
            BuiltRobot::Unicycle(r) => Ok(r),
            BuiltRobot::Other { model, .. } => Err(ParameterError::new(
                format!("robots[{i}].model"),
                model.name().to_string(),
                "plant mismatch (`uncertainty.plant`, `montecarlo.theta_relative`) and `controller: Kinematic` need Unicycle models (θ of (7))",
            )),
        }
    }

    /// Builds robot `i` (0-based) from its `model:` description ([`RobotSource::build`]).
    ///
    /// # Errors
    /// As [`robot`](Self::robot).
    pub fn built_robot(&self, i: usize) -> Result<BuiltRobot, ParameterError> {
        self.robots
            .get(i)
            .ok_or_else(|| {
                ParameterError::new(
                    "robots",
                    format!("{} robots", self.robots.len()),
                    format!("there is no robot {}", i + 1),
                )
            })?
            .model
            .build(&self.robot_context(i))
    }

    /// What robot `i`'s description is built with (its limits, the scenario's folder
    /// and trust).
    pub fn robot_context(&self, i: usize) -> RobotContext<'_> {
        RobotContext {
            index: i,
            own_limits: self.robots.get(i).and_then(|e| e.limits),
            scenario_limits: self.limits,
            saturate: self.saturate,
            control_period: self.control_period,
            base_dir: self.base_dir.as_deref(),
            load_options: self.load_options,
        }
    }

    /// The desired trajectory.
    ///
    /// # Panics
    /// On a `Path` trajectory that [`validate`](Self::validate) rejects (every loaded
    /// scenario has passed it).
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
    pub fn initial_state(&self, robots: &[AnyRobot]) -> Vec<f64> {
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
                v: i.v,
            };
            r.state_from_telemetry(&tel, &mut out[start..]);
        }
        out
    }

    /// Builds the simulator and the initial state.
    ///
    /// With `controller: Kinematic` the controller's models are the kinematic baseline's
    /// (see [`ControllerKind::Kinematic`]) and the scenario's robots become the plant;
    /// `uncertainty` adds plant mismatch, disturbances, noise and delay.
    pub fn build(&self) -> Result<(BuiltSimulator<F::Map>, Vec<f64>), ParameterError> {
        self.build_inner(None)
    }

    /// [`build`](Self::build) with `filter` (if given) in place of the `safety` field's.
    pub(crate) fn build_inner(
        &self,
        filter: Option<Box<dyn formation_core::SafetyFilter>>,
    ) -> Result<(BuiltSimulator<F::Map>, Vec<f64>), ParameterError> {
        let robots = AnyRobot::fleet(
            (0..self.robots.len())
                .map(|i| self.robot(i))
                .collect::<Result<Vec<_>, _>>()?,
        );
        let x0 = self.initial_state(&robots);
        let plant: Option<Vec<AnyRobot>> = match self.plant_robots()? {
            Some(p) => Some(AnyRobot::fleet(p.into_iter().map(AnyRobot::from))),
            // the kinematic baseline controls the scenario's robots as its plant
            None if self.controller == ControllerKind::Kinematic => Some(robots),
            None => None,
        };
        let sim = Simulator::new(self.centralized_controller()?, self.sim_config())?;
        let sim = match plant {
            Some(p) => sim.with_plant(p)?,
            None => sim,
        };
        let sim = match self.safety_stage(filter)? {
            Some(stage) => sim.with_safety(stage)?,
            None => sim,
        };
        let sim = match &self.uncertainty {
            None => sim,
            Some(u) => {
                let mut sim = sim;
                if !u.disturbance.is_off() {
                    let d =
                        UnicycleDelta::new(u.disturbance.clone(), u.seed, sim.plant().robots())?;
                    sim = sim.with_disturbance(Box::new(d));
                }
                if !u.noise.is_off() {
                    sim = sim.with_noise(Box::new(UniformNoise::new(u.noise, u.seed)?));
                }
                if u.delay > 0 {
                    sim = sim.with_delay(u.delay).map_err(|e| ParameterError {
                        field: "uncertainty.delay".into(),
                        ..e
                    })?;
                }
                sim
            }
        };
        Ok((sim, x0))
    }

    /// The robot models the controller (31) uses: the scenario's robots for
    /// `controller: Dynamic`; for `controller: Kinematic` the kinematic baseline's
    /// unicycles (θ = [T, T, 0, 1, 0, 1], see [`ControllerKind::Kinematic`]) with each
    /// robot's `a` and limits. The simulator and the control loop both take their
    /// controller from here, so a real robot driven by `formation control` gets the
    /// commands of the simulated run.
    ///
    /// # Errors
    /// An invalid robot, or `Kinematic` with a robot that is not a `Unicycle`.
    pub fn controller_robots(&self) -> Result<Vec<AnyRobot>, ParameterError> {
        let robots = (0..self.robots.len())
            .map(|i| match self.controller {
                ControllerKind::Dynamic => self.robot(i),
                ControllerKind::Kinematic => {
                    let t = self.control_period;
                    let u = self.unicycle(i)?;
                    let baseline =
                        Unicycle::new(Theta([t, t, 0.0, 1.0, 0.0, 1.0]), u.a(), *u.limits())?;
                    Ok(AnyRobot::from(baseline.named("kinematic")))
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        // equal unicycles share one copy of their parameters
        Ok(AnyRobot::fleet(robots))
    }

    /// The scenario's centralized controller (31): [`controller_robots`](Self::controller_robots),
    /// the formation map, the gains K1, K2 and the desired trajectory z¹_d(t). The one
    /// builder of the simulator ([`build`](Self::build)) and of the control loop
    /// ([`control_loop`](crate::control::control_loop)).
    ///
    /// # Errors
    /// As [`controller_robots`](Self::controller_robots), and invalid gains.
    pub fn centralized_controller(
        &self,
    ) -> Result<CentralizedController<AnyRobot, F::Map>, ParameterError> {
        // the map is built from a checked description (FormationSource::build's contract)
        self.formation.validate()?;
        CentralizedController::new(
            self.controller_robots()?,
            self.formation_map(),
            self.k1.clone(),
            self.k2.clone(),
            self.desired_trajectory(),
        )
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
