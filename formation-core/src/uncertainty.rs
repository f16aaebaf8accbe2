//! Robot-neutral pieces of uncertainty models: seeded scalar signals of time
//! ([`Signal`]) from which a robot crate builds its [`Disturbance`](crate::Disturbance) (the δ of its own
//! model, e.g. `robots::disturbance::UnicycleDelta` for (7)), and bounded measurement
//! noise on the [`Telemetry`] as a [`SensorNoise`] impl. All random signals are seeded
//! and *counter-based* (a value is a hash of the seed, the robot, the channel and the
//! time slot), so a run is reproducible bit for bit and the models are free of state:
//! RK4 may evaluate them at any stage time in any order.

use crate::error::{ParameterError, require_finite, require_positive};
use crate::robot_model::Telemetry;
use crate::simulation::SensorNoise;
use serde::{Deserialize, Serialize};

/// SplitMix64's finalizer: a bijective 64-bit mixer (Steele, Lea & Flood, OOPSLA 2014).
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform number in `[−1, 1)` determined by `(seed, a, b, c)` (counter-based: no state).
#[inline]
pub fn uniform_pm1(seed: u64, a: u64, b: u64, c: u64) -> f64 {
    let h = mix64(mix64(mix64(mix64(seed) ^ a) ^ b) ^ c);
    // 53 random bits into [0, 1), then to [−1, 1)
    ((h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)) * 2.0 - 1.0
}

/// A scalar signal of time for one disturbance channel. Units are the channel's.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Signal {
    /// Zero (the default).
    #[default]
    Off,
    /// A constant value.
    Constant(f64),
    /// `offset + amplitude · sin(omega · t + phase)`; `omega` [rad/s], `phase` \[rad\].
    Sinusoid {
        /// Amplitude.
        amplitude: f64,
        /// Angular frequency [rad/s].
        omega: f64,
        /// Phase \[rad\]. Default 0.
        #[serde(default)]
        phase: f64,
        /// Mean value. Default 0.
        #[serde(default)]
        offset: f64,
    },
    /// Random bounded: uniform in `[−bound, bound]`, a new independent value every `hold`
    /// seconds (piecewise constant), seeded by the scenario's seed.
    Random {
        /// Largest |value|.
        bound: f64,
        /// Time between new values \[s\] (> 0).
        hold: f64,
    },
}

/// The last value of one signal stream and what it was computed for (a hold slot or the
/// bits of `t`), for [`Signal::value_cached`]. Empty by default.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LastValue {
    key: Option<u64>,
    value: f64,
}

impl Signal {
    /// The value at `t` \[s\]; `seed`, `robot`, `channel` select the random stream.
    #[inline]
    pub fn value(&self, t: f64, seed: u64, robot: usize, channel: u64) -> f64 {
        match *self {
            Signal::Off => 0.0,
            Signal::Constant(v) => v,
            Signal::Sinusoid {
                amplitude,
                omega,
                phase,
                offset,
            } => offset + amplitude * crate::fastmath::sin_cos_any(omega * t + phase).0,
            Signal::Random { bound, hold } => {
                let slot = crate::fastmath::floor(t / hold).max(0.0) as u64;
                bound * uniform_pm1(seed, robot as u64, channel, slot)
            }
        }
    }

    /// [`value`](Self::value), bit for bit, reusing the last value of this signal's stream
    /// kept in `last` when it is still valid: the same `t` (RK4's two middle stages share
    /// a time), or for [`Signal::Random`] the same hold slot (a new value every `hold`
    /// seconds, so most calls). `last` must serve one `(self, seed, robot, channel)` only.
    #[inline]
    pub fn value_cached(
        &self,
        t: f64,
        seed: u64,
        robot: usize,
        channel: u64,
        last: &mut LastValue,
    ) -> f64 {
        match *self {
            Signal::Off | Signal::Constant(_) => self.value(t, seed, robot, channel),
            Signal::Random { bound, hold } => {
                let slot = crate::fastmath::floor(t / hold).max(0.0) as u64;
                if last.key != Some(slot) {
                    *last = LastValue {
                        key: Some(slot),
                        value: bound * uniform_pm1(seed, robot as u64, channel, slot),
                    };
                }
                last.value
            }
            Signal::Sinusoid { .. } => {
                let key = t.to_bits();
                if last.key != Some(key) {
                    *last = LastValue {
                        key: Some(key),
                        value: self.value(t, seed, robot, channel),
                    };
                }
                last.value
            }
        }
    }

