//! The barrier rows: the high-order control-barrier condition (HOCBF) on
//! `b = dist² − D²` for the double integrator `ḧ = υ`, written as one linear inequality
//! on `υ` per pair and per robot–obstacle pair, with its sampled-data margin.
//!
//! # Math
//! For a pair, `dp = h_i − h_j`, `dv = ḣ_i − ḣ_j`, `α = υ_i − υ_j`:
//!
//! ```text
//! b  = |dp|² − D²,   ḃ = 2 dp·dv,   b̈ = 2|dv|² + 2 dp·α
//! ψ  = b̈ + k₁ ḃ + k₀ b ≥ m − 2|dp| σ
//!  ⇔  −n·(υ_i − υ_j) − σ ≤ (2|dv|² + k₁ ḃ + k₀ b − m) / (2|dp|),   n = dp/|dp|
//! ```
//!
//! (`m` the sampled-data margin, `σ ≥ 0` the shared slack in m/s² of relative acceleration
//! along the line of centres). A disc obstacle is the same with `h_j` its centre, `ḣ_j` its
//! velocity and `υ_j = 0`. For a wall segment, `b = dist(h, S)² − D²` is C¹ with gradient
//! `2(h − q)` (`q` the closest point) and a piecewise-constant Hessian: `2 n nᵀ` when `q` is
//! inside the segment, `2 I` at an end point, so `b̈ = ḣᵀHḣ + 2(h − q)·υ` exactly in each
//! region (`2(n·ḣ)²` resp. `2|ḣ|²` for the velocity term).

use formation_core::nalgebra::Vector2;
use formation_core::safety::Nearest;

/// The gains `k₁ = p₁ + p₂`, `k₀ = p₁ p₂` of `s² + k₁ s + k₀ = (s + p₁)(s + p₂)` with real
/// poles `−p₁, −p₂ < 0` \[1/s\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// `k₁ = p₁ + p₂` \[1/s\].
    pub k1: f64,
    /// `k₀ = p₁ p₂` \[1/s²\].
    pub k0: f64,
    /// `max(p₁, p₂)` \[1/s\]: the start condition is `ḃ + p_max b ≥ 0`.
    pub p_max: f64,
}

impl Gains {
    /// The gains of the poles `−p₁, −p₂` (both `> 0`; checked by the config).
    pub fn from_poles(p1: f64, p2: f64) -> Self {
        Self {
            k1: p1 + p2,
            k0: p1 * p2,
            p_max: p1.max(p2),
        }
    }
}

/// One barrier as a normalized linear row on the relative acceleration `α`:
/// `−normal·α − σ ≤ rhs`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarrierRow {
    /// `n = ∇b / |∇b|`, the unit vector from the other point to robot i.
    pub normal: Vector2<f64>,
    /// `(Q + k₁ ḃ + k₀ b − m) / (2 dist)` [m/s²].
    pub rhs: f64,
    /// `b = dist² − D²` \[m²\].
    pub b: f64,
    /// `ḃ` \[m²/s\].
    pub b_dot: f64,
    /// The velocity term `Q` of `b̈ = Q + ∇b·α` \[m²/s²\].
    pub velocity_term: f64,
    /// The sampled-data margin `m` \[m²/s²\] subtracted (0 without it).
    pub margin: f64,
    /// `dist` \[m\] (between output points; from the output point to an obstacle's
    /// reference set).
    pub distance: f64,
    /// `D` \[m\].
    pub required: f64,
}

impl BarrierRow {
    /// `ḃ + p_max b ≥ 0`: the start condition of the invariance argument.
    pub fn start_condition_holds(&self, gains: &Gains) -> bool {
        self.b_dot + gains.p_max * self.b >= 0.0
    }

    /// `ψ = b̈ + k₁ḃ + k₀b` [m²/s²] for a relative acceleration `α` (recomputed from the
    /// row: `b̈ = Q + 2 dist · n·α`).
    pub fn psi(&self, gains: &Gains, alpha: Vector2<f64>) -> f64 {
        self.velocity_term
            + 2.0 * self.distance * self.normal.dot(&alpha)
            + gains.k1 * self.b_dot
            + gains.k0 * self.b
    }
}

