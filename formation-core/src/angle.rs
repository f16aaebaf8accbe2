//! Angle conventions: branches `f_ζ` of eq. (40) and wrapping of angle errors (31).

use crate::scalar::Real;
use std::f64::consts::{PI, TAU};

/// Wraps an angle into `(-π, π]` (radians). Used for angle components of the
/// formation error `z̃¹ = z¹_d − z¹` in the controller (31), where errors are taken
/// modulo 2π.
///
/// Non-finite input is returned unchanged (NaN stays NaN, so it is never hidden).
#[inline]
pub fn wrap_to_pi(a: f64) -> f64 {
    if (-PI..=PI).contains(&a) && a != -PI {
        return a;
    }
    let r = PI - (PI - a).rem_euclid(TAU);
    // rem_euclid can return TAU for tiny negative inputs through rounding.
    if r <= -PI { r + TAU } else { r }
}

/// Whether [`wrap_to_pi`] changes `a`: false exactly when `a ∈ (−π, π]`, where it
/// returns `a` itself (NaN: true). Branch-free, so that a loop over many errors can take
/// `a` as it is for every lane and redo only the lanes this flags (the wrap calls the C
/// library's `fmod`, which a vector loop cannot).
#[inline(always)]
pub fn needs_wrap(a: f64) -> bool {
    !((a > -PI) & (a <= PI))
}

/// One component of the formation error `z̃¹ = z¹_d − z¹` of (31): `desired − actual`,
/// wrapped into `(−π, π]` ([`wrap_to_pi`]) when the component is an angle (radians), as
/// is in the component's unit (m) otherwise. NaN stays NaN.
#[inline]
pub fn component_error(angle: bool, desired: f64, actual: f64) -> f64 {
    let e = desired - actual;
    if angle { wrap_to_pi(e) } else { e }
}

/// [`component_error`] of every component `k` into `out[k]`: `desired[k] − actual[k]`,
/// wrapped into `(−π, π]` where `angles[k]`. One pass taking every error as it is (which
/// vectorizes; the wrap leaves an error in `(−π, π]` unchanged), then, only if an angle's
/// error needs the wrap ([`needs_wrap`]: it calls the C library's `fmod`, which a vector
/// loop cannot), those components again: the values of `component_error`. Slices of
/// unequal length are taken to the shortest.
#[inline]
pub fn component_errors(angles: &[bool], desired: &[f64], actual: &[f64], out: &mut [f64]) {
    let mut wrap = false;
    let rows = out.iter_mut().zip(angles);
    for ((e, &angle), (&d, &a)) in rows.zip(desired.iter().zip(actual)) {
        *e = d - a;
        wrap |= angle & needs_wrap(*e);
    }
    if wrap {
        for (e, &angle) in out.iter_mut().zip(angles) {
            if angle {
                *e = wrap_to_pi(*e);
            }
        }
    }
}

/// The branch `f_ζ` of eq. (40): the angle of the vector `(x, y)` in `[ζ, ζ + 2π)`.
///
/// Units: radians. Singular set: `(x, y) = (0, 0)`, where the angle is undefined (the
/// caller checks the norm first and reports leaving the domain). The result jumps by
/// 2π where the vector crosses the direction `ζ`: that ray is the branch cut.
///
/// Generic over [`Real`], so derivatives flow through `atan2` exactly (the shift by a
/// multiple of 2π is a constant and does not change them).
#[inline]
pub fn angle_on_branch<T: Real>(x: T, y: T, zeta: f64) -> T {
    let a = y.atan2(x).re();
    let shift = branch_shift(a, zeta);
    y.atan2(x) + T::cst(shift)
}

/// [`angle_on_branch`] for `f64` with the branch-free [`atan2`](crate::fastmath::atan2)
/// (within 2 ulp of the C library's): what the hand-written formation states of the
/// chain and leader formations use on the controller's hot path. Same units, branch and
/// singular set.
#[inline]
pub fn angle_on_branch_f64(x: f64, y: f64, zeta: f64) -> f64 {
    let a = crate::fastmath::atan2(y, x);
    a + branch_shift(a, zeta)
}

/// The largest `|ζ|` \[rad\] for which [`angle_on_branch_lane`] holds.
pub const LANE_ZETA_MAX: f64 = 1e6;

/// [`angle_on_branch_f64`] without a branch, for `|ζ| ≤` [`LANE_ZETA_MAX`] (the caller
/// checks it once): there `(a − ζ)/2π` is far inside the range of
/// [`floor_small`](crate::fastmath::floor_small), so the result is the same to the last
/// bit. What lane-wise kernels use (the chain's formation state).
#[inline(always)]
pub fn angle_on_branch_lane(x: f64, y: f64, zeta: f64) -> f64 {
    let a = crate::fastmath::atan2(y, x);
    a + branch_shift_by(a, zeta, crate::fastmath::floor_small)
}

/// The multiple of 2π that moves `a ∈ (-π, π]` into `[ζ, ζ + 2π)`.
#[inline]
fn branch_shift(a: f64, zeta: f64) -> f64 {
    branch_shift_by(a, zeta, crate::fastmath::floor)
}

