//! Sampled-data simulation of the closed loop: control period `T` with zero-order hold,
//! the plant integrated by classical RK4 with step `dt` (`T` a multiple of `dt`),
//! per-robot command saturation, and a continuous-control mode for checking theory.
//!
//! # The control stage is the control loop
//! The simulator owns a [`ControlLoop`] and drives it as a real robot's loop is driven
//! (`formation control`): each control period at `t = p·T` it takes every robot's
//! [`Telemetry`] (from the plant's
//! [`TelemetryMap::telemetry`](crate::TelemetryMap::telemetry), corrupted by the
//! [`SensorNoise`] and delayed, if any), calls [`ControlLoop::update`] with it, and holds
//! the commands the loop returns until the next period. A simulated run and a robot fed
//! the same measurements compute the same commands by construction. Two differences,
//! both of the simulator's making:
//! - the rate limits act over the nominal period `T` ([`Elapsed::Nominal`]), since the
//!   simulated periods are `T` apart by construction;
//! - the limits are the plant's robots' ([`Simulator::with_plant`]): they belong to the
//!   real robots, not to the controller's models.
//!
//! In [`ControlMode::Continuous`] the loop evaluates the control law at every integrator
//! stage instead (the limits then act between consecutive stages).
//!
//! Sampled and without a disturbance, the commands are held and δ = 0 between control
//! instants, so the plant's RK4 step is the fleet's
//! [`Dynamics::fleet_rk4_step`](crate::Dynamics::fleet_rk4_step) (one call per step, bit
//! for bit the stacked [`try_rk4_step`] over
//! [`Dynamics::fleet_derivative`](crate::Dynamics::fleet_derivative) that a disturbed or
//! continuous run takes).
//!
//! Logging and stopping are [`Observer`]s, not branches in the loop.
//!
//! # Uncertainty
//! The simulator can run the controller on a model that differs from the plant:
//! - [`Simulator::with_plant`]: the plant integrates its own robot models (e.g. other θ)
//!   while the controller's models are used in (14);
//! - [`Simulator::with_disturbance`]: the δ terms of (7) ([`crate::uncertainty`]);
//! - [`Simulator::with_noise`]: the controller sees measured, not true, poses and
//!   velocities (a [`SensorNoise`] corrupts each robot's [`Telemetry`]);
//! - [`Simulator::with_delay`]: the controller at period p uses the measurement taken at
//!   period `p − d` (the first measurement until then).
//!
//! Noise and delay model a sampled system and need [`ControlMode::Sampled`].

use crate::actuator::Elapsed;
use crate::control_loop::{ControlLoop, LoopConfig};
use crate::controller::{CentralizedController, Fleet};
use crate::error::{ObserverError, ParameterError, SimError, require_positive};
use crate::formation_map::FormationMap;
use crate::integrate::try_rk4_step;
use crate::robot_model::{Command, HELD_RK4_SCRATCH, RobotModel, Telemetry};
use serde::{Deserialize, Serialize};

/// When the controller is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ControlMode {
    /// Every control period `T`, commands held constant in between (zero-order hold),
    /// as on a real robot.
    #[default]
    Sampled,
    /// At every integrator stage: the continuous-time control law of (31), for checking
    /// the closed-loop theory (32). `T` is then only the logging period.
    Continuous,
}

/// The most control periods one run may take: 1 000 000 (a row of `trajectory.csv` and
/// an observer call each, so this bounds a run's output too).
pub const MAX_PERIODS: u64 = 1_000_000;

/// The most RK4 integration steps one run may take: 10⁹ (about ten minutes of computing
/// for a pair of robots; `duration / dt` with `T` a multiple of `dt`).
pub const MAX_STEPS: u64 = 1_000_000_000;

/// The longest measurement delay [control periods] of [`Simulator::with_delay`]: 10 000
/// (the delay buffer holds `delay + 1` stacked states).
pub const MAX_DELAY_PERIODS: usize = 10_000;

