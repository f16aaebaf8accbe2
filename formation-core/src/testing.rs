//! Conformance checks that every [`FormationMap`] must pass (feature `testing`).
//!
//! [`check_point`] checks one configuration `(ξ, ξ̇)`:
//! - round trips `φ₁⁻¹(φ₁(ξ)) = ξ` and `φ₁(φ₁⁻¹(z¹)) = z¹` (angles compared wrapped);
//! - `J̄(z¹)` against central finite differences of φ₁⁻¹;
//! - `J̄(z¹) J(ξ) = I` (Remark 2, eq. 38);
//! - `J̄̇(z)z²` against a central finite difference of `J̄` along `z²`;
//! - the map's own (possibly hand-written) `state` (its `z¹` against φ₁(ξ), its `z²`),
//!   `jbar_mul`, `jbar_dot_z2` and `acceleration` against the derived ones of [`derived`].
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
//!
//! # A suite that cannot be escaped
//! Every call of a user method (the map's `forward`, `inverse`, `state`, `jbar_mul`,
//! `jbar_dot_z2`, `acceleration`, `jbar`, `jacobian`, `components`, `dim`, and the robot
//! model's methods in [`check_robot`]) runs under `catch_unwind`: a panic becomes a
//! failed case, [`ConformanceError::Panicked`], naming the method, its input and the
//! panic message. In the random cases (and in [`strategies::via_inverse`], which calls
//! `inverse` while drawing) it is shrunk and persisted like any other failure. Every
//! output is checked on its own, before it is used: a method that leaves an entry
//! unwritten or returns a NaN is blamed for it ([`ConformanceError::Unwritten`],
//! [`ConformanceError::NonFinite`]), so a NaN that `forward` produced is never reported as
//! `inverse` rejecting it. (Panics are caught only when the test profile unwinds, the
//! default; with `panic = "abort"` a panic ends the test binary.)
//!
//! Failures are typed: [`ConformanceError`] carries the case, the [`Call`] (method and
//! arguments) and the values.
//!
//! # What a user's crate needs
//! `formation-core` with the feature `testing` under `[dev-dependencies]`; the strategies
//! are proptest's, re-exported as [`testing::proptest`](proptest) so that no direct
//! dependency on it is needed (a direct one must be proptest 1.x).

use crate::angle::wrap_to_pi;
use crate::error::FormationError;
use crate::formation_map::{FormationMap, Workspace, derived};
use nalgebra::DMatrix;
use proptest::strategy::{BoxedStrategy, Strategy};
use proptest::test_runner::{Config, FileFailurePersistence, TestCaseError, TestError, TestRunner};
use std::any::Any;
use std::cell::RefCell;
use std::panic::{AssertUnwindSafe, catch_unwind};

mod error;
pub use error::{Call, Case, CaseKind, Check, ConformanceError, Method};
/// The property-testing crate the suite runs on, for writing strategies.
pub use proptest;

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

/// `|a − b| ≤ tol (1 + scale)`; false when either is NaN.
fn close(a: f64, b: f64, tol: f64, scale: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + scale)
}

/// `x ≤ bound`; false when either is NaN, so a NaN never passes a check.
fn within(x: f64, bound: f64) -> bool {
    x <= bound
}

/// What an output buffer holds before a user method writes it: a NaN with a payload no
/// arithmetic produces, so an entry still holding it was not written.
const UNWRITTEN: f64 = f64::from_bits(0x7ff8_dead_beef_0001);

/// Fills `buf` with [`UNWRITTEN`].
fn fresh(buf: &mut [f64]) {
    buf.iter_mut().for_each(|v| *v = UNWRITTEN);
}

/// The message of a caught panic.
fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "<non-string panic payload>".to_string()
    }
}

/// Runs `f`, one call of a user method, turning a panic into
/// [`ConformanceError::Panicked`] for the call `call()`.
fn guard<T>(call: &dyn Fn() -> Call, f: impl FnOnce() -> T) -> Result<T, ConformanceError> {
    catch_unwind(AssertUnwindSafe(f)).map_err(|p| ConformanceError::Panicked {
        call: call(),
        message: panic_message(p.as_ref()),
    })
}

