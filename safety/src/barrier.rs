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
//!
//! # Model error (robust rows)
//! On a real robot `ḧ_i = υ_i + δ_i`: θ mismatch in (14), slip and delay break the
//! double integrator. If `|δ_i| ≤ ε_i`, the true `b̈` differs from the nominal by
//! `2dp·(δ_i − δ_j) ≥ −2|dp|(ε_i + ε_j)`, so the row tightened by `ε_i + ε_j`
//! ([`robust_tightening`]) gives `ψ ≥ 0` for the *true* motion and the invariance argument
//! holds unchanged (a robust CBF; without it `{b ≥ −2|dp|ε̄/k₀}` is what stays invariant, the
//! input-to-state-safe set of Kolathaya & Ames, IEEE L-CSS 2019).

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
    /// The robust tightening `ε` [m/s²] subtracted from `rhs` ([`robust_tightening`]; 0
    /// without it).
    pub robust: f64,
    /// `dist` \[m\] (between output points; from the output point to an obstacle's
    /// reference set).
    pub distance: f64,
    /// `D` \[m\].
    pub required: f64,
    /// With the sampled-data margin for a pair or a disc: the second row, `ψ ≥ M` at the
    /// end of the hold ([`held_rows`]).
    pub end: Option<EndRow>,
}

/// The row `−direction·α − σ ≤ rhs` that asks `p(T) ≥ M` at the end of the hold (see
/// [`held_rows`]); `direction` is a unit vector, or zero when `p(T)` does not depend on
/// `α` (then the row is `−σ ≤ rhs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndRow {
    /// Unit direction `g/|g|` of the row's dependence on `α` (or zero).
    pub direction: Vector2<f64>,
    /// Right-hand side [m/s²] (unnormalized when `direction` is zero).
    pub rhs: f64,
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

