//! Checks that every [`RobotModel`](crate::RobotModel) must pass, ours and users' alike (feature `testing`):
//! a crate that writes a robot model needs `formation-core` alone to run them.
//!
//! - *Linearization exact* ([`OutputLinearization`](crate::OutputLinearization)): feeding the model's
//!   [`linearizing_input`] for `υ` into its own [`derivative`] (δ = 0) gives `ḧ = υ`. `ḧ`
//!   is computed independently of the model's algebra, as the derivative of the model's
//!   `ḣ` ([`output`]) along its own state derivative, by a central difference
//!   `(ḣ(X + sd) − ḣ(X − sd))/(2s)·|Ẋ|`, `d = Ẋ/|Ẋ|`. (For the unicycle this is the check
//!   that (14) inverts (7); a published MATLAB copy of the model once used θ₂ where 1/θ₂
//!   belongs, which this catches.)
//! - *Output rate*: `ḣ` of [`output`] is the rate of change of `h` along `Ẋ` (the same
//!   central difference, on `h`).
//! - *Additive disturbance* ([`Dynamics`](crate::Dynamics)): `derivative(X, c, δ) − derivative(X, c, 0) = δ`.
//! - *Limits* ([`OutputLinearization::limits`](crate::OutputLinearization::limits)): they pass [`CommandLimits::validate`](crate::CommandLimits::validate), and
//!   a command passed through them lies within the speed bounds and, relative to the
//!   previous command, within the rate bounds.
//! - *Telemetry round trip* ([`TelemetryMap`](crate::TelemetryMap)): [`state_from_telemetry`] then
//!   [`telemetry`] returns the pose and velocities, and the telemetry's `x, y` are `h`.
//! - *Fleet methods* ([`check_fleet_derivative`]): a model's
//!   [`fleet_derivative`](crate::Dynamics::fleet_derivative),
//!   [`fleet_outputs`](crate::OutputLinearization::fleet_outputs) and
//!   [`fleet_linearizing_input`](crate::OutputLinearization::fleet_linearizing_input)
//!   equal the per-robot loops bit for bit (an override must not change the simulation).
//! - *Lateral channel*: a model whose [`lateral`] is false has `v_ref = 0` in every
//!   linearizing input, `v = 0` in every telemetry, and a derivative that ignores `v_ref`.
//!
//! Every call of a model's method runs under `catch_unwind`, and every output is checked
//! for being written and finite before it is used: a panic, an unwritten entry or a NaN is
//! a failed case naming the method and its input ([`ConformanceError::Panicked`](crate::testing::ConformanceError::Panicked),
//! [`ConformanceError::Unwritten`](crate::testing::ConformanceError::Unwritten),
//! [`ConformanceError::NonFinite`](crate::testing::ConformanceError::NonFinite)), never a panic of the
//! check.
//!
//! [`check_robot`] runs all of them on seeded random states (counter-based from the seed,
//! so a case is reproducible from `(seed, case)` alone, which the error reports) and fails
//! when given no cases, so it cannot pass vacuously.
//!
//! ```
//! use formation_core::testing::robot::check_robot;
//! # fn demo<R: formation_core::RobotModel>(my_robot: &R) {
//! assert_eq!(check_robot(my_robot, 200, 7).unwrap(), 200);
//! # }
//! ```
//!
//! [`linearizing_input`]: crate::OutputLinearization::linearizing_input
//! [`derivative`]: crate::Dynamics::derivative
//! [`output`]: crate::OutputLinearization::output
//! [`state_from_telemetry`]: crate::TelemetryMap::state_from_telemetry
//! [`telemetry`]: crate::TelemetryMap::telemetry
//! [`lateral`]: crate::TelemetryMap::lateral

use super::{Call, CaseKind, ConformanceError, Method, finite, fresh, guard, within, written};
use crate::robot_model::{
    Command, CommandLimits, Dynamics, Output, OutputLinearization, RobotModel, Telemetry,
    TelemetryMap,
};
use crate::uncertainty::uniform_pm1;
use nalgebra::Vector2;

/// The step `s` of the central differences in state space.
const STEP: f64 = 1e-5;

