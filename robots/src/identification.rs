//! Identification of θ₁..θ₆ of model (7) from a velocity log by filtered least squares
//! on the linear parameterization (10).
//!
//! # Math
//! Eq. (10) is two independent linear regressions,
//!
//! ```text
//! θ₁ u̇ − θ₃ ω² + θ₄ u   = u_ref          (u channel:  θ₁, θ₃, θ₄)
//! θ₂ ω̇ + θ₅ u ω + θ₆ ω  = ω_ref          (ω channel:  θ₂, θ₅, θ₆)
//! ```
//!
//! Both sides pass through the filter `H(s) = λ/(s + λ)` (zero initial state), so that the
//! derivative is never taken numerically: `H[u̇](t) = λ(u − u(0)) − λ H[u − u(0)]`.
//! The identity holds in continuous time for every `t`; the regression uses it at the
//! sample instants.
//!
//! # Discretization
//! Over one period `T` the filter advances as `F(t+T) = p F(t) + λ∫₀ᵀ e^{−λ(T−σ)} s(t+σ) dσ`
//! with `p = e^{−λT}`. The integral is what must be computed from sampled data:
//! - the commands are held between samples, so for them it is exactly `(1 − p) s_k`
//!   (the zero-order-hold equivalent of H);
//! - the measured velocities are *not* held: between samples they follow the robot's
//!   dynamics (7). Treating them as held, or as straight lines (first-order hold), makes
//!   the filtered regression wrong by terms of order `(T/τ)²` (τ the robot's time
//!   constants, 0.26 s for a Pioneer: about 1 % at T = 0.1 s, a bias of the same size in
//!   θ). The first pass uses the first-order hold
//!   `(1 − p) s_k + (1 − (1−p)/(λT)) (s_{k+1} − s_k)`; then, as long as the estimate
//!   changes, each interval's path is reconstructed by integrating (7) with the current
//!   θ̂ from the *measured* sample `(u_k, ω_k)` under the held commands, and the exact
//!   filter integral of that path replaces the first-order-hold one (only the
//!   difference between the two is taken from the reconstruction, so measurement noise
//!   enters only through that small difference). At the true θ the reconstruction is the
//!   true path, so on noiseless data the regression is exact at the fixed point (bias
//!   below 1e-7 for every preset in practice, the accuracy of the simulated
//!   data; tests check 0.5 % for the paper's θ and 1e-6 for every preset).
//!
//! # Least squares and uncertainty
//! Each channel's columns are scaled to unit norm and solved by a Householder QR (faer),
//! never the normal equations. Reported:
//! - standard errors from a heteroscedasticity-and-autocorrelation-consistent
//!   (Newey–West) covariance, because filtered residuals are correlated over about
//!   `1/(λT)` samples (lag `⌈3/(λT)⌉`, bounded as [`MAX_COVARIANCE_TERMS`] says);
//! - the residual RMS of each channel (in the units of the filtered command);
//! - the condition number of the column-scaled regressor (both channels stacked: the
//!   ratio of the largest to the smallest singular value over both);
//! - validation on a held-out final part of the log: the identified model is simulated
//!   from the measured velocities at the hold-out's start under the logged commands, and
//!   the RMS errors of `u` [m/s] and `ω` [rad/s] against the log are reported.
//!
//! A parameter is flagged *poorly identified* when its standard error exceeds
//! `relative_tolerance · |θᵢ|` (10 % by default), where the standard error used for the flag is at least the
//! one a residual of `RESOLUTION · RMS(filtered command)` would give: a perfect fit of
//! weakly exciting data (e.g. constant commands) is not mistaken for certainty. A
//! regressor whose scaled condition number exceeds [`SINGULAR_CONDITION`] (or with a zero
//! column) is an error: the data cannot determine θ at all.
//!
//! # Refusal rules
//! [`identify`] returns an error, and `formation identify` writes no robot file, when
//! - an option is out of range (λ outside \[[`MIN_LAMBDA`], [`MAX_LAMBDA`]\], hold-out
//!   outside (0, 0.9], more than [`MAX_REFINEMENTS`] passes);
//! - the log breaks a rule of [`log`](crate::log) (for a log built in memory:
//!   [`VelocityLog::validate`]), or is too short for the fit and the hold-out;
//! - a channel's regressor is singular (a zero column, or a scaled condition number at
//!   or above [`SINGULAR_CONDITION`]): the data cannot determine θ;
//! - the estimate has θ₁ ≤ 0 or θ₂ ≤ 0 (model (7) has no meaning then);
//! - any reported number (θ, standard errors, residuals, condition number, validation
//!   errors) is not finite, e.g. an identified model that diverges on the hold-out;
//! - the identified model predicts the held-out velocities of a channel worse than the
//!   prediction "zero": its validation RMS error exceeds the RMS of the held-out
//!   measured values (at least [`RESOLUTION`] times the RMS of the whole channel, so that
//!   a log ending at rest still validates a good model): pure noise, or data not from
//!   such a robot;
//! - validating the model would take more than [`MAX_INTEGRATION_STEPS`] integration
//!   steps (a model much stiffer than the sampling).
//!
//! The reconstruction passes together are bounded by [`MAX_INTEGRATION_STEPS`] too; when
//! the bound (or `max_refinements`) stops them before convergence, the result says so
//! ([`Identification::converged`] is false).
//!
//! # References
//! De La Cruz & Carelli (2006), eqs. (7) and (10); W. K. Newey, K. D. West, "A simple,
//! positive semi-definite, heteroskedasticity and autocorrelation consistent covariance
//! matrix", Econometrica 55 (1987).

