//! The plant side: one robot with a velocity-input dynamic model and an output point `h`.
//!
//! The paper's unicycle (7) lives in the `robots` crate; this trait is what the
//! controller and the simulator need from any robot model.

use crate::error::ParameterError;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// The velocity references sent to a robot's own low-level controller.
///
/// For a unicycle: `u_ref` forward speed [m/s], `w_ref` angular speed [rad/s];
/// `v_ref` (lateral speed [m/s]) is used only by omnidirectional robots and is 0 otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Command {
    /// Forward velocity reference [m/s].
    pub u_ref: f64,
    /// Angular velocity reference [rad/s].
    pub w_ref: f64,
    /// Lateral velocity reference [m/s] (omnidirectional robots only).
    #[serde(default)]
    pub v_ref: f64,
}

impl Command {
    /// A unicycle command `(u_ref, w_ref)`.
    pub const fn new(u_ref: f64, w_ref: f64) -> Self {
        Self {
            u_ref,
            w_ref,
            v_ref: 0.0,
        }
    }
}

/// The output point and its velocity: `h = (x, y)` \[m\] and `ḣ` [m/s] (eqs. 12, 26).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// Position of the controlled point `h` \[m\].
    pub h: Vector2<f64>,
    /// Its velocity `ḣ` [m/s].
    pub h_dot: Vector2<f64>,
}

/// What a log of one robot shows: pose and velocities (`Default`: at the origin, heading
/// 0, at rest).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Telemetry {
    /// x of the point `h` \[m\].
    pub x: f64,
    /// y of the point `h` \[m\].
    pub y: f64,
    /// Heading ψ \[rad\].
    pub psi: f64,
    /// Forward velocity u [m/s].
    pub u: f64,
    /// Angular velocity ω [rad/s].
    pub w: f64,
    /// Lateral velocity v [m/s] of robots that have one (omnidirectional); 0 for
    /// unicycle-like robots, whose models ignore it.
    pub v: f64,
}

/// Command limits of a robot: `|u_ref| ≤ u_max`, `|ω_ref| ≤ w_max`, `|v_ref| ≤ v_max`,
/// and optional rate limits on the commands (acceleration limits of the robot's
/// velocity controller), applied per control period.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommandLimits {
    /// Largest |u_ref| [m/s]. Default: unbounded.
    #[serde(default = "infinite")]
    pub u_max: f64,
    /// Largest |ω_ref| [rad/s]. Default: unbounded.
    #[serde(default = "infinite")]
    pub w_max: f64,
    /// Largest |v_ref| [m/s] (omnidirectional robots). Default: unbounded.
    #[serde(default = "infinite")]
    pub v_max: f64,
    /// Largest |u̇_ref| [m/s²]. Default: none.
    #[serde(default)]
    pub du_max: Option<f64>,
    /// Largest |ω̇_ref| [rad/s²]. Default: none.
    #[serde(default)]
    pub dw_max: Option<f64>,
}

fn infinite() -> f64 {
    f64::INFINITY
}

impl Default for CommandLimits {
    fn default() -> Self {
        Self::unbounded()
    }
}

impl CommandLimits {
    /// No limits at all.
    pub const fn unbounded() -> Self {
        Self {
            u_max: f64::INFINITY,
            w_max: f64::INFINITY,
            v_max: f64::INFINITY,
            du_max: None,
            dw_max: None,
        }
    }

    /// Speed limits only.
    pub const fn speeds(u_max: f64, w_max: f64) -> Self {
        Self {
            u_max,
            w_max,
            v_max: f64::INFINITY,
            du_max: None,
            dw_max: None,
        }
    }

    /// Checks that every bound is positive (infinite allowed) and not NaN.
    pub fn validate(&self, prefix: &str) -> Result<(), ParameterError> {
        for (name, v) in [
            ("u_max", self.u_max),
            ("w_max", self.w_max),
            ("v_max", self.v_max),
        ] {
            if v.is_nan() || v <= 0.0 {
                return Err(ParameterError::new(
                    format!("{prefix}{name}"),
                    v,
                    "must be > 0 (or omitted for no limit)",
                ));
            }
        }
        for (name, v) in [("du_max", self.du_max), ("dw_max", self.dw_max)] {
            if let Some(v) = v
                && (v.is_nan() || v <= 0.0)
            {
                return Err(ParameterError::new(
                    format!("{prefix}{name}"),
                    v,
                    "must be > 0 (or omitted for no limit)",
                ));
            }
        }
        Ok(())
    }

