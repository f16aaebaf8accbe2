//! The plant side: one robot with a velocity-input dynamic model and an output point `h`.
//!
//! The paper's unicycle (7) lives in the `robots` crate. What the rest of the library
//! needs from any robot model is split into small capability traits, each stating its own
//! requirements:
//!
//! | trait | methods | who needs it |
//! |---|---|---|
//! | [`StateSpace`] | `name`, `state_dim` | everyone: the layout of the state vector |
//! | [`Dynamics`] | `derivative` | the [`Simulator`](crate::Simulator) (the plant, eq. 7) |
//! | [`OutputLinearization`] | `output`, `linearizing_input`, `limits` | the controller (12), (14), (31) and the [`Actuator`](crate::Actuator) |
//! | [`TelemetryMap`] | `telemetry`, `state_from_telemetry`, `lateral` | the [`ControlLoop`](crate::ControlLoop), sensors and logs |
//!
//! [`RobotModel`] is all four at once; it is implemented automatically for every type
//! that implements them, and is what a scenario's fleet (`Box<dyn RobotModel>`) holds.
//! `formation_core::testing::check_robot` (feature `testing`) verifies every
//! requirement below that can be checked from outside.
//!
//! # Example
//! A double integrator in the plane, commanded by its acceleration:
//! ```
//! use formation_core::nalgebra::Vector2;
//! use formation_core::{Command, CommandLimits, Dynamics, Output, OutputLinearization};
//! use formation_core::{RobotModel, StateSpace, Telemetry, TelemetryMap};
//!
//! /// State `[x, y, ψ, ẋ, ẏ]`; the command is the acceleration `(u_ref, w_ref) = ḧ`.
//! struct Point(CommandLimits);
//!
//! impl StateSpace for Point {
//!     fn name(&self) -> &str { "point" }
//!     fn state_dim(&self) -> usize { 5 }
//! }
//! impl Dynamics for Point {
//!     fn derivative(&self, s: &[f64], c: Command, d: &[f64], out: &mut [f64]) {
//!         let f = [s[3], s[4], 0.0, c.u_ref, c.w_ref];
//!         for k in 0..5 { out[k] = f[k] + d[k]; }
//!     }
//! }
//! impl OutputLinearization for Point {
//!     fn output(&self, s: &[f64]) -> Output {
//!         Output { h: Vector2::new(s[0], s[1]), h_dot: Vector2::new(s[3], s[4]) }
//!     }
//!     fn linearizing_input(&self, _s: &[f64], v: Vector2<f64>) -> Command { Command::new(v.x, v.y) }
//!     fn limits(&self) -> &CommandLimits { &self.0 }
//! }
//! impl TelemetryMap for Point {
//!     fn telemetry(&self, s: &[f64]) -> Telemetry {
//!         Telemetry { x: s[0], y: s[1], psi: s[2], u: s[3], w: s[4], v: 0.0 }
//!     }
//!     fn state_from_telemetry(&self, t: &Telemetry, out: &mut [f64]) {
//!         out.copy_from_slice(&[t.x, t.y, t.psi, t.u, t.w]);
//!     }
//! }
//!
//! // the four capabilities make a RobotModel, usable as a trait object
//! let fleet: Vec<Box<dyn RobotModel>> = vec![Box::new(Point(CommandLimits::unbounded()))];
//! assert_eq!(fleet[0].state_dim(), 5);
//! ```

use crate::error::ParameterError;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// The velocity references sent to a robot's own low-level controller.
///
/// For a unicycle: `u_ref` forward speed [m/s], `w_ref` angular speed [rad/s];
/// `v_ref` (lateral speed [m/s]) is used only by omnidirectional robots and is 0 otherwise.
///
/// Laid out as its three fields in order (`repr(C)`), so that a slice of commands is a
/// slice of numbers (the control loop's finiteness test reads it so).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[repr(C)]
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
///
/// Laid out as its six fields in order (`repr(C)`), so that a slice of measurements is
/// a slice of numbers (the control loop's finiteness test reads it so).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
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
    #[inline]
    pub fn apply(&self, cmd: Command, previous: Option<Command>, period: f64) -> (Command, bool) {
        let rate = |r: Option<f64>| (r.unwrap_or(0.0), r.is_some());
        limit_command(
            [self.u_max, self.w_max, self.v_max],
            [rate(self.du_max), rate(self.dw_max)],
            cmd,
            previous,
            period,
        )
    }
}

