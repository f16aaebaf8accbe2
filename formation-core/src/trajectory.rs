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
    /// Evaluates the trajectory at time `t` \[s\].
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
        /// Phase \[rad\].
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
        /// Start time \[s\].
        start: f64,
        /// Duration \[s\], > 0.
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

    /// Value, first and second time derivative at `t` (one hyper-dual evaluation; a
    /// constant rate in closed form, in line in its caller's loop).
    #[inline]
    pub fn derivatives(&self, t: f64) -> [f64; 3] {
        if let Profile::ConstantRate { value, rate } = self {
            // the hyper-dual evaluation's parts in closed form (bit-identical, tested)
            return [value + rate * t, *rate, 0.0];
        }
        self.derivatives_dual(t)
    }

    /// [`derivatives`](Self::derivatives) by one hyper-dual evaluation.
    fn derivatives_dual(&self, t: f64) -> [f64; 3] {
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
        sample_profiles(&self.0, t, z1, z2, z2_dot);
    }
}

/// Each profile `profiles[k]`'s value and first two derivatives at `t` into `z1[k]`,
/// `z2[k]`, `z2_dot[k]` (one zipped pass: no index checks, no branch but the profile's).
///
/// # Panics
/// An output shorter than `profiles`.
#[inline]
fn sample_profiles(
    profiles: &[Profile],
    t: f64,
    z1: &mut [f64],
    z2: &mut [f64],
    z2_dot: &mut [f64],
) {
    let n = profiles.len();
    let out = z1[..n].iter_mut().zip(&mut z2[..n]).zip(&mut z2_dot[..n]);
    for (p, ((v, d), dd)) in profiles.iter().zip(out) {
        [*v, *d, *dd] = p.derivatives(t);
    }
}

/// A path `p(t) = (x(t), y(t))` \[m\] for a formation's reference point (e.g. `x1, y1` of a
/// chain or the centroid `cx, cy`), with exact first and second time derivatives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Path {
    /// `p(t) = start + velocity · t`.
    Line {
        /// Position at t = 0 \[m\].
        start: [f64; 2],
        /// Velocity [m/s].
        velocity: [f64; 2],
    },
    /// `p(t) = center + radius (cos(ω t + phase), sin(ω t + phase))`; ω > 0 turns
    /// counter-clockwise.
    Circle {
        /// Centre \[m\].
        center: [f64; 2],
        /// Radius \[m\], > 0.
        radius: f64,
        /// Angular rate ω [rad/s].
        omega: f64,
        /// Phase at t = 0 \[rad\].
        #[serde(default)]
        phase: f64,
    },
    /// The lemniscate of Gerono, a figure eight:
    /// `p(t) = center + size (sin s, sin s cos s)`, `s = ω t + phase`.
    Lemniscate {
        /// Centre (the crossing point) \[m\].
        center: [f64; 2],
        /// Half-width \[m\], > 0.
        size: f64,
        /// Rate of the parameter ω [rad/s] (one figure eight per 2π/ω s).
        omega: f64,
        /// Phase at t = 0 \[rad\].
        #[serde(default)]
        phase: f64,
    },
    /// The clamped cubic spline through `points` at `times` (strictly increasing): C²
    /// between the first and last time, zero velocity at both ends, and at rest at the
    /// first (last) point before (after) them. Velocity and acceleration are exact
    /// derivatives of the spline.
    Waypoints {
        /// Times \[s\], at least 2, strictly increasing.
        times: Vec<f64>,
        /// Points \[m\], one per time.
        points: Vec<[f64; 2]>,
    },
}

/// A clamped cubic spline in one coordinate: knots, values and second derivatives.
#[derive(Debug, Clone, PartialEq)]
struct Spline {
    t: Vec<f64>,
    y: Vec<f64>,
    m: Vec<f64>,
}

