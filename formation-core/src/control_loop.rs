//! The control loop that drives real robots: each control period, measured robot states
//! in, velocity commands out, with the call order enforced.
//!
//! # Math
//! One period at time `t` evaluates the centralized controller: the formation state
//! `z¹ = φ₁(ξ)`, `z² = J(ξ)ξ̇` (27, 38) from the measured output points, the commanded
//! accelerations `μ` of eq. (31), and per robot the linearizing input (14), then clamps
//! each command to the robot's [`CommandLimits`] (speed limits, and
//! rate limits over the time elapsed since the previous command).
//!
//! The [`Simulator`](crate::Simulator)'s control stage is a `ControlLoop`: each control
//! period it calls [`update`](ControlLoop::update) with the simulated (noisy, possibly
//! delayed) [`Telemetry`] of its robots and sends the commands it returns, so a simulated
//! run and a real robot driven through this loop compute the same commands by
//! construction. (The simulator's rate limits use the nominal period rather than the
//! measured elapsed time: see [`Elapsed`].)
//!
//! # Call order
//! A period is `begin(t)`, then `measure(i, …)` once for every robot `i`, then
//! `compute()`; [`ControlLoop::update`] does all three. Times must be finite and increase
//! strictly from one accepted period to the next. Calling out of order, measuring a robot
//! twice, a missing robot, a non-finite value or a time that does not increase is a
//! [`ControlLoopError`], never silently accepted. After an error in `compute` (the
//! desired trajectory is not finite, the robots left the formation map's domain, or the
//! computed command is not finite) the period is dropped and the loop waits for the next
//! `begin`; [`ControlLoop::abort`] drops a period by hand.
//!
//! # A rejected period changes nothing
//! Only a period that produces commands changes the loop: its commands become the
//! previous commands of the rate limits, its time the time the next period must exceed
//! and the start of the next elapsed interval, and its saturation flags, z¹, z¹_d and
//! unsaturated commands what the accessors report. A period that fails anywhere (in
//! `begin`, `measure` or `compute`), or is aborted, leaves all of that exactly as it was,
//! so the next valid period gives, bit for bit, what it would have given had the failed
//! one never been tried. In particular a period whose computed command is not finite
//! (e.g. a measured ω of 1e160) is a [`ControlLoopError::NonFiniteCommand`], and a NaN
//! never reaches a robot or the rate limits.
//!
//! [`ControlLoop::reset`] forgets the previous commands and times (the loop is as
//! freshly built), e.g. after a time that was accepted but was wrong (t = 1e308 makes
//! every later time "not increasing").
//!
//! No method allocates after construction.
//!
//! # Safety filter
//! [`ControlLoop::with_safety`] puts a [`SafetyStage`] between (31) and (14): each
//! period the nominal `υ_nom = μ` goes through a [`SafetyFilter`] (which keeps the robots'
//! bodies apart and off the obstacles within the limits the loop applies) and the
//! commands are (14) of the filtered `υ`. The simulator and `formation control` both use
//! it this way. A filter failure is a [`ControlLoopError::Safety`] (no command); slack
//! and deadlocks are recorded in the stage's [`SafetyMonitor`] with their times and
//! robots.
//!
//! # Example
//! ```
//! use formation_core::control_loop::{ControlLoop, LoopConfig};
//! use formation_core::{CentralizedController, Gains, PerComponent, Profile, Telemetry};
//! # use formation_core::{Component, ComponentKind, FormationError, FormationMap, Real};
//! # use formation_core::{Command, CommandLimits, Output, StateSpace, Dynamics, OutputLinearization, TelemetryMap};
//! # use formation_core::nalgebra::Vector2;
//! # /// Two robots, z¹ = [x1, y1, x2 − x1, y2 − y1] (a linear map).
//! # struct Offset;
//! # impl FormationMap for Offset {
//! #     fn robot_count(&self) -> usize { 2 }
//! #     fn components(&self) -> Vec<Component> {
//! #         ["x1", "y1", "dx", "dy"].iter().map(|n| Component::new(*n, ComponentKind::Position)).collect()
//! #     }
//! #     fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
//! #         z[0] = xi[0]; z[1] = xi[1]; z[2] = xi[2] - xi[0]; z[3] = xi[3] - xi[1]; Ok(())
//! #     }
//! #     fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
//! #         xi[0] = z[0]; xi[1] = z[1]; xi[2] = z[0] + z[2]; xi[3] = z[1] + z[3]; Ok(())
//! #     }
//! # }
//! # /// A double integrator in the plane, state [x, y, psi, vx, vy], command = acceleration.
//! # struct Point(CommandLimits);
//! # impl StateSpace for Point {
//! #     fn name(&self) -> &str { "point" }
//! #     fn state_dim(&self) -> usize { 5 }
//! # }
//! # impl Dynamics for Point {
//! #     fn derivative(&self, s: &[f64], c: Command, d: &[f64], out: &mut [f64]) {
//! #         out[0] = s[3] + d[0]; out[1] = s[4] + d[1]; out[2] = 0.0; out[3] = c.u_ref; out[4] = c.w_ref;
//! #     }
//! # }
//! # impl OutputLinearization for Point {
//! #     fn output(&self, s: &[f64]) -> Output {
//! #         Output { h: Vector2::new(s[0], s[1]), h_dot: Vector2::new(s[3], s[4]) }
//! #     }
//! #     fn linearizing_input(&self, _s: &[f64], v: Vector2<f64>) -> Command { Command::new(v.x, v.y) }
//! #     fn limits(&self) -> &CommandLimits { &self.0 }
//! # }
//! # impl TelemetryMap for Point {
//! #     fn telemetry(&self, s: &[f64]) -> Telemetry { Telemetry { x: s[0], y: s[1], psi: s[2], u: s[3], w: s[4], v: 0.0 } }
//! #     fn state_from_telemetry(&self, t: &Telemetry, out: &mut [f64]) { out.copy_from_slice(&[t.x, t.y, t.psi, t.u, t.w]); }
//! # }
//! // A controller built in code: robots, formation map, gains K1, K2 and z¹_d(t) of (31).
//! let desired = PerComponent(vec![
//!     Profile::ConstantRate { value: 0.0, rate: 0.0 },
//!     Profile::ConstantRate { value: 0.0, rate: 0.0 },
//!     Profile::ConstantRate { value: -1.0, rate: 0.0 },
//!     Profile::ConstantRate { value: 0.0, rate: 0.0 },
//! ]);
//! let robots = vec![Point(CommandLimits::speeds(2.0, 2.0)), Point(CommandLimits::speeds(2.0, 2.0))];
//! let controller = CentralizedController::new(
//!     robots, Offset, Gains::Diagonal(vec![1.0; 4]), Gains::Diagonal(vec![2.0; 4]), Box::new(desired),
//! )?;
//! let mut control = ControlLoop::new(controller, LoopConfig { control_period: 0.1, saturate: true })?;
//!
//! // Each control period: the measured states and the time in, the commands out.
//! let measured = [
//!     Telemetry { x: 0.2, y: 0.1, psi: 0.0, u: 0.0, w: 0.0, v: 0.0 },
//!     Telemetry { x: -0.5, y: 0.3, psi: 0.0, u: 0.0, w: 0.0, v: 0.0 },
//! ];
//! let commands = control.update(0.0, &measured)?;
//! assert_eq!(commands.len(), 2);
//! // Robot 1 is 0.2 m ahead of x1_d = 0 and at rest: (31) gives μ = K1 z̃¹ = −0.2 m/s².
//! assert!((commands[0].u_ref + 0.2).abs() < 1e-12);
//!
//! // The same period step by step; the order is enforced.
//! control.begin(0.1)?;
//! control.measure(0, &measured[0])?;
//! assert!(control.compute().is_err()); // robot 2 (index 1) not measured yet
//! control.measure(1, &measured[1])?;
//! let commands = control.compute()?;
//! assert_eq!(commands.len(), 2);
//! assert!(control.begin(0.1).is_err()); // time must increase
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::actuator::{Actuator, Elapsed};
use crate::controller::CentralizedController;
use crate::error::{FormationError, ParameterError, StepError, require_positive};
use crate::formation_map::{Component, FormationMap};
use crate::io::Num;
use crate::robot_model::{Command, CommandLimits, RobotModel, Telemetry};
use crate::safety::{
    Body, DeadlockConfig, GeometryError, Obstacle, SafetyError, SafetyFilter, SafetyInput,
    SafetyMonitor, SafetyReport, SafetyRobot,
};
use nalgebra::Vector2;
use std::fmt;
use thiserror::Error;