    /// `sup_t |s(t)|`.
    pub fn bound(&self) -> f64 {
        match *self {
            Signal::Off => 0.0,
            Signal::Constant(v) => v.abs(),
            Signal::Sinusoid {
                amplitude, offset, ..
            } => offset.abs() + amplitude.abs(),
            Signal::Random { bound, .. } => bound.abs(),
        }
    }

    /// `sup_t |ṡ(t)|`, or `None` where it is unbounded (the jumps of `Random`).
    pub fn rate_bound(&self) -> Option<f64> {
        match *self {
            Signal::Off | Signal::Constant(_) => Some(0.0),
            Signal::Sinusoid {
                amplitude, omega, ..
            } => Some((amplitude * omega).abs()),
            Signal::Random { bound, .. } => (bound == 0.0).then_some(0.0),
        }
    }

    /// True for [`Signal::Off`].
    pub fn is_off(&self) -> bool {
        matches!(self, Signal::Off)
    }

    /// Checks every number; `field` names the signal in messages.
    pub fn validate(&self, field: &str) -> Result<(), ParameterError> {
        match *self {
            Signal::Off => Ok(()),
            Signal::Constant(v) => require_finite(field, v),
            Signal::Sinusoid {
                amplitude,
                omega,
                phase,
                offset,
            } => {
                require_finite(format!("{field}.amplitude"), amplitude)?;
                require_finite(format!("{field}.omega"), omega)?;
                require_finite(format!("{field}.phase"), phase)?;
                require_finite(format!("{field}.offset"), offset)
            }
            Signal::Random { bound, hold } => {
                require_finite(format!("{field}.bound"), bound)?;
                if bound < 0.0 {
                    return Err(ParameterError::new(
                        format!("{field}.bound"),
                        bound,
                        "must be >= 0",
                    ));
                }
                require_positive(format!("{field}.hold"), hold)
            }
        }
    }

    /// The same signal with every amplitude multiplied by `k` (for randomized copies).
    pub fn scaled(&self, k: f64) -> Signal {
        match *self {
            Signal::Off => Signal::Off,
            Signal::Constant(v) => Signal::Constant(k * v),
            Signal::Sinusoid {
                amplitude,
                omega,
                phase,
                offset,
            } => Signal::Sinusoid {
                amplitude: k * amplitude,
                omega,
                phase,
                offset: k * offset,
            },
            Signal::Random { bound, hold } => Signal::Random {
                bound: (k * bound).abs(),
                hold,
            },
        }
    }
}

/// Bounds of uniform measurement noise, per measured quantity (all default 0 = exact).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Largest error of each of x, y \[m\].
    #[serde(default)]
    pub position: f64,
    /// Largest error of ψ \[rad\].
    #[serde(default)]
    pub heading: f64,
    /// Largest error of u [m/s].
    #[serde(default)]
    pub velocity: f64,
    /// Largest error of ω [rad/s].
    #[serde(default)]
    pub angular_velocity: f64,
}

impl NoiseSpec {
    /// True when no quantity is noisy.
    pub fn is_off(&self) -> bool {
        self.position == 0.0
            && self.heading == 0.0
            && self.velocity == 0.0
            && self.angular_velocity == 0.0
    }