fn command(c: Command) -> [f64; 3] {
    [c.u_ref, c.w_ref, c.v_ref]
}

fn telemetry_array(t: &Telemetry) -> [f64; 6] {
    [t.x, t.y, t.psi, t.u, t.w, t.v]
}

/// `derivative(state, cmd, delta)`, guarded, every entry written and finite.
fn derivative<R: Dynamics + ?Sized>(
    robot: &R,
    state: &[f64],
    cmd: Command,
    delta: &[f64],
) -> Result<Vec<f64>, ConformanceError> {
    let mut out = vec![0.0; state.len()];
    fresh(&mut out);
    let call = || {
        Call::new(Method::Derivative)
            .arg("state", state)
            .arg("command", &command(cmd))
            .arg("δ", delta)
    };
    guard(&call, || robot.derivative(state, cmd, delta, &mut out))?;
    written(&call, "Ẋ", &out)?;
    Ok(out)
}

/// `output(state)`, guarded, finite.
fn output<R: OutputLinearization + ?Sized>(
    robot: &R,
    state: &[f64],
) -> Result<Output, ConformanceError> {
    let call = || Call::new(Method::Output).arg("state", state);
    let o = guard(&call, || robot.output(state))?;
    finite(&call, "(h, ḣ)", &[o.h.x, o.h.y, o.h_dot.x, o.h_dot.y])?;
    Ok(o)
}

/// `linearizing_input(state, υ)`, guarded, finite.
fn linearizing_input<R: OutputLinearization + ?Sized>(
    robot: &R,
    state: &[f64],
    upsilon: Vector2<f64>,
) -> Result<Command, ConformanceError> {
    let call = || {
        Call::new(Method::LinearizingInput)
            .arg("state", state)
            .arg("υ", upsilon.as_slice())
    };
    let c = guard(&call, || robot.linearizing_input(state, upsilon))?;
    finite(&call, "command (u_ref, w_ref, v_ref)", &command(c))?;
    Ok(c)
}

/// `telemetry(state)`, guarded, finite.
fn telemetry<R: TelemetryMap + ?Sized>(
    robot: &R,
    state: &[f64],
) -> Result<Telemetry, ConformanceError> {
    let call = || Call::new(Method::Telemetry).arg("state", state);
    let t = guard(&call, || robot.telemetry(state))?;
    finite(&call, "telemetry (x, y, ψ, u, ω, v)", &telemetry_array(&t))?;
    Ok(t)
}

/// The rate of change of `f(X)` along `Ẋ = xd` at `state`, by the central difference
/// `(f(X + s d) − f(X − s d))/(2s)·|Ẋ|`, `d = Ẋ/|Ẋ|`, `s` = 1e-5 (zero when `Ẋ = 0`).
fn rate_along(
    state: &[f64],
    xd: &[f64],
    mut f: impl FnMut(&[f64]) -> Result<Vector2<f64>, ConformanceError>,
) -> Result<Vector2<f64>, ConformanceError> {
    let norm = xd.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm == 0.0 {
        return Ok(Vector2::zeros());
    }
    let mut shifted = |sign: f64| {
        let x: Vec<f64> = state
            .iter()
            .zip(xd)
            .map(|(a, d)| a + sign * STEP * d / norm)
            .collect();
        f(&x)
    };
    Ok((shifted(1.0)? - shifted(-1.0)?) * (norm / (2.0 * STEP)))
}

/// `ḧ` of `robot` at `state` under the held command `cmd` (δ = 0), by a central
/// difference of `ḣ` along `Ẋ` (see the module docs). Step `s = 1e-5` in state space.
///
/// # Errors
/// A model method panicked or returned a non-finite or incomplete output.
pub fn h_ddot<R: Dynamics + OutputLinearization + ?Sized>(
    robot: &R,
    state: &[f64],
    cmd: Command,
) -> Result<Vector2<f64>, ConformanceError> {
    let xd = derivative(robot, state, cmd, &vec![0.0; state.len()])?;
    rate_along(state, &xd, |x| Ok(output(robot, x)?.h_dot))
}