/// Relative tolerance of "a whole multiple" in the timing checks: `T / dt` and
/// `duration / T` must be within `1e-9 ·` ratio of a whole number.
pub const TIMING_TOLERANCE: f64 = 1e-9;

/// Timing and actuation of a run. Times in seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Control period T \[s\] (> 0, a multiple of `dt`, at most `duration`).
    pub control_period: f64,
    /// Integration step dt \[s\] (> 0, ≤ T).
    pub dt: f64,
    /// Simulated duration \[s\] (> 0, a whole multiple of `T`).
    pub duration: f64,
    /// Sampled (ZOH) or continuous control.
    pub mode: ControlMode,
    /// Apply each robot's [`CommandLimits`](crate::CommandLimits).
    pub saturate: bool,
}

/// `a / b` rounded, if it is a whole number ≥ 1 within [`TIMING_TOLERANCE`] (relative).
fn whole_ratio(a: f64, b: f64) -> Option<f64> {
    let ratio = a / b;
    let k = ratio.round();
    (k >= 1.0 && (ratio - k).abs() <= TIMING_TOLERANCE * ratio.max(1.0)).then_some(k)
}

impl SimConfig {
    /// Number of integration steps per control period, after validating the timing: the
    /// run is exactly `duration`, never rounded or lengthened silently.
    ///
    /// # Errors
    /// A non-positive or non-finite time; `T` not a whole multiple of `dt` (`dt > T`
    /// included); `T` longer than the duration; the duration not a whole multiple of `T`;
    /// more than [`MAX_PERIODS`] control periods or [`MAX_STEPS`] integration steps.
    /// Each error names the field, its value and the other value or the limit.
    pub fn substeps(&self) -> Result<usize, ParameterError> {
        use crate::io::Num;
        require_positive("control_period", self.control_period)?;
        require_positive("dt", self.dt)?;
        require_positive("duration", self.duration)?;
        let (t, dt, duration) = (self.control_period, self.dt, self.duration);
        let Some(k) = whole_ratio(t, dt) else {
            return Err(ParameterError::new(
                "control_period",
                t,
                format!(
                    "must be a whole multiple of dt = {} (ratio {})",
                    Num(dt),
                    Num(t / dt)
                ),
            ));
        };
        if t > duration * (1.0 + TIMING_TOLERANCE) {
            return Err(ParameterError::new(
                "control_period",
                t,
                format!(
                    "is longer than the duration = {} s: the run would have no whole control period",
                    Num(duration)
                ),
            ));
        }
        if k > MAX_STEPS as f64 {
            return Err(ParameterError::new(
                "control_period",
                t,
                format!(
                    "with dt = {} this is {} integration steps per control period, more than the limit of {MAX_STEPS} steps a run may take (MAX_STEPS)",
                    Num(dt),
                    Num(k)
                ),
            ));
        }
        let Some(n) = whole_ratio(duration, t) else {
            return Err(ParameterError::new(
                "duration",
                duration,
                format!(
                    "must be a whole multiple of control_period = {} s (ratio {}): a run is never shortened or lengthened silently",
                    Num(t),
                    Num(duration / t)
                ),
            ));
        };
        if n > MAX_PERIODS as f64 {
            return Err(ParameterError::new(
                "duration",
                duration,
                format!(
                    "with control_period = {} s this is {} control periods, more than the limit of {MAX_PERIODS} a run may take (MAX_PERIODS)",
                    Num(t),
                    Num(n)
                ),
            ));
        }
        let total = n * k;
        if total > MAX_STEPS as f64 {
            return Err(ParameterError::new(
                "duration",
                duration,
                format!(
                    "with dt = {} s this is {} integration steps, more than the limit of {MAX_STEPS} a run may take (MAX_STEPS)",
                    Num(dt),
                    Num(total)
                ),
            ));
        }
        Ok(k as usize)
    }

    /// Number of control periods in the run (`duration / T`; meaningful once
    /// [`substeps`](Self::substeps) accepted the timing, at least 1 and at most
    /// [`MAX_PERIODS`] then).
    pub fn periods(&self) -> usize {
        let n = (self.duration / self.control_period).round();
        if n.is_finite() {
            n.clamp(1.0, MAX_PERIODS as f64) as usize
        } else {
            1
        }
    }
}