/// Bounds that the sampled-data margin needs: the period and the bound on `|α|`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    /// The hold period `T` \[s\].
    pub period: f64,
    /// A bound `Ā` [m/s²] on the relative acceleration `|α|` during the hold.
    pub accel: f64,
}

/// The sampled-data margin `m` \[m²/s²\] of one barrier: if `ψ(t_k) ≥ m` at the sample and
/// `α` is held for `T`, then `ψ(t) ≥ 0` on `[t_k, t_k + T]`.
///
/// # Math
/// During the hold `α` is constant, so `b⃛ = 6 dv·α` and
/// `ψ̇ = 6 dv·α + k₁(2|dv|² + 2 dp·α) + 2 k₀ dp·dv`. With `|α| ≤ Ā`, `|dv(τ)| ≤ V = |dv| + ĀT`
/// and `|dp(τ)| ≤ P = |dp| + |dv|T + ĀT²/2`:
///
/// ```text
/// |ψ̇| ≤ L = 6 V Ā + 2 k₁ (V² + P Ā) + 2 k₀ P V,     m = T L + j · 2V²
/// ```
///
/// `j` counts the wall end points whose perpendicular the robot can reach within the hold:
/// crossing from an end region into the interior drops the velocity term by
/// `2(t·ḣ)² ≤ 2V²`; a parabola crosses each perpendicular at most twice, so at most once
/// downwards (`j = 0` for pairs and discs).
pub fn hold_margin(gains: &Gains, hold: &Hold, distance: f64, rel_speed: f64, jumps: u32) -> f64 {
    let (t, a) = (hold.period, hold.accel);
    let v = rel_speed + a * t;
    let p = distance + rel_speed * t + 0.5 * a * t * t;
    let l = 6.0 * v * a + 2.0 * gains.k1 * (v * v + p * a) + 2.0 * gains.k0 * p * v;
    t * l + f64::from(jumps) * 2.0 * v * v
}

/// The distance deficit the hold leaves *without* the margin: if `ψ ≥ −m̄` throughout and
/// the start condition holds, then `b ≥ −m̄/k₀`, i.e.
/// `dist ≥ √(D² − m̄/k₀) ≥ D − m̄/(k₀ D)` \[m\] (the last for `m̄ ≤ k₀ D²`). Returns the
/// guaranteed lower bound on `dist` (0 when `m̄/k₀ ≥ D²`).
pub fn distance_bound_without_margin(gains: &Gains, required: f64, worst_margin: f64) -> f64 {
    (required * required - worst_margin / gains.k0)
        .max(0.0)
        .sqrt()
}

/// The smallest sensing range \[m\] that makes every pair enter the filter with
/// `ḃ + p b ≥ 0`, for a closing speed `|dv| ≤ w` [m/s] and period `T` \[s\]:
/// `R ≥ (w + √(w² + p² D²))/p + w T`.
///
/// # Math
/// At entry `ḃ ≥ −2 d w` and `b = d² − D²`, so `ḃ + p b ≥ p d² − 2 w d − p D² ≥ 0` for
/// `d ≥ (w + √(w² + p²D²))/p`; a pair is first seen up to `wT` inside the range.
pub fn min_sensing_range(required: f64, closing_speed: f64, p_max: f64, period: f64) -> f64 {
    let (w, p) = (closing_speed, p_max);
    (w + (w * w + p * p * required * required).sqrt()) / p + w * period
}

/// The row of robots `i` (point `h_i`, velocity `ḣ_i`) and `j` (`h_j`, `ḣ_j`) that must
/// stay `required` = `D_ij` apart; `None` when the points coincide (no direction to push).
pub fn pair_row(
    gains: &Gains,
    hold: Option<&Hold>,
    h_i: Vector2<f64>,
    v_i: Vector2<f64>,
    h_j: Vector2<f64>,
    v_j: Vector2<f64>,
    required: f64,
) -> Option<BarrierRow> {
    let dp = h_i - h_j;
    let dv = v_i - v_j;
    let distance = dp.norm();
    let q = 2.0 * dv.norm_squared();
    let margin = hold.map_or(0.0, |h| hold_margin(gains, h, distance, dv.norm(), 0));
    row(gains, dp, dv, q, distance, required, margin)
}