/// Tightens a barrier row for a bounded model error: `ε` [m/s²] bounds `|n·(δ_i − δ_j)|`
/// for a pair (`ε = ε_i + ε_j`) or `|n·δ_i|` for an obstacle (`ε = ε_i`), where
/// `ḧ_i = υ_i + δ_i` is the true acceleration.
///
/// # Math
/// The row `−n·α − σ ≤ rhs` is `ψ(α) ≥ m − 2|dp|σ`. With the true relative acceleration
/// `α + δ`, `ψ(α + δ) = ψ(α) + 2|dp| n·δ ≥ ψ(α) − 2|dp| ε`, so the row
/// `−n·α − σ ≤ rhs − ε` gives `ψ(α + δ) ≥ m − 2|dp|σ`: the guarantees of the nominal row
/// (forward invariance at the samples) hold for the true motion. The end-of-hold
/// row `−ĝ·α − σ ≤ rhs_T` (`ĝ = g/|g|`, `p(T) = K + g·α`) likewise becomes
/// `−ĝ·α − σ ≤ rhs_T − ε`: `g·(α + δ) ≥ g·α − |g| ε` because `|ĝ·(δ_i − δ_j)| ≤ ε_i + ε_j`
/// for every unit vector; a row that does not depend on `α` (`ĝ = 0`) is unchanged.
///
/// Not covered: the inter-sample part of the hold margin ([`held_rows`]) bounds the
/// relative acceleration by the filter's `Ā` built from `accel_max` alone, for an
/// acceleration held over the period; it does not add `ε_i + ε_j` nor allow `δ` to vary
/// within the hold. With `hold_margin` and a robust margin together, the guarantee for the
/// true motion is the one at the samples. Units: `rhs` in m/s².
pub fn robust_tightening(row: &mut BarrierRow, eps: f64) {
    row.rhs -= eps;
    row.robust = eps;
    if let Some(end) = row.end.as_mut()
        && end.direction != Vector2::zeros()
    {
        end.rhs -= eps;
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

/// A sampled-data margin `m` \[m²/s²\] of one barrier by a Lipschitz bound: if
/// `ψ(t_k) ≥ m` at the sample and `α` is held for `T`, then `ψ(t) ≥ 0` on
/// `[t_k, t_k + T]`. Used for walls (whose Hessian switches within a hold) and for the
/// distance bound of a filter without margin ([`distance_bound_without_margin`]); pairs
/// and discs use the sharper [`held_rows`].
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

/// The two rows that keep `ψ ≥ 0` through a hold for a pair or a disc: the margin `M`
/// \[m²/s²\] that both rows subtract, and the end row.
///
/// # Math
/// With `α` held, `dp(τ) = dp + dv τ + ατ²/2`, `dv(τ) = dv + ατ`, and
/// `ψ(τ) = 2|dv(τ)|² + 2dp(τ)·α + 2k₁ dp(τ)·dv(τ) + k₀(|dp(τ)|² − D²)` is a polynomial in τ.
/// Its terms in `|α|²` have the coefficient `3τ² + k₁τ³ + k₀τ⁴/4 ≥ 0`, so
/// `ψ(τ) ≥ p(τ) = c₀ + c₁τ + c₂τ² + c₃τ³`, affine in `α`:
///
/// ```text
/// c₀ = ψ(0) = 2|dv|² + 2dp·α + 2k₁dp·dv + k₀b
/// c₁ = 6dv·α + 2k₁dp·α + 2k₁|dv|² + 2k₀dp·dv
/// c₂ = 3k₁dv·α + k₀dp·α + k₀|dv|²
/// c₃ = k₀dv·α
/// ```
///
/// On `[0, T]` a C² function lies above the chord of its end values less
/// `T²/8 · max|p''|`, and `|p''| ≤ 2(3k₁|dv|Ā + k₀|dp|Ā + k₀|dv|²) + 6k₀|dv|ĀT`. So the
/// rows `p(0) ≥ M` and `p(T) ≥ M` with `M = T²/8 · that bound` give `ψ ≥ 0` on the whole
/// hold. `p(T) = K + g·α` with `g = (2 + 2k₁T + k₀T²) dp + (6T + 3k₁T² + k₀T³) dv` and
/// `K = 2|dv|² + 2k₁dp·dv + k₀b + T(2k₁|dv|² + 2k₀dp·dv) + T²k₀|dv|²`. The margin is
/// `O(T²)`, against the `O(T)` of the Lipschitz bound [`hold_margin`].
pub fn held_rows(
    gains: &Gains,
    hold: &Hold,
    dp: Vector2<f64>,
    dv: Vector2<f64>,
    b: f64,
) -> (f64, EndRow) {
    let (k1, k0) = (gains.k1, gains.k0);
    let (t, a) = (hold.period, hold.accel);
    let (p0, v0) = (dp.norm(), dv.norm());
    let pp = 2.0 * (3.0 * k1 * v0 * a + k0 * p0 * a + k0 * v0 * v0) + 6.0 * k0 * v0 * a * t;
    let margin = t * t / 8.0 * pp;
    let g =
        (2.0 + 2.0 * k1 * t + k0 * t * t) * dp + (6.0 * t + 3.0 * k1 * t * t + k0 * t * t * t) * dv;
    let dv2 = dv.norm_squared();
    let pdv = dp.dot(&dv);
    let k = 2.0 * dv2
        + 2.0 * k1 * pdv
        + k0 * b
        + t * (2.0 * k1 * dv2 + 2.0 * k0 * pdv)
        + t * t * k0 * dv2;
    let gn = g.norm();
    let end = if gn > 1e-9 * (1.0 + p0) {
        EndRow {
            direction: g / gn,
            rhs: (k - margin) / gn,
        }
    } else {
        EndRow {
            direction: Vector2::zeros(),
            rhs: k - margin,
        }
    };
    (margin, end)
}

/// The coefficients `[c₀, c₁, c₂, c₃]` of the lower cubic `p(τ) ≤ ψ(τ)` of a pair (or a
/// disc, with `dv` relative to it and `α = υ_i`) over a hold with `α` held (see
/// [`held_rows`]; `ψ(τ) = p(τ) + (3τ² + k₁τ³ + k₀τ⁴/4)|α|²` exactly).
pub fn lower_cubic(
    gains: &Gains,
    dp: Vector2<f64>,
    dv: Vector2<f64>,
    alpha: Vector2<f64>,
    b: f64,
) -> [f64; 4] {
    let (k1, k0) = (gains.k1, gains.k0);
    let (dv2, pdv, pa, va) = (
        dv.norm_squared(),
        dp.dot(&dv),
        dp.dot(&alpha),
        dv.dot(&alpha),
    );
    [
        2.0 * dv2 + 2.0 * pa + 2.0 * k1 * pdv + k0 * b,
        6.0 * va + 2.0 * k1 * pa + 2.0 * k1 * dv2 + 2.0 * k0 * pdv,
        3.0 * k1 * va + k0 * pa + k0 * dv2,
        k0 * va,
    ]
}

/// How far `ψ` can dip below zero during a hold of `period` \[s\]: `max(0, −min p(τ))`
/// over `τ ∈ [0, T]` for the lower cubic `c` of [`lower_cubic`] (end points and the
/// critical points of the cubic).
pub fn hold_dip(c: [f64; 4], period: f64) -> f64 {
    let p = |t: f64| c[0] + t * (c[1] + t * (c[2] + t * c[3]));
    let mut min = p(0.0).min(p(period));
    // p'(τ) = c₁ + 2c₂τ + 3c₃τ²
    let (qa, qb, qc) = (3.0 * c[3], 2.0 * c[2], c[1]);
    let mut check = |t: f64| {
        if t > 0.0 && t < period {
            min = min.min(p(t));
        }
    };
    if qa.abs() > 1e-300 {
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            let r = disc.sqrt();
            check((-qb + r) / (2.0 * qa));
            check((-qb - r) / (2.0 * qa));
        }
    } else if qb.abs() > 1e-300 {
        check(-qc / qb);
    }
    (-min).max(0.0)
}

/// The distance guaranteed *without* the sampled-data margin: if `ψ ≥ −ε̄` throughout
/// (`ε̄` the largest [`hold_dip`] of the run) and the start condition holds, then
/// `b ≥ −ε̄/k₀` (the invariance argument applied to `b + ε̄/k₀`), i.e.
/// `dist ≥ √(D² − ε̄/k₀) ≥ D − ε̄/(k₀ D)` \[m\] (the last for `ε̄ ≤ k₀ D²`). Returns the
/// lower bound on `dist` (0 when `ε̄/k₀ ≥ D²`).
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
    row(gains, hold, dp, dv, q, distance, required, None)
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
    // walls: the Lipschitz margin (the Hessian switches within a hold); discs: held rows
    let wall_margin = segment.zip(hold).map(|((a, b), hd)| {
        let jumps = {
            let len = (b - a).norm();
            let t = if len > 0.0 {
                (b - a) / len
            } else {
                Vector2::zeros()
            };
            let s = t.dot(&(h - a));
            let reach = dv.norm() * hd.period + 0.5 * hd.accel * hd.period * hd.period;
            u32::from(s.abs() <= reach) + u32::from((s - len).abs() <= reach)
        };
        hold_margin(gains, hd, distance, dv.norm(), jumps)
    });
    row(gains, hold, dp, dv, q, distance, required, wall_margin)
}

