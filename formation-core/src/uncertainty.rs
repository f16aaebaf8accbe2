//! Uncertainty models for simulation: the δ terms of (7) as [`Disturbance`] impls and
//! bounded measurement noise as a [`SensorNoise`] impl. All random signals are seeded
//! and *counter-based* (a value is a hash of the seed, the robot, the channel and the
//! time slot), so a run is reproducible bit for bit and the models are free of state:
//! RK4 may evaluate them at any stage time in any order.
//!
//! # Math
//! For the unicycle (7) with state `[x, y, ψ, u, ω]`, a longitudinal slip speed `σ_l`
//! [m/s] and a lateral slip speed `ū^s` [m/s] move the point h beside what `u, ω`
//! explain, and the tool and castor forces act on `u̇` and `ω̇`:
//!
//! ```text
//! δx = σ_l cos ψ − ū^s sin ψ,   δy = σ_l sin ψ + ū^s cos ψ,   δψ = 0,
//! δu = f_u(t) [m/s²],   δω = f_ω(t) [rad/s²]
//! ```
//!
//! (the paper's δx = −ū^s sin ψ, δy = ū^s cos ψ below (9), plus a longitudinal term; the
//! forces enter (7) through δ̄u, δ̄ω, given here directly as the accelerations they cause).
//! The linearized output then obeys `ḧ = υ + η` (15) with
//! `η = M(ψ) [δu; δω] + [δ̇x; δ̇y]`, bounded by [`DeltaSpec::eta_bound`].

use crate::error::{ParameterError, require_finite, require_positive};
use crate::robot_model::Telemetry;
use crate::simulation::{Disturbance, SensorNoise};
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
            } => offset + amplitude * (omega * t + phase).sin(),
            Signal::Random { bound, hold } => {
                let slot = (t / hold).floor().max(0.0) as u64;
                bound * uniform_pm1(seed, robot as u64, channel, slot)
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

/// The δ terms of (7) for a unicycle, one signal per physical cause (all default off).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeltaSpec {
    /// Lateral slip speed ū^s of the wheels [m/s].
    #[serde(default)]
    pub slip_lateral: Signal,
    /// Longitudinal slip speed of h along the heading [m/s].
    #[serde(default)]
    pub slip_longitudinal: Signal,
    /// Acceleration of u caused by tool and castor forces, δu [m/s²].
    #[serde(default)]
    pub du: Signal,
    /// Angular acceleration caused by tool forces and moment, δω [rad/s²].
    #[serde(default)]
    pub dw: Signal,
}

impl DeltaSpec {
    /// True when every channel is off.
    pub fn is_off(&self) -> bool {
        self.slip_lateral.is_off()
            && self.slip_longitudinal.is_off()
            && self.du.is_off()
            && self.dw.is_off()
    }

    /// Checks every signal; `field` prefixes names in messages.
    pub fn validate(&self, field: &str) -> Result<(), ParameterError> {
        self.slip_lateral
            .validate(&format!("{field}.slip_lateral"))?;
        self.slip_longitudinal
            .validate(&format!("{field}.slip_longitudinal"))?;
        self.du.validate(&format!("{field}.du"))?;
        self.dw.validate(&format!("{field}.dw"))
    }

    /// A bound on `‖η‖` of (15) for one robot with offset `a` \[m\] whose angular speed
    /// stays below `w_max` [rad/s]:
    ///
    /// ```text
    /// ‖η‖ ≤ √(δu_max² + a² δω_max²) + √(σ̇_l² + ū̇^s²) + w_max √(σ_l² + ū^s²)
    /// ```
    ///
    /// (`M(ψ)` maps `[δu; δω]` to `δu e_ψ + a δω e_ψ⊥`; the slip vector rotates with ψ).
    /// `None` when a slip rate is unbounded (random slip), or slip is present and
    /// `w_max` infinite.
    pub fn eta_bound(&self, a: f64, w_max: f64) -> Option<f64> {
        let acc = self.du.bound().hypot(a * self.dw.bound());
        let slip = self
            .slip_longitudinal
            .bound()
            .hypot(self.slip_lateral.bound());
        let rate = self
            .slip_longitudinal
            .rate_bound()?
            .hypot(self.slip_lateral.rate_bound()?);
        let rot = if slip == 0.0 {
            0.0
        } else if w_max.is_finite() {
            w_max * slip
        } else {
            return None;
        };
        Some(acc + rate + rot)
    }

    /// The same channels with every amplitude multiplied by `k`.
    pub fn scaled(&self, k: f64) -> DeltaSpec {
        DeltaSpec {
            slip_lateral: self.slip_lateral.scaled(k),
            slip_longitudinal: self.slip_longitudinal.scaled(k),
            du: self.du.scaled(k),
            dw: self.dw.scaled(k),
        }
    }
}

/// The δ of (7) for every robot of a fleet of unicycles (state `[x, y, ψ, u, ω, …]`;
/// entries past the fifth are set to 0). Random channels are independent across robots.
#[derive(Debug, Clone, PartialEq)]
pub struct UnicycleDelta {
    spec: DeltaSpec,
    seed: u64,
}

impl UnicycleDelta {
    /// The disturbance `spec` applied to every robot, random streams from `seed`.
    ///
    /// # Errors
    /// An invalid signal.
    pub fn new(spec: DeltaSpec, seed: u64) -> Result<Self, ParameterError> {
        spec.validate("disturbance")?;
        Ok(Self { spec, seed })
    }
}

impl Disturbance for UnicycleDelta {
    /// Writes zeros for a state shorter than `[x, y, ψ, u, ω]` (not a unicycle).
    #[inline]
    fn delta(&mut self, t: f64, robot: usize, state: &[f64], out: &mut [f64]) {
        if out.len() < 5 || state.len() < 5 {
            out.fill(0.0);
            return;
        }
        let s = &self.spec;
        let (lat, lon) = (
            s.slip_lateral.value(t, self.seed, robot, 0),
            s.slip_longitudinal.value(t, self.seed, robot, 1),
        );
        let (sn, cs) = state[2].sin_cos();
        out[0] = lon * cs - lat * sn;
        out[1] = lon * sn + lat * cs;
        out[2] = 0.0;
        out[3] = s.du.value(t, self.seed, robot, 2);
        out[4] = s.dw.value(t, self.seed, robot, 3);
        for o in out.iter_mut().skip(5) {
            *o = 0.0;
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

    #[test]
    fn slip_rotates_with_heading() {
        let spec = DeltaSpec {
            slip_lateral: Signal::Constant(0.1),
            ..Default::default()
        };
        let mut d = UnicycleDelta::new(spec, 0).unwrap();
        let mut out = [9.0; 5];
        d.delta(
            0.0,
            0,
            &[0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0],
            &mut out,
        );
        assert!((out[0] + 0.1).abs() < 1e-15 && out[1].abs() < 1e-15);
        assert_eq!(&out[2..], &[0.0, 0.0, 0.0]);
    }
}
