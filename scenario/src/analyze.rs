//! `formation analyze`: the paper's stability analysis for a scenario's gains and robots.
//!
//! - A_z (34) Hurwitz, P of (36) and its eigenvalues ([`formation_core::analysis`]);
//! - for `‖Π̄‖ ≤ π̄` (`--pibar`, or the bound implied by the scenario's disturbance): the
//!   ball radius of (37), the worst case `2 π̄ σmax(P_R)` and the ultimate bound;
//! - the bound (16) on the offset a and the internal-dynamics bound (25) on ω.
//!
//! # Math
//! The implied π̄: per robot, `‖η‖ ≤ η̄` by [`DeltaSpec::eta_bound`] (η of (15)), so
//! `‖Π‖ ≤ √(Σ η̄ᵢ²)` for the stacked Π of (26), and `‖Π̄‖ = ‖J̄⁻¹Π‖ ≤ ‖Π‖ / σmin(J̄)`,
//! with `σmin(J̄)` the smallest over the desired trajectory sampled every control period
//! (an approximation: the bound holds where the formation stays near z¹_d). Plant
//! mismatch, noise and delay are not δ terms and are not part of this π̄.
//!
//! Desired output velocities `ξ̇_d = J̄(z¹_d) z²_d` (28) give `C_xpd`, `C_ypd` of (23)-(24)
//! and `max‖ḣ_d‖`; the velocity tracking error is bounded to first order by
//! `C_pe = σmax(J̄) · ultimate bound` (0 without uncertainty). Then (16):
//! `a_min = C_hδ / ω_max` with `C_hδ = max‖ḣ_d‖ + C_pe + max|ū^s|`, and (25):
//! `|ω| ≤ (C_γ3 + C_γ4)/|a|`, `C_γ3 = C_pe + C_xpd + C_δ`, `C_γ4 = C_pe + C_ypd + C_δ`,
//! `C_δ` the bound of the slip speed `√(σ_l² + ū^s²)`.

use crate::scenario::{FilterSource, FormationSource, RobotSource, Scenario};
use formation_core::analysis::{
    AnalysisError, BlockMatrix, GRAM_MIN_COLS, Lyapunov, LyapunovMethod, UltimateBound,
    banded_gram_extremes, internal_dynamics_bound, singular_value_extremes,
};
use formation_core::io::Num;
use formation_core::nalgebra::DMatrix;
use formation_core::{FormationMap, Workspace};
use robots::DeltaSpec;
use serde::Serialize;
use thiserror::Error;

/// Why an analysis failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum AnalyzeError {
    /// The analysis itself (e.g. A_z not Hurwitz).
    #[error("{0}")]
    Analysis(#[from] AnalysisError),
    /// A bad option or scenario value.
    #[error("{0}")]
    Parameter(#[from] formation_core::ParameterError),
    /// The formation map failed on the desired trajectory.
    #[error("at t = {t:.3} s the desired trajectory is outside the formation's domain: {source}")]
    Domain {
        /// Time \[s\].
        t: f64,
        /// What happened.
        source: formation_core::FormationError,
    },
}

/// Per-robot bounds (16) and (25).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RobotBounds {
    /// Robot (1-based).
    pub robot: usize,
    /// Its offset a \[m\].
    pub a: f64,
    /// Whether `|a| ≥ a_min` (16).
    pub a_ok: bool,
    /// Its ω limit [rad/s] (∞ when unlimited).
    pub w_max: f64,
    /// `max |ẋ_d|` over the desired trajectory [m/s].
    pub c_xpd: f64,
    /// `max |ẏ_d|` [m/s].
    pub c_ypd: f64,
    /// `max ‖ḣ_d‖` [m/s].
    pub max_speed: f64,
    /// Bound (25) on |ω| [rad/s].
    pub omega_bound: f64,
    /// Bound η̄ on ‖η‖ of (15) implied by the disturbance [m/s²] (None if unbounded).
    pub eta_bound: Option<f64>,
}

/// A value repeated `multiplicity` times in a list (e.g. an eigenvalue of P).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Repeated {
    /// The value (the first of its group).
    pub value: f64,
    /// How many entries of the list it stands for.
    pub multiplicity: usize,
}

/// Relative tolerance under which consecutive sorted values form one group in
/// [`group_repeated`].
pub const GROUP_TOL: f64 = 1e-12;

