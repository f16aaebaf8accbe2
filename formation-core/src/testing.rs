//! Conformance checks that every [`FormationMap`] must pass (feature `testing`).
//!
//! [`check_point`] checks one configuration `(ξ, ξ̇)`:
//! - round trips `φ₁⁻¹(φ₁(ξ)) = ξ` and `φ₁(φ₁⁻¹(z¹)) = z¹` (angles compared wrapped);
//! - `J̄(z¹)` against central finite differences of φ₁⁻¹;
//! - `J̄(z¹) J(ξ) = I` (Remark 2, eq. 38);
//! - `J̄̇(z)z²` against a central finite difference of `J̄` along `z²`;
//! - the map's own (possibly hand-written) `state`, `jbar_mul`, `jbar_dot_z2` and
//!   `acceleration` against the derived ones of [`derived`].
//!
//! # The conformance suite
//! [`Conformance`] bundles everything a formation must pass: proptest-generated
//! configurations on the domain (shrunk and persisted on failure), curated edge cases
//! (angles at their branch cut, nearly coincident robots, collinear chains, …) and
//! inputs that must be rejected (by `forward`, `state`, `inverse`, `jbar_mul`,
//! `jbar_dot_z2` and `acceleration` alike, as an error, never a panic or NaN). It fails
//! if any of the three lists is empty. One line per formation runs it as a test:
//!
//! ```ignore
//! formation_core::conformance_test!(chain_5, my_cases::chain(5));
//! ```
//!
//! where the expression builds a [`Conformance`]; [`strategies::via_inverse`] turns a
//! strategy on `z¹` into one on `(ξ, ξ̇)`. [`check_closed_loop`] checks the controller
//! (31) with the map against the linear error dynamics (32).

use crate::angle::wrap_to_pi;
use crate::formation_map::{FormationMap, Workspace, derived};
use proptest::strategy::{BoxedStrategy, Strategy};
use proptest::test_runner::{Config, FileFailurePersistence, TestCaseError, TestRunner};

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

/// A curated configuration `(ξ, ξ̇)` in the domain, with a name for messages.
#[derive(Debug, Clone, PartialEq)]
pub struct EdgeCase {
    /// What it exercises (e.g. "bearing exactly at the branch cut").
    pub name: String,
    /// Stacked points ξ \[m\].
    pub xi: Vec<f64>,
    /// Stacked velocities ξ̇ [m/s].
    pub xi_dot: Vec<f64>,
}

/// An input that the map must reject with an error.
#[derive(Debug, Clone, PartialEq)]
pub enum Rejection {
    /// A configuration ξ outside the domain of φ₁ (`forward` and `state` must fail).
    Forward {
        /// What it is.
        name: String,
        /// The configuration.
        xi: Vec<f64>,
    },
    /// A formation state z¹ outside the domain of φ₁⁻¹ (`inverse`, `jbar_mul`,
    /// `jbar_dot_z2` and `acceleration` must fail).
    Inverse {
        /// What it is.
        name: String,
        /// The formation state.
        z: Vec<f64>,
    },
}

/// What a passing suite checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Report {
    /// Random configurations checked.
    pub random: u32,
    /// Edge cases checked.
    pub edge: usize,
    /// Rejections checked.
    pub rejected: usize,
}

/// The conformance suite of one formation: a map, a strategy for random
/// configurations, curated edge cases and inputs that must be rejected.
pub struct Conformance<F> {
    map: F,
    strategy: Option<BoxedStrategy<(Vec<f64>, Vec<f64>)>>,
    cases: u32,
    edges: Vec<EdgeCase>,
    rejections: Vec<Rejection>,
    tol: Tolerances,
    persistence: Option<&'static str>,
}