/// Checks `ḧ = υ` at one state, to `tol · (1 + |υ| + |Ẋ|)`.
///
/// # Errors
/// [`ConformanceError::Linearization`] with the state, υ, the command and ḧ; or the model
/// method that panicked or returned a non-finite or incomplete output.
pub fn check_linearization<R: Dynamics + OutputLinearization + ?Sized>(
    robot: &R,
    state: &[f64],
    upsilon: Vector2<f64>,
    tol: f64,
) -> Result<(), ConformanceError> {
    let cmd = linearizing_input(robot, state, upsilon)?;
    let xd = derivative(robot, state, cmd, &vec![0.0; state.len()])?;
    let scale = 1.0 + upsilon.norm() + xd.iter().map(|v| v * v).sum::<f64>().sqrt();
    let hdd = h_ddot(robot, state, cmd)?;
    if !within((hdd - upsilon).norm(), tol * scale) {
        return Err(ConformanceError::Linearization {
            state: state.to_vec(),
            upsilon: [upsilon.x, upsilon.y],
            command: command(cmd),
            h_ddot: [hdd.x, hdd.y],
        });
    }
    Ok(())
}

/// Checks that `ḣ` of `output` is the rate of change of `h` along the model's `Ẋ` under
/// `cmd` (δ = 0), to `tol · (1 + |ḣ| + |Ẋ|)`.
///
/// # Errors
/// [`ConformanceError::OutputRate`], or the model method that failed.
pub fn check_output_rate<R: Dynamics + OutputLinearization + ?Sized>(
    robot: &R,
    state: &[f64],
    cmd: Command,
    tol: f64,
) -> Result<(), ConformanceError> {
    let xd = derivative(robot, state, cmd, &vec![0.0; state.len()])?;
    let h_dot = output(robot, state)?.h_dot;
    let rate = rate_along(state, &xd, |x| Ok(output(robot, x)?.h))?;
    let scale = 1.0 + h_dot.norm() + xd.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !within((rate - h_dot).norm(), tol * scale) {
        return Err(ConformanceError::OutputRate {
            state: state.to_vec(),
            h_dot: [h_dot.x, h_dot.y],
            rate: [rate.x, rate.y],
        });
    }
    Ok(())
}

/// Checks that `delta` enters the model's derivative additively, to 1e-12 relative.
///
/// # Errors
/// [`ConformanceError::NotAdditive`], or the model method that failed.
pub fn check_additive<R: Dynamics + ?Sized>(
    robot: &R,
    state: &[f64],
    cmd: Command,
    delta: &[f64],
) -> Result<(), ConformanceError> {
    let nominal = derivative(robot, state, cmd, &vec![0.0; state.len()])?;
    let disturbed = derivative(robot, state, cmd, delta)?;
    for (index, ((a, b), d)) in nominal.iter().zip(&disturbed).zip(delta).enumerate() {
        let got = b - a;
        if !within((got - d).abs(), 1e-12 * (1.0 + a.abs() + d.abs())) {
            return Err(ConformanceError::NotAdditive {
                state: state.to_vec(),
                index,
                got,
                want: *d,
            });
        }
    }
    Ok(())
}

/// Checks that `limits.apply(cmd, previous, period)` lies within the bounds.
///
/// # Errors
/// [`ConformanceError::Limits`] naming the bound that is violated.
pub fn check_limits(
    limits: &CommandLimits,
    cmd: Command,
    previous: Command,
    period: f64,
) -> Result<(), ConformanceError> {
    let (out, _) = limits.apply(cmd, Some(previous), period);
    let eps = 1e-12;
    let beyond = |bound, value: f64, max: f64, previous| {
        if value.abs() <= max + eps {
            Ok(())
        } else {
            Err(ConformanceError::Limits {
                bound,
                value,
                max,
                previous,
            })
        }
    };
    beyond("u_max", out.u_ref, limits.u_max, previous.u_ref)?;
    beyond("w_max", out.w_ref, limits.w_max, previous.w_ref)?;
    beyond("v_max", out.v_ref, limits.v_max, previous.v_ref)?;
    // the rate bound holds whenever the previous command itself was within the speed bounds
    let within = |v: f64, max: f64| v.abs() <= max + eps;
    if within(previous.u_ref, limits.u_max) && within(previous.w_ref, limits.w_max) {
        if let Some(du) = limits.du_max {
            beyond(
                "du_max",
                out.u_ref - previous.u_ref,
                du * period,
                previous.u_ref,
            )?;
        }
        if let Some(dw) = limits.dw_max {
            beyond(
                "dw_max",
                out.w_ref - previous.w_ref,
                dw * period,
                previous.w_ref,
            )?;
        }
    }
    Ok(())
}

