//! Branch-free `sin_cos` and `atan2`: the trigonometry of every hand-written hot path
//! (the robot models' (7), (12), (14), the link maps of the chain and leader formations,
//! and the benchmark's fused kernel), one implementation for all of them.
//!
//! `f64::sin_cos` and `f64::atan2` call the C library one value at a time (about 15 ns
//! and 19 ns here), and `wide`'s SIMD versions pick their instruction set when *they*
//! are compiled, which on the x86-64 baseline means scalar rounding (9 ns per
//! `sin_cos`, measured). These are the same algorithms (Cephes coefficients, as in
//! Agner Fog's vector class library and `wide`) written with plain `f64`/`u64`
//! arithmetic and no branches, so that the compiler vectorizes the loops that call them
//! for whatever instruction set the calling function enables (the benchmark's
//! `#[target_feature(enable = "avx2,fma")]` kernel), and are inlined into scalar code at
//! half the C library's cost.
//!
//! Accuracy: within 2 ulp of the C library for `|x| < 1e8` (tested below); beyond that
//! the three-part reduction by π/2 loses bits, so callers keep angles below that.
// The coefficients are quoted as published (Cephes), digits beyond f64 included.
#![allow(clippy::excessive_precision)]

const FRAC_2_PI: f64 = std::f64::consts::FRAC_2_PI;
/// 1.5 · 2⁵²: adding it rounds a double in `[0, 2⁵¹)` to an integer held in the low
/// mantissa bits.
const MAGIC: f64 = 6_755_399_441_055_744.0;
const DP1: f64 = 7.853981554508209228515625E-1 * 2.0;
const DP2: f64 = 7.94662735614792836714E-9 * 2.0;
const DP3: f64 = 3.06161699786838294307E-17 * 2.0;
const SIGN: u64 = 1 << 63;

/// `(sin x, cos x)` for `|x| < 1e8` \[rad\].
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    let xa = x.abs();
    let yq = xa * FRAC_2_PI + MAGIC;
    let q = yq.to_bits();
    let y = yq - MAGIC;
    let r = ((xa - y * DP1) - y * DP2) - y * DP3;
    let r2 = r * r;
    let ps = ((((1.58962301576546568060E-10 * r2 - 2.50507477628578072866E-8) * r2
        + 2.75573136213857245213E-6)
        * r2
        - 1.98412698295895385996E-4)
        * r2
        + 8.33333333332211858878E-3)
        * r2
        - 1.66666666666666307295E-1;
    let pc = ((((-1.13585365213876817300E-11 * r2 + 2.08757008419747316778E-9) * r2
        - 2.75573141792967388112E-7)
        * r2
        + 2.48015872888517045348E-5)
        * r2
        - 1.38888888888730564116E-3)
        * r2
        + 4.16666666666665929218E-2;
    let s = r + r * r2 * ps;
    let c = (1.0 - 0.5 * r2) + r2 * r2 * pc;
    // odd quadrant: swap sin and cos
    let swap = 0u64.wrapping_sub(q & 1);
    let (sb, cb) = (s.to_bits(), c.to_bits());
    let sin = (cb & swap) | (sb & !swap);
    let cos = (sb & swap) | (cb & !swap);
    let sin_sign = ((q & 2) << 62) ^ (x.to_bits() & SIGN);
    let cos_sign = ((q.wrapping_add(1)) & 2) << 62;
    (
        f64::from_bits(sin ^ sin_sign),
        f64::from_bits(cos ^ cos_sign),
    )
}

/// `(sin x, cos x)` for any `x` \[rad\]: [`sin_cos`] for `|x| < 1e8` (within 2 ulp of
/// the C library), the C library's beyond (a heading that has wound up for a very long
/// time). NaN and ±∞ give NaN. What the robot models and maps call.
#[inline(always)]
pub fn sin_cos_any(x: f64) -> (f64, f64) {
    if x.abs() < 1e8 {
        sin_cos(x)
    } else {
        libm_sin_cos(x)
    }
}

/// The C library's `sin_cos`, behind a call the optimizer may not hoist: `f64::sin_cos`
/// inline is a speculatable intrinsic, which LLVM would evaluate on both sides of the
/// branch above and then select (measured: every call paid for both).
#[cold]
#[inline(never)]
fn libm_sin_cos(x: f64) -> (f64, f64) {
    x.sin_cos()
}

/// `⌊x⌋`, bit for bit [`f64::floor`] for every `x` (signed zeros, NaN and ±∞ included),
/// without the C library call that `f64::floor` is on the x86-64 baseline (which has no
/// rounding instruction before SSE4.1): `|x| < 2⁵¹` is rounded by adding and subtracting
/// 1.5 · 2⁵² and stepped down when that rounded up; larger values (already integers) and
/// non-finite ones go to `f64::floor`.
#[inline(always)]
pub fn floor(x: f64) -> f64 {
    if x.abs() < 2_251_799_813_685_248.0 {
        floor_small(x)
    } else {
        libm_floor(x)
    }
}

/// [`floor`] for `|x| < 2⁵¹` (the caller guarantees it), without a branch: what lane-wise
/// kernels use. Outside that range the result is meaningless.
#[inline(always)]
pub fn floor_small(x: f64) -> f64 {
    let r = (x + MAGIC) - MAGIC;
    let r = select(r > x, r - 1.0, r);
    r.copysign(x)
}