    /// Every bound finite and ≥ 0; `field` prefixes names.
    pub fn validate(&self, field: &str) -> Result<(), ParameterError> {
        for (n, v) in [
            ("position", self.position),
            ("heading", self.heading),
            ("velocity", self.velocity),
            ("angular_velocity", self.angular_velocity),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ParameterError::new(
                    format!("{field}.{n}"),
                    v,
                    "must be finite and >= 0",
                ));
            }
        }
        Ok(())
    }
}

/// Independent uniform noise in `[−bound, bound]` on each measured quantity, drawn anew
/// every control period; counter-based from `seed`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UniformNoise {
    spec: NoiseSpec,
    seed: u64,
}

impl UniformNoise {
    /// Noise with the bounds of `spec`.
    ///
    /// # Errors
    /// A negative or non-finite bound.
    pub fn new(spec: NoiseSpec, seed: u64) -> Result<Self, ParameterError> {
        spec.validate("noise")?;
        Ok(Self { spec, seed })
    }
}

impl SensorNoise for UniformNoise {
    #[inline]
    fn corrupt(&mut self, period: usize, robot: usize, tel: &mut Telemetry) {
        // a stream separate from the disturbance's (channel ids from 16 on)
        let s = self.seed ^ 0x6E6F_6973_655F_5F5F;
        let (p, r) = (period as u64, robot as u64);
        tel.x += self.spec.position * uniform_pm1(s, r, 16, p);
        tel.y += self.spec.position * uniform_pm1(s, r, 17, p);
        tel.psi += self.spec.heading * uniform_pm1(s, r, 18, p);
        tel.u += self.spec.velocity * uniform_pm1(s, r, 19, p);
        tel.w += self.spec.angular_velocity * uniform_pm1(s, r, 20, p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cached_values_are_the_values_bit_for_bit() {
        let signals = [
            Signal::Off,
            Signal::Constant(0.3),
            Signal::Sinusoid {
                amplitude: 0.01,
                omega: 0.5,
                phase: 0.2,
                offset: -0.1,
            },
            Signal::Random {
                bound: 0.02,
                hold: 0.5,
            },
        ];
        for sig in signals {
            let mut last = LastValue::default();
            // RK4's stage times of dt = 1 ms, and a jump back (a reset run)
            let times = (0..3000)
                .flat_map(|k| {
                    let t = k as f64 * 1e-3;
                    [t, t + 5e-4, t + 5e-4, t + 1e-3]
                })
                .chain([0.0, 0.25, 0.75]);
            for t in times {
                let want = sig.value(t, 7, 3, 2);
                let got = sig.value_cached(t, 7, 3, 2, &mut last);
                assert_eq!(got.to_bits(), want.to_bits(), "{sig:?} at t = {t}");
            }
        }
    }

    #[test]
    fn uniform_is_in_range_and_centred() {
        let n = 20_000;
        let mut sum = 0.0;
        for i in 0..n {
            let u = uniform_pm1(7, 1, 2, i);
            assert!((-1.0..1.0).contains(&u));
            sum += u;
        }
        // mean of n uniforms on [−1, 1): std 1/√(3n) ≈ 0.004
        assert!((sum / n as f64).abs() < 0.02);
        assert!(uniform_pm1(7, 1, 2, 3) != uniform_pm1(8, 1, 2, 3));
    }

    #[test]
    fn random_signal_is_bounded_and_piecewise_constant() {
        let s = Signal::Random {
            bound: 0.3,
            hold: 0.5,
        };
        assert_eq!(s.value(0.1, 1, 0, 0), s.value(0.4, 1, 0, 0));
        let mut max: f64 = 0.0;
        for k in 0..1000 {
            let v = s.value(k as f64 * 0.5 + 0.01, 1, 0, 0);
            assert!(v.abs() <= 0.3);
            max = max.max(v.abs());
        }
        assert!(max > 0.25);
        assert_eq!(s.rate_bound(), None);
    }
}