use crate::log::VelocityLog;
use crate::unicycle::Theta;
use faer::Mat;
use faer::linalg::solvers::{Qr, SolveLstsq};
use formation_core::integrate::{RK4_SCRATCH, rk4_step};
use formation_core::io::Num;
use formation_core::nalgebra::{Matrix3, Vector3};
use serde::Serialize;
use thiserror::Error;

/// Scaled condition number above which the regressor counts as singular.
pub const SINGULAR_CONDITION: f64 = 1e8;

/// Relative resolution used as the floor of the flagging standard error: a residual of
/// `RESOLUTION · RMS(filtered command)` (0.01 %) is assumed even for a perfect fit. With
/// constant commands from rest this flags θ₃ and θ₅ (their regressors `ω²`, `uω` are then
/// nearly proportional to `u`, `ω`), while a 100 s multisine log flags nothing.
pub const RESOLUTION: f64 = 1e-4;

/// Smallest filter pole λ \[rad/s\] accepted.
pub const MIN_LAMBDA: f64 = 1e-3;

/// Largest filter pole λ \[rad/s\] accepted.
pub const MAX_LAMBDA: f64 = 1e3;

/// Largest `max_refinements` accepted.
pub const MAX_REFINEMENTS: usize = 1000;

/// Most RK4 steps one identification integrates (reconstruction passes and the
/// validation together): bounds its time (about a minute at worst).
pub const MAX_INTEGRATION_STEPS: u64 = 1_000_000_000;

/// Most terms `fit samples × lag` of the Newey–West covariance: the lag `⌈3/(λT)⌉`
/// (at most a quarter of the fit) is reduced to `MAX_COVARIANCE_TERMS / fit` where it
/// would exceed this (only for λT far below the default 0.1 on long logs), which bounds
/// the time of the covariance.
pub const MAX_COVARIANCE_TERMS: usize = 100_000_000;

/// The Newey–West lag for filter pole `lambda`, period `period` and `fit` samples.
fn newey_west_lag(lambda: f64, period: f64, fit: usize) -> usize {
    let lag = (3.0 / (lambda * period)).ceil();
    let lag = if lag.is_finite() {
        lag as usize
    } else {
        usize::MAX
    };
    lag.min(fit / 4)
        .min(MAX_COVARIANCE_TERMS / fit.max(1))
        .max(1)
}

/// Names of θ₁..θ₆ in reports (`th1`..`th6`).
pub const PARAMETER_NAMES: [&str; 6] = ["th1", "th2", "th3", "th4", "th5", "th6"];

/// Options of [`identify`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifyOptions {
    /// Filter pole λ [rad/s] of `H(s) = λ/(s+λ)`. Default 1 rad/s: below the Pioneer's
    /// bandwidth (θ₄/θ₁ ≈ 3.8 rad/s). The derivative regressor `λ(u − H[u])` carries the
    /// raw measurement noise scaled by λ, which biases θ₁, θ₂ towards 0
    /// (errors-in-variables); a smaller λ lowers that bias but weights slow content more.
    pub lambda: f64,
    /// Fraction of the log (its end) held out for validation, in (0, 0.9]. Default 0.25.
    pub holdout: f64,
    /// Largest number of reconstruction passes (see the module docs). Default 200; a
    /// Pioneer log at T = 0.1 s converges (relative change < 1e-10) in about 6, robots
    /// much faster than the sampling (Khepera III at T = 0.1 s) in about 100.
    pub max_refinements: usize,
    /// A parameter whose standard error exceeds this fraction of its value is flagged
    /// poorly identified. Default 0.1.
    pub relative_tolerance: f64,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        Self {
            lambda: 1.0,
            holdout: 0.25,
            max_refinements: 200,
            relative_tolerance: 0.1,
        }
    }
}