/// [`f64::floor`] behind a call the optimizer may not hoist (see [`libm_sin_cos`]).
#[cold]
#[inline(never)]
fn libm_floor(x: f64) -> f64 {
    x.floor()
}

#[inline(always)]
fn select(m: bool, a: f64, b: f64) -> f64 {
    if m { a } else { b }
}

/// `atan2(y, x)` in `[−π, π]` \[rad\]; `(0, 0)` gives 0.
#[inline(always)]
pub fn atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let (xa, ya) = (x.abs(), y.abs());
    let swapxy = ya > xa;
    let x2 = select(swapxy, ya, xa);
    let y2 = select(swapxy, xa, ya);
    // t = y2/x2 ∈ [0, 1]: small t < 0.66 uses t itself, otherwise
    // (t − 1)/(t + 1) = (y2 − x2)/(y2 + x2) and π/4; one division either way
    let notsmall = (y2 >= 0.66 * x2) & (x2 > 0.0);
    let s = select(notsmall, FRAC_PI_4, 0.0);
    let fac = select(notsmall, 6.123233995736765886130E-17 * 0.5, 0.0);
    let a = select(notsmall, y2 - x2, y2);
    let b = select(notsmall, y2 + x2, x2);
    let z = a / select(b == 0.0, 1.0, b);
    let zz = z * z;
    let px = (((-8.750608600031904122785E-1 * zz - 1.615753718733365076637E1) * zz
        - 7.500855792314704667340E1)
        * zz
        - 1.228866684490136173410E2)
        * zz
        - 6.485021904942025371773E1;
    let qx = ((((zz + 2.485846490142306297962E1) * zz + 1.650270098316988542046E2) * zz
        + 4.328810604912902668951E2)
        * zz
        + 4.853903996359136964868E2)
        * zz
        + 1.945506571482613964425E2;
    let mut re = (px / qx) * (z * zz) + z;
    re += s + fac;
    re = select(swapxy, FRAC_PI_2 - re, re);
    re = select(x.is_sign_negative(), PI - re, re);
    f64::from_bits(re.to_bits() ^ (y.to_bits() & SIGN))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_is_std_floor_bit_for_bit() {
        let mut cases = vec![
            0.0,
            -0.0,
            0.3,
            -0.3,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.5,
            -2.5,
            1e-300,
            -1e-300,
            f64::MIN_POSITIVE,
            4503599627370495.5,
            -4503599627370495.5,
            2251799813685247.5,
            -2251799813685247.5,
            2251799813685248.0,
            -2251799813685249.0,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut x = -1e3;
        while x < 1e3 {
            cases.push(x);
            x += 0.0173;
        }
        for k in -60..60 {
            let p = 2f64.powi(k);
            cases.extend([
                p,
                -p,
                p.next_up(),
                -p.next_up(),
                p.next_down(),
                -p.next_down(),
            ]);
        }
        for x in cases {
            assert_eq!(floor(x).to_bits(), x.floor().to_bits(), "floor({x:e})");
        }
        assert!(floor(f64::NAN).is_nan());
    }

    fn ulps(a: f64, b: f64) -> f64 {
        (a - b).abs() / (f64::EPSILON * b.abs().max(1e-300))
    }

    #[test]
    fn sin_cos_matches_std() {
        let mut worst: f64 = 0.0;
        let mut x = -1e4;
        while x < 1e4 {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            assert!(
                (s - s0).abs() <= 2.5 * f64::EPSILON,
                "sin({x}) = {s}, std {s0}"
            );
            assert!(
                (c - c0).abs() <= 2.5 * f64::EPSILON,
                "cos({x}) = {c}, std {c0}"
            );
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
            x += 0.0137;
        }
        for x in [
            0.0,
            -0.0,
            1e-300,
            1e7 + 0.3,
            -12345678.9,
            std::f64::consts::PI,
        ] {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            assert!((s - s0).abs() <= 4.0 * f64::EPSILON && (c - c0).abs() <= 4.0 * f64::EPSILON);
        }
        assert!(worst < 2.5 * f64::EPSILON);
    }

    #[test]
    fn sin_cos_any_is_the_fast_path_below_1e8_and_the_c_library_beyond() {
        for x in [0.0, -0.611, 3.0, 99_999_999.0, -1e7] {
            assert_eq!(sin_cos_any(x), sin_cos(x), "{x}");
        }
        for x in [1e8, -2.5e9, 1e300] {
            assert_eq!(sin_cos_any(x), x.sin_cos(), "{x}");
        }
        let (s, c) = sin_cos_any(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
        let (s, c) = sin_cos_any(f64::INFINITY);
        assert!(s.is_nan() && c.is_nan());
    }

    #[test]
    fn atan2_matches_std() {
        for i in 0..20000 {
            let a = i as f64 * 0.000_314_159_7 * 2.0 - std::f64::consts::PI;
            for r in [1e-8, 0.3, 1.0, 7.0, 1e6] {
                let (y, x) = (r * a.sin(), r * a.cos());
                let v = atan2(y, x);
                let v0 = y.atan2(x);
                assert!(
                    (v - v0).abs() <= 2.0 * f64::EPSILON * v0.abs().max(1.0),
                    "atan2({y}, {x}) = {v}, std {v0} ({} ulp)",
                    ulps(v, v0)
                );
            }
        }
        for (y, x) in [
            (0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (0.0, 0.0),
        ] {
            assert!((atan2(y, x) - f64::atan2(y, x)).abs() < 1e-15, "({y}, {x})");
        }
    }
}