/// The row of robot i (point `h`, velocity `ḣ`, body reach `required − R`) against an
/// obstacle whose reference set's closest point is `nearest` and which moves at
/// `velocity`; `None` when `h` lies on the reference set.
///
/// `segment` gives a wall's end points (for the end-region crossings of the margin).
#[allow(clippy::too_many_arguments)]
pub fn obstacle_row(
    gains: &Gains,
    hold: Option<&Hold>,
    h: Vector2<f64>,
    h_dot: Vector2<f64>,
    nearest: &Nearest,
    velocity: Vector2<f64>,
    segment: Option<(Vector2<f64>, Vector2<f64>)>,
    required: f64,
) -> Option<BarrierRow> {
    let dp = h - nearest.point;
    let dv = h_dot - velocity;
    let distance = nearest.distance;
    let q = match nearest.tangent {
        // interior of a wall: Hessian 2 n nᵀ, so Q = 2 (n·ḣ)² = 2 (|ḣ|² − (t·ḣ)²)
        Some(t) => 2.0 * (dv.norm_squared() - t.dot(&dv).powi(2)).max(0.0),
        None => 2.0 * dv.norm_squared(),
    };
    let margin = hold.map_or(0.0, |hd| {
        let jumps = segment.map_or(0, |(a, b)| {
            let len = (b - a).norm();
            if len <= 0.0 {
                return 0;
            }
            let t = (b - a) / len;
            let s = t.dot(&(h - a));
            let reach = dv.norm() * hd.period + 0.5 * hd.accel * hd.period * hd.period;
            u32::from(s.abs() <= reach) + u32::from((s - len).abs() <= reach)
        });
        hold_margin(gains, hd, distance, dv.norm(), jumps)
    });
    row(gains, dp, dv, q, distance, required, margin)
}