/// [`CommandLimits::apply`] on the limits' numbers: the speed limits `[u_max, ω_max,
/// v_max]` and the rate limits of u and ω as `(value, whether set)`. The one expression
/// of the limits, which `apply` and the actuator's loop over columns of limits both run;
/// a rate limit that is not set is computed and not taken (a select, not a branch, so
/// that a loop over robots vectorizes).
#[inline(always)]
pub(crate) fn limit_command(
    speeds: [f64; 3],
    rates: [(f64, bool); 2],
    cmd: Command,
    previous: Option<Command>,
    period: f64,
) -> (Command, bool) {
    let [u_max, w_max, v_max] = speeds;
    let mut out = Command {
        u_ref: clamp_total(cmd.u_ref, -u_max, u_max),
        w_ref: clamp_total(cmd.w_ref, -w_max, w_max),
        v_ref: clamp_total(cmd.v_ref, -v_max, v_max),
    };
    if let Some(prev) = previous {
        let [(du, has_du), (dw, has_dw)] = rates;
        let u = rate_limit(out.u_ref, prev.u_ref, du, period);
        let w = rate_limit(out.w_ref, prev.w_ref, dw, period);
        out.u_ref = if has_du { u } else { out.u_ref };
        out.w_ref = if has_dw { w } else { out.w_ref };
    }
    // NaN != NaN, so a NaN result counts as active
    let active = out != cmd;
    (out, active)
}

/// `x` clamped to `[lo, hi]`; NaN if `x` is NaN or the interval is empty or NaN
/// (where `f64::clamp` panics).
#[inline(always)]
fn clamp_total(x: f64, lo: f64, hi: f64) -> f64 {
    // f64::clamp without its assertion (checked here): a NaN x stays NaN
    let v = if x < lo { lo } else { x };
    let v = if v > hi { hi } else { v };
    if lo <= hi { v } else { f64::NAN }
}

/// `x` within `rate · period` of `previous`. An infinite rate is no limit (even over a
/// zero period, where `∞ · 0` would be NaN); NaN when the window is undefined.
#[inline(always)]
fn rate_limit(x: f64, previous: f64, rate: f64, period: f64) -> f64 {
    let step = rate * period;
    let limited = clamp_total(x, previous - step, previous + step);
    // a select, not a branch, so that the actuator's loop over the robots vectorizes
    if rate == f64::INFINITY && period >= 0.0 && !previous.is_nan() {
        x
    } else {
        limited
    }
}

/// The identity of a robot model and the layout of its state vector: what every
/// consumer of a model needs.
///
/// # Requirements
/// - [`name`](Self::name) is a short, non-empty name for messages and logs.
/// - [`state_dim`](Self::state_dim) is the length `N ≥ 3` of the state vector `X`, the
///   same for the life of the value. Every state slice passed to the other traits'
///   methods has exactly `N` entries, in SI units.
/// - The first three state components are `x`, `y` \[m\] of the output point `h` and the
///   heading `ψ` \[rad\]; the others (velocities, actuator states, …) are the model's own.
///
/// The conformance check verifies `N ≥ 3` and that `x, y` are the output point (through
/// [`TelemetryMap`] and [`OutputLinearization`]).
pub trait StateSpace: Send + Sync {
    /// A short name for messages and logs (e.g. "unicycle").
    fn name(&self) -> &str;

    /// Length `N` of the state vector.
    fn state_dim(&self) -> usize;
}

