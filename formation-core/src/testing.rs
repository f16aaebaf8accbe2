//! Conformance checks that every [`FormationMap`] must pass (feature `testing`).
//!
//! [`check_point`] checks one configuration `(ξ, ξ̇)`:
//! - round trips `φ₁⁻¹(φ₁(ξ)) = ξ` and `φ₁(φ₁⁻¹(z¹)) = z¹` (angles compared wrapped);
//! - `J̄(z¹)` against central finite differences of φ₁⁻¹;
//! - `J̄(z¹) J(ξ) = I` (Remark 2, eq. 38);
//! - `J̄̇(z)z²` against a central finite difference of `J̄` along `z²`;
//! - the map's own (possibly hand-written) `state`, `jbar_mul`, `jbar_dot_z2` and
//!   `acceleration` against the derived ones of [`derived`](crate::derived).
//!
//! [`check_random`] runs it on proptest-generated configurations and fails if it was
//! given no cases, so it cannot pass vacuously.

use crate::angle::wrap_to_pi;
use crate::formation_map::{FormationMap, Workspace, derived};
use proptest::strategy::{Strategy, ValueTree};
use proptest::test_runner::{Config, TestRunner};

/// Tolerances of the checks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Round trips (absolute, per component).
    pub round_trip: f64,
    /// Finite-difference checks (relative to the largest entry, plus absolute).
    pub finite_difference: f64,
    /// `J̄ J = I`.
    pub identity: f64,
    /// Hand-written against derived.
    pub derived: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self {
            round_trip: 1e-9,
            finite_difference: 1e-6,
            identity: 1e-9,
            derived: 1e-10,
        }
    }
}

fn close(a: f64, b: f64, tol: f64, scale: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + scale)
}

fn err<T>(msg: String) -> Result<T, String> {
    Err(msg)
}