impl<F: FormationMap> Conformance<F> {
    /// An empty suite for `map` (it fails until given cases of every kind).
    pub fn new(map: F) -> Self {
        Self {
            map,
            strategy: None,
            cases: 0,
            edges: Vec::new(),
            rejections: Vec::new(),
            tol: Tolerances::default(),
            persistence: None,
        }
    }
    /// The map under test.
    pub fn map(&self) -> &F {
        &self.map
    }
    /// Random configurations `(ξ, ξ̇)` from `strategy`, `cases` of them (the environment
    /// variable `PROPTEST_CASES` raises the count, as in CI).
    pub fn random<S>(mut self, strategy: S, cases: u32) -> Self
    where
        S: Strategy<Value = (Vec<f64>, Vec<f64>)> + 'static,
    {
        self.strategy = Some(strategy.boxed());
        self.cases = cases;
        self
    }
    /// A curated configuration in the domain.
    pub fn edge(mut self, name: impl Into<String>, xi: Vec<f64>, xi_dot: Vec<f64>) -> Self {
        self.edges.push(EdgeCase {
            name: name.into(),
            xi,
            xi_dot,
        });
        self
    }
    /// A configuration ξ that `forward` must reject.
    pub fn reject_forward(mut self, name: impl Into<String>, xi: Vec<f64>) -> Self {
        self.rejections.push(Rejection::Forward {
            name: name.into(),
            xi,
        });
        self
    }
    /// A formation state z¹ that `inverse` must reject.
    pub fn reject_inverse(mut self, name: impl Into<String>, z: Vec<f64>) -> Self {
        self.rejections.push(Rejection::Inverse {
            name: name.into(),
            z,
        });
        self
    }
    /// Tolerances (default [`Tolerances::default`]).
    pub fn tolerances(mut self, tol: Tolerances) -> Self {
        self.tol = tol;
        self
    }
    /// Persist failing random cases to this file (proptest's regression format; the
    /// [`conformance_test!`](crate::conformance_test) macro sets
    /// `<crate>/proptest-regressions/<test name>.txt`). Seeds in it are replayed first.
    pub fn persist_failures(mut self, path: &'static str) -> Self {
        self.persistence = Some(path);
        self
    }

    /// Runs every check.
    ///
    /// # Errors
    /// A message naming the failed case and property, or an empty list of random cases,
    /// edge cases or rejections (a suite that checks nothing must not pass).
    pub fn run(&self) -> Result<Report, String> {
        let strategy = match (&self.strategy, self.cases) {
            (Some(s), c) if c > 0 => s,
            _ => return err("the conformance suite was given no random cases".into()),
        };
        if self.edges.is_empty() {
            return err("the conformance suite was given no edge cases".into());
        }
        if self.rejections.is_empty() {
            return err("the conformance suite was given no inputs that must be rejected".into());
        }
        for e in &self.edges {
            check_point(&self.map, &e.xi, &e.xi_dot, self.tol)
                .map_err(|m| format!("edge case {:?}: {m}", e.name))?;
        }
        for r in &self.rejections {
            check_rejection(&self.map, r)?;
        }
        let cases = std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse::<u32>().ok())
            .map_or(self.cases, |c| c.max(self.cases));
        let mut config = Config::with_cases(cases);
        config.failure_persistence = self
            .persistence
            .map(|p| Box::new(FileFailurePersistence::Direct(p)) as _);
        let mut runner = TestRunner::new(config);
        let map = &self.map;
        let tol = self.tol;
        runner
            .run(strategy, |(xi, xid)| {
                check_point(map, &xi, &xid, tol).map_err(TestCaseError::fail)
            })
            .map_err(|e| format!("random configurations: {e}"))?;
        Ok(Report {
            random: cases,
            edge: self.edges.len(),
            rejected: self.rejections.len(),
        })
    }
}