/// Timing and actuation of a [`ControlLoop`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// The nominal control period T \[s\] (> 0). Rate limits use the time actually elapsed
    /// since the previous command; T is used for the first command of a run.
    pub control_period: f64,
    /// Clamp commands to each robot's [`CommandLimits`].
    pub saturate: bool,
}

/// Where a [`ControlLoop`] is within a control period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Between periods: the next call must be `begin(t)`.
    Idle,
    /// After `begin(t)`: robots are being measured; `compute()` ends the period.
    Measuring,
}

impl fmt::Display for Phase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Phase::Idle => "idle (between periods)",
            Phase::Measuring => "measuring (after begin)",
        })
    }
}

/// A misuse of the [`ControlLoop`] or a failure of one period.
///
/// The `index` fields are 0-based positions in the formation's order of robots (as in
/// [`ControlLoop::measure`]); the messages number robots from 1, as the paper does:
/// index 0 is "robot 1".
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ControlLoopError {
    /// A method called in the wrong phase.
    #[error("`{call}` called while {phase}: {hint}")]
    OutOfOrder {
        /// The method called.
        call: &'static str,
        /// The phase the loop was in.
        phase: Phase,
        /// What to call instead.
        hint: &'static str,
    },
    /// `begin` with a time that is not finite.
    #[error("time t = {} is not finite", Num(*.t))]
    NonFiniteTime {
        /// The time given \[s\].
        t: f64,
    },
    /// `begin` with a time not later than the last accepted period's.
    #[error(
        "time t = {} s does not increase (previous accepted period at t = {} s; reset the loop to start again)",
        Num(*.t),
        Num(*.previous)
    )]
    TimeNotIncreasing {
        /// The time given \[s\].
        t: f64,
        /// The last accepted period's time \[s\].
        previous: f64,
    },
    /// A robot index outside `0..robots`.
    #[error(
        "robot index {index} is out of range: the formation has {robots} robots, indexed from 0 (0..{robots})"
    )]
    RobotIndex {
        /// The index given (0-based).
        index: usize,
        /// The number of robots.
        robots: usize,
    },
    /// A robot measured twice in one period.
    #[error("robot {} was already measured in this period", .index + 1)]
    AlreadyMeasured {
        /// The robot (0-based index).
        index: usize,
    },
    /// A measured value that is NaN or infinite.
    #[error("robot {}: measured {field} = {} is not finite", .index + 1, Num(*.value))]
    NonFinite {
        /// The robot (0-based index).
        index: usize,
        /// `x`, `y`, `psi`, `u` or `w`.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// `compute` before every robot was measured.
    #[error(
        "robot {} has no measurement in this period ({missing} of {robots} missing)",
        .index + 1
    )]
    Missing {
        /// The first robot not measured (0-based index).
        index: usize,
        /// How many are missing.
        missing: usize,
        /// The number of robots.
        robots: usize,
    },
    /// `update` with the wrong number of robot states.
    #[error("{got} robot states given, the formation has {expected} robots")]
    RobotCount {
        /// The number of robots.
        expected: usize,
        /// The number given.
        got: usize,
    },
    /// The measured configuration is outside the formation map's domain.
    #[error("at t = {} s the formation is outside its domain: {source}", Num(*.t))]
    Formation {
        /// The period's time \[s\].
        t: f64,
        /// What the map reported (or the z¹ component that is not finite).
        source: FormationError,
    },
    /// The desired trajectory or one of its first two derivatives is not finite at the
    /// period's time (it overflowed): the controller cannot follow it
    /// ([`StepError::DesiredNotFinite`]). The period is dropped.
    #[error(
        "at t = {} s the desired trajectory is not finite: {what} component {component} = {}",
        Num(*.t),
        Num(*.value)
    )]
    DesiredNotFinite {
        /// The period's time \[s\].
        t: f64,
        /// "z¹_d", "ż¹_d" or "z̈¹_d".
        what: &'static str,
        /// Component (1-based).
        component: usize,
        /// Its value (NaN or infinite).
        value: f64,
    },
    /// The command computed for a robot (eq. 14 with μ of eq. 31, before the limits, or
    /// after them) is NaN or infinite: the measured states are beyond what the
    /// controller can handle in floating point (e.g. ω = 1e160). The period is dropped:
    /// no command is sent and the loop is unchanged.
    #[error(
        "at t = {} s the command of robot {} is not finite ({field} = {}): no command for this period",
        Num(*.t),
        .index + 1,
        Num(*.value)
    )]
    NonFiniteCommand {
        /// The robot (0-based index).
        index: usize,
        /// The period's time \[s\].
        t: f64,
        /// `u_ref`, `w_ref` or `v_ref`.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// The safety filter found no safe command (its QP failed, or its input was
    /// invalid): no command is sent for this period, never an unfiltered or zero one.
    /// The period is dropped.
    #[error("at t = {} s the safety filter failed: {source}", Num(*.t))]
    Safety {
        /// The period's time \[s\].
        t: f64,
        /// What the filter reported.
        source: SafetyError,
    },
}

