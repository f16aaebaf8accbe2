//! Checks that every [`RobotModel`](crate::RobotModel) must pass, ours and users' alike (feature `testing`):
//! a crate that writes a robot model needs `formation-core` alone to run them.
//!
//! - *Linearization exact*: feeding the model's [`linearizing_input`] for `υ` into its own
//!   [`derivative`] (δ = 0) gives `ḧ = υ`. `ḧ` is computed independently of the model's
//!   algebra, as the derivative of the model's `ḣ` ([`output`]) along its own state
//!   derivative, by a central difference `(ḣ(X + sd) − ḣ(X − sd))/(2s)·|Ẋ|`, `d = Ẋ/|Ẋ|`.
//!   (For the unicycle this is the check that (14) inverts (7); a published MATLAB copy
//!   of the model once used θ₂ where 1/θ₂ belongs, which this catches.)
//! - *Limits respected*: a command passed through the model's [`CommandLimits`](crate::CommandLimits) lies
//!   within the speed bounds and, relative to the previous command, within the rate
//!   bounds.
//! - *Telemetry round trip*: [`state_from_telemetry`] then [`telemetry`] returns the pose
//!   and velocities.
//!
//! [`check_robot`] runs all of them on seeded random states (counter-based from the seed,
//! so a case is reproducible from `(seed, case)` alone) and fails when given no cases, so
//! it cannot pass vacuously.
//!
//! ```
//! use formation_core::testing::robot::check_robot;
//! # fn demo<R: formation_core::RobotModel>(my_robot: &R) {
//! assert_eq!(check_robot(my_robot, 200, 7).unwrap(), 200);
//! # }
//! ```
//!
//! [`linearizing_input`]: crate::RobotModel::linearizing_input
//! [`derivative`]: crate::RobotModel::derivative
//! [`output`]: crate::RobotModel::output
//! [`state_from_telemetry`]: crate::RobotModel::state_from_telemetry
//! [`telemetry`]: crate::RobotModel::telemetry

use crate::robot_model::{Command, CommandLimits, RobotModel, Telemetry};
use crate::uncertainty::uniform_pm1;
use nalgebra::Vector2;

/// `ḧ` of `robot` at `state` under the held command `cmd` (δ = 0), by a central
/// difference of `ḣ` along `Ẋ` (see the module docs). Step `s = 1e-5` in state space.
pub fn h_ddot<R: RobotModel + ?Sized>(robot: &R, state: &[f64], cmd: Command) -> Vector2<f64> {
    let n = robot.state_dim();
    let zero = vec![0.0; n];
    let mut xd = vec![0.0; n];
    robot.derivative(state, cmd, &zero, &mut xd);
    let norm = xd.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm == 0.0 {
        return Vector2::zeros();
    }
    let s = 1e-5;
    let shifted = |sign: f64| -> Vector2<f64> {
        let x: Vec<f64> = state
            .iter()
            .zip(&xd)
            .map(|(a, d)| a + sign * s * d / norm)
            .collect();
        robot.output(&x).h_dot
    };
    (shifted(1.0) - shifted(-1.0)) * (norm / (2.0 * s))
}

/// Checks `ḧ = υ` at one state, to `tol · (1 + |υ| + |Ẋ|)`.
///
/// # Errors
/// A message with the model's name, the state, υ and ḧ.
pub fn check_linearization<R: RobotModel + ?Sized>(
    robot: &R,
    state: &[f64],
    upsilon: Vector2<f64>,
    tol: f64,
) -> Result<(), String> {
    let cmd = robot.linearizing_input(state, upsilon);
    let n = robot.state_dim();
    let mut xd = vec![0.0; n];
    robot.derivative(state, cmd, &vec![0.0; n], &mut xd);
    let scale = 1.0 + upsilon.norm() + xd.iter().map(|v| v * v).sum::<f64>().sqrt();
    let hdd = h_ddot(robot, state, cmd);
    if (hdd - upsilon).norm() > tol * scale || !hdd.iter().all(|v| v.is_finite()) {
        return Err(format!(
            "{}: the linearizing input {cmd:?} gives ḧ = {:?}, not υ = {:?} (state {state:?})",
            robot.name(),
            hdd.as_slice(),
            upsilon.as_slice()
        ));
    }
    Ok(())
}