/// Groups a non-decreasing list into runs of equal values (to [`GROUP_TOL`] relative to
/// the group's first value). O(len).
pub fn group_repeated(sorted: &[f64]) -> Vec<Repeated> {
    let mut out: Vec<Repeated> = Vec::new();
    for &v in sorted {
        match out.last_mut() {
            Some(g) if (v - g.value).abs() <= GROUP_TOL * g.value.abs().max(f64::MIN_POSITIVE) => {
                g.multiplicity += 1;
            }
            _ => out.push(Repeated {
                value: v,
                multiplicity: 1,
            }),
        }
    }
    out
}

/// The result of `formation analyze` (`--json` prints this object).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Analysis {
    /// Scenario name.
    pub scenario: String,
    /// The scenario's control law. The analysis is that of (31) with the exact
    /// compensation (14); for the kinematic baseline the neglected dynamics are part of Π
    /// and not covered by π̄.
    pub controller: crate::scenario::ControllerKind,
    /// Whether A_z (34) is Hurwitz (always true when this object exists).
    pub hurwitz: bool,
    /// Eigenvalues of A_z as `[re, im]`.
    pub a_z_eigenvalues: Vec<[f64; 2]>,
    /// How P was computed.
    pub method: LyapunovMethod,
    /// Q of (36); serialized row-major (a list of rows).
    pub q: BlockMatrix,
    /// P of (36); serialized row-major (a list of rows), streamed from its block form.
    pub p: BlockMatrix,
    /// Eigenvalues of P, non-decreasing.
    pub p_eigenvalues: Vec<f64>,
    /// Relative residual `‖A_zᵀP + PA_z + Q‖_F / ‖Q‖_F`.
    pub lyapunov_residual: f64,
    /// Relative difference closed form vs Bartels–Stewart (diagonal gains only).
    pub cross_check: Option<f64>,
    /// σmax of P's right block column.
    pub sigma_p_right: f64,
    /// π̄ used (None when no bound is known: random slip without `--pibar`).
    pub pibar: Option<f64>,
    /// Where π̄ came from: `option`, `disturbance` or `none`.
    pub pibar_source: String,
    /// `2 π̄ σmax(P_R)`.
    pub worst_case: Option<f64>,
    /// Radius of (37) outside which V decreases.
    pub ball_radius: Option<f64>,
    /// Level `λmax(P) r²` of the smallest level set of V containing the ball.
    pub level: Option<f64>,
    /// Ultimate bound on ‖z̃‖.
    pub ultimate_bound: Option<f64>,
    /// Smallest σ of J̄(z¹_d) over the desired trajectory.
    pub sigma_min_jbar: f64,
    /// Largest σ of J̄(z¹_d).
    pub sigma_max_jbar: f64,
    /// Points of z¹_d at which J̄ was evaluated (one per control period).
    pub sigma_points: usize,
    /// Of those, the points at which J̄ had changed and a dense SVD ran ([`JbarSigma`]).
    pub sigma_svds: usize,
    /// The eigenvalues of P grouped: distinct values (to [`GROUP_TOL`] relative) with
    /// their multiplicities, ascending.
    pub p_eigenvalue_groups: Vec<Repeated>,
    /// Velocity tracking error bound C_pe used in (16), (25) [m/s].
    pub c_pe: f64,
    /// C_hδ of (16) [m/s].
    pub c_hd: f64,
    /// Smallest ω limit of the robots [rad/s].
    pub w_max: f64,
    /// Bound (16): `a_min = C_hδ / ω_max` \[m\] (0 without an ω limit).
    pub a_min: f64,
    /// (16) without the tracking-error allowance: `(max‖ḣ_d‖ + max|ū^s|) / ω_max` \[m\], the
    /// bound once the formation tracks exactly.
    pub a_min_nominal: f64,
    /// Per robot.
    pub robots: Vec<RobotBounds>,
}

impl Analysis {
    /// The bound (37) as the library computes it (for programmatic use).
    pub fn bound(&self) -> Option<UltimateBound> {
        Some(UltimateBound {
            pibar: self.pibar?,
            worst_case: self.worst_case?,
            ball_radius: self.ball_radius?,
            level: self.level?,
            ultimate_bound: self.ultimate_bound?,
        })
    }
}

/// The largest `--pibar` accepted: beyond it the bound (37) and its squares overflow.
pub const MAX_PIBAR: f64 = 1e100;
/// The smallest `--q` entry accepted.
pub const MIN_Q: f64 = 1e-100;
/// The largest `--q` entry accepted (P of (36) scales with Q and must stay finite).
pub const MAX_Q: f64 = 1e100;