/// The row at the sample, and with a hold either the given Lipschitz margin (walls) or
/// the held rows (pairs, discs).
#[allow(clippy::too_many_arguments)]
fn row(
    gains: &Gains,
    hold: Option<&Hold>,
    dp: Vector2<f64>,
    dv: Vector2<f64>,
    q: f64,
    distance: f64,
    required: f64,
    wall_margin: Option<f64>,
) -> Option<BarrierRow> {
    // NaN-safe: a NaN distance gives no row
    if distance.is_nan() || distance <= 1e-9 {
        return None;
    }
    let b = distance * distance - required * required;
    let (margin, end) = match (hold, wall_margin) {
        (Some(_), Some(m)) => (m, None),
        (Some(h), None) => {
            let (m, end) = held_rows(gains, h, dp, dv, b);
            (m, Some(end))
        }
        (None, _) => (0.0, None),
    };
    let b_dot = 2.0 * dp.dot(&dv);
    let rhs = (q + gains.k1 * b_dot + gains.k0 * b - margin) / (2.0 * distance);
    Some(BarrierRow {
        normal: dp / distance,
        rhs,
        b,
        b_dot,
        velocity_term: q,
        margin,
        robust: 0.0,
        distance,
        required,
        end,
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
            let row0 = pair_row(&g, None, h[0], v[0], h[1], v[1], d).unwrap();
            let m = hold_margin(&g, &hold, row0.distance, (v[0] - v[1]).norm(), 0);
            let psi0 = row0.psi(&g, alpha);
            for s in 1..=20 {
                let t = hold.period * s as f64 / 20.0;
                let p = |k: usize| h[k] + v[k] * t + 0.5 * a[k] * t * t;
                let w = |k: usize| v[k] + a[k] * t;
                let r = pair_row(&g, None, p(0), w(0), p(1), w(1), d).unwrap();
                assert!(r.psi(&g, alpha) >= psi0 - m - 1e-12);
            }
        }
    }

    #[test]
    fn held_rows_keep_psi_nonnegative_through_the_hold() {
        // ψ(τ) recomputed from the motion over the hold, for α meeting both rows with
        // equality or better: never below 0; and the end row is p(T) exactly
        let g = Gains::from_poles(2.0, 3.0);
        let hold = Hold {
            period: 0.1,
            accel: 2.0,
        };
        let d = 0.5;
        let mut tight = 0;
        for k in 0..400 {
            let f = k as f64;
            let h = [
                Vector2::zeros(),
                Vector2::new(0.6 + 0.005 * f, 0.3 * (f * 0.3).sin()),
            ];
            let v = [
                Vector2::new(0.5 * (f * 0.7).cos(), 0.2),
                Vector2::new(-0.4, 0.3 * (f * 1.1).sin()),
            ];
            let row = pair_row(&g, Some(&hold), h[0], v[0], h[1], v[1], d).unwrap();
            let end = row.end.unwrap();
            // the α of norm ≤ Ā that meets both rows best (scan directions)
            for s in 0..16 {
                let th = std::f64::consts::TAU * s as f64 / 16.0;
                let alpha = hold.accel * Vector2::new(th.cos(), th.sin());
                let ok0 = -row.normal.dot(&alpha) <= row.rhs;
                let ok1 = -end.direction.dot(&alpha) <= end.rhs;
                let psi = |t: f64| {
                    let p = |k: usize| {
                        h[k] + v[k] * t
                            + if k == 0 {
                                0.5 * alpha * t * t
                            } else {
                                Vector2::zeros()
                            }
                    };
                    let w = |k: usize| v[k] + if k == 0 { alpha * t } else { Vector2::zeros() };
                    pair_row(&g, None, p(0), w(0), p(1), w(1), d)
                        .unwrap()
                        .psi(&g, alpha)
                };
                if ok0 && ok1 {
                    tight += 1;
                    for q in 0..=40 {
                        let t = hold.period * q as f64 / 40.0;
                        assert!(psi(t) >= -1e-9, "ψ({t}) = {} < 0", psi(t));
                    }
                }
                // p(T) = K + g·α, and ψ(T) ≥ p(T) (the |α|² terms are ≥ 0)
                let t = hold.period;
                let quad = (3.0 * t * t + g.k1 * t.powi(3) + g.k0 * t.powi(4) / 4.0)
                    * alpha.norm_squared();
                let gn = (2.0 + 2.0 * g.k1 * t + g.k0 * t * t) * (h[0] - h[1])
                    + (6.0 * t + 3.0 * g.k1 * t * t + g.k0 * t.powi(3)) * (v[0] - v[1]);
                let p_t = (end.rhs * gn.norm() + row.margin) + gn.dot(&alpha);
                assert_relative_eq!(psi(t), p_t + quad, epsilon = 1e-9);
            }
        }
        assert!(tight > 500, "only {tight} admissible samples");
    }

    #[test]
    fn hold_dip_bounds_the_exact_psi_and_is_sharp_for_the_cubic() {
        let g = Gains::from_poles(2.0, 2.0);
        let t = 0.1;
        let d = 0.6;
        for k in 0..300 {
            let f = k as f64;
            let dp = Vector2::new(0.61 + 0.002 * f, 0.1 * (f * 0.37).sin());
            let dv = Vector2::new(-0.8 * (f * 0.11).cos(), 0.3 * (f * 0.7).sin());
            let alpha = Vector2::new(1.5 * (f * 0.53).cos(), 1.5 * (f * 0.29).sin());
            let b = dp.norm_squared() - d * d;
            let c = lower_cubic(&g, dp, dv, alpha, b);
            let dip = hold_dip(c, t);
            let mut sampled: f64 = 0.0;
            let mut cubic_min = f64::INFINITY;
            for q in 0..=200 {
                let tau = t * q as f64 / 200.0;
                let p = dp + dv * tau + 0.5 * alpha * tau * tau;
                let w = dv + alpha * tau;
                let r = pair_row(&g, None, p, w, Vector2::zeros(), Vector2::zeros(), d).unwrap();
                sampled = sampled.max(-r.psi(&g, alpha));
                cubic_min = cubic_min.min(c[0] + tau * (c[1] + tau * (c[2] + tau * c[3])));
            }
            assert!(
                dip + 1e-12 >= sampled,
                "dip {dip} below the exact ψ's {sampled}"
            );
            assert!((dip - (-cubic_min).max(0.0)).abs() < 1e-6 * (1.0 + dip));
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