/// Checks the telemetry at `state`: `state_from_telemetry` writes every entry, the round
/// trip returns the telemetry, and its `x, y` are the output point `h`.
///
/// # Errors
/// [`ConformanceError::TelemetryRoundTrip`], [`ConformanceError::TelemetryNotOutput`], or
/// the model method that failed.
pub fn check_telemetry<R: TelemetryMap + OutputLinearization + ?Sized>(
    robot: &R,
    state: &[f64],
) -> Result<(), ConformanceError> {
    let t = telemetry(robot, state)?;
    let mut back = vec![0.0; state.len()];
    fresh(&mut back);
    let before = telemetry_array(&t);
    let call =
        || Call::new(Method::StateFromTelemetry).arg("telemetry (x, y, ψ, u, ω, v)", &before);
    guard(&call, || robot.state_from_telemetry(&t, &mut back))?;
    written(&call, "state", &back)?;
    let t2 = telemetry(robot, &back)?;
    if t2 != t {
        return Err(ConformanceError::TelemetryRoundTrip {
            before,
            after: telemetry_array(&t2),
        });
    }
    let o = output(robot, &back)?;
    if (o.h.x - t.x).abs() > 1e-12 || (o.h.y - t.y).abs() > 1e-12 {
        return Err(ConformanceError::TelemetryNotOutput {
            xy: [t.x, t.y],
            h: [o.h.x, o.h.y],
        });
    }
    Ok(())
}

/// For a model without a lateral channel ([`TelemetryMap::lateral`] false): the
/// linearizing input for `υ` has `v_ref = 0`, the telemetry `v = 0`, and the derivative
/// does not change when `v_ref` does. Nothing to check for a lateral model.
///
/// # Errors
/// [`ConformanceError::LateralUsed`] naming the method, or the model method that failed.
pub fn check_lateral<R: RobotModel + ?Sized>(
    robot: &R,
    state: &[f64],
    upsilon: Vector2<f64>,
) -> Result<(), ConformanceError> {
    if guard(&|| Call::new(Method::Lateral), || robot.lateral())? {
        return Ok(());
    }
    let used = |method, what, value: f64| ConformanceError::LateralUsed {
        method,
        what,
        value,
        state: state.to_vec(),
    };
    let cmd = linearizing_input(robot, state, upsilon)?;
    if cmd.v_ref != 0.0 {
        return Err(used(Method::LinearizingInput, "v_ref", cmd.v_ref));
    }
    let t = telemetry(robot, state)?;
    if t.v != 0.0 {
        return Err(used(Method::Telemetry, "v", t.v));
    }
    let zero = vec![0.0; state.len()];
    let plain = derivative(robot, state, cmd, &zero)?;
    let sideways = derivative(robot, state, Command { v_ref: 0.7, ..cmd }, &zero)?;
    let change = plain
        .iter()
        .zip(&sideways)
        .fold(0.0f64, |a, (p, s)| a.max((p - s).abs()));
    if change != 0.0 {
        return Err(used(
            Method::Derivative,
            "largest change of Ẋ under v_ref = 0.7",
            change,
        ));
    }
    Ok(())
}