impl Spline {
    /// The clamped spline (zero end slopes) by the tridiagonal (Thomas) solve for the
    /// knot second derivatives `m`.
    fn clamped(t: &[f64], y: &[f64]) -> Self {
        let n = t.len();
        let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        // rows: h[i-1] m[i-1] + 2(h[i-1]+h[i]) m[i] + h[i] m[i+1] = 6(Δ_i − Δ_{i−1}),
        // ends: 2 h0 m0 + h0 m1 = 6 Δ_0, h_{n−2} m_{n−2} + 2 h_{n−2} m_{n−1} = −6 Δ_{n−2}
        let d: Vec<f64> = (0..n - 1).map(|i| (y[i + 1] - y[i]) / h[i]).collect();
        let (mut a, mut b, mut c, mut r) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        b[0] = 2.0 * h[0];
        c[0] = h[0];
        r[0] = 6.0 * d[0];
        for i in 1..n - 1 {
            a[i] = h[i - 1];
            b[i] = 2.0 * (h[i - 1] + h[i]);
            c[i] = h[i];
            r[i] = 6.0 * (d[i] - d[i - 1]);
        }
        a[n - 1] = h[n - 2];
        b[n - 1] = 2.0 * h[n - 2];
        r[n - 1] = -6.0 * d[n - 2];
        for i in 1..n {
            let w = a[i] / b[i - 1];
            b[i] -= w * c[i - 1];
            r[i] -= w * r[i - 1];
        }
        let mut m = vec![0.0; n];
        m[n - 1] = r[n - 1] / b[n - 1];
        for i in (0..n - 1).rev() {
            m[i] = (r[i] - c[i] * m[i + 1]) / b[i];
        }
        Self {
            t: t.to_vec(),
            y: y.to_vec(),
            m,
        }
    }

    fn eval<T: Real>(&self, t: T) -> T {
        let n = self.t.len();
        let tr = t.re();
        if tr <= self.t[0] {
            return T::cst(self.y[0]);
        }
        if tr >= self.t[n - 1] {
            return T::cst(self.y[n - 1]);
        }
        let i = self.t.partition_point(|&k| k <= tr).clamp(1, n - 1) - 1;
        let h = self.t[i + 1] - self.t[i];
        let a = (T::cst(self.t[i + 1]) - t) / T::cst(h);
        let b = (t - T::cst(self.t[i])) / T::cst(h);
        let h2 = T::cst(h * h / 6.0);
        a * T::cst(self.y[i])
            + b * T::cst(self.y[i + 1])
            + ((a * a * a - a) * T::cst(self.m[i]) + (b * b * b - b) * T::cst(self.m[i + 1])) * h2
    }
}

impl Path {
    /// Checks every number (finite; radius and size > 0; waypoint times strictly
    /// increasing, at least 2, one point each). `field` names the path in messages.
    pub fn validate(&self, field: &str) -> Result<(), ParameterError> {
        use crate::error::{require_finite, require_positive};
        let fin2 = |name: &str, v: &[f64; 2]| -> Result<(), ParameterError> {
            require_finite(format!("{field}.{name}[0]"), v[0])?;
            require_finite(format!("{field}.{name}[1]"), v[1])
        };
        match self {
            Path::Line { start, velocity } => {
                fin2("start", start)?;
                fin2("velocity", velocity)
            }
            Path::Circle {
                center,
                radius,
                omega,
                phase,
            } => {
                fin2("center", center)?;
                require_positive(format!("{field}.radius"), *radius)?;
                require_finite(format!("{field}.omega"), *omega)?;
                require_finite(format!("{field}.phase"), *phase)
            }
            Path::Lemniscate {
                center,
                size,
                omega,
                phase,
            } => {
                fin2("center", center)?;
                require_positive(format!("{field}.size"), *size)?;
                require_finite(format!("{field}.omega"), *omega)?;
                require_finite(format!("{field}.phase"), *phase)
            }
            Path::Waypoints { times, points } => {
                if times.len() < 2 || times.len() != points.len() {
                    return Err(ParameterError::new(
                        format!("{field}.times"),
                        format!("{} times, {} points", times.len(), points.len()),
                        "need at least 2 times and one point per time",
                    ));
                }
                for (i, t) in times.iter().enumerate() {
                    require_finite(format!("{field}.times[{i}]"), *t)?;
                    if i > 0 && *t <= times[i - 1] {
                        return Err(ParameterError::new(
                            format!("{field}.times[{i}]"),
                            t,
                            format!(
                                "times must increase strictly (previous {})",
                                crate::io::Num(times[i - 1])
                            ),
                        ));
                    }
                }
                for (i, p) in points.iter().enumerate() {
                    fin2(&format!("points[{i}]"), p)?;
                }
                Ok(())
            }
        }
    }
}