/// Parses `--q`: one value (a multiple of I) or `2m` comma-separated diagonal entries,
/// each between [`MIN_Q`] and [`MAX_Q`].
///
/// # Errors
/// Not numbers, wrong count, not finite, or outside the range.
pub fn parse_q(text: &str, m: usize) -> Result<BlockMatrix, formation_core::ParameterError> {
    let vals: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| {
            formation_core::ParameterError::new("--q", text, format!("not a number: {e}"))
        })?;
    let d = match vals.len() {
        1 => vec![vals[0]; 2 * m],
        n if n == 2 * m => vals,
        n => {
            return Err(formation_core::ParameterError::new(
                "--q",
                format!("{n} values"),
                format!("give 1 value or 2m = {} diagonal entries", 2 * m),
            ));
        }
    };
    for (i, &v) in d.iter().enumerate() {
        if !(v.is_finite() && v > 0.0) {
            return Err(formation_core::ParameterError::new(
                format!("--q[{i}]"),
                v,
                "must be finite and > 0",
            ));
        }
        if !(MIN_Q..=MAX_Q).contains(&v) {
            return Err(formation_core::ParameterError::new(
                format!("--q[{i}]"),
                v,
                format!(
                    "must lie in [{}, {}] (P of (36) scales with Q)",
                    Num(MIN_Q),
                    Num(MAX_Q)
                ),
            ));
        }
    }
    Ok(BlockMatrix::diagonal(&d))
}

/// Runs the analysis of `scenario` with optional `pibar` (≥ 0) and `q`.
///
/// # Errors
/// `pibar` negative or NaN, A_z not Hurwitz, a numerical failure, or the desired
/// trajectory leaving the formation's domain.
pub fn analyze<F: FormationSource, R: RobotSource, S: FilterSource>(
    scenario: &Scenario<F, R, S>,
    pibar: Option<f64>,
    q: Option<&BlockMatrix>,
) -> Result<Analysis, AnalyzeError> {
    if let Some(p) = pibar
        && !(p.is_finite() && p >= 0.0)
    {
        return Err(
            formation_core::ParameterError::new("--pibar", p, "must be finite and >= 0").into(),
        );
    }
    if let Some(p) = pibar
        && p > MAX_PIBAR
    {
        return Err(formation_core::ParameterError::new(
            "--pibar",
            p,
            format!(
                "must be at most {} (the bound (37) overflows)",
                Num(MAX_PIBAR)
            ),
        )
        .into());
    }
    let lyap = Lyapunov::new(&scenario.k1, &scenario.k2, q)?;
    let map = scenario.formation_map();
    let m = map.dim();
    let n = map.robot_count();
    let desired = scenario.desired_trajectory();
    let (mut z1, mut z2, mut z2dot) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    let mut xi_dot = vec![0.0; 2 * n];
    let mut ws = Workspace::new(m);
    let mut c_xpd = vec![0.0f64; n];
    let mut c_ypd = vec![0.0f64; n];
    let mut speed = vec![0.0f64; n];
    let mut sigma = JbarSigma::new(m);
    let steps = (scenario.duration / scenario.control_period).round() as usize;
    for k in 0..=steps {
        let t = k as f64 * scenario.control_period;
        desired.sample(t, &mut z1, &mut z2, &mut z2dot);
        map.jbar_mul(&z1, &z2, &mut xi_dot, &mut ws)
            .map_err(|source| AnalyzeError::Domain { t, source })?;
        for i in 0..n {
            let (vx, vy) = (xi_dot[2 * i], xi_dot[2 * i + 1]);
            c_xpd[i] = c_xpd[i].max(vx.abs());
            c_ypd[i] = c_ypd[i].max(vy.abs());
            speed[i] = speed[i].max(vx.hypot(vy));
        }
        sigma.add(&map, t, &z1, &mut ws)?;
    }
    let (smin, smax) = (sigma.min, sigma.max);
    let delta = scenario
        .uncertainty
        .as_ref()
        .map(|u| u.disturbance.clone())
        .unwrap_or_default();
    let mut robots = Vec::with_capacity(n);
    let mut etas = Vec::with_capacity(n);
    for i in 0..n {
        let r = scenario.built_robot(i)?;
        // (16) and (25) are bounds of unicycle-like robots (a `Unicycle`, or a model
        // built with its offset `a`); any other is refused as the θ features refuse it
        let a = r
            .offset()
            .map_or_else(|| scenario.unicycle(i).map(|u| u.a()), Ok)?;
        let w_max = r.model().limits().w_max;
        let eta = delta.eta_bound(a, w_max);
        etas.push(eta);
        robots.push((a, w_max, eta));
    }
    let (pibar, source) = match pibar {
        Some(p) => (Some(p), "option"),
        None if delta.is_off() => (Some(0.0), "none"),
        None => {
            let s: Option<f64> = etas.iter().map(|e| e.map(|e| e * e)).sum();
            (s.map(|s| s.sqrt() / smin), "disturbance")
        }
    };
    let bound = pibar.map(|p| lyap.bound(p));
    let c_pe = bound
        .map(|b| smax * b.ultimate_bound)
        .unwrap_or(f64::INFINITY);
    let slip = slip_bound(&delta);
    let w_max = robots.iter().map(|r| r.1).fold(f64::INFINITY, f64::min);
    let max_speed = speed.iter().copied().fold(0.0, f64::max);
    let c_hd = max_speed + c_pe + slip;
    let offset = |c: f64| {
        if w_max.is_finite() {
            robots::min_offset_for_turn_rate(c, w_max)
        } else {
            0.0
        }
    };
    let (a_min, a_min_nominal) = (offset(c_hd), offset(max_speed + slip));
    let robots = robots
        .into_iter()
        .enumerate()
        .map(|(i, (a, w, eta))| RobotBounds {
            robot: i + 1,
            a,
            a_ok: a.abs() >= a_min,
            w_max: w,
            c_xpd: c_xpd[i],
            c_ypd: c_ypd[i],
            max_speed: speed[i],
            omega_bound: internal_dynamics_bound(a, c_pe + c_xpd[i] + slip, c_pe + c_ypd[i] + slip),
            eta_bound: eta,
        })
        .collect();
    Ok(Analysis {
        scenario: scenario.name.clone(),
        controller: scenario.controller,
        hurwitz: true,
        a_z_eigenvalues: lyap.a_z_eigenvalues.iter().map(|&(r, i)| [r, i]).collect(),
        method: lyap.method,
        q: lyap.q.clone(),
        p: lyap.p.clone(),
        p_eigenvalues: lyap.p_eigenvalues.clone(),
        lyapunov_residual: lyap.residual,
        cross_check: lyap.cross_check,
        sigma_p_right: lyap.sigma_p_right,
        pibar,
        pibar_source: source.to_string(),
        worst_case: bound.map(|b| b.worst_case),
        ball_radius: bound.map(|b| b.ball_radius),
        level: bound.map(|b| b.level),
        ultimate_bound: bound.map(|b| b.ultimate_bound),
        sigma_min_jbar: smin,
        sigma_max_jbar: smax,
        sigma_points: sigma.points,
        sigma_svds: sigma.svds,
        p_eigenvalue_groups: group_repeated(&lyap.p_eigenvalues),
        c_pe,
        c_hd,
        w_max,
        a_min,
        a_min_nominal,
        robots,
    })
}