/// Additive disturbances δ of (7): slip, castor and tool terms, per robot.
pub trait Disturbance: Send {
    /// Fills `out` (length of robot `robot`'s state, 0-based robot index) with δ at time
    /// `t` \[s\] and the robot's current `state`. Called at every integrator stage.
    fn delta(&mut self, t: f64, robot: usize, state: &[f64], out: &mut [f64]);
}

/// Measurement noise: corrupts what the controller sees of one robot. The corrupted
/// telemetry must stay finite: a NaN or infinite measurement stops the run
/// ([`SimError::Control`]).
pub trait SensorNoise: Send {
    /// Adds the measurement error of control period `period` (0-based) for robot `robot`
    /// (0-based) to its true pose and velocities `telemetry`.
    fn corrupt(&mut self, period: usize, robot: usize, telemetry: &mut Telemetry);
}

/// What an observer sees once per control period (and at the end).
#[derive(Debug)]
pub struct Snapshot<'a> {
    /// Time \[s\].
    pub t: f64,
    /// Stacked robot states (the plant's true states).
    pub states: &'a [f64],
    /// Each robot's pose and velocities (from
    /// [`TelemetryMap::telemetry`](crate::TelemetryMap::telemetry) of the plant's true
    /// state).
    pub telemetry: &'a [Telemetry],
    /// What the control loop measured at `t` and computed the commands from: the true
    /// telemetry corrupted by the [`SensorNoise`] and delayed by
    /// [`Simulator::with_delay`] (`telemetry` itself without either). Fed to a
    /// [`ControlLoop`] built from the same controller, it gives `commands`.
    pub measured: &'a [Telemetry],
    /// Commands sent at `t` (after saturation), one per robot.
    pub commands: &'a [Command],
    /// Whether a limit clipped robot i's command at `t`.
    pub saturated: &'a [bool],
    /// Formation state z¹(t).
    pub z1: &'a [f64],
    /// z²(t).
    pub z2: &'a [f64],
    /// Desired z¹_d(t).
    pub z1_desired: &'a [f64],
    /// Desired z²_d(t).
    pub z2_desired: &'a [f64],
}

/// Watches a run. All methods have no-op defaults.
pub trait Observer {
    /// Called once per control period with the state at the period's start and the
    /// commands sent then. Returning an error stops the run
    /// ([`SimError::Observer`]); return [`ObserverError::Interrupted`] to stop it on
    /// request (a signal) rather than on a failure.
    fn observe(&mut self, _snapshot: &Snapshot<'_>) -> Result<(), ObserverError> {
        Ok(())
    }
}

/// An observer that records nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoObserver;
impl Observer for NoObserver {}

/// Summary of a completed run.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Final time \[s\].
    pub t: f64,
    /// Control periods simulated.
    pub periods: usize,
    /// Number of (period, robot) pairs whose command was clipped.
    pub saturated: usize,
}

/// Drives the closed loop of a [`CentralizedController`] and its robots.
pub struct Simulator<R, F> {
    /// The control stage: the controller, its limits and the commands sent.
    control: ControlLoop<R, F>,
    config: SimConfig,
    substeps: usize,
    disturbance: Option<Box<dyn Disturbance>>,
    plant: Option<Fleet<R>>,
    noise: Option<Box<dyn SensorNoise>>,
    delay: usize,
    /// Ring buffer of `delay + 1` periods of measured telemetry, one per robot each.
    history: Vec<Telemetry>,
    state: Vec<f64>,
    /// RK4 scratch ([`HELD_RK4_SCRATCH`] stacked states).
    scratch: Vec<f64>,
    delta: Vec<f64>,
    /// The plant's true telemetry (of the period's state, or of an integrator stage).
    telemetry: Vec<Telemetry>,
}