/// What the [`Simulator`](crate::Simulator) needs: the plant dynamics `Ẋ = f(X, command) + δ`.
///
/// # Requirements
/// - [`derivative`](Self::derivative) writes all `N` entries of `out`, the time derivative
///   of each state component (its unit per second), given `state` and `delta` of length `N`
///   (`N` = [`state_dim`](StateSpace::state_dim)).
/// - The disturbance enters additively: `derivative(X, c, δ) = derivative(X, c, 0) + δ`
///   (`δ` is the slip, castor and tool term of (7); all zero for the nominal model).
/// - It is a pure function of its arguments (the simulator evaluates it at the four RK4
///   stages of every step), finite for finite inputs, and never panics on them.
/// - The command is held (zero-order hold): the model reads `u_ref`, `w_ref` and, only if
///   [`lateral`](TelemetryMap::lateral), `v_ref`.
///
/// The conformance check verifies that every entry is written and finite, the additive
/// `δ`, and (with [`TelemetryMap::lateral`] false) that `v_ref` has no effect.
pub trait Dynamics: StateSpace {
    /// The state derivative `Ẋ = f(X, command) + δ` (eq. 7 for the unicycle). `delta` has
    /// `state_dim()` entries (all zero for the nominal model); `out` receives
    /// `state_dim()` entries.
    fn derivative(&self, state: &[f64], command: Command, delta: &[f64], out: &mut [f64]);

    /// Eq. (7) for a whole fleet of this model at once: robot `i`'s state is the `i`-th
    /// run of [`state_dim`](StateSpace::state_dim) entries of `states` (the stacked state
    /// (26)), its command `commands[i]`, its `δ` the same run of `delta` (zero for the
    /// nominal model), its derivative the same run of `out`. The simulator's RK4 stages
    /// call this once per stage, so a fleet costs one call, not one per robot.
    ///
    /// The default loops over [`derivative`](Self::derivative); a model overrides it to
    /// evaluate many robots in one pass (the unicycle does, without per-robot offsets and
    /// bounds checks). An override must equal the loop to the last bit (the conformance
    /// suite checks it: `check_fleet_derivative`).
    ///
    /// `states`, `delta` and `out` have `Σ state_dim` entries and `commands` one per robot
    /// (the simulator guarantees it); a shorter slice ends the loop early.
    fn fleet_derivative(
        robots: &[Self],
        states: &[f64],
        commands: &[Command],
        delta: &[f64],
        out: &mut [f64],
    ) where
        Self: Sized,
    {
        fleet_derivative_loop(robots, states, commands, delta, out);
    }

    /// One classical RK4 step ([`crate::integrate`]: its formula, in its order) of the
    /// nominal model (δ = 0) over `h` \[s\] with `command` held (zero-order hold): on
    /// return `state` holds the state `h` later. `scratch` has at least
    /// [`HELD_RK4_SCRATCH`]` · state_dim()` values.
    ///
    /// The model is autonomous between commands, so one robot's step is its rows of the
    /// fleet's stacked step: the simulator integrates a fleet without disturbance this
    /// way ([`fleet_rk4_step`](Self::fleet_rk4_step)), one call per robot and step
    /// instead of four derivative calls. The default is [`rk4_step_held_default`]; an
    /// override (the unicycle's evaluates its four stages in registers) must equal it to
    /// the last bit (`check_fleet_derivative` checks it).
    fn rk4_step_held(&self, state: &mut [f64], command: Command, h: f64, scratch: &mut [f64]) {
        rk4_step_held_default(self, state, command, h, scratch);
    }

    /// One RK4 step of the whole fleet's nominal model (δ = 0) over `h` \[s\] with the
    /// commands held: robot `i`'s state is the `i`-th run of
    /// [`state_dim`](StateSpace::state_dim) entries of `states`, updated in place.
    /// `scratch` has at least [`HELD_RK4_SCRATCH`]` · states.len()` values.
    ///
    /// The default is [`fleet_rk4_step_stacked`]: the stacked step of
    /// [`rk4_step`](crate::rk4_step) over [`fleet_derivative`](Self::fleet_derivative)
    /// (so a model's own `fleet_derivative` serves here too), which the simulator takes
    /// with a disturbance as well. A fleet of boxed models steps each robot with its
    /// [`rk4_step_held`](Self::rk4_step_held) instead ([`fleet_rk4_step_each`]: one
    /// virtual call per robot and step, not four), and the unicycle overrides it with
    /// whole groups of robots in vector registers. Any override must equal the stacked
    /// step to the last bit (`check_fleet_derivative` checks it).
    fn fleet_rk4_step(
        robots: &[Self],
        states: &mut [f64],
        commands: &[Command],
        h: f64,
        scratch: &mut [f64],
    ) where
        Self: Sized,
    {
        fleet_rk4_step_stacked(robots, states, commands, h, scratch);
    }
}