/// Relative tolerance under which two probe products `J̄(z¹) v` count as the same J̄.
pub const SAME_JBAR_TOL: f64 = 4.0 * f64::EPSILON;

/// The extreme singular values of `J̄(z¹)` (28) over the points of the desired trajectory.
///
/// # Math
/// At each point one O(n) product `w = J̄(z¹) v` with a fixed probe `v` (entries drawn once,
/// pseudo-randomly in [0.5, 1.5] with alternating sign) is compared with that of the last
/// point whose spectrum was computed; when they agree to [`SAME_JBAR_TOL`] relative (max
/// norm) the matrix is taken as unchanged and its singular values are reused. For a
/// generic probe, `(J̄₁ − J̄₂) v = 0` only when `J̄₁ = J̄₂` (the probes for which it fails
/// form a proper subspace). Only at points where J̄ changed is the dense `m × m` J̄
/// assembled (m products) and its extreme singular values computed
/// ([`singular_value_extremes`]: an SVD, or the Gram matrix's eigenvalues for large m). So the cost is
/// O(n) per point for a formation whose J̄ does not change along z¹_d — a rigid chain,
/// leader formation or the paper's pair moving at a fixed shape, where J̄ depends only on
/// the shape components — and one dense SVD per change otherwise.
#[derive(Debug, Clone)]
pub struct JbarSigma {
    probe: Vec<f64>,
    product: Vec<f64>,
    last: Vec<f64>,
    have_last: bool,
    unit: Vec<f64>,
    col: Vec<f64>,
    /// Smallest σ seen (+∞ before the first point).
    pub min: f64,
    /// Largest σ seen (0 before the first point).
    pub max: f64,
    /// Points added.
    pub points: usize,
    /// Points at which the dense SVD ran (J̄ differed from the last such point).
    pub svds: usize,
}