/// What the control loop measures: history slot `slot` (sampled: noisy and delayed), or
/// the true telemetry (continuous, or sampled without noise and delay: `slot` is `None`).
fn measured<'a>(
    mode: ControlMode,
    history: &'a [Telemetry],
    truth: &'a [Telemetry],
    slot: Option<usize>,
) -> &'a [Telemetry] {
    match (mode, slot) {
        (ControlMode::Sampled, Some(slot)) => {
            &history[slot * truth.len()..(slot + 1) * truth.len()]
        }
        _ => truth,
    }
}

impl<R: RobotModel, F: FormationMap> Simulator<R, F> {
    /// A simulator.
    ///
    /// # Errors
    /// Invalid timing (see [`SimConfig::substeps`]).
    pub fn new(
        controller: CentralizedController<R, F>,
        config: SimConfig,
    ) -> Result<Self, ParameterError> {
        let substeps = config.substeps()?;
        let len = controller.fleet().state_len();
        let n = controller.fleet().len();
        let control = ControlLoop::with_elapsed(
            controller,
            LoopConfig {
                control_period: config.control_period,
                saturate: config.saturate,
            },
            Elapsed::Nominal,
        )?;
        Ok(Self {
            control,
            config,
            substeps,
            disturbance: None,
            plant: None,
            noise: None,
            delay: 0,
            history: vec![Telemetry::default(); n],
            state: vec![0.0; len],
            scratch: vec![0.0; HELD_RK4_SCRATCH * len],
            delta: vec![0.0; len],
            telemetry: vec![Telemetry::default(); n],
        })
    }

    /// Adds a disturbance model (δ terms of (7)).
    pub fn with_disturbance(mut self, d: Box<dyn Disturbance>) -> Self {
        self.disturbance = Some(d);
        self
    }

    /// Integrates `robots` as the plant instead of the controller's own models: the
    /// controller keeps using its models in (14) (parametric uncertainty, model mismatch).
    /// The plant's telemetry is what the controller measures, and the plant's limits are
    /// the ones applied.
    ///
    /// # Errors
    /// A different number of robots or a robot with another state dimension.
    pub fn with_plant(mut self, robots: Vec<R>) -> Result<Self, ParameterError> {
        let ctl = self.control.controller().fleet();
        if robots.len() != ctl.len() {
            return Err(ParameterError::new(
                "plant",
                format!("{} robots", robots.len()),
                format!("the controller has {}", ctl.len()),
            ));
        }
        for (i, (p, c)) in robots.iter().zip(ctl.robots()).enumerate() {
            if p.state_dim() != c.state_dim() {
                return Err(ParameterError::new(
                    format!("plant[{i}]"),
                    format!("state dimension {}", p.state_dim()),
                    format!("the controller's model has {}", c.state_dim()),
                ));
            }
        }
        let plant = Fleet::new(robots);
        self.control
            .set_limits(plant.robots().iter().map(|r| *r.limits()).collect())?;
        self.plant = Some(plant);
        Ok(self)
    }

    /// Puts a safety filter into the control stage
    /// ([`ControlLoop::with_safety`](crate::ControlLoop::with_safety)).
    ///
    /// # Errors
    /// Not one body per robot.
    pub fn with_safety(
        mut self,
        stage: crate::control_loop::SafetyStage,
    ) -> Result<Self, ParameterError> {
        self.control = self.control.with_safety(stage)?;
        Ok(self)
    }

    /// Adds measurement noise (sampled mode only).
    pub fn with_noise(mut self, noise: Box<dyn SensorNoise>) -> Self {
        self.noise = Some(noise);
        self
    }

    /// Delays every measurement by `periods` whole control periods (sampled mode only).
    ///
    /// # Errors
    /// More than [`MAX_DELAY_PERIODS`] periods (the buffer holds `periods + 1`
    /// measurements of every robot).
    pub fn with_delay(mut self, periods: usize) -> Result<Self, ParameterError> {
        if periods > MAX_DELAY_PERIODS {
            return Err(ParameterError::new(
                "delay",
                periods,
                format!("must be at most {MAX_DELAY_PERIODS} control periods (MAX_DELAY_PERIODS)"),
            ));
        }
        self.delay = periods;
        self.history = vec![Telemetry::default(); (periods + 1) * self.control.robots()];
        Ok(self)
    }