impl ControlLoopError {
    /// The safety filter's error, if this is one.
    pub fn safety(&self) -> Option<&SafetyError> {
        match self {
            Self::Safety { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// A measurement's fields, in the order of their names in [`TELEMETRY_FIELDS`].
#[inline]
fn telemetry_values(s: &Telemetry) -> [f64; 6] {
    [s.x, s.y, s.psi, s.u, s.w, s.v]
}
const TELEMETRY_FIELDS: [&str; 6] = ["x", "y", "psi", "u", "w", "v"];

/// A command's fields, in the order of their names in [`COMMAND_FIELDS`].
#[inline]
fn command_values(c: &Command) -> [f64; 3] {
    [c.u_ref, c.w_ref, c.v_ref]
}
const COMMAND_FIELDS: [&str; 3] = ["u_ref", "w_ref", "v_ref"];

/// A `repr(C)` struct of `FIELDS` `f64` fields and nothing else: a slice of it is a
/// slice of numbers ([`values`]).
///
/// # Safety
/// Implement it only for such a struct: size `8 · FIELDS`, alignment 8, no padding, every
/// field an `f64`.
unsafe trait F64Fields: Copy {
    const FIELDS: usize;
}

// SAFETY: `Command` is `repr(C)` with the three `f64` fields u_ref, w_ref, v_ref.
unsafe impl F64Fields for Command {
    const FIELDS: usize = 3;
}

// SAFETY: `Telemetry` is `repr(C)` with the six `f64` fields x, y, psi, u, w, v.
unsafe impl F64Fields for Telemetry {
    const FIELDS: usize = 6;
}

/// The fields of `items` as one slice of numbers (`T::FIELDS` per item, in field order).
fn values<T: F64Fields>(items: &[T]) -> &[f64] {
    const {
        assert!(
            size_of::<T>() == T::FIELDS * size_of::<f64>() && align_of::<T>() == align_of::<f64>()
        )
    };
    // SAFETY: by `F64Fields`, `T` is `T::FIELDS` `f64`s without padding (size and
    // alignment asserted above), and every bit pattern of an `f64` is valid; the slice
    // covers exactly the memory of `items`, borrowed for as long as `items`.
    unsafe { std::slice::from_raw_parts(items.as_ptr().cast::<f64>(), T::FIELDS * items.len()) }
}

/// Whether every field of every command is finite, as numbers ([`values`]) through the
/// vectorized [`all_finite`](crate::error::all_finite).
#[inline]
fn commands_finite(commands: &[Command]) -> bool {
    crate::error::all_finite(values(commands))
}

/// [`commands_finite`] for measurements.
#[inline]
fn telemetry_finite(telemetry: &[Telemetry]) -> bool {
    crate::error::all_finite(values(telemetry))
}

/// `Err(NonFiniteCommand)` for the first non-finite component of the commands (one per
/// robot, in order): one pass for the common case, [`check_command`] then names the
/// robot and field.
#[inline]
fn check_commands(t: f64, commands: &[Command]) -> Result<(), ControlLoopError> {
    if commands_finite(commands) {
        return Ok(());
    }
    for (i, c) in commands.iter().enumerate() {
        check_command(i, t, c)?;
    }
    Ok(())
}

/// `Err(NonFiniteCommand)` for the first non-finite component of robot `index`'s command.
#[cold]
fn check_command(index: usize, t: f64, c: &Command) -> Result<(), ControlLoopError> {
    for (field, value) in COMMAND_FIELDS.into_iter().zip(command_values(c)) {
        if !value.is_finite() {
            return Err(ControlLoopError::NonFiniteCommand {
                index,
                t,
                field,
                value,
            });
        }
    }
    Ok(())
}

/// The centralized controller as a loop for real robots: per control period, measured
/// robot states and the time in, each robot's `(u_ref, ω_ref)` out. See the
/// [module documentation](self) for the call order and an example.
pub struct ControlLoop<R, F> {
    controller: CentralizedController<R, F>,
    config: LoopConfig,
    phase: Phase,
    /// Time of the period being measured \[s\].
    period_t: f64,
    states: Vec<f64>,
    measured: Vec<bool>,
    n_measured: usize,
    // What the last accepted period produced; a failed period leaves these untouched.
    /// The limits, the sent commands, their flags and the last accepted period's time
    /// (committed only when a period is accepted).
    actuator: Actuator,
    unsaturated: Vec<Command>,
    z1: Vec<f64>,
    z1_desired: Vec<f64>,
    /// The safety filter between (31) and (14), if any.
    safety: Option<SafetyStage>,
}

impl<R: RobotModel, F: FormationMap> ControlLoop<R, F> {
    /// A loop around `controller`.
    ///
    /// # Errors
    /// A non-positive or non-finite control period.
    pub fn new(
        controller: CentralizedController<R, F>,
        config: LoopConfig,
    ) -> Result<Self, ParameterError> {
        Self::with_elapsed(controller, config, Elapsed::Measured)
    }

    /// A loop whose rate limits use `elapsed` ([`Elapsed::Nominal`]: the simulator's,
    /// whose periods are exactly one control period apart).
    pub(crate) fn with_elapsed(
        controller: CentralizedController<R, F>,
        config: LoopConfig,
        elapsed: Elapsed,
    ) -> Result<Self, ParameterError> {
        require_positive("control_period", config.control_period)?;
        let limits = controller
            .fleet()
            .robots()
            .iter()
            .map(|r| *r.limits())
            .collect();
        let actuator = Actuator::new(limits, config.control_period, config.saturate, elapsed)?;
        let n = controller.fleet().len();
        let len = controller.fleet().state_len();
        let m = controller.formation().z1().len();
        Ok(Self {
            controller,
            config,
            phase: Phase::Idle,
            period_t: 0.0,
            states: vec![0.0; len],
            measured: vec![false; n],
            n_measured: 0,
            actuator,
            unsaturated: vec![Command::default(); n],
            z1: vec![0.0; m],
            z1_desired: vec![0.0; m],
            safety: None,
        })
    }

    /// Puts `stage` between the formation law (31) and the linearizing input (14): every
    /// period's `υ_nom` is filtered before the commands are computed ([`SafetyStage`]).
    /// The loop is reset.
    ///
    /// # Errors
    /// Not one body per robot.
    pub fn with_safety(mut self, stage: SafetyStage) -> Result<Self, ParameterError> {
        if stage.bodies.len() != self.robots() {
            return Err(ParameterError::new(
                "safety bodies",
                format!("{} bodies", stage.bodies.len()),
                format!("the formation has {} robots", self.robots()),
            ));
        }
        self.safety = Some(stage);
        self.reset();
        Ok(self)
    }

    /// The safety stage, if any.
    pub fn safety(&self) -> Option<&SafetyStage> {
        self.safety.as_ref()
    }

    /// The safety stage, if any, to change its moving obstacles.
    pub fn safety_mut(&mut self) -> Option<&mut SafetyStage> {
        self.safety.as_mut()
    }

    /// Forgets the previous commands and times: the loop is as freshly built (no
    /// previous command for the rate limits, any finite time accepted next, commands,
    /// flags, z¹ and z¹_d all zero). A period being measured is dropped. Use it when a
    /// robot stack restarts, or to recover from a time that was accepted but wrong.
    pub fn reset(&mut self) {
        self.phase = Phase::Idle;
        self.period_t = 0.0;
        self.measured.iter_mut().for_each(|m| *m = false);
        self.n_measured = 0;
        self.actuator.reset();
        self.unsaturated
            .iter_mut()
            .for_each(|c| *c = Command::default());
        self.z1.iter_mut().for_each(|z| *z = 0.0);
        self.z1_desired.iter_mut().for_each(|z| *z = 0.0);
        if let Some(s) = self.safety.as_mut() {
            s.reset();
        }
    }

    /// Number of robots.
    pub fn robots(&self) -> usize {
        self.measured.len()
    }
    /// The configuration.
    pub fn config(&self) -> &LoopConfig {
        &self.config
    }
    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }
    /// The controller (robots, formation, gains, desired trajectory).
    pub fn controller(&self) -> &CentralizedController<R, F> {
        &self.controller
    }
    /// The limits the loop applies, one per robot.
    pub fn limits(&self) -> &[CommandLimits] {
        self.actuator.limits()
    }

    /// Applies `limits` (one per robot) instead of the controller's robots' own: the
    /// simulator's, whose plant may be other robots than the controller's models. The
    /// previous commands and time are forgotten (as [`reset`](Self::reset)).
    ///
    /// # Errors
    /// Not one limit per robot.
    pub(crate) fn set_limits(&mut self, limits: Vec<CommandLimits>) -> Result<(), ParameterError> {
        self.actuator.set_limits(limits)?;
        self.reset();
        Ok(())
    }
    /// The components of z¹ (names and units).
    pub fn components(&self) -> &[Component] {
        self.controller.formation().components()
    }

    /// Starts the period at time `t` \[s\].
    ///
    /// # Errors
    /// Called while measuring (the previous period was neither computed nor aborted),
    /// `t` not finite, or `t` not later than the last accepted period's time (periods
    /// that failed or were aborted do not count). Nothing changes on an error.
    pub fn begin(&mut self, t: f64) -> Result<(), ControlLoopError> {
        if self.phase != Phase::Idle {
            return Err(ControlLoopError::OutOfOrder {
                call: "begin",
                phase: self.phase,
                hint: "finish the period with `compute()` or drop it with `abort()`",
            });
        }
        if !t.is_finite() {
            return Err(ControlLoopError::NonFiniteTime { t });
        }
        if let Some(previous) = self.actuator.time()
            && t <= previous
        {
            return Err(ControlLoopError::TimeNotIncreasing { t, previous });
        }
        self.period_t = t;
        self.measured.iter_mut().for_each(|m| *m = false);
        self.n_measured = 0;
        self.phase = Phase::Measuring;
        Ok(())
    }

    /// Records robot `index`'s measured pose and velocities: `x, y` of its output point
    /// `h` \[m\], heading ψ \[rad\], forward velocity u [m/s], angular velocity ω [rad/s].
    ///
    /// # Errors
    /// Not after `begin`, index out of range, robot already measured in this period, or
    /// a non-finite value (the robot then stays unmeasured; measure it again).
    pub fn measure(&mut self, index: usize, state: &Telemetry) -> Result<(), ControlLoopError> {
        if self.phase != Phase::Measuring {
            return Err(ControlLoopError::OutOfOrder {
                call: "measure",
                phase: self.phase,
                hint: "call `begin(t)` first",
            });
        }
        let robots = self.robots();
        if index >= robots {
            return Err(ControlLoopError::RobotIndex { index, robots });
        }
        if self.measured[index] {
            return Err(ControlLoopError::AlreadyMeasured { index });
        }
        self.load(index, state)?;
        self.measured[index] = true;
        self.n_measured += 1;
        Ok(())
    }

    /// Checks robot `index`'s (in range) measurement and writes its state into the
    /// stacked measured states.
    fn load(&mut self, index: usize, state: &Telemetry) -> Result<(), ControlLoopError> {
        // one test for the common case; the loop of non_finite names the field
        if !crate::error::all_finite(&telemetry_values(state)) {
            self.non_finite(index, state)?;
        }
        let fleet = self.controller.fleet();
        let range = fleet.range(index);
        fleet.robots()[index].state_from_telemetry(state, &mut self.states[range]);
        Ok(())
    }

    /// Checks every robot's measurement (one per robot, in order) and writes the stacked
    /// measured states in one fleet call
    /// ([`fleet_state_from_telemetry`](crate::TelemetryMap::fleet_state_from_telemetry)).
    /// The error names the first robot and field that is not finite.
    fn load_all(&mut self, telemetry: &[Telemetry]) -> Result<(), ControlLoopError> {
        if !telemetry_finite(telemetry) {
            for (index, state) in telemetry.iter().enumerate() {
                self.non_finite(index, state)?;
            }
        }
        R::fleet_state_from_telemetry(
            self.controller.fleet().robots(),
            telemetry,
            &mut self.states,
        );
        Ok(())
    }

    /// The error naming robot `index`'s first measured field that is not finite.
    #[cold]
    fn non_finite(&self, index: usize, state: &Telemetry) -> Result<(), ControlLoopError> {
        for (field, value) in TELEMETRY_FIELDS.into_iter().zip(telemetry_values(state)) {
            if !value.is_finite() {
                return Err(ControlLoopError::NonFinite {
                    index,
                    field,
                    value,
                });
            }
        }
        Ok(())
    }

    /// Ends the period: eq. (31) and (14) at the measured states, then the limits.
    /// Returns one command per robot, in the formation's order.
    ///
    /// # Errors
    /// Not after `begin`; a robot not measured (the period stays open: measure it); the
    /// desired sample z¹_d, ż¹_d or z̈¹_d not finite
    /// ([`DesiredNotFinite`](ControlLoopError::DesiredNotFinite), checked first); the
    /// configuration outside the formation map's domain, or z¹ not finite
    /// ([`Formation`](ControlLoopError::Formation)); a command, before or after the
    /// limits, not finite ([`NonFiniteCommand`](ControlLoopError::NonFiniteCommand)).
    /// In the last three cases the period is dropped and the loop is exactly as before it
    /// (see the [module documentation](self)).
    pub fn compute(&mut self) -> Result<&[Command], ControlLoopError> {
        if self.phase != Phase::Measuring {
            return Err(ControlLoopError::OutOfOrder {
                call: "compute",
                phase: self.phase,
                hint: "call `begin(t)` and `measure` every robot first",
            });
        }
        let robots = self.robots();
        if self.n_measured < robots {
            let index = self.measured.iter().position(|m| !m).unwrap_or(0);
            return Err(ControlLoopError::Missing {
                index,
                missing: robots - self.n_measured,
                robots,
            });
        }
        // the period ends here, accepted or not
        self.phase = Phase::Idle;
        self.period(self.period_t)
    }

    /// The continuous-time control law at `t` \[s\] for the robots' `telemetry` (one per
    /// robot): eq. (31) and (14), the limits, committed as a period would be, without the
    /// call order and without requiring `t` to increase. The simulator's
    /// [`ControlMode::Continuous`](crate::ControlMode::Continuous) evaluates it at every
    /// integrator stage (two of which share a time).
    ///
    /// # Errors
    /// As [`measure`](Self::measure) and [`compute`](Self::compute); the loop is then
    /// unchanged.
    pub(crate) fn evaluate(
        &mut self,
        t: f64,
        telemetry: &[Telemetry],
    ) -> Result<&[Command], ControlLoopError> {
        let robots = self.robots();
        if telemetry.len() != robots {
            return Err(ControlLoopError::RobotCount {
                expected: robots,
                got: telemetry.len(),
            });
        }
        self.phase = Phase::Idle;
        self.load_all(telemetry)?;
        self.period(t)
    }

    /// One period at `t` on the measured states: the controller, the checks, the limits,
    /// and the commit of an accepted period.
    fn period(&mut self, t: f64) -> Result<&[Command], ControlLoopError> {
        let robots = self.robots();
        let formation = |source| ControlLoopError::Formation { t, source };
        self.controller.step(t, &self.states).map_err(|e| match e {
            StepError::DesiredNotFinite {
                what,
                component,
                value,
            } => ControlLoopError::DesiredNotFinite {
                t,
                what,
                component,
                value,
            },
            StepError::Formation(source) => formation(source),
        })?;
        let f = self.controller.formation();
        if !crate::error::all_finite(f.z1()) {
            FormationError::check_finite("z¹", f.z1()).map_err(formation)?;
        }
        let mut commands = self.controller.commands();
        check_commands(t, commands)?;
        if let Some(stage) = self.safety.as_mut() {
            stage.filter_period(
                t,
                &self.controller,
                &self.states,
                &self.actuator,
                &self.config,
            )?;
            commands = &stage.commands;
            check_commands(t, commands)?;
        }
        // the limits over the time since the last accepted period, not yet committed
        let proposal =
            self.actuator
                .propose(t, commands)
                .map_err(|_| ControlLoopError::RobotCount {
                    expected: robots,
                    got: commands.len(),
                })?;
        // finite inputs give a finite result unless the limits are invalid
        check_commands(t, proposal.commands())?;
        // accepted: commit
        proposal.commit();
        self.unsaturated.copy_from_slice(commands);
        self.z1.copy_from_slice(f.z1());
        self.z1_desired.copy_from_slice(f.z1_desired());
        if let Some(stage) = self.safety.as_mut() {
            let error = (0..self.z1.len())
                .map(|k| f.error_component(k, self.z1_desired[k], self.z1[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            stage.commit(t, self.config.control_period, error);
        }
        Ok(self.actuator.commands())
    }

    /// Drops the period being measured (no commands); the loop waits for `begin`.
    /// Does nothing between periods.
    pub fn abort(&mut self) {
        self.phase = Phase::Idle;
    }

    /// One whole period: `begin(t)`, `measure` every robot from `states` (one per robot,
    /// in order), `compute()`. On any error the period is dropped and the loop is as it
    /// was before the call, so the next call can go on (with any time later than the last
    /// accepted period's).
    ///
    /// # Errors
    /// As [`begin`](Self::begin), [`measure`](Self::measure), [`compute`](Self::compute),
    /// and a number of states different from the number of robots.
    pub fn update(&mut self, t: f64, states: &[Telemetry]) -> Result<&[Command], ControlLoopError> {
        if states.len() != self.robots() {
            return Err(ControlLoopError::RobotCount {
                expected: self.robots(),
                got: states.len(),
            });
        }
        self.begin(t)?;
        // `measure` for every robot in order: the indices are in range and each is
        // measured once, so only the measurements themselves can be refused
        if let Err(e) = self.load_all(states) {
            self.abort();
            return Err(e);
        }
        self.measured.iter_mut().for_each(|m| *m = true);
        self.n_measured = states.len();
        self.compute()
    }

    /// The commands of the last accepted period (after the limits), one per robot.
    /// All zero before the first and after a [`reset`](Self::reset).
    pub fn commands(&self) -> &[Command] {
        self.actuator.commands()
    }
    /// Whether a limit clipped robot i's command in the last accepted period.
    pub fn saturated(&self) -> &[bool] {
        self.actuator.saturated()
    }
    /// The unsaturated commands (14)+(31) of the last accepted period (with a safety
    /// stage: (14) of the filtered `υ`, before the limits).
    pub fn unsaturated(&self) -> &[Command] {
        &self.unsaturated
    }
    /// Time of the last accepted period \[s\] (0 before the first and after a reset).
    pub fn time(&self) -> f64 {
        self.actuator.time().unwrap_or(0.0)
    }
    /// z¹ measured in the last accepted period.
    pub fn z1(&self) -> &[f64] {
        &self.z1
    }
    /// z¹_d of the last accepted period.
    pub fn z1_desired(&self) -> &[f64] {
        &self.z1_desired
    }
    /// The error `z¹_d − z¹` of component `k` in the last accepted period, wrapped into
    /// `(−π, π]` for angles (as the controller (31) uses it).
    ///
    /// # Panics
    /// `k` not below the number of components.
    pub fn error(&self, k: usize) -> f64 {
        self.controller
            .formation()
            .error_component(k, self.z1_desired[k], self.z1[k])
    }
}

/// The safety stage of a [`ControlLoop`]: a [`SafetyFilter`] between the nominal `υ_nom`
/// of (31) and the linearizing input (14), with the robots' bodies, the obstacles and a
/// [`SafetyMonitor`] of what it did.
///
/// # Math
/// Each period the loop computes `υ_nom = μ` of (31), hands it with every robot as a
/// [`SafetyRobot`] (its `h`, `ḣ`, ψ, the affine map of (14), the limits the loop applies
/// and the previous command for the rate limits) to the filter, and sends
/// `(14)(υ)` of the filtered `υ` through the limits. When the filter leaves `υ_nom`
/// unchanged ([`FilterStatus::Inactive`](crate::safety::FilterStatus)) the commands are
/// bit for bit those of the loop without a filter. When it fails the period is a
/// [`ControlLoopError::Safety`]: no command, never an unfiltered one.
pub struct SafetyStage {
    /// The filter, behind a mutex only so that the stage (and the loop) is `Sync`; it is
    /// reached through `get_mut` (no locking: the stage is borrowed mutably).
    filter: std::sync::Mutex<Box<dyn SafetyFilter>>,
    name: String,
    bodies: Vec<Body>,
    /// The fixed obstacles first, then this period's moving ones.
    obstacles: Vec<Obstacle>,
    /// The fixed obstacles as given (a moving disc at t = 0).
    initial: Vec<Obstacle>,
    fixed: usize,
    robots: Vec<SafetyRobot>,
    nominal: Vec<f64>,
    upsilon: Vec<f64>,
    commands: Vec<Command>,
    /// The report of the period being computed (committed with it).
    pending: SafetyReport,
    report: SafetyReport,
    monitor: SafetyMonitor,
}

/// Room reserved for moving obstacles ([`SafetyStage::set_moving_obstacles`]) so that a
/// few of them per period allocate nothing.
pub const MOVING_OBSTACLES_RESERVED: usize = 32;

impl SafetyStage {
    /// A stage filtering with `filter`, keeping the robots' `bodies` (one per robot, in
    /// the formation's order) apart and off the fixed `obstacles`; deadlocks judged by
    /// `deadlock`.
    ///
    /// # Errors
    /// A body or obstacle that is invalid (negative radius, not finite).
    pub fn new(
        filter: Box<dyn SafetyFilter>,
        bodies: Vec<Body>,
        obstacles: Vec<Obstacle>,
        deadlock: DeadlockConfig,
    ) -> Result<Self, SafetyError> {
        for (i, b) in bodies.iter().enumerate() {
            b.validate(i + 1)?;
        }
        for (k, o) in obstacles.iter().enumerate() {
            o.validate(k + 1)?;
        }
        deadlock.validate()?;
        let n = bodies.len();
        let fixed = obstacles.len();
        let initial = obstacles.clone();
        let mut all = obstacles;
        all.reserve(MOVING_OBSTACLES_RESERVED);
        let zero = SafetyRobot {
            h: Vector2::zeros(),
            h_dot: Vector2::zeros(),
            psi: 0.0,
            map: crate::safety::AffineCommandMap {
                m: [[0.0; 2]; 3],
                c: [0.0; 3],
            },
            limits: CommandLimits::unbounded(),
            previous: None,
            body: Body {
                radius: 0.0,
                offset: 0.0,
            },
        };
        Ok(Self {
            name: filter.name().to_string(),
            filter: std::sync::Mutex::new(filter),
            bodies,
            obstacles: all,
            initial,
            fixed,
            robots: vec![zero; n],
            nominal: vec![0.0; 2 * n],
            upsilon: vec![0.0; 2 * n],
            commands: vec![Command::default(); n],
            pending: SafetyReport::default(),
            report: SafetyReport::default(),
            monitor: SafetyMonitor::new(deadlock),
        })
    }

    /// The filter's name.
    pub fn filter_name(&self) -> &str {
        &self.name
    }

    fn filter_mut(&mut self) -> &mut Box<dyn SafetyFilter> {
        self.filter
            .get_mut()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
    /// The bodies, one per robot.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }
    /// The obstacles of the last period: the fixed ones, then the moving ones.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }
    /// The scenario's obstacles as given (a moving disc where it is at t = 0; the
    /// filter sees it at [`Obstacle::at`] the period's time).
    pub fn fixed_obstacles(&self) -> &[Obstacle] {
        &self.initial
    }
    /// Replaces the moving obstacles (a request's people seen by a camera, at their
    /// positions now) used from the next period on. Up to
    /// [`MOVING_OBSTACLES_RESERVED`] allocate nothing.
    ///
    /// # Errors
    /// An invalid obstacle (numbered after the fixed ones); the moving obstacles are then
    /// none.
    pub fn set_moving_obstacles(&mut self, moving: &[Obstacle]) -> Result<(), GeometryError> {
        self.obstacles.truncate(self.fixed);
        for (k, o) in moving.iter().enumerate() {
            o.validate(self.fixed + k + 1)?;
        }
        self.obstacles.extend_from_slice(moving);
        Ok(())
    }
    /// The report of the last accepted period.
    pub fn report(&self) -> &SafetyReport {
        &self.report
    }
    /// What the stage did since the loop was built or reset.
    pub fn monitor(&self) -> &SafetyMonitor {
        &self.monitor
    }
    /// The filtered `υ` of the last period computed (2n values).
    pub fn upsilon(&self) -> &[f64] {
        &self.upsilon
    }
    /// The robots as the filter saw them in the last period computed.
    pub fn robots(&self) -> &[SafetyRobot] {
        &self.robots
    }

    fn reset(&mut self) {
        self.filter_mut().reset();
        self.monitor.clear();
        self.report = SafetyReport::default();
        self.pending = SafetyReport::default();
    }

    /// Filters one period: the robots from the controller's models at `states`, `υ_nom`
    /// its μ, the limits the actuator applies (none without saturation) and its previous
    /// commands; writes the filtered commands.
    fn filter_period<R: RobotModel, F: FormationMap>(
        &mut self,
        t: f64,
        controller: &CentralizedController<R, F>,
        states: &[f64],
        actuator: &Actuator,
        config: &LoopConfig,
    ) -> Result<(), ControlLoopError> {
        let fleet = controller.fleet();
        let previous = actuator.time().is_some();
        for (i, model) in fleet.robots().iter().enumerate() {
            let s = &states[fleet.range(i)];
            let mut r = SafetyRobot::from_model(
                model,
                s,
                self.bodies[i],
                previous.then(|| actuator.commands()[i]),
            );
            r.limits = if config.saturate {
                actuator.limits()[i]
            } else {
                CommandLimits::unbounded()
            };
            self.robots[i] = r;
        }
        self.nominal.copy_from_slice(controller.mu());
        for (o, i) in self.obstacles.iter_mut().zip(&self.initial) {
            *o = i.at(t);
        }
        let input = SafetyInput {
            robots: &self.robots,
            obstacles: &self.obstacles,
            nominal: &self.nominal,
            period: config.control_period,
        };
        let filter = self
            .filter
            .get_mut()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        self.pending = filter
            .filter(&input, &mut self.upsilon)
            .map_err(|source| ControlLoopError::Safety { t, source })?;
        for (i, model) in fleet.robots().iter().enumerate() {
            let s = &states[fleet.range(i)];
            let v = Vector2::new(self.upsilon[2 * i], self.upsilon[2 * i + 1]);
            self.commands[i] = model.linearizing_input(s, v);
        }
        Ok(())
    }

    /// Commits the period computed last (its report and the monitor).
    fn commit(&mut self, t: f64, period: f64, formation_error: f64) {
        self.report = self.pending;
        self.monitor.record(
            t,
            period,
            &self.report,
            &self.robots,
            &self.nominal,
            &self.upsilon,
            formation_error,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The finiteness of a team's commands and measurements, read as one slice of numbers,
    /// finds a NaN or an infinity in every field of every robot, for teams on both sides
    /// of the groups of `all_finite` (the inline path below 32 numbers, whole groups of 32
    /// and 8, and their rest).
    #[test]
    fn every_field_of_every_robot_is_tested() {
        for n in [1, 2, 3, 5, 6, 10, 11, 16, 17, 33] {
            let tel = vec![
                Telemetry {
                    x: 1.0,
                    y: -2.0,
                    psi: 0.5,
                    u: 0.1,
                    w: 0.2,
                    v: 0.0
                };
                n
            ];
            let cmd = vec![
                Command {
                    u_ref: 0.3,
                    w_ref: -0.1,
                    v_ref: 0.0
                };
                n
            ];
            assert!(
                telemetry_finite(&tel) && commands_finite(&cmd),
                "{n} robots"
            );
            for i in 0..n {
                for k in 0..6 {
                    for bad in [f64::NAN, f64::INFINITY] {
                        let mut t = tel.clone();
                        let mut v = telemetry_values(&t[i]);
                        v[k] = bad;
                        let [x, y, psi, u, w, lateral] = v;
                        t[i] = Telemetry {
                            x,
                            y,
                            psi,
                            u,
                            w,
                            v: lateral,
                        };
                        assert!(
                            !telemetry_finite(&t),
                            "{n} robots, robot {i}, {}",
                            TELEMETRY_FIELDS[k]
                        );
                        if k < 3 {
                            let mut c = cmd.clone();
                            let mut v = command_values(&c[i]);
                            v[k] = bad;
                            c[i] = Command {
                                u_ref: v[0],
                                w_ref: v[1],
                                v_ref: v[2],
                            };
                            assert!(
                                !commands_finite(&c),
                                "{n} robots, robot {i}, {}",
                                COMMAND_FIELDS[k]
                            );
                        }
                    }
                }
            }
        }
    }
}