/// [`branch_shift`] with the floor `floor`, the guards as selects.
#[inline(always)]
fn branch_shift_by(a: f64, zeta: f64, floor: impl Fn(f64) -> f64) -> f64 {
    let k = floor((a - zeta) * (1.0 / TAU));
    let s = -k * TAU;
    // Guard against rounding at the cut.
    let (up, down) = (a + s < zeta, a + s >= zeta + TAU);
    if up {
        s + TAU
    } else if down {
        s - TAU
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn component_errors_are_each_components_error() {
        let desired = [0.5, 3.0, -3.0, 7.0, 1.0, f64::NAN, PI, 10.0];
        let actual = [0.2, -3.0, 3.0, 0.0, 1.0 + TAU, 0.0, -PI, -10.0];
        let angles = [true, true, true, true, true, true, true, false];
        // all in range, then with wraps (3 − (−3) = 6 rad, 7 rad, −2π, NaN, 2π)
        for m in [1, desired.len()] {
            let mut out = [0.0; 8];
            component_errors(&angles[..m], &desired[..m], &actual[..m], &mut out[..m]);
            for k in 0..m {
                let want = component_error(angles[k], desired[k], actual[k]);
                assert_eq!(out[k].to_bits(), want.to_bits(), "component {k} of {m}");
            }
        }
    }

    #[test]
    fn needs_wrap_is_exactly_where_the_wrap_changes_the_angle() {
        let mut cases = vec![
            0.0, -0.0, 1.0, -1.0, PI, -PI, TAU, -TAU, 3.2, -3.2, 1e9, -1e9,
        ];
        for a in [PI, -PI] {
            let (up, down) = (
                f64::from_bits(a.to_bits() + 1),
                f64::from_bits(a.to_bits() - 1),
            );
            cases.extend([up, down]);
        }
        cases.extend([f64::INFINITY, f64::NEG_INFINITY]);
        for a in cases {
            let changed = wrap_to_pi(a).to_bits() != a.to_bits();
            assert_eq!(needs_wrap(a), changed, "{a:e}");
        }
        assert!(
            needs_wrap(f64::NAN),
            "NaN goes to the slow path (it stays NaN)"
        );
    }

    /// The branch-free bearing equals `angle_on_branch_f64` to the bit for every branch
    /// start up to `LANE_ZETA_MAX`, on both sides of each cut.
    #[test]
    fn the_lane_bearing_is_the_f64_bearing_bit_for_bit() {
        let mut checked = 0;
        for k in 0..2000u32 {
            let a = -3.2 + 6.4 * f64::from(k) / 2000.0;
            let (x, y) = (a.cos(), a.sin());
            for zeta in [
                0.0,
                -PI,
                PI,
                1e-3,
                -2.5,
                7.0,
                -40.0,
                1234.5,
                -9.9e5,
                LANE_ZETA_MAX,
                -LANE_ZETA_MAX,
            ] {
                for z in [zeta, a, a + 1e-12, a - 1e-12] {
                    if z.abs() > LANE_ZETA_MAX {
                        continue;
                    }
                    let (lane, f) = (angle_on_branch_lane(x, y, z), angle_on_branch_f64(x, y, z));
                    assert_eq!(
                        lane.to_bits(),
                        f.to_bits(),
                        "({x}, {y}) ζ = {z}: {lane} vs {f}"
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 80_000, "{checked}");
    }

    #[test]
    fn wrap_range() {
        for k in -20..=20 {
            let a = 0.3 + k as f64 * TAU;
            assert_relative_eq!(wrap_to_pi(a), 0.3, epsilon = 1e-9);
        }
        assert_relative_eq!(wrap_to_pi(PI), PI);
        assert_relative_eq!(wrap_to_pi(-PI), PI);
        assert_relative_eq!(wrap_to_pi(3.0 * PI), PI, epsilon = 1e-12);
        assert!(wrap_to_pi(f64::NAN).is_nan());
    }

    #[test]
    fn the_f64_branch_is_the_generic_one_within_2_ulp() {
        for zeta in [0.0, -PI, 1.0, 5.0] {
            for i in 0..720 {
                let a = i as f64 * TAU / 720.0 + 1e-3;
                let (x, y) = (a.cos() * 2.5, a.sin() * 2.5);
                let (fast, generic) =
                    (angle_on_branch_f64(x, y, zeta), angle_on_branch(x, y, zeta));
                assert!(
                    (fast - generic).abs() <= 2.0 * f64::EPSILON * generic.abs().max(1.0),
                    "ζ = {zeta}, ({x}, {y}): {fast} vs {generic}"
                );
                assert!((zeta..zeta + TAU).contains(&fast));
            }
        }
    }

    #[test]
    fn branch_range() {
        for zeta in [0.0, -PI, 1.0, 5.0] {
            for i in 0..64 {
                let t = i as f64 * TAU / 64.0 + 0.01;
                let a = angle_on_branch(t.cos(), t.sin(), zeta);
                assert!(a >= zeta && a < zeta + TAU, "a = {a}, zeta = {zeta}");
                assert_relative_eq!(wrap_to_pi(a - t), 0.0, epsilon = 1e-12);
            }
        }
        // exactly on the cut belongs to the branch start
        assert_relative_eq!(angle_on_branch(1.0, 0.0, 0.0), 0.0);
        assert_relative_eq!(angle_on_branch(-1.0, 0.0, 0.0), PI);
    }
}
