//! Desired formation trajectories `z¹_d(t)` with exact `z²_d = ż¹_d` and `ż²_d` (31).
//!
//! Profiles are written once, generic over [`Real`]; the first and second time
//! derivatives come from one hyper-dual evaluation (exact, no finite differences).
//! Time-varying components give moving and reshaping formations (Remark 1).

use crate::error::ParameterError;
use crate::scalar::Real;
use num_dual::HyperDual64;
use serde::{Deserialize, Serialize};

/// A desired formation trajectory.
///
/// # Requirements
/// `sample` fills `z1 = z¹_d(t)`, `z2 = ż¹_d(t)` and `z2_dot = z̈¹_d(t)` (each of length
/// [`dim`](Self::dim)), consistently: `z2` is the exact derivative of `z1`.
pub trait DesiredTrajectory: Send + Sync {
    /// Number of formation-state components.
    fn dim(&self) -> usize;
    /// Evaluates the trajectory at time `t` [s].
    fn sample(&self, t: f64, z1: &mut [f64], z2: &mut [f64], z2_dot: &mut [f64]);
}

/// A scalar function of time for one component of `z¹_d`. Units are those of the
/// component (m or rad); times in s, angular frequencies in rad/s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Profile {
    /// `value + rate · t` (the paper's Section V trajectory is of this form).
    ConstantRate {
        /// Value at t = 0.
        value: f64,
        /// Rate [unit/s].
        #[serde(default)]
        rate: f64,
    },
    /// `offset + amplitude · sin(omega · t + phase)`.
    Sinusoid {
        /// Mean value.
        offset: f64,
        /// Amplitude.
        amplitude: f64,
        /// Angular frequency [rad/s].
        omega: f64,
        /// Phase [rad].
        #[serde(default)]
        phase: f64,
    },
    /// A C² transition from `from` to `to` over `[start, start + duration]` by the quintic
    /// smoothstep `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` (zero velocity and acceleration at both ends);
    /// constant outside. For reshaping a formation in time (Remark 1).
    SmoothStep {
        /// Value before `start`.
        from: f64,
        /// Value after `start + duration`.
        to: f64,
        /// Start time [s].
        start: f64,
        /// Duration [s], > 0.
        duration: f64,
    },
    /// The sum of several profiles.
    Sum(Vec<Profile>),
}

impl Profile {
    /// The profile's value at `t`, generic so derivatives come from dual numbers.
    pub fn eval<T: Real>(&self, t: T) -> T {
        match self {
            Profile::ConstantRate { value, rate } => T::cst(*value) + T::cst(*rate) * t,
            Profile::Sinusoid {
                offset,
                amplitude,
                omega,
                phase,
            } => T::cst(*offset) + T::cst(*amplitude) * (T::cst(*omega) * t + T::cst(*phase)).sin(),
            Profile::SmoothStep {
                from,
                to,
                start,
                duration,
            } => {
                let tau = (t - T::cst(*start)) / T::cst(*duration);
                if tau.re() <= 0.0 {
                    T::cst(*from)
                } else if tau.re() >= 1.0 {
                    T::cst(*to)
                } else {
                    let t3 = tau * tau * tau;
                    let s = t3 * (T::cst(10.0) + tau * (T::cst(-15.0) + T::cst(6.0) * tau));
                    T::cst(*from) + T::cst(to - from) * s
                }
            }
            Profile::Sum(parts) => parts.iter().fold(T::cst(0.0), |acc, p| acc + p.eval(t)),
        }
    }

    /// Value, first and second time derivative at `t` (one hyper-dual evaluation).
    pub fn derivatives(&self, t: f64) -> [f64; 3] {
        let v = self.eval(HyperDual64::new(t, 1.0, 1.0, 0.0));
        [v.re, v.eps1, v.eps1eps2]
    }

    /// Checks that every number is finite and durations are positive; `field` names
    /// the profile in messages.
    pub fn validate(&self, field: &str) -> Result<(), ParameterError> {
        use crate::error::{require_finite, require_positive};
        match self {
            Profile::ConstantRate { value, rate } => {
                require_finite(format!("{field}.value"), *value)?;
                require_finite(format!("{field}.rate"), *rate)
            }
            Profile::Sinusoid {
                offset,
                amplitude,
                omega,
                phase,
            } => {
                require_finite(format!("{field}.offset"), *offset)?;
                require_finite(format!("{field}.amplitude"), *amplitude)?;
                require_finite(format!("{field}.omega"), *omega)?;
                require_finite(format!("{field}.phase"), *phase)
            }
            Profile::SmoothStep {
                from,
                to,
                start,
                duration,
            } => {
                require_finite(format!("{field}.from"), *from)?;
                require_finite(format!("{field}.to"), *to)?;
                require_finite(format!("{field}.start"), *start)?;
                require_positive(format!("{field}.duration"), *duration)
            }
            Profile::Sum(parts) => {
                for (i, p) in parts.iter().enumerate() {
                    p.validate(&format!("{field}[{i}]"))?;
                }
                Ok(())
            }
        }
    }
}

/// A desired trajectory given component by component.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerComponent(pub Vec<Profile>);

impl DesiredTrajectory for PerComponent {
    fn dim(&self) -> usize {
        self.0.len()
    }

    fn sample(&self, t: f64, z1: &mut [f64], z2: &mut [f64], z2_dot: &mut [f64]) {
        for (k, p) in self.0.iter().enumerate() {
            let [v, d, dd] = p.derivatives(t);
            z1[k] = v;
            z2[k] = d;
            z2_dot[k] = dd;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn fd(p: &Profile, t: f64) -> (f64, f64) {
        let h = 1e-4;
        let f = |t| p.eval(t);
        (
            (f(t + h) - f(t - h)) / (2.0 * h),
            (f(t + h) - 2.0 * f(t) + f(t - h)) / (h * h),
        )
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let ps = [
            Profile::ConstantRate {
                value: 0.5,
                rate: 0.05,
            },
            Profile::Sinusoid {
                offset: 1.0,
                amplitude: 0.3,
                omega: 0.7,
                phase: 0.2,
            },
            Profile::SmoothStep {
                from: 1.0,
                to: 2.0,
                start: 1.0,
                duration: 4.0,
            },
        ];
        for p in &ps {
            for &t in &[0.3, 2.0, 3.7] {
                let [_, d, dd] = p.derivatives(t);
                let (fd1, fd2) = fd(p, t);
                assert_relative_eq!(d, fd1, epsilon = 1e-6);
                assert_relative_eq!(dd, fd2, epsilon = 1e-4);
            }
        }
        let s = Profile::Sinusoid {
            offset: 0.0,
            amplitude: 2.0,
            omega: 3.0,
            phase: 0.0,
        };
        let [v, d, dd] = s.derivatives(0.4);
        assert_relative_eq!(v, 2.0 * (1.2f64).sin(), epsilon = 1e-14);
        assert_relative_eq!(d, 6.0 * (1.2f64).cos(), epsilon = 1e-14);
        assert_relative_eq!(dd, -18.0 * (1.2f64).sin(), epsilon = 1e-13);
    }
}