/// Scratch of [`Dynamics::rk4_step_held`], in state-sized slices: the four RK4 stages,
/// the stage state and a zero `δ`.
pub const HELD_RK4_SCRATCH: usize = crate::integrate::RK4_SCRATCH + 1;

/// The default of [`Dynamics::rk4_step_held`]: [`rk4_step`](crate::rk4_step) of
/// [`Dynamics::derivative`] with `δ = 0` and `command` held.
///
/// # Panics
/// `scratch` shorter than [`HELD_RK4_SCRATCH`]` · state.len()`.
pub fn rk4_step_held_default<R: Dynamics + ?Sized>(
    robot: &R,
    state: &mut [f64],
    command: Command,
    h: f64,
    scratch: &mut [f64],
) {
    rk4_step_zero_delta(state, h, scratch, |x, zero, out| {
        robot.derivative(x, command, zero, out)
    });
}

/// [`rk4_step`](crate::rk4_step) of `x` over `h` for the derivative `f(x, δ, out)` of an
/// autonomous system with `δ = 0`: the first `x.len()` values of `scratch` hold the zero
/// `δ`, the rest the RK4 scratch.
fn rk4_step_zero_delta(
    x: &mut [f64],
    h: f64,
    scratch: &mut [f64],
    mut f: impl FnMut(&[f64], &[f64], &mut [f64]),
) {
    let (zero, rest) = scratch.split_at_mut(x.len());
    zero.fill(0.0);
    let zero = &*zero;
    crate::integrate::rk4_step(|_, y, out| f(y, zero, out), 0.0, h, x, rest);
}

/// [`Dynamics::fleet_rk4_step`] robot by robot: [`Dynamics::rk4_step_held`] for each
/// robot in turn (a shorter slice ends the loop early), bit for bit the stacked step.
/// What a fleet of boxed models takes.
pub fn fleet_rk4_step_each<R: Dynamics>(
    robots: &[R],
    states: &mut [f64],
    commands: &[Command],
    h: f64,
    scratch: &mut [f64],
) {
    for ((r, rg), &c) in state_ranges(robots).zip(commands) {
        let Some(s) = states.get_mut(rg) else {
            return;
        };
        r.rk4_step_held(s, c, h, scratch);
    }
}

/// Each robot of `robots` with its range in the fleet's stacked vectors (robot `i`'s is
/// the `i`-th run of [`state_dim`](StateSpace::state_dim) entries): the offsets of the
/// per-robot loops, one `state_dim` call per robot.
fn state_ranges<R: StateSpace>(robots: &[R]) -> impl Iterator<Item = (&R, Range<usize>)> {
    robots.iter().scan(0, |at, r| {
        let rg = *at..*at + r.state_dim();
        *at = rg.end;
        Some((r, rg))
    })
}

/// The default and reference of [`Dynamics::fleet_rk4_step`]: one
/// [`rk4_step`](crate::rk4_step) of the stacked state with [`Dynamics::fleet_derivative`]
/// and `δ = 0`. `scratch` has [`HELD_RK4_SCRATCH`]` · states.len()` values.
///
/// # Panics
/// `scratch` too short.
pub fn fleet_rk4_step_stacked<R: Dynamics>(
    robots: &[R],
    states: &mut [f64],
    commands: &[Command],
    h: f64,
    scratch: &mut [f64],
) {
    rk4_step_zero_delta(states, h, scratch, |x, zero, out| {
        R::fleet_derivative(robots, x, commands, zero, out)
    });
}

