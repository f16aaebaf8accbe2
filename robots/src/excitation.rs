//! Rich excitation for identification: sums of sinusoids within a robot's command limits,
//! and simulated logs of a robot driven by them (`formation excite`).
//!
//! # The excitation
//! ```text
//! u_ref(t) = S_u (0.25 + 0.30 sin(2π·0.031 t)       + 0.22 sin(2π·0.083 t + 1.1)
//!                       + 0.15 sin(2π·0.21 t + 2.3) + 0.08 sin(2π·0.47 t + 0.7))   [m/s]
//! ω_ref(t) = S_ω (0.40 sin(2π·0.047 t + 0.4)       + 0.30 sin(2π·0.13 t + 2.0)
//!                       + 0.20 sin(2π·0.29 t + 1.0) + 0.10 sin(2π·0.61 t + 2.9))   [rad/s]
//! ```
//! (frequencies in Hz, incommensurate so the pair never repeats within a run). The forward
//! command has a positive mean so that `uω` and `ω²` (the regressors of θ₃, θ₅ in eq. 10)
//! are excited. Each shape has peak ≤ 1 and rate ≤ `2π Σ aᵢ fᵢ` (0.607 and 1.111 per
//! second), so the scales
//! `S_u = 0.9 min(u_max, du_max / 0.607)`, `S_ω = 0.9 min(ω_max, dω_max / 1.111)` keep the
//! commands and their changes per period inside the robot's [`CommandLimits`] (speeds
//! default to 0.5 m/s and 1.5 rad/s where the limits are unbounded). The same profile
//! can be replayed on a real robot: sample it at the robot's control period.

use crate::log::{MAX_ABS_VALUE, MAX_PERIOD, MAX_SAMPLES, MIN_PERIOD, MIN_SAMPLES, VelocityLog};
use crate::unicycle::Unicycle;
use formation_core::error::require_positive;
use formation_core::integrate::{RK4_SCRATCH, rk4_step};
use formation_core::io::Num;
use formation_core::{
    Command, CommandLimits, Dynamics, OutputLinearization, ParameterError, StateSpace,
};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::TAU;

/// One sinusoid `a sin(2π f t + φ)` of a normalized shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sinusoid {
    /// Amplitude (fraction of the channel's scale).
    pub amplitude: f64,
    /// Frequency \[Hz\].
    pub frequency: f64,
    /// Phase \[rad\].
    pub phase: f64,
}

/// A normalized multisine `offset + Σ aᵢ sin(2π fᵢ t + φᵢ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Multisine {
    /// Constant part.
    pub offset: f64,
    /// The sinusoids.
    pub components: [Sinusoid; 4],
}

const fn sine(amplitude: f64, frequency: f64, phase: f64) -> Sinusoid {
    Sinusoid {
        amplitude,
        frequency,
        phase,
    }
}

/// The forward-command shape (see the module docs).
pub const U_SHAPE: Multisine = Multisine {
    offset: 0.25,
    components: [
        sine(0.30, 0.031, 0.0),
        sine(0.22, 0.083, 1.1),
        sine(0.15, 0.21, 2.3),
        sine(0.08, 0.47, 0.7),
    ],
};

/// The angular-command shape (see the module docs).
pub const W_SHAPE: Multisine = Multisine {
    offset: 0.0,
    components: [
        sine(0.40, 0.047, 0.4),
        sine(0.30, 0.13, 2.0),
        sine(0.20, 0.29, 1.0),
        sine(0.10, 0.61, 2.9),
    ],
};

impl Multisine {
    /// Value at `t` \[s\].
    pub fn value(&self, t: f64) -> f64 {
        self.offset
            + self
                .components
                .iter()
                .map(|c| c.amplitude * (TAU * c.frequency * t + c.phase).sin())
                .sum::<f64>()
    }
    /// Upper bound of |value|: `|offset| + Σ|aᵢ|`.
    pub fn peak_bound(&self) -> f64 {
        self.offset.abs()
            + self
                .components
                .iter()
                .map(|c| c.amplitude.abs())
                .sum::<f64>()
    }
    /// Upper bound of |d value/dt| [1/s]: `2π Σ|aᵢ fᵢ|`.
    pub fn rate_bound(&self) -> f64 {
        TAU * self
            .components
            .iter()
            .map(|c| (c.amplitude * c.frequency).abs())
            .sum::<f64>()
    }
}