/// Why identification failed.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum IdentifyError {
    /// An option is out of range.
    #[error("invalid option {name} = {}: {reason}", Num(*value))]
    Option {
        /// Option name (`lambda`, `holdout`, ...).
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is required.
        reason: String,
    },
    /// The log breaks a rule of [`log`](crate::log) (the message of its [`crate::LogError`]).
    #[error("{0}")]
    BadLog(String),
    /// Too few samples for the fit or the hold-out.
    #[error(
        "the log has {samples} samples: too few for a fit of {fit} and a hold-out of {holdout}"
    )]
    TooShort {
        /// Samples in the log.
        samples: usize,
        /// Samples in the fit part.
        fit: usize,
        /// Samples in the hold-out part.
        holdout: usize,
    },
    /// The regressor is singular: the data do not determine the parameters.
    #[error(
        "the {channel} regressor is singular (scaled condition number {condition:.3e}; {detail}): the log does not excite the robot enough to identify {parameters}"
    )]
    Singular {
        /// `u` or `ω`.
        channel: &'static str,
        /// The channel's parameters.
        parameters: &'static str,
        /// Scaled condition number (infinite for a zero column).
        condition: f64,
        /// What was found.
        detail: String,
    },
    /// The estimate violates θ₁, θ₂ > 0: model (7) makes no sense with it.
    #[error(
        "the estimate θ = [{}] has θ1 or θ2 ≤ 0, which model (7) forbids (time constants); the log is too short, too noisy or not from such a robot",
        join(theta)
    )]
    NotPhysical {
        /// The estimate.
        theta: [f64; 6],
    },
    /// A reported number is NaN or infinite: the identification is refused.
    #[error(
        "the {metric} is not finite ({value}): the data cannot determine θ (the identified model θ = [{}] {hint})",
        join(theta)
    )]
    NonFinite {
        /// The metric (`validation RMS error of u`, `standard error of θ3`, ...).
        metric: String,
        /// Its value as printed.
        value: String,
        /// The estimate.
        theta: [f64; 6],
        /// What that usually means.
        hint: &'static str,
    },
    /// The model predicts the held-out data worse than zero does.
    #[error(
        "the identified model does not predict the held-out data: validation RMS error of {channel} {} {unit} exceeds the RMS {} {unit} of the measured {channel} itself (the log looks like noise or not like model (7), or the held-out part has no motion: a --holdout that covers excited motion may help); θ = [{}]",
        Num(*error), Num(*reference), join(theta)
    )]
    NoPredictivePower {
        /// `u` or `ω`.
        channel: &'static str,
        /// Unit of the channel.
        unit: &'static str,
        /// Validation RMS error.
        error: f64,
        /// RMS of the held-out measurements.
        reference: f64,
        /// The estimate.
        theta: [f64; 6],
    },
    /// Validating the model would integrate more than [`MAX_INTEGRATION_STEPS`] steps.
    #[error(
        "validating the identified model θ = [{}] needs {steps} integration steps ({substeps} per period over {samples} held-out samples), above the limit of {MAX_INTEGRATION_STEPS}: the model is far faster than the sampling",
        join(theta)
    )]
    TooStiff {
        /// Steps needed.
        steps: u64,
        /// Substeps per period.
        substeps: usize,
        /// Held-out samples.
        samples: usize,
        /// The estimate.
        theta: [f64; 6],
    },
}