fn row(
    gains: &Gains,
    dp: Vector2<f64>,
    dv: Vector2<f64>,
    q: f64,
    distance: f64,
    required: f64,
    margin: f64,
) -> Option<BarrierRow> {
    if !(distance > 1e-9) {
        return None;
    }
    let b = distance * distance - required * required;
    let b_dot = 2.0 * dp.dot(&dv);
    let rhs = (q + gains.k1 * b_dot + gains.k0 * b - margin) / (2.0 * distance);
    Some(BarrierRow {
        normal: dp / distance,
        rhs,
        b,
        b_dot,
        velocity_term: q,
        margin,
        distance,
        required,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// b(t) of a pair under constant accelerations, for finite differences.
    fn b_at(
        t: f64,
        h: [Vector2<f64>; 2],
        v: [Vector2<f64>; 2],
        a: [Vector2<f64>; 2],
        d: f64,
    ) -> f64 {
        let p = |k: usize| h[k] + v[k] * t + 0.5 * a[k] * t * t;
        (p(0) - p(1)).norm_squared() - d * d
    }

    #[test]
    fn psi_of_the_row_matches_finite_differences_of_b() {
        let g = Gains::from_poles(1.5, 2.5);
        let h = [Vector2::new(0.3, -0.2), Vector2::new(1.4, 0.5)];
        let v = [Vector2::new(0.2, 0.1), Vector2::new(-0.3, 0.05)];
        let a = [Vector2::new(-0.4, 0.7), Vector2::new(0.2, -0.1)];
        let d = 0.6;
        let row = pair_row(&g, None, h[0], v[0], h[1], v[1], d).unwrap();
        let e = 1e-4;
        let b0 = b_at(0.0, h, v, a, d);
        let db = (b_at(e, h, v, a, d) - b_at(-e, h, v, a, d)) / (2.0 * e);
        let ddb = (b_at(e, h, v, a, d) - 2.0 * b0 + b_at(-e, h, v, a, d)) / (e * e);
        assert_relative_eq!(row.b, b0, epsilon = 1e-12);
        assert_relative_eq!(row.b_dot, db, epsilon = 1e-7);
        let psi = ddb + g.k1 * db + g.k0 * b0;
        assert_relative_eq!(row.psi(&g, a[0] - a[1]), psi, epsilon = 1e-5);
        // the row: −n·α − σ ≤ rhs  ⇔  ψ ≥ −2|dp|σ (no margin)
        let lhs = -row.normal.dot(&(a[0] - a[1]));
        assert_relative_eq!(row.rhs - lhs, psi / (2.0 * row.distance), epsilon = 1e-5);
    }

    #[test]
    fn wall_interior_row_matches_finite_differences() {
        let g = Gains::from_poles(2.0, 2.0);
        let wall = formation_core::Obstacle::segment([-5.0, 0.0], [5.0, 0.0]);
        let (h, v, acc) = (
            Vector2::new(0.4, 1.2),
            Vector2::new(0.3, -0.4),
            Vector2::new(0.1, -0.2),
        );
        let near = wall.nearest(h);
        let d = 0.5;
        let row = obstacle_row(&g, None, h, v, &near, Vector2::zeros(), None, d).unwrap();
        let b = |t: f64| {
            let p = h + v * t + 0.5 * acc * t * t;
            wall.nearest(p).distance.powi(2) - d * d
        };
        let e = 1e-4;
        let ddb = (b(e) - 2.0 * b(0.0) + b(-e)) / (e * e);
        let db = (b(e) - b(-e)) / (2.0 * e);
        assert_relative_eq!(
            row.psi(&g, acc),
            ddb + g.k1 * db + g.k0 * b(0.0),
            epsilon = 1e-5
        );
    }

    #[test]
    fn hold_margin_bounds_the_drop_of_psi_over_a_hold() {
        // sample many holds; ψ(τ) never drops below ψ(0) − m
        let g = Gains::from_poles(2.0, 3.0);
        let hold = Hold {
            period: 0.1,
            accel: 2.0,
        };
        let d = 0.5;
        for k in 0..200 {
            let f = k as f64;
            let h = [
                Vector2::new(0.0, 0.0),
                Vector2::new(0.6 + 0.01 * f, 0.2 * (f * 0.3).sin()),
            ];
            let v = [
                Vector2::new(0.3 * (f * 0.7).cos(), 0.1),
                Vector2::new(-0.2, 0.3 * (f * 1.1).sin()),
            ];
            let alpha = hold.accel * Vector2::new((f * 0.9).cos(), (f * 0.9).sin());
            let a = [alpha, Vector2::zeros()];
            let row0 = pair_row(&g, Some(&hold), h[0], v[0], h[1], v[1], d).unwrap();
            let psi0 = row0.psi(&g, alpha);
            for s in 1..=20 {
                let t = hold.period * s as f64 / 20.0;
                let p = |k: usize| h[k] + v[k] * t + 0.5 * a[k] * t * t;
                let w = |k: usize| v[k] + a[k] * t;
                let r = pair_row(&g, None, p(0), w(0), p(1), w(1), d).unwrap();
                assert!(r.psi(&g, alpha) >= psi0 - row0.margin - 1e-12);
            }
        }
    }

    #[test]
    fn sensing_range_gives_the_start_condition() {
        let g = Gains::from_poles(2.0, 2.0);
        let (d, w, t) = (0.84, 0.6, 0.1);
        let r = min_sensing_range(d, w, g.p_max, t);
        // worst entry: closing head-on at w, first seen wT inside the range
        let at = |e: f64| {
            pair_row(
                &g,
                None,
                Vector2::new(e, 0.0),
                Vector2::new(-w, 0.0),
                Vector2::zeros(),
                Vector2::zeros(),
                d,
            )
            .unwrap()
        };
        let e = r - w * t;
        assert_relative_eq!(at(e).b_dot + g.p_max * at(e).b, 0.0, epsilon = 1e-9);
        assert!(at(e + 1e-6).start_condition_holds(&g));
        assert!(!at(e - 1e-3).start_condition_holds(&g));
    }

    #[test]
    fn distance_bound_without_margin_is_the_comparison_bound() {
        let g = Gains::from_poles(2.0, 2.0);
        assert_relative_eq!(distance_bound_without_margin(&g, 1.0, 0.0), 1.0);
        assert_relative_eq!(distance_bound_without_margin(&g, 1.0, 2.0), 0.5f64.sqrt());
        assert_relative_eq!(distance_bound_without_margin(&g, 1.0, 8.0), 0.0);
    }
}