/// Checks that `rejection` is rejected with an error by every entry point it reaches.
///
/// # Errors
/// The entry point that accepted it (or returned a non-finite value silently).
pub fn check_rejection<F: FormationMap>(map: &F, rejection: &Rejection) -> Result<(), String> {
    let m = map.dim();
    let mut ws = Workspace::new(m);
    match rejection {
        Rejection::Forward { name, xi } => {
            let mut z = vec![0.0; m];
            if map.forward(xi, &mut z).is_ok() {
                return err(format!(
                    "rejection {name:?}: forward accepted ξ = {xi:?} (gave z¹ = {z:?})"
                ));
            }
            let (mut z1, mut z2) = (vec![0.0; m], vec![0.0; m]);
            let xid = vec![0.1; xi.len()];
            if map.state(xi, &xid, &mut z1, &mut z2, &mut ws).is_ok() {
                return err(format!("rejection {name:?}: state accepted ξ = {xi:?}"));
            }
        }
        Rejection::Inverse { name, z } => {
            let mut xi = vec![0.0; m];
            if map.inverse(z, &mut xi).is_ok() {
                return err(format!(
                    "rejection {name:?}: inverse accepted z¹ = {z:?} (gave ξ = {xi:?})"
                ));
            }
            let v = vec![0.1; z.len()];
            let mut out = vec![0.0; m];
            if map.jbar_mul(z, &v, &mut out, &mut ws).is_ok() {
                return err(format!("rejection {name:?}: jbar_mul accepted z¹ = {z:?}"));
            }
            if map.jbar_dot_z2(z, &v, &mut out, &mut ws).is_ok() {
                return err(format!(
                    "rejection {name:?}: jbar_dot_z2 accepted z¹ = {z:?}"
                ));
            }
            if map.acceleration(z, &v, &v, &mut out, &mut ws).is_ok() {
                return err(format!(
                    "rejection {name:?}: acceleration accepted z¹ = {z:?}"
                ));
            }
        }
    }
    Ok(())
}

/// Strategies for configurations.
pub mod strategies {
    use super::*;
    use proptest::collection::vec;

    /// Configurations `(ξ, ξ̇)` with `ξ = φ₁⁻¹(z¹)` for `z¹` drawn from `z` (so every case
    /// lies in the domain by construction) and `ξ̇` uniform in `[−speed, speed]²ⁿ` [m/s].
    /// States that `inverse` rejects are discarded.
    pub fn via_inverse<F, S>(
        map: F,
        z: S,
        speed: f64,
    ) -> impl Strategy<Value = (Vec<f64>, Vec<f64>)>
    where
        F: FormationMap + Clone + 'static,
        S: Strategy<Value = Vec<f64>> + 'static,
    {
        let m = map.dim();
        (z, vec(-speed..=speed, m)).prop_filter_map(
            "z¹ outside the domain of the inverse",
            move |(z, xid)| {
                let mut xi = vec![0.0; m];
                map.inverse(&z, &mut xi).ok().map(|_| (xi, xid))
            },
        )
    }
}

/// Defines a `#[test]` that runs a [`Conformance`] suite, persisting failing random
/// cases to `<crate>/proptest-regressions/<name>.txt`:
///
/// ```ignore
/// formation_core::conformance_test!(chain_5, cases::chain(5));
/// ```
#[macro_export]
macro_rules! conformance_test {
    ($name:ident, $suite:expr) => {
        #[test]
        fn $name() {
            let suite = $suite.persist_failures(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/proptest-regressions/",
                stringify!($name),
                ".txt"
            ));
            match suite.run() {
                Ok(report) => {
                    assert!(report.random > 0 && report.edge > 0 && report.rejected > 0);
                }
                Err(e) => panic!("{}: {e}", stringify!($name)),
            }
        }
    };
}