impl JbarSigma {
    /// For a formation of `m` components (`J̄` is `m × m`).
    pub fn new(m: usize) -> Self {
        // a fixed low-discrepancy probe: golden-ratio sequence in [0.5, 1.5), alternating sign
        let probe = (0..m)
            .map(|i| {
                let f = ((i as f64 + 1.0) * 0.618_033_988_749_894_9).fract() + 0.5;
                if i % 2 == 0 { f } else { -f }
            })
            .collect();
        Self {
            probe,
            product: vec![0.0; m],
            last: vec![0.0; m],
            have_last: false,
            unit: vec![0.0; m],
            col: vec![0.0; m],
            min: f64::INFINITY,
            max: 0.0,
            points: 0,
            svds: 0,
        }
    }

    /// Adds the point `z1` (length m) of the desired trajectory at time `t` \[s\].
    ///
    /// # Errors
    /// The formation map failing at `z1` ([`AnalyzeError::Domain`]), or the SVD not
    /// converging.
    pub fn add<M: FormationMap + ?Sized>(
        &mut self,
        map: &M,
        t: f64,
        z1: &[f64],
        ws: &mut Workspace,
    ) -> Result<(), AnalyzeError> {
        self.points += 1;
        map.jbar_mul(z1, &self.probe, &mut self.product, ws)
            .map_err(|source| AnalyzeError::Domain { t, source })?;
        if self.have_last {
            let scale = self.last.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let diff = self
                .last
                .iter()
                .zip(&self.product)
                .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
            if diff <= SAME_JBAR_TOL * scale {
                return Ok(());
            }
        }
        std::mem::swap(&mut self.last, &mut self.product);
        self.have_last = true;
        self.svds += 1;
        let m = self.probe.len();
        if m > GRAM_MIN_COLS
            && let Some((lo, hi)) = self.banded(map, t, z1, ws)?
        {
            self.min = self.min.min(lo);
            self.max = self.max.max(hi);
            return Ok(());
        }
        let mut j = DMatrix::zeros(m, m);
        for c in 0..m {
            self.unit.iter_mut().for_each(|v| *v = 0.0);
            self.unit[c] = 1.0;
            map.jbar_mul(z1, &self.unit, &mut self.col, ws)
                .map_err(|source| AnalyzeError::Domain { t, source })?;
            j.column_mut(c).copy_from_slice(&self.col);
        }
        let (lo, hi) = singular_value_extremes(&j)?;
        self.min = self.min.min(lo);
        self.max = self.max.max(hi);
        Ok(())
    }
}

impl JbarSigma {
    /// `(σmin, σmax)` of J̄(z¹) from the sparse `J = J̄⁻¹ = ∂φ₁/∂ξ` at `ξ = φ₁⁻¹(z¹)` when
    /// `JᵀJ` is banded ([`banded_gram_extremes`]: `σ(J̄) = 1/σ(J)`), in O(m) memory and
    /// O(m²) time (m products `J e_c`); `None` when it is not (the caller then uses the
    /// dense J̄).
    fn banded<M: FormationMap + ?Sized>(
        &mut self,
        map: &M,
        t: f64,
        z1: &[f64],
        ws: &mut Workspace,
    ) -> Result<Option<(f64, f64)>, AnalyzeError> {
        let m = z1.len();
        let domain = |source| AnalyzeError::Domain { t, source };
        let mut xi = vec![0.0; m];
        map.inverse(z1, &mut xi).map_err(domain)?;
        let mut z = vec![0.0; m];
        let mut columns = Vec::with_capacity(m);
        for c in 0..m {
            self.unit.iter_mut().for_each(|v| *v = 0.0);
            self.unit[c] = 1.0;
            map.state(&xi, &self.unit, &mut z, &mut self.col, ws)
                .map_err(domain)?;
            columns.push(
                self.col
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| **v != 0.0)
                    .map(|(r, &v)| (r, v))
                    .collect::<Vec<_>>(),
            );
        }
        Ok(banded_gram_extremes(m, &columns)
            .filter(|&(lo, hi)| lo > 0.0 && hi > 0.0)
            .map(|(lo, hi)| (1.0 / hi.sqrt(), 1.0 / lo.sqrt())))
    }
}