/// [`guard`] for a fallible map method: its error becomes [`ConformanceError::Failed`].
fn fallible(
    call: &dyn Fn() -> Call,
    f: impl FnOnce() -> Result<(), FormationError>,
) -> Result<(), ConformanceError> {
    guard(call, f)?.map_err(|source| ConformanceError::Failed {
        call: call(),
        source,
    })
}

/// Every entry of `out` (filled by [`fresh`] before the call) written and finite.
fn written(
    call: &dyn Fn() -> Call,
    output: &'static str,
    out: &[f64],
) -> Result<(), ConformanceError> {
    if let Some(index) = out.iter().position(|v| v.to_bits() == UNWRITTEN.to_bits()) {
        return Err(ConformanceError::Unwritten {
            call: call(),
            output,
            index,
            len: out.len(),
        });
    }
    finite(call, output, out)
}

/// Every entry of `out` finite.
fn finite(
    call: &dyn Fn() -> Call,
    output: &'static str,
    out: &[f64],
) -> Result<(), ConformanceError> {
    match out.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(ConformanceError::NonFinite {
            call: call(),
            output,
            index,
            value: out[index],
        }),
    }
}

/// A dense `m × m` matrix with finite entries.
fn square(
    call: &dyn Fn() -> Call,
    output: &'static str,
    a: &DMatrix<f64>,
    dim: usize,
) -> Result<(), ConformanceError> {
    if a.nrows() != dim || a.ncols() != dim {
        return Err(ConformanceError::Shape {
            call: call(),
            rows: a.nrows(),
            cols: a.ncols(),
            dim,
        });
    }
    // row-major index for the message
    let t = a.transpose();
    finite(call, output, t.as_slice())
}

fn mismatch(check: Check, row: usize, col: Option<usize>, got: f64, want: f64) -> ConformanceError {
    ConformanceError::Mismatch {
        check,
        row,
        col,
        got,
        want,
    }
}