/// The default of [`Dynamics::fleet_derivative`]: one [`Dynamics::derivative`] call per
/// robot. Public so that an override can fall back on it and a test compare with it.
pub fn fleet_derivative_loop<R: Dynamics>(
    robots: &[R],
    states: &[f64],
    commands: &[Command],
    delta: &[f64],
    out: &mut [f64],
) {
    for ((r, rg), &c) in state_ranges(robots).zip(commands) {
        let (Some(s), Some(d)) = (states.get(rg.clone()), delta.get(rg.clone())) else {
            return;
        };
        let Some(o) = out.get_mut(rg) else {
            return;
        };
        r.derivative(s, c, d, o);
    }
}

/// What the controller needs: the output point `h`, the input that linearizes the model to
/// `ḧ = υ` (eq. 14 for the unicycle), and the limits its commands are clamped to.
///
/// # Requirements
/// - [`output`](Self::output) gives `h` \[m\] and `ḣ` [m/s] as functions of the state alone
///   (eqs. 12, 26), smooth in it. Where the type also implements [`Dynamics`], `ḣ` is the
///   rate of change of `h` along the model's own `Ẋ` (δ = 0).
/// - [`linearizing_input`](Self::linearizing_input) is the exact inverse of the nominal
///   model: feeding its command for `υ` [m/s²] into [`Dynamics::derivative`] with `δ = 0`
///   gives `ḧ = υ`, for every state off the model's documented singular set (e.g. `a = 0`
///   for the unicycle). It is finite there and never panics. Without a lateral velocity
///   ([`TelemetryMap::lateral`] false) its `v_ref` is 0.
/// - [`limits`](Self::limits) pass [`CommandLimits::validate`] and do not change.
///
/// The conformance check verifies `ḣ` against a central difference of `h` along `Ẋ`,
/// `ḧ = υ` to 1e-7 (ḧ by a central difference of `ḣ` along `Ẋ`, independent of the model's
/// algebra), the limits, and that limited commands stay within them.
pub trait OutputLinearization: StateSpace {
    /// The output point `h` and its velocity `ḣ` (eq. 12 for the unicycle).
    fn output(&self, state: &[f64]) -> Output;

    /// The command that makes `ḧ = υ` (`υ` in m/s²) at this state: eq. (14) for the
    /// unicycle. Exact for the nominal model (δ = 0).
    fn linearizing_input(&self, state: &[f64], upsilon: Vector2<f64>) -> Command;

    /// The robot's command limits (applied by the [`Actuator`](crate::Actuator) to every
    /// command sent).
    fn limits(&self) -> &CommandLimits;

    /// The stacked outputs (26) of a whole fleet of this model: `ξ = [h¹; …; hⁿ]` \[m\]
    /// into `xi` and `ξ̇ = [ḣ¹; …; ḣⁿ]` [m/s] into `xi_dot` (two entries per robot), robot
    /// `i`'s state being the `i`-th run of [`state_dim`](StateSpace::state_dim) entries
    /// of `states`. The controller calls it once per period.
    ///
    /// The default loops over [`output`](Self::output) ([`fleet_outputs_loop`]); a model
    /// overrides it to evaluate many robots in one pass (the unicycle does, in vector
    /// groups). An override must equal the loop to the last bit (the conformance suite's
    /// `check_fleet_derivative` checks it). A shorter slice ends the loop early.
    fn fleet_outputs(robots: &[Self], states: &[f64], xi: &mut [f64], xi_dot: &mut [f64])
    where
        Self: Sized,
    {
        fleet_outputs_loop(robots, states, xi, xi_dot);
    }

    /// Eq. (14) for a whole fleet of this model: robot `i`'s command for
    /// `υ_i = (mu[2i], mu[2i+1])` [m/s²] at its state (the `i`-th run of
    /// [`state_dim`](StateSpace::state_dim) entries of `states`) into `out[i]`. The
    /// controller calls it once per period.
    ///
    /// The default loops over [`linearizing_input`](Self::linearizing_input)
    /// ([`fleet_linearizing_input_loop`]); an override must equal the loop to the last bit
    /// (checked by the conformance suite's `check_fleet_derivative`). A shorter slice ends
    /// the loop early.
    fn fleet_linearizing_input(robots: &[Self], states: &[f64], mu: &[f64], out: &mut [Command])
    where
        Self: Sized,
    {
        fleet_linearizing_input_loop(robots, states, mu, out);
    }
}