/// Runs every check on `cases` seeded random states (positions in [−3, 3] m, headings in
/// [−7, 7] rad, other components — velocities — in [−0.5, 0.5], inside the speed bounds
/// of the robots here, υ in [−2, 2]² m/s², δ in [−0.3, 0.3] per component). Returns the
/// number of cases checked.
///
/// # Errors
/// The first failure, as [`ConformanceError::Robot`] with the model's name, the case and
/// the seed (a case is reproducible from them alone); `cases == 0`
/// ([`ConformanceError::NoCases`]); a `state_dim` below 3
/// ([`ConformanceError::StateDim`]); invalid limits ([`ConformanceError::InvalidLimits`]);
/// or a panic in `name`, `state_dim` or `limits`.
pub fn check_robot<R: RobotModel + ?Sized>(
    robot: &R,
    cases: usize,
    seed: u64,
) -> Result<usize, ConformanceError> {
    if cases == 0 {
        return Err(ConformanceError::NoCases(CaseKind::RobotState));
    }
    let name = guard(&|| Call::new(Method::Name), || robot.name().to_string())?;
    let n = guard(&|| Call::new(Method::StateDim), || robot.state_dim())?;
    let in_case = |case: usize, source| ConformanceError::Robot {
        robot: name.clone(),
        case,
        seed,
        source: Box::new(source),
    };
    if n < 3 {
        return Err(in_case(0, ConformanceError::StateDim { dim: n }));
    }
    let lim =
        guard(&|| Call::new(Method::Limits), || *robot.limits()).map_err(|e| in_case(0, e))?;
    lim.validate("")
        .map_err(|e| in_case(0, ConformanceError::InvalidLimits(e)))?;
    let mut x = vec![0.0; n];
    let mut delta = vec![0.0; n];
    for case in 0..cases {
        // channel k of case `case`: uniform in [−m, m), independent across channels
        let draw = |k: usize, m: f64| m * uniform_pm1(seed, case as u64, k as u64, 0);
        x[0] = draw(0, 3.0);
        x[1] = draw(1, 3.0);
        x[2] = draw(2, 7.0);
        for (j, v) in x.iter_mut().enumerate().skip(3) {
            *v = draw(j, 0.5);
        }
        let ch = n + 3; // the channels after the state's
        let ups = Vector2::new(draw(ch, 2.0), draw(ch + 1, 2.0));
        for (j, d) in delta.iter_mut().enumerate() {
            *d = draw(ch + 5 + j, 0.3);
        }
        let pick = |m: f64| if m.is_finite() { m } else { 1.0 };
        let prev = Command {
            u_ref: draw(ch + 2, 1.0) * pick(lim.u_max),
            w_ref: draw(ch + 3, 1.0) * pick(lim.w_max),
            v_ref: draw(ch + 4, 1.0) * pick(lim.v_max),
        };
        let checks = || -> Result<(), ConformanceError> {
            check_linearization(robot, &x, ups, 1e-7)?;
            let cmd = linearizing_input(robot, &x, ups)?;
            check_output_rate(robot, &x, cmd, 1e-7)?;
            check_additive(robot, &x, cmd, &delta)?;
            // limits: a large command after a random admissible one
            let big = linearizing_input(robot, &x, ups * 50.0)?;
            check_limits(&lim, big, prev, 0.1)?;
            check_telemetry(robot, &x)?;
            check_lateral(robot, &x, ups)
        };
        checks().map_err(|e| in_case(case, e))?;
    }
    Ok(cases)
}

