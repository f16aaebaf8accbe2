//! Helpers shared by the safety tests: robots as the filter sees them, a sampled double
//! integrator, the QP's optimality conditions and the barrier function computed from
//! first principles (finite differences of the motion, not the filter's algebra).
#![allow(dead_code)]

/// The workspace's one counting allocator (`tests/tests/common/alloc.rs`), shared, not copied.
#[path = "../../../tests/tests/common/alloc.rs"]
pub mod alloc;

use formation_core::nalgebra::Vector2;
use formation_core::safety::{AffineCommandMap, Body, SafetyRobot};
use formation_core::{CommandLimits, SafetyFilter, SafetyInput, SafetyReport};
use formation_safety::{CbfFilter, QpSnapshot};

/// A point robot whose "command" is `υ` itself (`M = I`, `c = 0`), without limits.
pub fn point(h: [f64; 2], v: [f64; 2], body: Body) -> SafetyRobot {
    SafetyRobot {
        h: Vector2::from(h),
        h_dot: Vector2::from(v),
        psi: 0.0,
        map: AffineCommandMap {
            m: [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]],
            c: [0.0; 3],
        },
        limits: CommandLimits::unbounded(),
        previous: None,
        body,
    }
}

/// `n` point robots at rest on a circle of `radius` [m] (angles `2πk/n + 0.03 sin k`, so
/// that no three pass through the centre at once), each with its antipode as its goal.
pub fn antipodal(n: usize, radius: f64, body: Body) -> (Vec<SafetyRobot>, Vec<Vector2<f64>>) {
    (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64 + 0.03 * (k as f64).sin();
            let h = radius * Vector2::new(a.cos(), a.sin());
            (point([h.x, h.y], [0.0, 0.0], body), -h)
        })
        .unzip()
}

/// Checks the KKT conditions of `min ½xᵀPx + qᵀx s.t. Ax + s = b, s ≥ 0` at the snapshot's
/// `(x, s, z)`: stationarity `Px + q + Aᵀz = 0`, primal feasibility `Ax + s = b`, `s ≥ 0`,
/// dual feasibility `z ≥ 0` and complementarity `sᵢzᵢ = 0`, each to `tol` relative to the
/// size of its terms (as an interior-point solver measures them; the tests pass ten times
/// the solver's tolerance). Returns the largest relative residual.
pub fn check_kkt(qp: &QpSnapshot, tol: f64) -> f64 {
    let (n, m) = (qp.q.len(), qp.b.len());
    assert_eq!(qp.x.len(), n);
    assert_eq!((qp.z.len(), qp.s.len()), (m, m));
    let mut grad: Vec<f64> = (0..n).map(|j| qp.p_diag[j] * qp.x[j] + qp.q[j]).collect();
    // the size of the terms of each stationarity entry
    let mut size: Vec<f64> = (0..n)
        .map(|j| 1.0 + (qp.p_diag[j] * qp.x[j]).abs() + qp.q[j].abs())
        .collect();
    let mut ax = vec![0.0; m];
    let mut ax_size = vec![0.0; m];
    for j in 0..n {
        for k in qp.colptr[j]..qp.colptr[j + 1] {
            let i = qp.rowval[k];
            grad[j] += qp.nzval[k] * qp.z[i];
            size[j] += (qp.nzval[k] * qp.z[i]).abs();
            ax[i] += qp.nzval[k] * qp.x[j];
            ax_size[i] += (qp.nzval[k] * qp.x[j]).abs();
        }
    }
    let primal_objective: f64 = (0..n)
        .map(|j| 0.5 * qp.p_diag[j] * qp.x[j] * qp.x[j] + qp.q[j] * qp.x[j])
        .sum();
    let gap_scale = 1.0 + primal_objective.abs();
    let mut worst: f64 = 0.0;
    for j in 0..n {
        let r = grad[j].abs() / size[j];
        assert!(
            r <= tol,
            "stationarity of x[{j}]: {} (terms of size {})",
            grad[j],
            size[j]
        );
        worst = worst.max(r);
    }
    let mut gap = 0.0;
    for i in 0..m {
        let row_scale = 1.0 + ax_size[i] + qp.b[i].abs() + qp.s[i].abs();
        let prim = (ax[i] + qp.s[i] - qp.b[i]).abs() / row_scale;
        assert!(prim <= tol, "primal residual of row {i}: {prim}");
        assert!(
            ax[i] <= qp.b[i] + tol * row_scale,
            "row {i} violated: {} > {}",
            ax[i],
            qp.b[i]
        );
        assert!(qp.s[i] >= -tol, "slack s[{i}] = {} < 0", qp.s[i]);
        assert!(qp.z[i] >= -tol, "multiplier z[{i}] = {} < 0", qp.z[i]);
        gap += qp.s[i] * qp.z[i];
        worst = worst.max(prim);
    }
    // sᵀz is the duality gap (pobj − dobj); each term is ≥ 0 so each is below it
    let rel_gap = gap.abs() / gap_scale;
    assert!(
        rel_gap <= tol,
        "complementarity: sᵀz = {gap} (objective {primal_objective})"
    );
    worst.max(rel_gap)
}