    /// Clamps a command to the speed limits and, given the previously sent command and the
    /// time `period` \[s\] elapsed since it, to the rate limits. Returns the command actually
    /// sent and whether any limit was active (the result differs from `cmd`).
    ///
    /// Total: it never panics, whatever the inputs. A command is only meaningful when
    /// `cmd` and `previous` are finite, `period ≥ 0` and the limits pass
    /// [`validate`](Self::validate); a caller must reject a non-finite command before it
    /// gets here (as [`ControlLoop`](crate::ControlLoop) does). Outside that domain:
    /// - a NaN component of `cmd` stays NaN (a NaN is never turned into a plausible
    ///   finite command), and so does a rate-limited component whose `previous` value or
    ///   `period` is NaN, or whose `period` is negative;
    /// - a limit that `validate` rejects (NaN or negative) makes its component NaN;
    /// - ±∞ in `cmd` is clamped like any other value, to the finite limit if there is one.
    ///
    /// So the result is finite whenever the inputs are in the domain, and never finite
    /// from a NaN; a NaN result counts as active.
    pub fn apply(&self, cmd: Command, previous: Option<Command>, period: f64) -> (Command, bool) {
        let mut out = Command {
            u_ref: clamp_total(cmd.u_ref, -self.u_max, self.u_max),
            w_ref: clamp_total(cmd.w_ref, -self.w_max, self.w_max),
            v_ref: clamp_total(cmd.v_ref, -self.v_max, self.v_max),
        };
        if let Some(prev) = previous {
            if let Some(du) = self.du_max {
                out.u_ref = rate_limit(out.u_ref, prev.u_ref, du, period);
            }
            if let Some(dw) = self.dw_max {
                out.w_ref = rate_limit(out.w_ref, prev.w_ref, dw, period);
            }
        }
        // NaN != NaN, so a NaN result counts as active
        let active = out != cmd;
        (out, active)
    }
}

/// `x` clamped to `[lo, hi]`; NaN if `x` is NaN or the interval is empty or NaN
/// (where `f64::clamp` panics).
fn clamp_total(x: f64, lo: f64, hi: f64) -> f64 {
    if lo <= hi { x.clamp(lo, hi) } else { f64::NAN }
}

/// `x` within `rate · period` of `previous`. An infinite rate is no limit (even over a
/// zero period, where `∞ · 0` would be NaN); NaN when the window is undefined.
fn rate_limit(x: f64, previous: f64, rate: f64, period: f64) -> f64 {
    if rate == f64::INFINITY && period >= 0.0 && !previous.is_nan() {
        return x;
    }
    let step = rate * period;
    clamp_total(x, previous - step, previous + step)
}

/// A robot model: the plant dynamics, its output point `h`, and the input that
/// linearizes it to `ḧ = υ` (eq. 14 for the unicycle).
///
/// # Requirements
/// - [`derivative`](Self::derivative) is the model's `Ẋ = f(X, command) + δ`, with the
///   additive disturbance `δ` (the slip, castor and tool terms of (7)), one entry per
///   state component.
/// - [`linearizing_input`](Self::linearizing_input) must be the exact inverse of the
///   model: feeding its command into `derivative` with `δ = 0` gives `ḧ = υ`. The
///   conformance suite (`testing`) checks this to 1e-9.
/// - State slices have length [`state_dim`](Self::state_dim); the first three
///   components are `x, y, ψ` of the output point and heading.
///
/// The trait is object-safe: a formation may mix robot models as `Box<dyn RobotModel>`.
pub trait RobotModel: Send + Sync {
    /// A short name for messages and logs (e.g. "unicycle").
    fn name(&self) -> &str;

    /// Length of the state vector.
    fn state_dim(&self) -> usize;

    /// The state derivative `Ẋ = f(X, command) + δ`. `delta` has `state_dim()` entries
    /// (all zero for the nominal model); `out` receives `state_dim()` entries.
    fn derivative(&self, state: &[f64], command: Command, delta: &[f64], out: &mut [f64]);

    /// The output point `h` and its velocity `ḣ` (eq. 12 for the unicycle).
    fn output(&self, state: &[f64]) -> Output;

    /// The command that makes `ḧ = υ` (`υ` in m/s²) at this state: eq. (14) for the
    /// unicycle. Exact for the nominal model (δ = 0).
    fn linearizing_input(&self, state: &[f64], upsilon: Vector2<f64>) -> Command;

    /// The robot's command limits.
    fn limits(&self) -> &CommandLimits;

    /// Pose and velocities for logs.
    fn telemetry(&self, state: &[f64]) -> Telemetry;

    /// The state with the given pose and velocities (the inverse of
    /// [`telemetry`](Self::telemetry); other state components at rest).
    fn state_from_telemetry(&self, telemetry: &Telemetry, out: &mut [f64]);

    /// Whether the robot has a lateral velocity: it takes the command `v_ref` and
    /// reports `v` in its [`Telemetry`] (omnidirectional robots). Default: no.
    fn lateral(&self) -> bool {
        false
    }
}

impl<R: RobotModel + ?Sized> RobotModel for Box<R> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn state_dim(&self) -> usize {
        (**self).state_dim()
    }
    #[inline]
    fn derivative(&self, state: &[f64], command: Command, delta: &[f64], out: &mut [f64]) {
        (**self).derivative(state, command, delta, out)
    }
    #[inline]
    fn output(&self, state: &[f64]) -> Output {
        (**self).output(state)
    }
    #[inline]
    fn linearizing_input(&self, state: &[f64], upsilon: Vector2<f64>) -> Command {
        (**self).linearizing_input(state, upsilon)
    }
    fn limits(&self) -> &CommandLimits {
        (**self).limits()
    }
    fn telemetry(&self, state: &[f64]) -> Telemetry {
        (**self).telemetry(state)
    }
    fn state_from_telemetry(&self, telemetry: &Telemetry, out: &mut [f64]) {
        (**self).state_from_telemetry(telemetry, out)
    }
    fn lateral(&self) -> bool {
        (**self).lateral()
    }
}