/// Checks that `limits.apply(cmd, previous, period)` lies within the bounds.
///
/// # Errors
/// The bound that is violated.
pub fn check_limits(
    limits: &CommandLimits,
    cmd: Command,
    previous: Command,
    period: f64,
) -> Result<(), String> {
    let (out, _) = limits.apply(cmd, Some(previous), period);
    let eps = 1e-12;
    let within = |v: f64, max: f64| v.abs() <= max + eps;
    if !within(out.u_ref, limits.u_max)
        || !within(out.w_ref, limits.w_max)
        || !within(out.v_ref, limits.v_max)
    {
        return Err(format!(
            "command {out:?} exceeds the speed bounds of {limits:?}"
        ));
    }
    // the rate bound holds whenever the previous command itself was within the speed bounds
    let prev_ok = within(previous.u_ref, limits.u_max) && within(previous.w_ref, limits.w_max);
    if prev_ok {
        if let Some(du) = limits.du_max
            && (out.u_ref - previous.u_ref).abs() > du * period + eps
        {
            return Err(format!(
                "u_ref changes faster than du_max = {du}: {out:?} after {previous:?}"
            ));
        }
        if let Some(dw) = limits.dw_max
            && (out.w_ref - previous.w_ref).abs() > dw * period + eps
        {
            return Err(format!(
                "w_ref changes faster than dw_max = {dw}: {out:?} after {previous:?}"
            ));
        }
    }
    Ok(())
}

/// Runs every check on `cases` seeded random states (positions in [−3, 3] m, headings in
/// [−7, 7] rad, other components — velocities — in [−0.5, 0.5], inside the speed bounds
/// of the robots here, υ in [−2, 2]² m/s²). Returns the number of
/// cases checked.
///
/// # Errors
/// The first failure, or `cases == 0`.
pub fn check_robot<R: RobotModel + ?Sized>(
    robot: &R,
    cases: usize,
    seed: u64,
) -> Result<usize, String> {
    if cases == 0 {
        return Err("the robot conformance suite was given no cases".into());
    }
    let n = robot.state_dim();
    if n < 3 {
        return Err(format!(
            "{}: state_dim {n} < 3 (x, y, ψ come first)",
            robot.name()
        ));
    }
    let mut x = vec![0.0; n];
    let mut back = vec![0.0; n];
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
        check_linearization(robot, &x, ups, 1e-7).map_err(|e| format!("case {case}: {e}"))?;
        // limits: a large command after a random admissible one
        let lim = robot.limits();
        let big = robot.linearizing_input(&x, ups * 50.0);
        let pick = |m: f64| if m.is_finite() { m } else { 1.0 };
        let prev = Command {
            u_ref: draw(ch + 2, 1.0) * pick(lim.u_max),
            w_ref: draw(ch + 3, 1.0) * pick(lim.w_max),
            v_ref: draw(ch + 4, 1.0) * pick(lim.v_max),
        };
        check_limits(lim, big, prev, 0.1)
            .map_err(|e| format!("case {case}: {}: {e}", robot.name()))?;
        // telemetry round trip
        let t: Telemetry = robot.telemetry(&x);
        back.iter_mut().for_each(|v| *v = 0.0);
        robot.state_from_telemetry(&t, &mut back);
        let t2 = robot.telemetry(&back);
        if t2 != t {
            return Err(format!(
                "case {case}: {}: telemetry round trip {t:?} → {t2:?}",
                robot.name()
            ));
        }
        let o = robot.output(&back);
        if (o.h.x - t.x).abs() > 1e-12 || (o.h.y - t.y).abs() > 1e-12 {
            return Err(format!(
                "case {case}: {}: telemetry x, y are not the output point h",
                robot.name()
            ));
        }
    }
    Ok(cases)
}