/// θ as messages print it.
fn join(theta: &[f64; 6]) -> String {
    theta
        .iter()
        .map(|v| Num(*v).to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Result of [`identify`]. Serializes to the `--json` report of `formation identify`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Identification {
    /// θ₁..θ₆ [s, s, s·m/rad², –, s/m, –].
    pub theta: [f64; 6],
    /// Standard error of each θᵢ (Newey–West), same units.
    pub std_err: [f64; 6],
    /// Names (`th1`..`th6`) of the parameters the data do not determine well.
    pub poorly_identified: Vec<String>,
    /// Residual RMS of the filtered regression: u channel [m/s], ω channel [rad/s].
    pub residual_rms: [f64; 2],
    /// Condition number of the column-scaled regressor (both channels).
    pub condition_number: f64,
    /// RMS error of the identified model's simulated `u` [m/s] and `ω` [rad/s] against the
    /// held-out part of the log.
    pub validation_rms: [f64; 2],
    /// Filter pole λ [rad/s].
    pub lambda: f64,
    /// Sampling period of the log \[s\].
    pub period: f64,
    /// Samples used for the fit.
    pub fit_samples: usize,
    /// Samples held out for validation.
    pub validation_samples: usize,
    /// Reconstruction passes performed after the first-order-hold pass.
    pub refinements: usize,
    /// False when the passes stopped (at `max_refinements` or at
    /// [`MAX_INTEGRATION_STEPS`]) before the estimate converged.
    pub converged: bool,
}

impl Identification {
    /// θ as a [`Theta`].
    pub fn theta(&self) -> Theta {
        Theta(self.theta)
    }
}

/// The velocity part of (7): `(u̇, ω̇)` for parameters `th` (δ = 0).
#[inline]
pub fn velocity_rates(th: &[f64; 6], u: f64, w: f64, u_ref: f64, w_ref: f64) -> (f64, f64) {
    let [t1, t2, t3, t4, t5, t6] = *th;
    (
        (t3 * w * w - t4 * u + u_ref) / t1,
        (-t5 * u * w - t6 * w + w_ref) / t2,
    )
}

/// Substeps per period for RK4 on (7) with parameters `th` and filter pole `lambda`:
/// keeps (fastest rate) × step ≤ 0.05.
fn substeps(th: &[f64; 6], lambda: f64, period: f64) -> usize {
    let rate = (th[3] / th[0])
        .abs()
        .max((th[5] / th[1]).abs())
        .max(lambda)
        .max(1.0);
    ((rate * period / 0.05).ceil() as usize).clamp(4, 20_000)
}

/// Simulates the velocities of (7) from `(u0, w0)` over one period under held commands,
/// with the filter integrals `λ∫₀ᵀ e^{−λ(T−σ)} s dσ` of `s ∈ {u, ω, ω², uω}` integrated
/// alongside. Returns `(u(T), ω(T), integrals)`.
fn interval(
    th: &[f64; 6],
    lambda: f64,
    period: f64,
    n: usize,
    start: (f64, f64),
    cmd: (f64, f64),
) -> (f64, f64, [f64; 4]) {
    let h = period / n as f64;
    let f = |_t: f64, x: &[f64], out: &mut [f64]| {
        let (u, w) = (x[0], x[1]);
        let (du, dw) = velocity_rates(th, u, w, cmd.0, cmd.1);
        out.copy_from_slice(&[
            du,
            dw,
            lambda * (u - x[2]),
            lambda * (w - x[3]),
            lambda * (w * w - x[4]),
            lambda * (u * w - x[5]),
        ]);
    };
    let mut x = [start.0, start.1, 0.0, 0.0, 0.0, 0.0];
    let mut scratch = [0.0; 6 * RK4_SCRATCH];
    for _ in 0..n {
        rk4_step(f, 0.0, h, &mut x, &mut scratch);
    }
    (x[0], x[1], [x[2], x[3], x[4], x[5]])
}

/// Simulates the velocities of (7) with parameters `th` through the log's commands from
/// sample `from` (starting at the measured `u, ω` there) to the end. Returns the RMS
/// errors of `u` and `ω` against the log over samples `from+1..`: NaN when there are
/// none (`from + 1 ≥ len`) or the log's columns have different lengths.
pub fn simulate_rms(log: &VelocityLog, th: &[f64; 6], from: usize) -> [f64; 2] {
    let len = log.len();
    if from.saturating_add(1) >= len
        || [&log.u_ref, &log.w_ref, &log.u, &log.w]
            .iter()
            .any(|c| c.len() != len)
    {
        return [f64::NAN; 2];
    }
    let period = log.period();
    let n = substeps(th, 0.0, period);
    let (mut u, mut w) = (log.u[from], log.w[from]);
    let (mut su, mut sw) = (0.0, 0.0);
    let count = log.len() - from - 1;
    for k in from..log.len() - 1 {
        let (u1, w1, _) = interval(th, 0.0, period, n, (u, w), (log.u_ref[k], log.w_ref[k]));
        u = u1;
        w = w1;
        su += (u - log.u[k + 1]).powi(2);
        sw += (w - log.w[k + 1]).powi(2);
    }
    [(su / count as f64).sqrt(), (sw / count as f64).sqrt()]
}

/// The filtered regression of both channels: rows `x`, right-hand sides `y`.
struct Regression {
    xu: Vec<[f64; 3]>,
    yu: Vec<f64>,
    xw: Vec<[f64; 3]>,
    yw: Vec<f64>,
}

/// Builds the filtered regression over samples `0..n`. `corr[k]` (if given) corrects the
/// first-order-hold filter integrals of `u, ω, ω², uω` over interval `k`.
fn regression(log: &VelocityLog, n: usize, lambda: f64, corr: Option<&[[f64; 4]]>) -> Regression {
    let period = log.period();
    let p = (-lambda * period).exp();
    let g = 1.0 - (1.0 - p) / (lambda * period);
    let foh = |a: f64, b: f64| (1.0 - p) * a + g * (b - a);
    let (u0, w0) = (log.u[0], log.w[0]);
    let mut r = Regression {
        xu: Vec::with_capacity(n),
        yu: Vec::with_capacity(n),
        xw: Vec::with_capacity(n),
        yw: Vec::with_capacity(n),
    };
    // filter states of u, ω, ω², uω, u_ref, ω_ref, and of the constant 1
    let mut f = [0.0f64; 7];
    for k in 0..n {
        let (u, w) = (log.u[k], log.w[k]);
        let one = f[6];
        r.xu.push([lambda * (u - u0) - lambda * (f[0] - u0 * one), -f[2], f[0]]);
        r.yu.push(f[4]);
        r.xw.push([lambda * (w - w0) - lambda * (f[1] - w0 * one), f[3], f[1]]);
        r.yw.push(f[5]);
        if k + 1 < n {
            let (u1, w1) = (log.u[k + 1], log.w[k + 1]);
            let c = corr.map_or([0.0; 4], |c| c[k]);
            let inc = [
                foh(u, u1) + c[0],
                foh(w, w1) + c[1],
                foh(w * w, w1 * w1) + c[2],
                foh(u * w, u1 * w1) + c[3],
                (1.0 - p) * log.u_ref[k],
                (1.0 - p) * log.w_ref[k],
                1.0 - p,
            ];
            for (fi, di) in f.iter_mut().zip(inc) {
                *fi = p * *fi + di;
            }
        }
    }
    r
}

/// Reconstruction corrections over intervals `0..n−1` for parameters `th`.
fn corrections(log: &VelocityLog, n: usize, lambda: f64, th: &[f64; 6]) -> Option<Vec<[f64; 4]>> {
    if !(th[0] > 0.0 && th[1] > 0.0) || th.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let period = log.period();
    let p = (-lambda * period).exp();
    let g = 1.0 - (1.0 - p) / (lambda * period);
    let foh = |a: f64, b: f64| (1.0 - p) * a + g * (b - a);
    let ns = substeps(th, lambda, period);
    let mut out = Vec::with_capacity(n);
    for k in 0..n.saturating_sub(1) {
        let (u, w) = (log.u[k], log.w[k]);
        let (u1, w1, exact) =
            interval(th, lambda, period, ns, (u, w), (log.u_ref[k], log.w_ref[k]));
        let c = [
            exact[0] - foh(u, u1),
            exact[1] - foh(w, w1),
            exact[2] - foh(w * w, w1 * w1),
            exact[3] - foh(u * w, u1 * w1),
        ];
        if c.iter().any(|v| !v.is_finite()) {
            return None;
        }
        out.push(c);
    }
    Some(out)
}

/// Least-squares solution of one channel.
struct ChannelFit {
    theta: [f64; 3],
    std_err: [f64; 3],
    floor_std: [f64; 3],
    residual_rms: f64,
    singular_values: [f64; 3],
}

fn fit_channel(
    x: &[[f64; 3]],
    y: &[f64],
    lag: usize,
    channel: &'static str,
    parameters: &'static str,
    names: [&str; 3],
) -> Result<ChannelFit, IdentifyError> {
    let n = x.len();
    let mut norms = [0.0f64; 3];
    for row in x {
        for j in 0..3 {
            norms[j] += row[j] * row[j];
        }
    }
    let ynorm = y.iter().map(|v| v * v).sum::<f64>().sqrt();
    for j in 0..3 {
        norms[j] = norms[j].sqrt();
        if !norms[j].is_finite() || norms[j] <= 1e-12 * ynorm.max(1e-300) {
            return Err(IdentifyError::Singular {
                channel,
                parameters,
                condition: f64::INFINITY,
                detail: format!("the column of {} is zero", names[j]),
            });
        }
    }
    let a = Mat::<f64>::from_fn(n, 3, |i, j| x[i][j] / norms[j]);
    let b = Mat::<f64>::from_fn(n, 1, |i, _| y[i]);
    let qr = Qr::new(a.as_ref());
    let sol = qr.solve_lstsq(&b);
    let r = qr.thin_R();
    let rm = Matrix3::from_fn(|i, j| if j >= i { r[(i, j)] } else { 0.0 });
    let sv = rm.singular_values();
    let (smax, smin) = (sv.max(), sv.min());
    let cond = smax / smin;
    if cond.is_nan() || cond >= SINGULAR_CONDITION {
        return Err(IdentifyError::Singular {
            channel,
            parameters,
            condition: cond,
            detail: "the columns are (nearly) linearly dependent".into(),
        });
    }
    let ts = Vector3::new(sol[(0, 0)], sol[(1, 0)], sol[(2, 0)]);
    // residuals
    let e: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(xi, yi)| yi - (0..3).map(|j| xi[j] / norms[j] * ts[j]).sum::<f64>())
        .collect();
    let ss: f64 = e.iter().map(|v| v * v).sum();
    // (AᵀA)⁻¹ = R⁻¹ R⁻ᵀ
    let rinv = rm.try_inverse().ok_or_else(|| IdentifyError::Singular {
        channel,
        parameters,
        condition: cond,
        detail: "R is not invertible".into(),
    })?;
    let ainv = rinv * rinv.transpose();
    // Newey–West meat
    let row = |i: usize| Vector3::new(x[i][0] / norms[0], x[i][1] / norms[1], x[i][2] / norms[2]);
    let mut meat = Matrix3::zeros();
    for (i, ei) in e.iter().enumerate() {
        let xi = row(i);
        meat += xi * xi.transpose() * (ei * ei);
    }
    for l in 1..=lag.min(n.saturating_sub(1)) {
        let wl = 1.0 - l as f64 / (lag as f64 + 1.0);
        let mut gamma = Matrix3::zeros();
        for i in l..n {
            gamma += row(i) * row(i - l).transpose() * (e[i] * e[i - l]);
        }
        meat += (gamma + gamma.transpose()) * wl;
    }
    let dof = (n as f64 - 3.0).max(1.0);
    let cov = ainv * meat * ainv * (n as f64 / dof);
    let floor_sigma = RESOLUTION * ynorm / (n as f64).sqrt();
    let mut theta = [0.0; 3];
    let mut std_err = [0.0; 3];
    let mut floor_std = [0.0; 3];
    for j in 0..3 {
        theta[j] = ts[j] / norms[j];
        std_err[j] = cov[(j, j)].max(0.0).sqrt() / norms[j];
        floor_std[j] = floor_sigma * ainv[(j, j)].sqrt() / norms[j];
    }
    Ok(ChannelFit {
        theta,
        std_err,
        floor_std,
        residual_rms: (ss / n as f64).sqrt(),
        singular_values: [sv[0], sv[1], sv[2]],
    })
}

/// Identifies θ from a log (see the module docs).
///
/// # Errors
/// Options out of range, a log too short for the fit and hold-out, a singular regressor,
/// an estimate with θ₁ or θ₂ ≤ 0.
pub fn identify(
    log: &VelocityLog,
    opts: &IdentifyOptions,
) -> Result<Identification, IdentifyError> {
    if !(MIN_LAMBDA..=MAX_LAMBDA).contains(&opts.lambda) {
        return Err(IdentifyError::Option {
            name: "lambda",
            value: opts.lambda,
            reason: format!(
                "must lie in [{}, {}] rad/s",
                Num(MIN_LAMBDA),
                Num(MAX_LAMBDA)
            ),
        });
    }
    if !(opts.holdout > 0.0 && opts.holdout <= 0.9) {
        return Err(IdentifyError::Option {
            name: "holdout",
            value: opts.holdout,
            reason: "must lie in (0, 0.9]".into(),
        });
    }
    if opts.relative_tolerance.is_nan() || opts.relative_tolerance <= 0.0 {
        return Err(IdentifyError::Option {
            name: "relative_tolerance",
            value: opts.relative_tolerance,
            reason: "must be > 0".into(),
        });
    }
    if opts.max_refinements > MAX_REFINEMENTS {
        return Err(IdentifyError::Option {
            name: "max_refinements",
            value: opts.max_refinements as f64,
            reason: format!("must be at most {MAX_REFINEMENTS}"),
        });
    }
    log.validate("log")
        .map_err(|e| IdentifyError::BadLog(e.to_string()))?;
    let total = log.len();
    let fit = ((1.0 - opts.holdout) * total as f64).round() as usize;
    let hold = total.saturating_sub(fit);
    if fit < 30 || hold < 10 {
        return Err(IdentifyError::TooShort {
            samples: total,
            fit,
            holdout: hold,
        });
    }
    let period = log.period();
    let lag = newey_west_lag(opts.lambda, period, fit);
    // the passes need only θ (lag 0); the covariance with the full lag is formed once
    let solve = |corr: Option<&[[f64; 4]]>,
                 lag: usize|
     -> Result<(ChannelFit, ChannelFit), IdentifyError> {
        let r = regression(log, fit, opts.lambda, corr);
        let cu = fit_channel(&r.xu, &r.yu, lag, "u", "θ1, θ3, θ4", ["θ1", "θ3", "θ4"])?;
        let cw = fit_channel(&r.xw, &r.yw, lag, "ω", "θ2, θ5, θ6", ["θ2", "θ5", "θ6"])?;
        Ok((cu, cw))
    };
    let theta_of = |cu: &ChannelFit, cw: &ChannelFit| {
        [
            cu.theta[0],
            cw.theta[0],
            cu.theta[1],
            cu.theta[2],
            cw.theta[1],
            cw.theta[2],
        ]
    };
    let (mut cu, mut cw) = solve(None, 0)?;
    let mut last_corr = None;
    let mut refinements = 0;
    let mut converged = false;
    let mut integrated = 0u64;
    let mut previous_change = f64::INFINITY;
    for _ in 0..opts.max_refinements {
        let th = theta_of(&cu, &cw);
        if !(th[0] > 0.0 && th[1] > 0.0) || th.iter().any(|v| !v.is_finite()) {
            break;
        }
        let cost = (fit as u64).saturating_mul(substeps(&th, opts.lambda, period) as u64);
        if integrated.saturating_add(cost) > MAX_INTEGRATION_STEPS / 2 {
            break;
        }
        integrated += cost;
        let Some(corr) = corrections(log, fit, opts.lambda, &th) else {
            break;
        };
        let (nu, nw) = solve(Some(&corr), 0)?;
        last_corr = Some(corr);
        refinements += 1;
        let new = theta_of(&nu, &nw);
        let change = th
            .iter()
            .zip(&new)
            .map(|(a, b)| (a - b).abs() / b.abs().max(1e-12))
            .fold(0.0, f64::max);
        cu = nu;
        cw = nw;
        // converged, or stalled at rounding level
        if change < 1e-10 || (change < 1e-8 && change >= 0.5 * previous_change) {
            converged = true;
            break;
        }
        previous_change = change;
    }
    // the same θ as the last pass, now with the Newey–West covariance
    let (cu, cw) = solve(last_corr.as_deref(), lag)?;
    let theta = theta_of(&cu, &cw);
    if !(theta[0] > 0.0 && theta[1] > 0.0) {
        return Err(IdentifyError::NotPhysical { theta });
    }
    let std_err = [
        cu.std_err[0],
        cw.std_err[0],
        cu.std_err[1],
        cu.std_err[2],
        cw.std_err[1],
        cw.std_err[2],
    ];
    let floor = [
        cu.floor_std[0],
        cw.floor_std[0],
        cu.floor_std[1],
        cu.floor_std[2],
        cw.floor_std[1],
        cw.floor_std[2],
    ];
    let poorly_identified = (0..6)
        .filter(|&i| std_err[i].max(floor[i]) > opts.relative_tolerance * theta[i].abs())
        .map(|i| PARAMETER_NAMES[i].to_string())
        .collect();
    let sv = cu.singular_values.iter().chain(&cw.singular_values);
    let smax = sv.clone().fold(0.0f64, |a, &b| a.max(b));
    let smin = sv.fold(f64::INFINITY, |a, &b| a.min(b));
    let hold_steps = (log.len() - fit - 1) as u64;
    let ns = substeps(&theta, 0.0, period);
    let steps = hold_steps.saturating_mul(ns as u64);
    if steps > MAX_INTEGRATION_STEPS / 2 {
        return Err(IdentifyError::TooStiff {
            steps,
            substeps: ns,
            samples: hold,
            theta,
        });
    }
    let validation_rms = simulate_rms(log, &theta, fit);
    let condition_number = smax / smin;
    let nonfinite = |metric: String, value: f64, hint: &'static str| IdentifyError::NonFinite {
        metric,
        value: Num(value).to_string(),
        theta,
        hint,
    };
    for (i, v) in theta.iter().enumerate() {
        if !v.is_finite() {
            return Err(nonfinite(
                format!("estimate of θ{}", i + 1),
                *v,
                "is not finite",
            ));
        }
    }
    for (i, v) in std_err.iter().enumerate() {
        if !v.is_finite() {
            return Err(nonfinite(
                format!("standard error of θ{}", i + 1),
                *v,
                "has no finite uncertainty",
            ));
        }
    }
    for (c, v) in ["u", "ω"].iter().zip([cu.residual_rms, cw.residual_rms]) {
        if !v.is_finite() {
            return Err(nonfinite(
                format!("residual RMS of the {c} channel"),
                v,
                "does not fit",
            ));
        }
    }
    if !condition_number.is_finite() {
        return Err(nonfinite(
            "condition number".into(),
            condition_number,
            "comes from a singular regressor",
        ));
    }
    // the RMS of the held-out measurements, at least RESOLUTION times the RMS of the
    // whole channel (a log that ends at rest still validates a good model)
    let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
    let held = |x: &[f64]| rms(&x[fit + 1..]).max(RESOLUTION * rms(x));
    for (k, (channel, unit, reference)) in
        [("u", "m/s", held(&log.u)), ("ω", "rad/s", held(&log.w))]
            .into_iter()
            .enumerate()
    {
        let error = validation_rms[k];
        if !error.is_finite() {
            return Err(nonfinite(
                format!("validation RMS error of {channel}"),
                error,
                "diverges when simulated over the held-out part",
            ));
        }
        if error > reference {
            return Err(IdentifyError::NoPredictivePower {
                channel,
                unit,
                error,
                reference,
                theta,
            });
        }
    }
    Ok(Identification {
        theta,
        std_err,
        poorly_identified,
        residual_rms: [cu.residual_rms, cw.residual_rms],
        condition_number,
        validation_rms,
        lambda: opts.lambda,
        period,
        fit_samples: fit,
        validation_samples: hold,
        refinements,
        converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::excitation::{Excitation, simulate_log};
    use crate::presets::preset;
    use formation_core::{Command, Dynamics, OutputLinearization};

    #[test]
    fn velocity_rates_match_the_unicycle() {
        let r = preset("pioneer3dx-no-laser").unwrap().robot(0.12).unwrap();
        let x = [0.1, 0.2, 0.3, 0.4, -0.7];
        let mut d = [0.0; 5];
        r.derivative(&x, Command::new(0.5, -0.2), &[0.0; 5], &mut d);
        let (du, dw) = velocity_rates(&r.theta().0, 0.4, -0.7, 0.5, -0.2);
        assert!((du - d[3]).abs() < 1e-14 && (dw - d[4]).abs() < 1e-14);
    }

    #[test]
    fn first_order_hold_alone_is_biased_and_refinement_removes_it() {
        let r = preset("pioneer3dx-camera").unwrap().robot(0.12).unwrap();
        let e = Excitation::for_limits(r.limits());
        let log = simulate_log(&r, &e, 0.1, 120.0, [0.0, 0.0], 1).unwrap();
        let truth = r.theta().0;
        let rel = |id: &Identification, i: usize| (id.theta[i] / truth[i] - 1.0).abs();
        let foh = identify(
            &log,
            &IdentifyOptions {
                max_refinements: 0,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(rel(&foh, 0) > 2e-3, "FOH bias of θ1 only {}", rel(&foh, 0));
        let id = identify(&log, &IdentifyOptions::default()).unwrap();
        for i in 0..6 {
            assert!(rel(&id, i) < 1e-5, "θ{} off by {}", i + 1, rel(&id, i));
        }
        assert!(id.refinements >= 2);
    }

    #[test]
    fn options_are_checked() {
        let r = preset("pioneer3dx-camera").unwrap().robot(0.12).unwrap();
        let log = simulate_log(
            &r,
            &Excitation::for_limits(r.limits()),
            0.1,
            20.0,
            [0.0; 2],
            1,
        )
        .unwrap();
        for o in [
            IdentifyOptions {
                lambda: 0.0,
                ..Default::default()
            },
            IdentifyOptions {
                lambda: f64::NAN,
                ..Default::default()
            },
            IdentifyOptions {
                holdout: 0.0,
                ..Default::default()
            },
            IdentifyOptions {
                holdout: 0.95,
                ..Default::default()
            },
        ] {
            assert!(matches!(
                identify(&log, &o),
                Err(IdentifyError::Option { .. })
            ));
        }
    }
}