/// A [`Path`] ready to evaluate (waypoint splines solved once).
#[derive(Debug, Clone, PartialEq)]
pub struct PathEval {
    path: Path,
    splines: Option<(Spline, Spline)>,
}

impl PathEval {
    /// Validates `path` and prepares it.
    ///
    /// # Errors
    /// See [`Path::validate`].
    pub fn new(path: Path, field: &str) -> Result<Self, ParameterError> {
        path.validate(field)?;
        let splines = match &path {
            Path::Waypoints { times, points } => {
                let xs: Vec<f64> = points.iter().map(|p| p[0]).collect();
                let ys: Vec<f64> = points.iter().map(|p| p[1]).collect();
                Some((Spline::clamped(times, &xs), Spline::clamped(times, &ys)))
            }
            _ => None,
        };
        Ok(Self { path, splines })
    }

    /// The point at time `t`, generic so derivatives come from dual numbers.
    pub fn eval<T: Real>(&self, t: T) -> [T; 2] {
        match &self.path {
            Path::Line { start, velocity } => [
                T::cst(start[0]) + T::cst(velocity[0]) * t,
                T::cst(start[1]) + T::cst(velocity[1]) * t,
            ],
            Path::Circle {
                center,
                radius,
                omega,
                phase,
            } => {
                let (s, c) = (T::cst(*omega) * t + T::cst(*phase)).sin_cos();
                [
                    T::cst(center[0]) + T::cst(*radius) * c,
                    T::cst(center[1]) + T::cst(*radius) * s,
                ]
            }
            Path::Lemniscate {
                center,
                size,
                omega,
                phase,
            } => {
                let (s, c) = (T::cst(*omega) * t + T::cst(*phase)).sin_cos();
                [
                    T::cst(center[0]) + T::cst(*size) * s,
                    T::cst(center[1]) + T::cst(*size) * s * c,
                ]
            }
            Path::Waypoints { .. } => {
                let (sx, sy) = self.splines.as_ref().expect("built by PathEval::new");
                [sx.eval(t), sy.eval(t)]
            }
        }
    }

    /// Position, velocity and acceleration at `t` (one hyper-dual evaluation).
    pub fn derivatives(&self, t: f64) -> [[f64; 3]; 2] {
        let [x, y] = self.eval(HyperDual64::new(t, 1.0, 1.0, 0.0));
        [[x.re, x.eps1, x.eps1eps2], [y.re, y.eps1, y.eps1eps2]]
    }
}

/// A desired trajectory whose reference point follows a [`Path`] and whose other
/// components follow [`Profile`]s (a distance or spread changing smoothly reshapes
/// the formation in time, Remark 1).
#[derive(Debug, Clone, PartialEq)]
pub struct PathTrajectory {
    path: PathEval,
    reference: usize,
    shape: Vec<Profile>,
}

impl PathTrajectory {
    /// The path drives components `reference` (x) and `reference + 1` (y); `shape` gives
    /// the other components in order (length `dim − 2`).
    ///
    /// # Errors
    /// An invalid path or profile.
    pub fn new(path: Path, reference: usize, shape: Vec<Profile>) -> Result<Self, ParameterError> {
        let path = PathEval::new(path, "desired.path")?;
        for (k, p) in shape.iter().enumerate() {
            p.validate(&format!("desired.shape[{k}]"))?;
        }
        if reference > shape.len() {
            return Err(ParameterError::new(
                "desired.reference",
                reference,
                format!("the formation has {} components", shape.len() + 2),
            ));
        }
        Ok(Self {
            path,
            reference,
            shape,
        })
    }
}