/// Largest measurement-noise standard deviation \[m/s, rad/s\] `simulate_log` adds: far
/// above any real sensor's, and small enough that every noisy sample stays finite and
/// within the log limit [`MAX_ABS_VALUE`].
pub const MAX_NOISE: f64 = 1e3;

/// Most RK4 steps one simulated log may take (samples × substeps per period): bounds the
/// time of `formation excite` (ten to twenty seconds at worst; a million samples of the
/// paper's robot take 2e7).
pub const MAX_INTEGRATION_STEPS: u64 = 500_000_000;

/// Forward speed scale used where `u_max` is unbounded [m/s].
pub const DEFAULT_U: f64 = 0.5;
/// Angular speed scale used where `w_max` is unbounded [rad/s].
pub const DEFAULT_W: f64 = 1.5;

/// The excitation of the module docs, scaled to a robot's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excitation {
    /// `S_u` [m/s].
    pub u_scale: f64,
    /// `S_ω` [rad/s].
    pub w_scale: f64,
}

impl Excitation {
    /// Scales the shapes to 90 % of `limits` (speeds and rates).
    pub fn for_limits(limits: &CommandLimits) -> Self {
        let scale = |max: f64, rate: Option<f64>, default: f64, shape: &Multisine| {
            let mut s = if max.is_finite() { max } else { default } / shape.peak_bound();
            if let Some(r) = rate {
                s = s.min(r / shape.rate_bound());
            }
            0.9 * s
        };
        Self {
            u_scale: scale(limits.u_max, limits.du_max, DEFAULT_U, &U_SHAPE),
            w_scale: scale(limits.w_max, limits.dw_max, DEFAULT_W, &W_SHAPE),
        }
    }

    /// The command at time `t` \[s\].
    pub fn command(&self, t: f64) -> Command {
        Command::new(
            self.u_scale * U_SHAPE.value(t),
            self.w_scale * W_SHAPE.value(t),
        )
    }
}