/// `b(τ) = |dp(τ)|² − D²` of points moving with constant accelerations from `(h, v)`.
pub fn b_of(
    tau: f64,
    hi: &SafetyRobot,
    ai: Vector2<f64>,
    hj: &SafetyRobot,
    aj: Vector2<f64>,
    d: f64,
) -> f64 {
    let p = |r: &SafetyRobot, a: Vector2<f64>| r.h + r.h_dot * tau + 0.5 * a * tau * tau;
    (p(hi, ai) - p(hj, aj)).norm_squared() - d * d
}

/// `ψ = b̈ + k₁ḃ + k₀b` at τ = 0 by central differences of the motion (step 1e-4 s).
pub fn psi_fd(k1: f64, k0: f64, f: impl Fn(f64) -> f64) -> f64 {
    let e = 1e-4;
    let (bm, b0, bp) = (f(-e), f(0.0), f(e));
    (bp - 2.0 * b0 + bm) / (e * e) + k1 * (bp - bm) / (2.0 * e) + k0 * b0
}

/// The sampled double integrator `ḧ = υ` with `υ` held for `period`: exact update.
pub fn hold_step(robots: &mut [SafetyRobot], upsilon: &[f64], period: f64) {
    for (i, r) in robots.iter_mut().enumerate() {
        let a = Vector2::new(upsilon[2 * i], upsilon[2 * i + 1]);
        r.h += r.h_dot * period + 0.5 * a * period * period;
        r.h_dot += a * period;
    }
}

/// The smallest distance between output points of robots `i`, `j` during a hold of
/// `period` from their current states under `upsilon` (20 sub-samples and the ends).
pub fn min_distance_during_hold(
    robots: &[SafetyRobot],
    upsilon: &[f64],
    period: f64,
    i: usize,
    j: usize,
) -> f64 {
    let a = |k: usize| Vector2::new(upsilon[2 * k], upsilon[2 * k + 1]);
    (0..=20)
        .map(|s| {
            let t = period * s as f64 / 20.0;
            let p = |k: usize| robots[k].h + robots[k].h_dot * t + 0.5 * a(k) * t * t;
            (p(i) - p(j)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

/// One filter step with the period's inputs.
pub fn step(
    filter: &mut CbfFilter,
    robots: &[SafetyRobot],
    obstacles: &[formation_core::Obstacle],
    nominal: &[f64],
    period: f64,
    upsilon: &mut [f64],
) -> SafetyReport {
    let input = SafetyInput {
        robots,
        obstacles,
        nominal,
        period,
    };
    filter
        .filter(&input, upsilon)
        .expect("the filter step succeeds")
}