/// Checks that the fleet methods of a fleet of `copies` of `robot` equal the per-robot
/// loops bit for bit: [`Dynamics::fleet_derivative`](crate::Dynamics::fleet_derivative)
/// against [`fleet_derivative_loop`](crate::fleet_derivative_loop),
/// [`OutputLinearization::fleet_outputs`](crate::OutputLinearization::fleet_outputs)
/// against [`fleet_outputs_loop`](crate::fleet_outputs_loop) and
/// [`OutputLinearization::fleet_linearizing_input`](crate::OutputLinearization::fleet_linearizing_input)
/// against [`fleet_linearizing_input_loop`](crate::fleet_linearizing_input_loop),
/// [`TelemetryMap::fleet_telemetry`](crate::TelemetryMap::fleet_telemetry) and
/// [`TelemetryMap::fleet_state_from_telemetry`](crate::TelemetryMap::fleet_state_from_telemetry)
/// against [`fleet_telemetry_loop`](crate::fleet_telemetry_loop) and
/// [`fleet_state_from_telemetry_loop`](crate::fleet_state_from_telemetry_loop), and
/// [`Dynamics::fleet_rk4_step`](crate::Dynamics::fleet_rk4_step) and each robot's
/// [`Dynamics::rk4_step_held`](crate::Dynamics::rk4_step_held) against the stacked
/// [`fleet_rk4_step_stacked`](crate::fleet_rk4_step_stacked) (steps of 0.01, 0.05 and
/// 0.3 s), on
/// `cases` seeded random stacked states, commands, accelerations and disturbances (every
/// other case with one robot's heading beyond 1e8 rad, where fast trigonometry hands over
/// to the C library). Use `copies` of at least 17 to cover whole vector groups and a
/// remainder. Returns the number of cases.
///
/// # Errors
/// [`ConformanceError::FleetDerivative`] with the method and the first entry that
/// differs, a panic in either, or `cases == 0` ([`ConformanceError::NoCases`]).
pub fn check_fleet_derivative<R: RobotModel + Clone>(
    robot: &R,
    copies: usize,
    cases: usize,
    seed: u64,
) -> Result<usize, ConformanceError> {
    check_fleet_methods(&vec![robot.clone(); copies], cases, seed)
}