impl DesiredTrajectory for PathTrajectory {
    fn dim(&self) -> usize {
        self.shape.len() + 2
    }

    fn sample(&self, t: f64, z1: &mut [f64], z2: &mut [f64], z2_dot: &mut [f64]) {
        // the shape's components before the reference point, then those after its two
        let r = self.reference;
        let (before, after) = self.shape.split_at(r);
        sample_profiles(before, t, z1, z2, z2_dot);
        let rest = r + 2;
        sample_profiles(
            after,
            t,
            &mut z1[rest..],
            &mut z2[rest..],
            &mut z2_dot[rest..],
        );
        let [px, py] = self.path.derivatives(t);
        for (o, c) in [(r, px), (r + 1, py)] {
            z1[o] = c[0];
            z2[o] = c[1];
            z2_dot[o] = c[2];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn constant_rate_closed_form_is_the_hyper_dual_evaluation() {
        for (value, rate) in [(0.3, -1.7), (1e-300, 3.0), (-2.5, 0.0), (7.0, 1e5)] {
            let p = Profile::ConstantRate { value, rate };
            for t in [0.0, 0.01, 1.234_567, 60.0, 1e6] {
                let v = p.eval(HyperDual64::new(t, 1.0, 1.0, 0.0));
                let d = p.derivatives(t);
                assert_eq!(
                    d.map(f64::to_bits),
                    [v.re, v.eps1, v.eps1eps2].map(f64::to_bits),
                    "{p:?} at {t}"
                );
            }
        }
    }

    fn fd_path(p: &PathEval, t: f64) -> [[f64; 2]; 2] {
        let h = 1e-4;
        let f = |t: f64| p.eval(t);
        let (a, b, c) = (f(t - h), f(t), f(t + h));
        [
            [
                (c[0] - a[0]) / (2.0 * h),
                (c[0] - 2.0 * b[0] + a[0]) / (h * h),
            ],
            [
                (c[1] - a[1]) / (2.0 * h),
                (c[1] - 2.0 * b[1] + a[1]) / (h * h),
            ],
        ]
    }

    #[test]
    fn path_derivatives_match_finite_differences() {
        let paths = [
            Path::Line {
                start: [1.0, -2.0],
                velocity: [0.1, 0.3],
            },
            Path::Circle {
                center: [0.5, 0.5],
                radius: 2.0,
                omega: 0.3,
                phase: 0.4,
            },
            Path::Lemniscate {
                center: [0.0, 1.0],
                size: 3.0,
                omega: 0.2,
                phase: 0.0,
            },
            Path::Waypoints {
                times: vec![0.0, 5.0, 9.0, 20.0],
                points: vec![[0.0, 0.0], [2.0, 1.0], [3.0, -1.0], [6.0, 0.5]],
            },
        ];
        for p in paths {
            let e = PathEval::new(p, "path").unwrap();
            for t in [0.7, 3.3, 6.1, 12.9] {
                let d = e.derivatives(t);
                let f = fd_path(&e, t);
                for c in 0..2 {
                    assert_relative_eq!(d[c][1], f[c][0], epsilon = 1e-6);
                    assert_relative_eq!(d[c][2], f[c][1], epsilon = 1e-4);
                }
            }
        }
    }

    #[test]
    fn waypoint_spline_interpolates_and_is_c2() {
        let times = vec![0.0, 5.0, 9.0, 20.0];
        let points = vec![[0.0, 0.0], [2.0, 1.0], [3.0, -1.0], [6.0, 0.5]];
        let e = PathEval::new(
            Path::Waypoints {
                times: times.clone(),
                points: points.clone(),
            },
            "p",
        )
        .unwrap();
        for (t, p) in times.iter().zip(&points) {
            let d = e.derivatives(*t);
            assert_relative_eq!(d[0][0], p[0], epsilon = 1e-12);
            assert_relative_eq!(d[1][0], p[1], epsilon = 1e-12);
        }
        // continuity of velocity and acceleration across an interior knot
        for c in 0..2 {
            let (l, r) = (e.derivatives(5.0 - 1e-9), e.derivatives(5.0 + 1e-9));
            assert_relative_eq!(l[c][1], r[c][1], epsilon = 1e-6);
            assert_relative_eq!(l[c][2], r[c][2], epsilon = 1e-6);
        }
        // clamped: at rest at both ends
        let d = e.derivatives(0.0 + 1e-12);
        assert!(d[0][1].abs() < 1e-9 && d[1][1].abs() < 1e-9);
        let d = e.derivatives(20.0 - 1e-12);
        assert!(d[0][1].abs() < 1e-9 && d[1][1].abs() < 1e-9);
    }

    #[test]
    fn closed_forms() {
        let e = PathEval::new(
            Path::Circle {
                center: [1.0, 2.0],
                radius: 3.0,
                omega: 0.5,
                phase: 0.0,
            },
            "p",
        )
        .unwrap();
        let d = e.derivatives(2.0);
        assert_relative_eq!(d[0][0], 1.0 + 3.0 * 1f64.cos(), epsilon = 1e-14);
        assert_relative_eq!(d[1][1], 1.5 * 1f64.cos(), epsilon = 1e-14);
        assert_relative_eq!(d[0][2], -0.75 * 1f64.cos(), epsilon = 1e-14);
        let e = PathEval::new(
            Path::Lemniscate {
                center: [0.0, 0.0],
                size: 2.0,
                omega: 1.0,
                phase: 0.0,
            },
            "p",
        )
        .unwrap();
        let d = e.derivatives(0.3);
        assert_relative_eq!(d[1][0], 2.0 * 0.3f64.sin() * 0.3f64.cos(), epsilon = 1e-14);
        assert_relative_eq!(d[1][1], 2.0 * 0.6f64.cos(), epsilon = 1e-14);
    }

    #[test]
    fn bad_paths_are_rejected() {
        let bad = [
            Path::Circle {
                center: [0.0, 0.0],
                radius: 0.0,
                omega: 1.0,
                phase: 0.0,
            },
            Path::Lemniscate {
                center: [f64::NAN, 0.0],
                size: 1.0,
                omega: 1.0,
                phase: 0.0,
            },
            Path::Waypoints {
                times: vec![0.0, 1.0, 1.0],
                points: vec![[0.0; 2]; 3],
            },
            Path::Waypoints {
                times: vec![0.0],
                points: vec![[0.0; 2]],
            },
        ];
        for p in bad {
            assert!(p.validate("desired.path").is_err(), "{p:?}");
        }
        let e = Path::Waypoints {
            times: vec![0.0, 2.0, 1.0],
            points: vec![[0.0; 2]; 3],
        }
        .validate("desired.path")
        .unwrap_err();
        assert_eq!(e.field, "desired.path.times[2]");
    }

    #[test]
    fn path_trajectory_places_components() {
        let tr = PathTrajectory::new(
            Path::Line {
                start: [1.0, 2.0],
                velocity: [0.5, 0.0],
            },
            2,
            vec![
                Profile::ConstantRate {
                    value: 7.0,
                    rate: 0.0,
                },
                Profile::ConstantRate {
                    value: 8.0,
                    rate: 1.0,
                },
                Profile::ConstantRate {
                    value: 9.0,
                    rate: 0.0,
                },
            ],
        )
        .unwrap();
        let (mut a, mut b, mut c) = ([0.0; 5], [0.0; 5], [0.0; 5]);
        tr.sample(2.0, &mut a, &mut b, &mut c);
        assert_eq!(tr.dim(), 5);
        for (k, v) in [7.0, 10.0, 2.0, 2.0, 9.0].iter().enumerate() {
            assert_relative_eq!(a[k], *v, epsilon = 1e-14);
        }
        assert_relative_eq!(b[1], 1.0);
        assert_relative_eq!(b[2], 0.5);
    }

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