/// Simulates `robot` from rest under `excitation`, commands held over each `period` \[s\],
/// for `duration` \[s\], and returns the log (`t,u_ref,w_ref,u,w` and extra columns
/// `x,y,psi` of the output point and heading). Gaussian noise of standard deviations
/// `noise = [σ_u, σ_ω]` (m/s, rad/s) is added to the logged velocities, from a generator
/// seeded with `seed`. The plant is integrated by RK4 with at least 20 steps per period.
///
/// The log satisfies every rule of [`log`](crate::log), so it can be read back.
///
/// # Errors
/// A period outside \[[`MIN_PERIOD`], [`MAX_PERIOD`]\], a non-positive or non-finite
/// duration, a noise level outside \[0, [`MAX_NOISE`]\], fewer than [`MIN_SAMPLES`] or
/// more than [`MAX_SAMPLES`] samples, more than [`MAX_INTEGRATION_STEPS`] integration
/// steps, or a simulated velocity that leaves ±[`MAX_ABS_VALUE`] (an unstable robot).
pub fn simulate_log(
    robot: &Unicycle,
    excitation: &Excitation,
    period: f64,
    duration: f64,
    noise: [f64; 2],
    seed: u64,
) -> Result<VelocityLog, ParameterError> {
    require_positive("period", period)?;
    if !(MIN_PERIOD..=MAX_PERIOD).contains(&period) {
        return Err(ParameterError::new(
            "period",
            period,
            format!(
                "must lie in [{}, {}] s (the limits of a log)",
                Num(MIN_PERIOD),
                Num(MAX_PERIOD)
            ),
        ));
    }
    require_positive("duration", duration)?;
    for (name, v) in [("noise σu", noise[0]), ("noise σw", noise[1])] {
        if !(0.0..=MAX_NOISE).contains(&v) {
            return Err(ParameterError::new(
                name,
                v,
                format!("must lie in [0, {}] (the limit MAX_NOISE)", Num(MAX_NOISE)),
            ));
        }
    }
    let count = (duration / period).round() + 1.0;
    if count > MAX_SAMPLES as f64 {
        return Err(ParameterError::new(
            "duration",
            duration,
            format!(
                "gives {} samples at period {} s, above the limit of {MAX_SAMPLES} samples",
                Num(count),
                Num(period)
            ),
        ));
    }
    let samples = count as usize;
    if samples < MIN_SAMPLES {
        return Err(ParameterError::new(
            "duration",
            duration,
            format!(
                "gives {samples} samples at period {} s; at least {MIN_SAMPLES} are needed",
                Num(period)
            ),
        ));
    }
    let th = robot.theta().0;
    let rate = (th[3] / th[0]).abs().max((th[5] / th[1]).abs());
    let n = ((rate * period / 0.02).ceil() as usize).clamp(20, 100_000);
    let steps = samples as u64 * n as u64;
    if steps > MAX_INTEGRATION_STEPS {
        return Err(ParameterError::new(
            "duration",
            duration,
            format!(
                "needs {steps} integration steps ({samples} samples × {n} per period for this robot), above the limit of {MAX_INTEGRATION_STEPS}"
            ),
        ));
    }
    let h = period / n as f64;
    let mut rng = StdRng::seed_from_u64(seed);
    let nu = Normal::new(0.0, noise[0])
        .map_err(|e| ParameterError::new("noise σu", noise[0], e.to_string()))?;
    let nw = Normal::new(0.0, noise[1])
        .map_err(|e| ParameterError::new("noise σw", noise[1], e.to_string()))?;
    let mut log = VelocityLog {
        extra: vec![
            ("x".into(), Vec::with_capacity(samples)),
            ("y".into(), Vec::with_capacity(samples)),
            ("psi".into(), Vec::with_capacity(samples)),
        ],
        ..VelocityLog::default()
    };
    let zero = [0.0; 5];
    let mut x = [0.0; 5];
    let mut scratch = [0.0; 5 * RK4_SCRATCH];
    let mut prev: Option<Command> = None;
    for k in 0..samples {
        let t = k as f64 * period;
        let (cmd, _) = robot.limits().apply(excitation.command(t), prev, period);
        prev = Some(cmd);
        log.t.push(t);
        log.u_ref.push(cmd.u_ref);
        log.w_ref.push(cmd.w_ref);
        let (u, w) = (x[3] + nu.sample(&mut rng), x[4] + nw.sample(&mut rng));
        if !(u.abs() <= MAX_ABS_VALUE && w.abs() <= MAX_ABS_VALUE) {
            return Err(ParameterError::new(
                "robot",
                robot.name(),
                format!(
                    "its simulated velocities reach u = {} m/s, ω = {} rad/s at t = {} s, beyond the log limit ±{} (the model is unstable)",
                    Num(u),
                    Num(w),
                    Num(t),
                    Num(MAX_ABS_VALUE)
                ),
            ));
        }
        log.u.push(u);
        log.w.push(w);
        log.extra[0].1.push(x[0]);
        log.extra[1].1.push(x[1]);
        log.extra[2].1.push(x[2]);
        for s in 0..n {
            rk4_step(
                |_, st, out| robot.derivative(st, cmd, &zero, out),
                t + s as f64 * h,
                h,
                &mut x,
                &mut scratch,
            );
        }
    }
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::{PIONEER_LIMITS, preset};

    #[test]
    fn excitation_respects_the_limits() {
        let e = Excitation::for_limits(&PIONEER_LIMITS);
        let t_step = 0.1;
        let mut prev = e.command(0.0);
        for k in 0..20_000 {
            let c = e.command(k as f64 * t_step);
            assert!(c.u_ref.abs() <= 0.9 * 0.75 + 1e-12 && c.w_ref.abs() <= 0.9 * 1.745 + 1e-12);
            assert!((c.u_ref - prev.u_ref).abs() <= 0.9 * 0.3 * t_step + 1e-12);
            assert!((c.w_ref - prev.w_ref).abs() <= 0.9 * 1.745 * t_step + 1e-12);
            let (sent, active) = PIONEER_LIMITS.apply(c, Some(prev), t_step);
            assert!(!active && sent == c);
            prev = c;
        }
    }

    #[test]
    fn log_is_seeded_and_matches_its_robot() {
        let r = preset("pioneer3dx-camera").unwrap().robot(0.12).unwrap();
        let e = Excitation::for_limits(r.limits());
        let a = simulate_log(&r, &e, 0.1, 10.0, [0.005, 0.01], 7).unwrap();
        let b = simulate_log(&r, &e, 0.1, 10.0, [0.005, 0.01], 7).unwrap();
        let c = simulate_log(&r, &e, 0.1, 10.0, [0.005, 0.01], 8).unwrap();
        assert_eq!(a, b);
        assert_ne!(a.u, c.u);
        assert_eq!(a.len(), 101);
        assert!(simulate_log(&r, &e, 0.1, 1.0, [0.0, 0.0], 0).is_err());
        assert!(simulate_log(&r, &e, 0.1, 10.0, [-1.0, 0.0], 0).is_err());
    }
}