/// [`check_fleet_derivative`] on a given fleet `robots` (which may differ in their
/// parameters, so that a kernel mixing up the robots' parameters across vector lanes is
/// caught; every robot of the fleet has the state dimension of the first).
///
/// # Errors
/// As [`check_fleet_derivative`]; robots of different state dimensions
/// ([`ConformanceError::NoCases`]).
pub fn check_fleet_methods<R: RobotModel>(
    robots: &[R],
    cases: usize,
    seed: u64,
) -> Result<usize, ConformanceError> {
    let copies = robots.len();
    if cases == 0 || copies == 0 {
        return Err(ConformanceError::NoCases(CaseKind::RobotState));
    }
    let n = guard(&|| Call::new(Method::StateDim), || robots[0].state_dim())?;
    if robots.iter().any(|r| r.state_dim() != n) {
        return Err(ConformanceError::NoCases(CaseKind::RobotState));
    }
    let len = n * copies;
    let (mut states, mut delta) = (vec![0.0; len], vec![0.0; len]);
    let mut commands = vec![Command::default(); copies];
    let (mut fleet, mut each) = (vec![0.0; len], vec![0.0; len]);
    for case in 0..cases {
        let draw = |k: usize, m: f64| m * uniform_pm1(seed, case as u64, k as u64, 1);
        for (j, v) in states.iter_mut().enumerate() {
            *v = draw(j, if j % n == 2 { 7.0 } else { 3.0 });
        }
        if case % 2 == 1 && n > 2 {
            // a heading that has wound up far: the C library's range of `sin_cos_any`
            states[(case / 2 % copies) * n + 2] = 3e8 + draw(len, 1.0);
        }
        for (j, d) in delta.iter_mut().enumerate() {
            *d = draw(len + j, 0.3);
        }
        for (i, c) in commands.iter_mut().enumerate() {
            let k = 2 * len + 3 * i;
            *c = Command {
                u_ref: draw(k, 1.0),
                w_ref: draw(k + 1, 2.0),
                v_ref: draw(k + 2, 0.5),
            };
        }
        let call = || Call::new(Method::Derivative);
        guard(&call, || {
            R::fleet_derivative(robots, &states, &commands, &delta, &mut fleet)
        })?;
        guard(&call, || {
            crate::fleet_derivative_loop(robots, &states, &commands, &delta, &mut each)
        })?;
        first_difference("fleet_derivative", &states, &fleet, &each)?;
        // one RK4 step with the commands held (δ = 0): the fleet's own, each robot's
        // rk4_step_held, and the stacked step of fleet_derivative (the reference)
        let h = [0.01, 0.05, 0.3][case % 3];
        let mut scratch = vec![0.0; crate::HELD_RK4_SCRATCH * len];
        let (mut by_fleet, mut by_robot, mut stacked) =
            (states.clone(), states.clone(), states.clone());
        guard(&call, || {
            R::fleet_rk4_step(robots, &mut by_fleet, &commands, h, &mut scratch)
        })?;
        guard(&call, || {
            crate::fleet_rk4_step_each(robots, &mut by_robot, &commands, h, &mut scratch)
        })?;
        guard(&call, || {
            crate::fleet_rk4_step_stacked(robots, &mut stacked, &commands, h, &mut scratch)
        })?;
        first_difference("fleet_rk4_step", &states, &by_fleet, &stacked)?;
        first_difference("rk4_step_held", &states, &by_robot, &stacked)?;
        let ups: Vec<f64> = (0..2 * copies).map(|k| draw(3 * len + k, 2.0)).collect();
        let (mut xi, mut xi_dot) = (vec![0.0; 2 * copies], vec![0.0; 2 * copies]);
        let (mut xi_each, mut xi_dot_each) = (vec![0.0; 2 * copies], vec![0.0; 2 * copies]);
        let call = || Call::new(Method::Output);
        guard(&call, || {
            R::fleet_outputs(robots, &states, &mut xi, &mut xi_dot)
        })?;
        guard(&call, || {
            crate::fleet_outputs_loop(robots, &states, &mut xi_each, &mut xi_dot_each)
        })?;
        first_difference("fleet_outputs (ξ)", &states, &xi, &xi_each)?;
        first_difference("fleet_outputs (ξ̇)", &states, &xi_dot, &xi_dot_each)?;
        let (mut cmd, mut cmd_each) = (
            vec![Command::default(); copies],
            vec![Command::default(); copies],
        );
        let call = || Call::new(Method::LinearizingInput);
        guard(&call, || {
            R::fleet_linearizing_input(robots, &states, &ups, &mut cmd)
        })?;
        guard(&call, || {
            crate::fleet_linearizing_input_loop(robots, &states, &ups, &mut cmd_each)
        })?;
        let flat = |c: &[Command]| -> Vec<f64> {
            c.iter().flat_map(|c| [c.u_ref, c.w_ref, c.v_ref]).collect()
        };
        first_difference(
            "fleet_linearizing_input",
            &states,
            &flat(&cmd),
            &flat(&cmd_each),
        )?;
        // telemetry and back: the fleet's own against the loops
        let (mut tel, mut tel_each) = (
            vec![Telemetry::default(); copies],
            vec![Telemetry::default(); copies],
        );
        let call = || Call::new(Method::Telemetry);
        guard(&call, || R::fleet_telemetry(robots, &states, &mut tel))?;
        guard(&call, || {
            crate::fleet_telemetry_loop(robots, &states, &mut tel_each)
        })?;
        let flat = |t: &[Telemetry]| -> Vec<f64> {
            t.iter()
                .flat_map(|t| [t.x, t.y, t.psi, t.u, t.w, t.v])
                .collect()
        };
        first_difference("fleet_telemetry", &states, &flat(&tel), &flat(&tel_each))?;
        let call = || Call::new(Method::StateFromTelemetry);
        // every entry written: both start from values no model would write
        let (mut back, mut back_each) = (vec![f64::NAN; len], vec![f64::NAN; len]);
        guard(&call, || {
            R::fleet_state_from_telemetry(robots, &tel_each, &mut back)
        })?;
        guard(&call, || {
            crate::fleet_state_from_telemetry_loop(robots, &tel_each, &mut back_each)
        })?;
        first_difference("fleet_state_from_telemetry", &states, &back, &back_each)?;
    }
    Ok(cases)
}

/// `Ok` if `got` and `want` are equal bit for bit, else the first entry that differs.
fn first_difference(
    method: &'static str,
    states: &[f64],
    got: &[f64],
    want: &[f64],
) -> Result<(), ConformanceError> {
    match (0..got.len()).find(|&j| got[j].to_bits() != want[j].to_bits()) {
        Some(index) => Err(ConformanceError::FleetDerivative {
            method,
            states: states.to_vec(),
            index,
            got: got[index],
            want: want[index],
        }),
        None => Ok(()),
    }
}