fn amax(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

/// `m = dim()` of `map`, checked against `robot_count()` (both user methods, guarded).
fn dimension<F: FormationMap + ?Sized>(map: &F) -> Result<usize, ConformanceError> {
    let robots = guard(&|| Call::new(Method::RobotCount), || map.robot_count())?;
    let dim = guard(&|| Call::new(Method::Dim), || map.dim())?;
    if robots == 0 || Some(dim) != robots.checked_mul(2) {
        return Err(ConformanceError::Dimension { robots, dim });
    }
    Ok(dim)
}

/// Checks the map at one configuration `ξ` (must lie in the domain) with velocity `ξ̇`.
///
/// Every user method runs guarded and every output is checked for being written and
/// finite before it is used (see the module docs), so a failure names the method that
/// caused it.
///
/// # Errors
/// The failed property with the entry and both values ([`ConformanceError::Mismatch`]),
/// or the user call that panicked, failed, left an entry unwritten or returned a
/// non-finite value.
pub fn check_point<F: FormationMap>(
    map: &F,
    xi: &[f64],
    xi_dot: &[f64],
    tol: Tolerances,
) -> Result<(), ConformanceError> {
    let m = dimension(map)?;
    let comps = guard(&|| Call::new(Method::Components), || map.components())?;
    for (what, got) in [
        ("components()", comps.len()),
        ("ξ", xi.len()),
        ("ξ̇", xi_dot.len()),
    ] {
        if got != m {
            return Err(ConformanceError::Length { what, got, want: m });
        }
    }
    let mut ws = Workspace::new(m);
    let (mut z1, mut z2) = (vec![0.0; m], vec![0.0; m]);
    // φ₁(ξ), checked on its own before anything uses it
    let call = || Call::new(Method::Forward).arg("ξ", xi);
    fresh(&mut z1);
    fallible(&call, || map.forward(xi, &mut z1))?;
    written(&call, "z¹", &z1)?;
    // round trip ξ → z → ξ
    let mut xi2 = vec![0.0; m];
    let call = || Call::new(Method::Inverse).arg("z¹", &z1);
    fresh(&mut xi2);
    fallible(&call, || map.inverse(&z1, &mut xi2))?;
    written(&call, "ξ", &xi2)?;
    // the domain test agrees: z¹ = φ₁(ξ) is in the inverse's domain
    let call = || Call::new(Method::CheckInverse).arg("z¹", &z1);
    let mut scratch = vec![0.0; m];
    fallible(&call, || map.check_inverse(&z1, &mut scratch))?;
    for k in 0..m {
        if !close(xi[k], xi2[k], tol.round_trip, xi[k].abs()) {
            return Err(mismatch(Check::RoundTripXi, k, None, xi2[k], xi[k]));
        }
    }
    // round trip z → ξ → z
    let mut z1b = vec![0.0; m];
    let call = || Call::new(Method::Forward).arg("ξ", &xi2);
    fresh(&mut z1b);
    fallible(&call, || map.forward(&xi2, &mut z1b))?;
    written(&call, "z¹", &z1b)?;
    for k in 0..m {
        let d = if comps[k].kind.is_angle() {
            wrap_to_pi(z1b[k] - z1[k])
        } else {
            z1b[k] - z1[k]
        };
        if !within(d.abs(), tol.round_trip * (1.0 + z1[k].abs())) {
            return Err(mismatch(Check::RoundTripZ, k, None, z1b[k], z1[k]));
        }
    }
    // z¹, z² by the map and by the derived dual evaluation
    let call = || Call::new(Method::State).arg("ξ", xi).arg("ξ̇", xi_dot);
    fresh(&mut z1b);
    fresh(&mut z2);
    fallible(&call, || map.state(xi, xi_dot, &mut z1b, &mut z2, &mut ws))?;
    written(&call, "z¹", &z1b)?;
    written(&call, "z²", &z2)?;
    let (mut z1d, mut z2d) = (vec![0.0; m], vec![0.0; m]);
    let call = || {
        Call::new(Method::Forward)
            .arg("ξ", xi)
            .arg("ξ̇ (dual part)", xi_dot)
    };
    fallible(&call, || {
        derived::state(map, xi, xi_dot, &mut z1d, &mut z2d, &mut ws)
    })?;
    finite(&call, "z² (dual part)", &z2d)?;
    let s1 = amax(&z1);
    let s2 = amax(&z2d);
    for k in 0..m {
        if !close(z1b[k], z1[k], tol.derived, s1) {
            return Err(mismatch(Check::StateZ1, k, None, z1b[k], z1[k]));
        }
        if !close(z2[k], z2d[k], tol.derived, s2) {
            return Err(mismatch(Check::StateZ2, k, None, z2[k], z2d[k]));
        }
    }
    // dense J̄ vs central finite differences of φ₁⁻¹
    let call = || Call::new(Method::Jbar).arg("z¹", &z1);
    let jbar = guard(&call, || map.jbar(&z1))?.map_err(|source| ConformanceError::Failed {
        call: call(),
        source,
    })?;
    square(&call, "J̄", &jbar, m)?;
    let scale = jbar.amax();
    let mut zp = z1.clone();
    let (mut xp, mut xm) = (vec![0.0; m], vec![0.0; m]);
    for c in 0..m {
        let h = 1e-6 * (1.0 + z1[c].abs());
        for (sign, out) in [(1.0, &mut xp), (-1.0, &mut xm)] {
            zp.copy_from_slice(&z1);
            zp[c] = z1[c] + sign * h;
            let call = || Call::new(Method::Inverse).arg("z¹", &zp);
            fresh(out);
            fallible(&call, || map.inverse(&zp, out))?;
            written(&call, "ξ", out)?;
        }
        for r in 0..m {
            let fd = (xp[r] - xm[r]) / (2.0 * h);
            if !close(jbar[(r, c)], fd, tol.finite_difference, scale) {
                return Err(mismatch(
                    Check::JbarFiniteDifference,
                    r,
                    Some(c),
                    jbar[(r, c)],
                    fd,
                ));
            }
        }
    }
    // J̄ J = I (38)
    let call = || Call::new(Method::Jacobian).arg("ξ", xi);
    let j = guard(&call, || map.jacobian(xi))?.map_err(|source| ConformanceError::Failed {
        call: call(),
        source,
    })?;
    square(&call, "J", &j, m)?;
    let p = &jbar * &j;
    for r in 0..m {
        for c in 0..m {
            let want = if r == c { 1.0 } else { 0.0 };
            if !within(
                (p[(r, c)] - want).abs(),
                tol.identity * (1.0 + scale * j.amax()),
            ) {
                return Err(mismatch(Check::Identity, r, Some(c), p[(r, c)], want));
            }
        }
    }
    // J̄̇z² vs finite difference of J̄ along z²: (J̄(z¹+h z²) − J̄(z¹−h z²)) z² / 2h
    let mut a = vec![0.0; m];
    let call = || Call::new(Method::JbarDotZ2).arg("z¹", &z1).arg("z²", &z2);
    fresh(&mut a);
    fallible(&call, || map.jbar_dot_z2(&z1, &z2, &mut a, &mut ws))?;
    written(&call, "J̄̇z²", &a)?;
    let n2 = amax(&z2);
    if n2 > 0.0 {
        let h = 1e-5 / n2;
        let (mut jp, mut jm) = (vec![0.0; m], vec![0.0; m]);
        for (sign, out) in [(1.0, &mut jp), (-1.0, &mut jm)] {
            for k in 0..m {
                zp[k] = z1[k] + sign * h * z2[k];
            }
            let call = || Call::new(Method::JbarMul).arg("z¹", &zp).arg("r", &z2);
            fresh(out);
            fallible(&call, || map.jbar_mul(&zp, &z2, out, &mut ws))?;
            written(&call, "J̄r", out)?;
        }
        let sa = amax(&a);
        for k in 0..m {
            let fd = (jp[k] - jm[k]) / (2.0 * h);
            if !close(a[k], fd, tol.finite_difference, sa + scale * n2 * n2) {
                return Err(mismatch(
                    Check::JbarDotZ2FiniteDifference,
                    k,
                    None,
                    a[k],
                    fd,
                ));
            }
        }
    }
    // overrides against the derived versions
    let mut b = vec![0.0; m];
    let call = || {
        Call::new(Method::Inverse)
            .arg("z¹", &z1)
            .arg("z² (both dual parts)", &z2)
    };
    fallible(&call, || {
        derived::jbar_dot_z2(map, &z1, &z2, &mut b, &mut ws)
    })?;
    finite(&call, "J̄̇z² (hyper-dual part)", &b)?;
    let sb = amax(&b);
    for k in 0..m {
        if !close(a[k], b[k], tol.derived, sb) {
            return Err(mismatch(Check::JbarDotZ2Derived, k, None, a[k], b[k]));
        }
    }
    let jd = b.clone();
    let r: Vec<f64> = (0..m).map(|k| ((k as f64) * 0.7).sin() + 0.3).collect();
    let call = || Call::new(Method::JbarMul).arg("z¹", &z1).arg("r", &r);
    fresh(&mut a);
    fallible(&call, || map.jbar_mul(&z1, &r, &mut a, &mut ws))?;
    written(&call, "J̄r", &a)?;
    let call = || {
        Call::new(Method::Inverse)
            .arg("z¹", &z1)
            .arg("r (dual part)", &r)
    };
    fallible(&call, || derived::jbar_mul(map, &z1, &r, &mut b, &mut ws))?;
    finite(&call, "J̄r (dual part)", &b)?;
    for k in 0..m {
        if !close(a[k], b[k], tol.derived, scale) {
            return Err(mismatch(Check::JbarMulDerived, k, None, a[k], b[k]));
        }
    }
    // acceleration = J̄ r + J̄̇ z²
    let mut mu = vec![0.0; m];
    let call = || {
        Call::new(Method::Acceleration)
            .arg("z¹", &z1)
            .arg("z²", &z2)
            .arg("r", &r)
    };
    fresh(&mut mu);
    fallible(&call, || map.acceleration(&z1, &z2, &r, &mut mu, &mut ws))?;
    written(&call, "μ", &mu)?;
    for k in 0..m {
        let want = b[k] + jd[k];
        if !close(mu[k], want, tol.derived, scale + sb) {
            return Err(mismatch(Check::AccelerationSum, k, None, mu[k], want));
        }
    }
    Ok(())
}

/// Checks one drawn [`Case`]: [`check_point`] for a configuration, the drawing's own
/// error for a case that could not be drawn.
///
/// # Errors
/// As [`check_point`].
pub fn check_case<F: FormationMap>(
    map: &F,
    case: &Case,
    tol: Tolerances,
) -> Result<(), ConformanceError> {
    match case {
        Case::Point { xi, xi_dot } => check_point(map, xi, xi_dot, tol),
        Case::Invalid(e) => Err((**e).clone()),
    }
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
    strategy: Option<BoxedStrategy<Case>>,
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
    /// Random cases from `strategy`, `cases` of them (the environment variable
    /// `PROPTEST_CASES` raises the count, as in CI). The strategy draws configurations
    /// `(ξ, ξ̇)` or [`Case`]s (as [`strategies::via_inverse`] does).
    pub fn random<S>(mut self, strategy: S, cases: u32) -> Self
    where
        S: Strategy + 'static,
        S::Value: Into<Case>,
    {
        self.strategy = Some(strategy.prop_map(Into::into).boxed());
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

    /// Runs every check: the edge cases, the rejections, then the random cases.
    ///
    /// # Errors
    /// The first failure, wrapped in the case it happened in
    /// ([`ConformanceError::Edge`], [`ConformanceError::Rejection`] or, shrunk to a minimal
    /// case, [`ConformanceError::Random`]); or an empty list of random cases, edge cases or
    /// rejections ([`ConformanceError::NoCases`]: a suite that checks nothing must not
    /// pass).
    pub fn run(&self) -> Result<Report, ConformanceError> {
        let strategy = match (&self.strategy, self.cases) {
            (Some(s), c) if c > 0 => s,
            _ => return Err(ConformanceError::NoCases(CaseKind::Random)),
        };
        if self.edges.is_empty() {
            return Err(ConformanceError::NoCases(CaseKind::Edge));
        }
        if self.rejections.is_empty() {
            return Err(ConformanceError::NoCases(CaseKind::Rejection));
        }
        for e in &self.edges {
            check_point(&self.map, &e.xi, &e.xi_dot, self.tol).map_err(|source| {
                ConformanceError::Edge {
                    name: e.name.clone(),
                    source: Box::new(source),
                }
            })?;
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
        let (map, tol) = (&self.map, self.tol);
        // the typed error of the latest failing case (the minimal one once shrinking ends)
        let last = RefCell::new(None);
        let outcome = runner.run(strategy, |case| {
            check_case(map, &case, tol).map_err(|e| {
                let reason = e.to_string();
                *last.borrow_mut() = Some(e);
                TestCaseError::fail(reason)
            })
        });
        match outcome {
            Ok(()) => Ok(Report {
                random: cases,
                edge: self.edges.len(),
                rejected: self.rejections.len(),
            }),
            Err(TestError::Fail(reason, case)) => {
                // the typed error of the minimal case itself (checks are deterministic)
                let source = check_case(map, &case, tol)
                    .err()
                    .or_else(|| last.take())
                    .unwrap_or_else(|| ConformanceError::Aborted {
                        reason: reason.to_string(),
                    });
                Err(ConformanceError::Random {
                    case,
                    source: Box::new(source),
                })
            }
            Err(TestError::Abort(reason)) => Err(ConformanceError::Aborted {
                reason: reason.to_string(),
            }),
        }
    }
}

/// Checks that `rejection` is rejected with an error by every entry point it reaches.
///
/// # Errors
/// [`ConformanceError::Rejection`] around the entry point that accepted it
/// ([`ConformanceError::Accepted`]) or panicked on it.
pub fn check_rejection<F: FormationMap>(
    map: &F,
    rejection: &Rejection,
) -> Result<(), ConformanceError> {
    let (name, result) = match rejection {
        Rejection::Forward { name, xi } => (name, rejects_forward(map, xi)),
        Rejection::Inverse { name, z } => (name, rejects_inverse(map, z)),
    };
    result.map_err(|source| ConformanceError::Rejection {
        name: name.clone(),
        source: Box::new(source),
    })
}

/// The guarded result of one call on an input outside the domain: `Ok` when it returned
/// an error, [`ConformanceError::Accepted`] with what it wrote when it returned `Ok`.
fn rejected(
    call: &dyn Fn() -> Call,
    result: Result<Result<(), FormationError>, ConformanceError>,
    output: &[f64],
) -> Result<(), ConformanceError> {
    match result? {
        Err(_) => Ok(()),
        Ok(()) => Err(ConformanceError::Accepted {
            call: call(),
            output: output.to_vec(),
        }),
    }
}

fn rejects_forward<F: FormationMap>(map: &F, xi: &[f64]) -> Result<(), ConformanceError> {
    let m = dimension(map)?;
    let mut ws = Workspace::new(m);
    let mut z = vec![0.0; m];
    let call = || Call::new(Method::Forward).arg("ξ", xi);
    let result = guard(&call, || map.forward(xi, &mut z));
    rejected(&call, result, &z)?;
    let (mut z1, mut z2) = (vec![0.0; m], vec![0.0; m]);
    let xid = vec![0.1; xi.len()];
    let call = || Call::new(Method::State).arg("ξ", xi).arg("ξ̇", &xid);
    let result = guard(&call, || map.state(xi, &xid, &mut z1, &mut z2, &mut ws));
    rejected(&call, result, &[z1, z2].concat())
}

fn rejects_inverse<F: FormationMap>(map: &F, z: &[f64]) -> Result<(), ConformanceError> {
    let m = dimension(map)?;
    let mut ws = Workspace::new(m);
    let mut out = vec![0.0; m];
    let call = || Call::new(Method::Inverse).arg("z¹", z);
    let result = guard(&call, || map.inverse(z, &mut out));
    rejected(&call, result, &out)?;
    let call = || Call::new(Method::CheckInverse).arg("z¹", z);
    let result = guard(&call, || map.check_inverse(z, &mut out));
    rejected(&call, result, &out)?;
    let v = vec![0.1; z.len()];
    let call = || Call::new(Method::JbarMul).arg("z¹", z).arg("r", &v);
    let result = guard(&call, || map.jbar_mul(z, &v, &mut out, &mut ws));
    rejected(&call, result, &out)?;
    let call = || Call::new(Method::JbarDotZ2).arg("z¹", z).arg("z²", &v);
    let result = guard(&call, || map.jbar_dot_z2(z, &v, &mut out, &mut ws));
    rejected(&call, result, &out)?;
    let call = || {
        Call::new(Method::Acceleration)
            .arg("z¹", z)
            .arg("z²", &v)
            .arg("r", &v)
    };
    let result = guard(&call, || map.acceleration(z, &v, &v, &mut out, &mut ws));
    rejected(&call, result, &out)
}

/// Strategies for configurations.
pub mod strategies {
    use super::*;
    use proptest::collection::vec;

    /// Configurations `(ξ, ξ̇)` with `ξ = φ₁⁻¹(z¹)` for `z¹` drawn from `z` (so every case
    /// lies in the domain by construction) and `ξ̇` uniform in `[−speed, speed]²ⁿ` [m/s].
    /// States that `inverse` rejects are discarded.
    ///
    /// `inverse` is a user method called while drawing: where it panics, or returns `Ok`
    /// with an entry of ξ unwritten or non-finite, the draw is a [`Case::Invalid`] naming
    /// the call, which the suite fails, shrinks (on `z¹`) and persists like any other case.
    pub fn via_inverse<F, S>(map: F, z: S, speed: f64) -> impl Strategy<Value = Case>
    where
        F: FormationMap + Clone + 'static,
        S: Strategy<Value = Vec<f64>> + 'static,
    {
        // a map whose dim() panics gets no velocities; the suite reports the panic
        let m = guard(&|| Call::new(Method::Dim), || map.dim()).unwrap_or(0);
        (z, vec(-speed..=speed, m)).prop_filter_map(
            "z¹ outside the domain of the inverse",
            move |(z, xi_dot)| {
                let mut xi = vec![0.0; m];
                fresh(&mut xi);
                let call = || Call::new(Method::Inverse).arg("z¹", &z);
                let invalid = |e| Some(Case::Invalid(Box::new(e)));
                match guard(&call, || map.inverse(&z, &mut xi)) {
                    Err(panicked) => invalid(panicked),
                    Ok(Err(_)) => None,
                    Ok(Ok(())) => match written(&call, "ξ", &xi) {
                        Ok(()) => Some(Case::Point { xi, xi_dot }),
                        Err(e) => invalid(e),
                    },
                }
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
/// [`ConformanceError::Oracle`] when the deviation of `z̃(t)` (angles wrapped) from the
/// oracle exceeds `tol` (or is NaN); the target `z1d` outside the domain of φ₁⁻¹
/// ([`ConformanceError::Failed`]); the run leaving the map's domain
/// ([`ConformanceError::LeftDomain`]); a map method panicking inside the controller
/// ([`ConformanceError::ControllerPanicked`]); or any failure of the map's own calls.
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
) -> Result<f64, ConformanceError> {
    use crate::controller::{FormationController, Gains};
    use crate::trajectory::{PerComponent, Profile};
    let m = dimension(map)?;
    let comps = guard(&|| Call::new(Method::Components), || map.components())?;
    for (what, got) in [
        ("components()", comps.len()),
        ("ξ₀", xi0.len()),
        ("ξ̇₀", xi_dot0.len()),
        ("z¹_d", z1d.len()),
        ("K1", k1.len()),
        ("K2", k2.len()),
    ] {
        if got != m {
            return Err(ConformanceError::Length { what, got, want: m });
        }
    }
    let mut target = vec![0.0; m];
    let call = || Call::new(Method::Inverse).arg("z¹", z1d);
    fresh(&mut target);
    fallible(&call, || map.inverse(z1d, &mut target))?;
    written(&call, "ξ", &target)?;
    let mut ctrl = FormationController::new(
        map.clone(),
        Gains::Diagonal(k1.to_vec()),
        Gains::Diagonal(k2.to_vec()),
    )
    .map_err(ConformanceError::Setup)?;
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
    let call = || Call::new(Method::State).arg("ξ", xi0).arg("ξ̇", xi_dot0);
    fresh(&mut z1);
    fresh(&mut z2);
    fallible(&call, || map.state(xi0, xi_dot0, &mut z1, &mut z2, &mut ws))?;
    written(&call, "z¹", &z1)?;
    written(&call, "z²", &z2)?;
    let e: Vec<f64> = (0..m).map(|k| wrap(k, z1d[k] - z1[k])).collect();
    let ed: Vec<f64> = z2.iter().map(|v| -v).collect();
    // one state for RK4: (ξ, ξ̇, z̃, z̃') with (ξ, ξ̇)' = (ξ̇, μ) and the oracle
    // (z̃, z̃')' = (z̃', −K2 z̃' − K1 z̃)
    let mut y = [xi0, xi_dot0, &e[..], &ed[..]].concat();
    let mut scratch = vec![0.0; crate::integrate::RK4_SCRATCH * y.len()];
    let steps = (duration / dt).round() as usize;
    let mut worst = 0.0f64;
    let mut f = |_t: f64, s: &[f64], out: &mut [f64]| -> Result<(), FormationError> {
        let (x, rest) = s.split_at(m);
        let (v, rest) = rest.split_at(m);
        let (es, eds) = rest.split_at(m);
        let (dx, rest) = out.split_at_mut(m);
        let (dv, rest) = rest.split_at_mut(m);
        let (de, dde) = rest.split_at_mut(m);
        dx.copy_from_slice(v);
        dv.copy_from_slice(ctrl.compute(x, v)?);
        de.copy_from_slice(eds);
        for j in 0..m {
            dde[j] = -k2[j] * eds[j] - k1[j] * es[j];
        }
        Ok(())
    };
    for step in 0..steps {
        let t = step as f64 * dt;
        let stepped = catch_unwind(AssertUnwindSafe(|| {
            crate::integrate::try_rk4_step(&mut f, t, dt, &mut y, &mut scratch)
        }))
        .map_err(|p| ConformanceError::ControllerPanicked {
            t,
            message: panic_message(p.as_ref()),
        })?;
        stepped.map_err(|source| ConformanceError::LeftDomain { t, source })?;
        let t1 = (step + 1) as f64 * dt;
        let (x, e) = (&y[..m], &y[2 * m..3 * m]);
        let call = || Call::new(Method::Forward).arg("ξ", x);
        fresh(&mut z1);
        fallible(&call, || map.forward(x, &mut z1))
            .and_then(|()| written(&call, "z¹", &z1))
            .map_err(|source| ConformanceError::AtTime {
                t: t1,
                source: Box::new(source),
            })?;
        for k in 0..m {
            let got = wrap(k, z1d[k] - z1[k]);
            let d = (got - e[k]).abs();
            worst = worst.max(d);
            if !within(d, tol) {
                return Err(ConformanceError::Oracle {
                    t: t1,
                    component: k + 1,
                    got,
                    oracle: e[k],
                });
            }
        }
    }
    Ok(worst)
}

/// The robot conformance suite: checks every [`RobotModel`](crate::RobotModel) must pass
/// (linearization exact, output rate, additive δ, limits respected, telemetry round trip,
/// lateral channel), every method guarded as in the formation suite.
pub mod robot;
pub use robot::check_robot;