/// The default of [`OutputLinearization::fleet_outputs`]: one
/// [`output`](OutputLinearization::output) call per robot. Public so that an override can
/// fall back on it and a test compare with it.
pub fn fleet_outputs_loop<R: OutputLinearization>(
    robots: &[R],
    states: &[f64],
    xi: &mut [f64],
    xi_dot: &mut [f64],
) {
    let rows = xi.chunks_exact_mut(2).zip(xi_dot.chunks_exact_mut(2));
    for ((r, rg), (h, h_dot)) in state_ranges(robots).zip(rows) {
        let Some(s) = states.get(rg) else {
            return;
        };
        let o = r.output(s);
        h.copy_from_slice(&[o.h.x, o.h.y]);
        h_dot.copy_from_slice(&[o.h_dot.x, o.h_dot.y]);
    }
}

/// The default of [`OutputLinearization::fleet_linearizing_input`]: one
/// [`linearizing_input`](OutputLinearization::linearizing_input) call per robot. Public so
/// that an override can fall back on it and a test compare with it.
pub fn fleet_linearizing_input_loop<R: OutputLinearization>(
    robots: &[R],
    states: &[f64],
    mu: &[f64],
    out: &mut [Command],
) {
    for (((r, rg), ups), c) in state_ranges(robots).zip(mu.chunks_exact(2)).zip(out) {
        let Some(s) = states.get(rg) else {
            return;
        };
        *c = r.linearizing_input(s, Vector2::new(ups[0], ups[1]));
    }
}

/// What the [`ControlLoop`](crate::ControlLoop), sensors and logs need: the map between
/// the model's state and what a real robot reports, a [`Telemetry`].
///
/// # Requirements
/// - [`telemetry`](Self::telemetry) reads `x`, `y` of the output point `h` (the same point
///   as [`OutputLinearization::output`]), the heading ψ \[rad\], the forward and angular
///   velocities `u` [m/s], `ω` [rad/s] and, only when [`lateral`](Self::lateral), the
///   lateral velocity `v` [m/s] (0 otherwise).
/// - [`state_from_telemetry`](Self::state_from_telemetry) is its inverse: it writes all `N`
///   entries of `out` (components a telemetry does not carry at rest, 0), and
///   `telemetry(state_from_telemetry(t)) = t` for every `t` it could have produced.
/// - [`lateral`](Self::lateral) says whether the robot has a lateral velocity channel:
///   its commands' `v_ref` is meaningful (the control protocol sends it) and its telemetry
///   reports `v`. When false, `v_ref` is ignored by [`Dynamics::derivative`], is 0 in every
///   [`OutputLinearization::linearizing_input`], and `v` is 0 in every telemetry.
///
/// The conformance check verifies the round trip, that `x, y` are `h`, that every entry is
/// written, and the three consequences of `lateral() == false`.
pub trait TelemetryMap: StateSpace {
    /// Pose and velocities for logs and for the measurements of real robots.
    fn telemetry(&self, state: &[f64]) -> Telemetry;

    /// The state with the given pose and velocities (the inverse of
    /// [`telemetry`](Self::telemetry); other state components at rest).
    fn state_from_telemetry(&self, telemetry: &Telemetry, out: &mut [f64]);

    /// Whether the robot has a lateral velocity channel: it takes the command `v_ref` and
    /// reports `v` in its [`Telemetry`] (omnidirectional robots). Default: no.
    fn lateral(&self) -> bool {
        false
    }

    /// The telemetry of a whole fleet of this model: robot `i`'s of its state (the `i`-th
    /// run of [`state_dim`](StateSpace::state_dim) entries of `states`) into `out[i]`.
    /// The simulator calls it once per control period.
    ///
    /// The default loops over [`telemetry`](Self::telemetry)
    /// ([`fleet_telemetry_loop`]); an override (the unicycle's writes each robot's
    /// telemetry in place) must equal the loop exactly (the conformance suite's
    /// `check_fleet_methods` checks it). A shorter slice ends the loop early.
    fn fleet_telemetry(robots: &[Self], states: &[f64], out: &mut [Telemetry])
    where
        Self: Sized,
    {
        fleet_telemetry_loop(robots, states, out);
    }