fn slip_bound(d: &DeltaSpec) -> f64 {
    d.slip_longitudinal.bound().hypot(d.slip_lateral.bound())
}

/// Six decimals for ordinary magnitudes, exponent form beyond (never 100 digits).
fn opt(v: Option<f64>) -> String {
    v.map(|v| fixed(v, 6)).unwrap_or_else(|| "unknown".into())
}

/// `v` with `d` decimals when 1e-3 ≤ |v| < 1e6 (or 0), else in exponent form.
fn fixed(v: f64, d: usize) -> String {
    if v == 0.0 || (1e-3..1e6).contains(&v.abs()) {
        format!("{v:.d$}")
    } else {
        format!("{v:.d$e}")
    }
}

/// The human-readable report.
pub fn format_analysis(a: &Analysis) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Stability analysis of scenario {:?} (De La Cruz & Carelli, (34)-(37))",
        a.scenario
    );
    let right = a
        .a_z_eigenvalues
        .iter()
        .map(|e| e[0])
        .fold(f64::NEG_INFINITY, f64::max);
    let _ = writeln!(
        s,
        "A_z (34): Hurwitz = {} (rightmost real part {})",
        if a.hurwitz { "yes" } else { "no" },
        fixed(right, 6)
    );
    let _ = writeln!(
        s,
        "P (36), Q = {}: {} (residual {:.2e}{})",
        if a.q.is_identity() { "I" } else { "given" },
        match a.method {
            LyapunovMethod::ClosedForm => "closed form per coordinate",
            LyapunovMethod::BartelsStewart => "Bartels–Stewart (Schur)",
        },
        a.lyapunov_residual,
        a.cross_check
            .map(|c| format!(", Bartels–Stewart agrees to {c:.1e}"))
            .unwrap_or_default()
    );
    if a.controller == crate::scenario::ControllerKind::Kinematic {
        let _ = writeln!(
            s,
            "note: the scenario uses the kinematic baseline; its neglected dynamics are part of Π and not in π̄ below"
        );
    }
    let ev: Vec<String> = a
        .p_eigenvalue_groups
        .iter()
        .map(|g| {
            if g.multiplicity == 1 {
                fixed(g.value, 6)
            } else {
                format!("{} × {}", fixed(g.value, 6), g.multiplicity)
            }
        })
        .collect();
    let _ = writeln!(
        s,
        "eigenvalues of P ({} in all, value × multiplicity): [{}]",
        a.p_eigenvalues.len(),
        ev.join(", ")
    );
    let _ = writeln!(s, "σmax(P[:, m..2m]) = {}", fixed(a.sigma_p_right, 6));
    let _ = writeln!(
        s,
        "π̄ (bound on ‖J̄⁻¹Π‖) = {} ({})",
        opt(a.pibar),
        match a.pibar_source.as_str() {
            "option" => "--pibar",
            "disturbance" => "implied by the scenario's disturbance, σmin(J̄) along z1_d",
            _ => "no disturbance",
        }
    );
    if a.pibar.is_none() {
        let _ = writeln!(
            s,
            "  (random slip has no bounded rate, so δ̇ in η of (15) is unbounded: pass --pibar)"
        );
    }
    let _ = writeln!(
        s,
        "worst case 2‖P[0; Π̄]‖ = 2 π̄ σmax = {}",
        opt(a.worst_case)
    );
    let _ = writeln!(
        s,
        "ball radius (37), V decreases outside: {}",
        opt(a.ball_radius)
    );
    let _ = writeln!(
        s,
        "ultimate bound on ‖z̃‖ (level set of V): {}",
        opt(a.ultimate_bound)
    );
    let _ = writeln!(
        s,
        "(16): C_hδ = {} m/s, ω_max = {} rad/s → a ≥ a_min = {} m",
        fixed(a.c_hd, 4),
        Num(a.w_max),
        fixed(a.a_min, 4)
    );
    let _ = writeln!(
        s,
        "     (without the tracking-error allowance C_pe = {} m/s: a_min = {} m)",
        fixed(a.c_pe, 4),
        fixed(a.a_min_nominal, 4)
    );
    for r in &a.robots {
        let _ = writeln!(
            s,
            "  robot {}: a = {} m ({}), max‖ḣ_d‖ = {} m/s, (25): |ω| ≤ {} rad/s (limit {})",
            r.robot,
            Num(r.a),
            if r.a_ok { "ok" } else { "BELOW a_min" },
            fixed(r.max_speed, 4),
            fixed(r.omega_bound, 4),
            Num(r.w_max)
        );
    }
    s
}