/// Checks the closed loop (31)-(32) of `map` against its linear oracle.
///
/// The robots are ideal double integrators `ξ̈ = μ` (Π = 0 in (26)); the controller (31)
/// with diagonal gains `k1`, `k2` drives them from `(ξ₀, ξ̇₀)` towards the constant
/// formation `z1d`, and then each error component obeys `z̃'' + K2 z̃' + K1 z̃ = 0`
/// exactly (32). Both systems are integrated by classical RK4 with step `dt` for
/// `duration` seconds (control evaluated at every stage) and compared at every step.
///
/// Returns the largest deviation found.
///
/// # Errors
/// The largest deviation of `z̃(t)` (angles wrapped) from the oracle exceeds `tol`, the
/// target `z1d` is outside the domain of φ₁⁻¹, or the run leaves the map's domain.
#[allow(clippy::too_many_arguments)]
pub fn check_closed_loop<F: FormationMap + Clone>(
    map: &F,
    xi0: &[f64],
    xi_dot0: &[f64],
    z1d: &[f64],
    k1: &[f64],
    k2: &[f64],
    duration: f64,
    dt: f64,
    tol: f64,
) -> Result<f64, String> {
    use crate::controller::{FormationController, Gains};
    use crate::trajectory::{PerComponent, Profile};
    let m = map.dim();
    let comps = map.components();
    let mut target = vec![0.0; m];
    map.inverse(z1d, &mut target)
        .map_err(|e| format!("the target z¹_d = {z1d:?} is outside the domain: {e}"))?;
    let mut ctrl = FormationController::new(
        map.clone(),
        Gains::Diagonal(k1.to_vec()),
        Gains::Diagonal(k2.to_vec()),
    )
    .map_err(|e| e.to_string())?;
    let desired = PerComponent(
        z1d.iter()
            .map(|&v| Profile::ConstantRate {
                value: v,
                rate: 0.0,
            })
            .collect(),
    );
    ctrl.set_desired(&desired, 0.0);
    let wrap = |k: usize, e: f64| {
        if comps[k].kind.is_angle() {
            wrap_to_pi(e)
        } else {
            e
        }
    };
    // initial errors from the map
    let (mut z1, mut z2) = (vec![0.0; m], vec![0.0; m]);
    let mut ws = Workspace::new(m);
    map.state(xi0, xi_dot0, &mut z1, &mut z2, &mut ws)
        .map_err(|e| format!("initial state: {e}"))?;
    let e: Vec<f64> = (0..m).map(|k| wrap(k, z1d[k] - z1[k])).collect();
    let ed: Vec<f64> = z2.iter().map(|v| -v).collect();
    // one state for RK4: (ξ, ξ̇, z̃, z̃') with (ξ, ξ̇)' = (ξ̇, μ) and the oracle
    // (z̃, z̃')' = (z̃', −K2 z̃' − K1 z̃)
    let mut y = [xi0, xi_dot0, &e[..], &ed[..]].concat();
    let mut scratch = vec![0.0; crate::integrate::RK4_SCRATCH * y.len()];
    let steps = (duration / dt).round() as usize;
    let mut worst = 0.0f64;
    let mut f = |_t: f64, s: &[f64], out: &mut [f64]| -> Result<(), String> {
        let (x, rest) = s.split_at(m);
        let (v, rest) = rest.split_at(m);
        let (es, eds) = rest.split_at(m);
        let (dx, rest) = out.split_at_mut(m);
        let (dv, rest) = rest.split_at_mut(m);
        let (de, dde) = rest.split_at_mut(m);
        dx.copy_from_slice(v);
        dv.copy_from_slice(ctrl.compute(x, v).map_err(|e| e.to_string())?);
        de.copy_from_slice(eds);
        for j in 0..m {
            dde[j] = -k2[j] * eds[j] - k1[j] * es[j];
        }
        Ok(())
    };
    for step in 0..steps {
        let t = step as f64 * dt;
        crate::integrate::try_rk4_step(&mut f, t, dt, &mut y, &mut scratch)
            .map_err(|err| format!("step {step}: {err}"))?;
        let (x, e) = (&y[..m], &y[2 * m..3 * m]);
        map.forward(x, &mut z1)
            .map_err(|err| format!("t = {}: {err}", (step + 1) as f64 * dt))?;
        for k in 0..m {
            let got = wrap(k, z1d[k] - z1[k]);
            let d = (got - e[k]).abs();
            worst = worst.max(d);
            if d > tol {
                return err(format!(
                    "closed loop (32): at t = {:.3} s the error z̃{} = {got} but the linear oracle gives {}",
                    (step + 1) as f64 * dt,
                    k + 1,
                    e[k]
                ));
            }
        }
    }
    Ok(worst)
}

/// The robot conformance suite: checks every [`RobotModel`](crate::RobotModel) must pass
/// (linearization exact, limits respected, telemetry round trip).
pub mod robot;
pub use robot::check_robot;