    /// The inverse of [`fleet_telemetry`](Self::fleet_telemetry): robot `i`'s state of
    /// `telemetry[i]` into the `i`-th run of [`state_dim`](StateSpace::state_dim)
    /// entries of `out`. The control loop calls it once per period, after it has checked
    /// that every measurement is finite.
    ///
    /// The default loops over [`state_from_telemetry`](Self::state_from_telemetry)
    /// ([`fleet_state_from_telemetry_loop`]); an override must equal the loop exactly
    /// (checked by `check_fleet_methods`). A shorter slice ends the loop early.
    fn fleet_state_from_telemetry(robots: &[Self], telemetry: &[Telemetry], out: &mut [f64])
    where
        Self: Sized,
    {
        fleet_state_from_telemetry_loop(robots, telemetry, out);
    }
}

/// The default of [`TelemetryMap::fleet_telemetry`]: one
/// [`telemetry`](TelemetryMap::telemetry) call per robot. Public so that an override can
/// fall back on it and a test compare with it.
pub fn fleet_telemetry_loop<R: TelemetryMap>(robots: &[R], states: &[f64], out: &mut [Telemetry]) {
    for ((r, rg), tel) in state_ranges(robots).zip(out) {
        let Some(s) = states.get(rg) else {
            return;
        };
        *tel = r.telemetry(s);
    }
}

/// The default of [`TelemetryMap::fleet_state_from_telemetry`]: one
/// [`state_from_telemetry`](TelemetryMap::state_from_telemetry) call per robot. Public so
/// that an override can fall back on it and a test compare with it.
pub fn fleet_state_from_telemetry_loop<R: TelemetryMap>(
    robots: &[R],
    telemetry: &[Telemetry],
    out: &mut [f64],
) {
    for ((r, rg), tel) in state_ranges(robots).zip(telemetry) {
        let Some(s) = out.get_mut(rg) else {
            return;
        };
        r.state_from_telemetry(tel, s);
    }
}

/// A complete robot model: the plant dynamics, its output point `h`, the input that
/// linearizes it to `ḧ = υ` (eq. 14 for the unicycle), and its telemetry — the four
/// capability traits [`StateSpace`], [`Dynamics`], [`OutputLinearization`] and
/// [`TelemetryMap`] at once.
///
/// Implemented automatically for every type that implements the four; never implement it
/// by hand. The requirements are those of the four traits.
///
/// The trait is object-safe: a formation may mix robot models as `Box<dyn RobotModel>`.
pub trait RobotModel: Dynamics + OutputLinearization + TelemetryMap {}

impl<R: Dynamics + OutputLinearization + TelemetryMap + ?Sized> RobotModel for R {}

impl<R: StateSpace + ?Sized> StateSpace for Box<R> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn state_dim(&self) -> usize {
        (**self).state_dim()
    }
}

impl<R: Dynamics + ?Sized> Dynamics for Box<R> {
    #[inline]
    fn derivative(&self, state: &[f64], command: Command, delta: &[f64], out: &mut [f64]) {
        (**self).derivative(state, command, delta, out)
    }
    #[inline]
    fn rk4_step_held(&self, state: &mut [f64], command: Command, h: f64, scratch: &mut [f64]) {
        (**self).rk4_step_held(state, command, h, scratch)
    }
    /// Robot by robot ([`fleet_rk4_step_each`]): a boxed fleet's `fleet_derivative` is the
    /// loop of virtual calls, so one call per robot and step beats four.
    fn fleet_rk4_step(
        robots: &[Self],
        states: &mut [f64],
        commands: &[Command],
        h: f64,
        scratch: &mut [f64],
    ) {
        fleet_rk4_step_each(robots, states, commands, h, scratch);
    }
}

impl<R: OutputLinearization + ?Sized> OutputLinearization for Box<R> {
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
}

impl<R: TelemetryMap + ?Sized> TelemetryMap for Box<R> {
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