/// Checks the map at one configuration `ξ` (must lie in the domain) with velocity `ξ̇`.
///
/// # Errors
/// A message naming the failed property, the component and both values.
pub fn check_point<F: FormationMap>(
    map: &F,
    xi: &[f64],
    xi_dot: &[f64],
    tol: Tolerances,
) -> Result<(), String> {
    let m = map.dim();
    let comps = map.components();
    if comps.len() != m {
        return err(format!(
            "components() has {} entries, dim() is {m}",
            comps.len()
        ));
    }
    let mut ws = Workspace::new(m);
    let (mut z1, mut z2) = (vec![0.0; m], vec![0.0; m]);
    map.forward(xi, &mut z1)
        .map_err(|e| format!("φ₁(ξ) failed at ξ = {xi:?}: {e}"))?;
    // round trip ξ → z → ξ
    let mut xi2 = vec![0.0; m];
    map.inverse(&z1, &mut xi2)
        .map_err(|e| format!("φ₁⁻¹ failed at z¹ = {z1:?}: {e}"))?;
    for k in 0..m {
        if !close(xi[k], xi2[k], tol.round_trip, xi[k].abs()) {
            return err(format!(
                "φ₁⁻¹(φ₁(ξ)) ≠ ξ at component {k}: {} vs {} (ξ = {xi:?})",
                xi2[k], xi[k]
            ));
        }
    }
    // round trip z → ξ → z
    let mut z1b = vec![0.0; m];
    map.forward(&xi2, &mut z1b)
        .map_err(|e| format!("φ₁ failed on φ₁⁻¹(z¹): {e}"))?;
    for k in 0..m {
        let d = if comps[k].kind.is_angle() {
            wrap_to_pi(z1b[k] - z1[k])
        } else {
            z1b[k] - z1[k]
        };
        if d.abs() > tol.round_trip * (1.0 + z1[k].abs()) {
            return err(format!(
                "φ₁(φ₁⁻¹(z¹)) ≠ z¹ at component {k}: {} vs {}",
                z1b[k], z1[k]
            ));
        }
    }
    // z² by the map and by the derived dual evaluation
    map.state(xi, xi_dot, &mut z1b, &mut z2, &mut ws)
        .map_err(|e| format!("state failed: {e}"))?;
    let (mut z1d, mut z2d) = (vec![0.0; m], vec![0.0; m]);
    derived::state(map, xi, xi_dot, &mut z1d, &mut z2d, &mut ws).map_err(|e| e.to_string())?;
    let s2 = z2d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for k in 0..m {
        if !close(z2[k], z2d[k], tol.derived, s2) {
            return err(format!(
                "state: z²[{k}] = {} but the derived value is {}",
                z2[k], z2d[k]
            ));
        }
    }
    // dense J̄ vs central finite differences of φ₁⁻¹
    let jbar = map.jbar(&z1).map_err(|e| e.to_string())?;
    let scale = jbar.amax();
    let mut zp = z1.clone();
    let (mut xp, mut xm) = (vec![0.0; m], vec![0.0; m]);
    for c in 0..m {
        let h = 1e-6 * (1.0 + z1[c].abs());
        zp.copy_from_slice(&z1);
        zp[c] = z1[c] + h;
        map.inverse(&zp, &mut xp).map_err(|e| e.to_string())?;
        zp[c] = z1[c] - h;
        map.inverse(&zp, &mut xm).map_err(|e| e.to_string())?;
        for r in 0..m {
            let fd = (xp[r] - xm[r]) / (2.0 * h);
            if !close(jbar[(r, c)], fd, tol.finite_difference, scale) {
                return err(format!(
                    "J̄[{r},{c}] = {} but the finite difference is {fd}",
                    jbar[(r, c)]
                ));
            }
        }
    }
    // J̄ J = I (38)
    let j = map.jacobian(xi).map_err(|e| e.to_string())?;
    let p = &jbar * &j;
    for r in 0..m {
        for c in 0..m {
            let want = if r == c { 1.0 } else { 0.0 };
            if (p[(r, c)] - want).abs() > tol.identity * (1.0 + scale * j.amax()) {
                return err(format!(
                    "(J̄ J)[{r},{c}] = {} (eq. 38 wants {want})",
                    p[(r, c)]
                ));
            }
        }
    }
    // J̄̇z² vs finite difference of J̄ along z²: (J̄(z¹+h z²) − J̄(z¹−h z²)) z² / 2h
    let mut a = vec![0.0; m];
    map.jbar_dot_z2(&z1, &z2, &mut a, &mut ws)
        .map_err(|e| e.to_string())?;
    let n2 = z2.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    if n2 > 0.0 {
        let h = 1e-5 / n2;
        let (mut jp, mut jm) = (vec![0.0; m], vec![0.0; m]);
        for k in 0..m {
            zp[k] = z1[k] + h * z2[k];
        }
        map.jbar_mul(&zp, &z2, &mut jp, &mut ws)
            .map_err(|e| e.to_string())?;
        for k in 0..m {
            zp[k] = z1[k] - h * z2[k];
        }
        map.jbar_mul(&zp, &z2, &mut jm, &mut ws)
            .map_err(|e| e.to_string())?;
        let sa = a.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        for k in 0..m {
            let fd = (jp[k] - jm[k]) / (2.0 * h);
            if !close(a[k], fd, tol.finite_difference, sa + scale * n2 * n2) {
                return err(format!(
                    "J̄̇z²[{k}] = {} but the finite difference is {fd}",
                    a[k]
                ));
            }
        }
    }
    // overrides against the derived versions
    let mut b = vec![0.0; m];
    derived::jbar_dot_z2(map, &z1, &z2, &mut b, &mut ws).map_err(|e| e.to_string())?;
    let sb = b.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    for k in 0..m {
        if !close(a[k], b[k], tol.derived, sb) {
            return err(format!(
                "jbar_dot_z2[{k}] = {} but the derived value is {}",
                a[k], b[k]
            ));
        }
    }
    let r: Vec<f64> = (0..m).map(|k| ((k as f64) * 0.7).sin() + 0.3).collect();
    map.jbar_mul(&z1, &r, &mut a, &mut ws)
        .map_err(|e| e.to_string())?;
    derived::jbar_mul(map, &z1, &r, &mut b, &mut ws).map_err(|e| e.to_string())?;
    for k in 0..m {
        if !close(a[k], b[k], tol.derived, scale) {
            return err(format!(
                "jbar_mul[{k}] = {} but the derived value is {}",
                a[k], b[k]
            ));
        }
    }
    // acceleration = J̄ r + J̄̇ z²
    let mut mu = vec![0.0; m];
    map.acceleration(&z1, &z2, &r, &mut mu, &mut ws)
        .map_err(|e| e.to_string())?;
    let mut jd = vec![0.0; m];
    derived::jbar_dot_z2(map, &z1, &z2, &mut jd, &mut ws).map_err(|e| e.to_string())?;
    for k in 0..m {
        let want = b[k] + jd[k];
        if !close(mu[k], want, tol.derived, scale + sb) {
            return err(format!(
                "acceleration[{k}] = {} but J̄r + J̄̇z² = {want}",
                mu[k]
            ));
        }
    }
    Ok(())
}

/// Runs [`check_point`] on `cases` configurations drawn from `strategy` (pairs `(ξ, ξ̇)`).
/// Returns the number of cases checked.
///
/// # Errors
/// The first failing case with its message, or `cases == 0` (a suite that checks nothing
/// is an error).
pub fn check_random<F, S>(map: &F, strategy: S, cases: u32, tol: Tolerances) -> Result<u32, String>
where
    F: FormationMap,
    S: Strategy<Value = (Vec<f64>, Vec<f64>)>,
{
    if cases == 0 {
        return err("the conformance suite was given no cases".into());
    }
    let mut runner = TestRunner::new(Config {
        cases,
        ..Config::default()
    });
    let mut checked = 0;
    for _ in 0..cases {
        let tree = strategy
            .new_tree(&mut runner)
            .map_err(|e| format!("strategy failed: {e}"))?;
        let (xi, xid) = tree.current();
        check_point(map, &xi, &xid, tol).map_err(|e| format!("case {checked}: {e}"))?;
        checked += 1;
    }
    Ok(checked)
}