    /// The plant's robots (the controller's own unless [`with_plant`](Self::with_plant)).
    pub fn plant(&self) -> &Fleet<R> {
        self.plant
            .as_ref()
            .unwrap_or(self.control.controller().fleet())
    }

    /// The controller.
    pub fn controller(&self) -> &CentralizedController<R, F> {
        self.control.controller()
    }
    /// The control loop of the simulator's control stage (the commands, saturation flags
    /// and formation state of the last period).
    pub fn control_loop(&self) -> &ControlLoop<R, F> {
        &self.control
    }
    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }
    /// The current stacked state.
    pub fn state(&self) -> &[f64] {
        &self.state
    }

    /// The plant's true telemetry of the current state into `self.telemetry`.
    fn true_telemetry(&mut self) {
        let fleet = self
            .plant
            .as_ref()
            .unwrap_or(self.control.controller().fleet());
        R::fleet_telemetry(fleet.robots(), &self.state, &mut self.telemetry);
    }

    /// Takes the measurement of period `p` (the true telemetry, corrupted by the noise)
    /// into the ring buffer and returns the slot the controller uses now: that of period
    /// `p − d` for a delay of `d` periods (the first measurement until then). Without
    /// noise and delay the measurement is the true telemetry itself: `None`, nothing
    /// copied.
    fn measure(&mut self, p: usize) -> Option<usize> {
        let d = self.delay;
        if self.noise.is_none() && d == 0 {
            return None;
        }
        let n = self.telemetry.len();
        let slot = p % (d + 1);
        let buf = &mut self.history[slot * n..(slot + 1) * n];
        buf.copy_from_slice(&self.telemetry);
        if let Some(noise) = self.noise.as_mut() {
            for (i, tel) in buf.iter_mut().enumerate() {
                noise.corrupt(p, i, tel);
            }
        }
        Some(if p >= d { (p - d) % (d + 1) } else { 0 })
    }

    /// The control stage of a period at `t`: the loop's commands for the measurement in
    /// history slot `slot` (sampled) or the true telemetry (continuous). Returns how
    /// many commands a limit clipped.
    fn control(&mut self, t: f64, slot: Option<usize>) -> Result<usize, SimError> {
        let measured = measured(self.config.mode, &self.history, &self.telemetry, slot);
        let result = match self.config.mode {
            ControlMode::Sampled => self.control.update(t, measured).map(|_| ()),
            ControlMode::Continuous => self.control.evaluate(t, measured).map(|_| ()),
        };
        result.map_err(|e| SimError::from_control(t, e))?;
        Ok(self.control.saturated().iter().filter(|&&s| s).count())
    }

    fn observe(
        &mut self,
        t: f64,
        slot: Option<usize>,
        obs: &mut dyn Observer,
    ) -> Result<(), SimError> {
        let f = self.control.controller().formation();
        let measured = measured(self.config.mode, &self.history, &self.telemetry, slot);
        let snap = Snapshot {
            t,
            states: &self.state,
            telemetry: &self.telemetry,
            measured,
            commands: self.control.commands(),
            saturated: self.control.saturated(),
            z1: f.z1(),
            z2: f.z2(),
            z1_desired: f.z1_desired(),
            z2_desired: f.z2_desired(),
        };
        obs.observe(&snap)
            .map_err(|source| SimError::Observer { t, source })
    }

    /// One classical RK4 step of length `dt` from `t` ([`try_rk4_step`]); in continuous
    /// mode the control loop evaluates the commands at every stage. Sampled and without a
    /// disturbance, the commands are held and δ = 0: the fleet's
    /// [`fleet_rk4_step`](crate::Dynamics::fleet_rk4_step) takes the step, bit for bit the
    /// stacked one.
    fn rk4(&mut self, t: f64, dt: f64) -> Result<(), SimError> {
        let continuous = self.config.mode == ControlMode::Continuous;
        if !continuous && self.disturbance.is_none() {
            let fleet = self
                .plant
                .as_ref()
                .unwrap_or(self.control.controller().fleet());
            R::fleet_rk4_step(
                fleet.robots(),
                &mut self.state,
                self.control.commands(),
                dt,
                &mut self.scratch,
            );
            return Ok(());
        }
        let control = &mut self.control;
        let plant = self.plant.as_ref();
        let disturbance = &mut self.disturbance;
        let delta = &mut self.delta;
        let telemetry = &mut self.telemetry;
        let derivative = |t: f64, stage: &[f64], out: &mut [f64]| -> Result<(), SimError> {
            if continuous {
                let fleet = plant.unwrap_or(control.controller().fleet());
                R::fleet_telemetry(fleet.robots(), stage, telemetry);
                control
                    .evaluate(t, telemetry)
                    .map_err(|e| SimError::from_control(t, e))?;
            }
            let fleet = plant.unwrap_or(control.controller().fleet());
            if let Some(dist) = disturbance.as_mut() {
                for i in 0..fleet.len() {
                    let rg = fleet.range(i);
                    dist.delta(t, i, &stage[rg.clone()], &mut delta[rg]);
                }
            }
            R::fleet_derivative(fleet.robots(), stage, control.commands(), delta, out);
            Ok(())
        };
        try_rk4_step(derivative, t, dt, &mut self.state, &mut self.scratch)
    }

    fn check_finite(&self, t: f64) -> Result<(), SimError> {
        if crate::error::all_finite(&self.state) {
            return Ok(());
        }
        let fleet = self.control.controller().fleet();
        for i in 0..fleet.len() {
            let rg = fleet.range(i);
            if let Some(c) = self.state[rg].iter().position(|v| !v.is_finite()) {
                return Err(SimError::Diverged {
                    t,
                    robot: i + 1,
                    component: c,
                });
            }
        }
        Ok(())
    }

    /// One control period's start at `t`: measure, control, observe.
    fn period(&mut self, p: usize, t: f64, observer: &mut dyn Observer) -> Result<usize, SimError> {
        self.true_telemetry();
        let slot = self.measure(p);
        let saturated = self.control(t, slot)?;
        self.observe(t, slot, observer)?;
        Ok(saturated)
    }

    /// Runs from the stacked initial state `initial` at t = 0 for the configured duration,
    /// calling `observer` once per control period and at the final time.
    ///
    /// # Errors
    /// Leaving the formation's domain, a desired trajectory or a command that is not
    /// finite, divergence, or an observer's error; everything up to the failure has
    /// been observed.
    pub fn run(
        &mut self,
        initial: &[f64],
        observer: &mut dyn Observer,
    ) -> Result<Outcome, SimError> {
        if initial.len() != self.state.len() {
            return Err(ParameterError::new(
                "initial state",
                format!("{} values", initial.len()),
                format!("the fleet's stacked state has {}", self.state.len()),
            )
            .into());
        }
        if self.config.mode == ControlMode::Continuous && (self.noise.is_some() || self.delay > 0) {
            return Err(ParameterError::new(
                "control_mode",
                "Continuous",
                "measurement noise and delay need Sampled control (they act per control period)",
            )
            .into());
        }
        self.state.copy_from_slice(initial);
        self.control.reset();
        self.check_finite(0.0)?;
        let periods = self.config.periods();
        let dt = self.config.control_period / self.substeps as f64;
        let mut saturated = 0;
        for p in 0..periods {
            let t = p as f64 * self.config.control_period;
            saturated += self.period(p, t, observer)?;
            for s in 0..self.substeps {
                self.rk4(t + s as f64 * dt, dt)?;
            }
            self.check_finite(t + self.config.control_period)?;
        }
        let t_end = periods as f64 * self.config.control_period;
        self.period(periods, t_end, observer)?;
        Ok(Outcome {
            t: t_end,
            periods,
            saturated,
        })
    }
}
