//! The scalar type that formation maps and trajectories are written over.
//!
//! Maps written once as `fn forward<T: Real>(..)` run unchanged on `f64` (values),
//! on [`Dual64`](num_dual::Dual64) (first directional derivatives, exact) and on
//! [`HyperDual64`](num_dual::HyperDual64) (second directional derivatives, exact). This is
//! how `formation-core` derives J̄ and J̄̇(z)z² of eqs. (28)-(29) without hand-written
//! derivatives.
//!
//! [`Real`] is implemented for *every* num-dual number over `f64` that nalgebra can use as
//! a real field, so a user may differentiate a map further than the library does, e.g.
//! with [`Dual2_64`](num_dual::Dual2_64) (second derivatives along one direction),
//! [`Dual3_64`](num_dual::Dual3_64) (third), [`HyperHyperDual64`](num_dual::HyperHyperDual64)
//! or [`DualSVec64`](num_dual::DualSVec64) (a whole gradient in one pass).

use nalgebra::{Const, RealField, Scalar};
use num_dual::{DualNum, DualStruct};

/// A real scalar usable in formation maps: `f64` or a forward-mode dual number.
///
/// Everything `nalgebra::RealField` offers (`sin`, `atan2`, `sqrt`, comparisons, ...) is
/// available; comparisons of dual numbers compare their real parts, so domain checks
/// written with `<` behave the same for every scalar.
///
/// # Requirements
/// None to meet by hand: the trait is implemented for `f64` and for every num-dual number
/// that is a [`DualNum`] with `f64` as its primitive, a [`RealField`] and `Copy` —
/// `Dual64`, `HyperDual64`, `Dual2_64`, `Dual3_64`, `HyperHyperDual64`, `DualSVec64<N>`,
/// `HyperDualSVec64<M, N>`, `Dual2SVec64<N>`, `num_dual::Real<f64>`. A map must use only
/// `T` arithmetic and [`cst`](Self::cst) for constants, so that the derivative parts flow
/// through every operation.
///
/// The blanket impls are one per num-dual number type (each generic over its inner type
/// and bounded by `DualNum<Primitive = f64> + RealField + Copy`) rather than a single
/// `impl<T> Real for T`: with a single one, `map.forward(&[0.0, 1.0], &mut z)` could no
/// longer infer `f64` for float literals.
pub trait Real: RealField + Copy {
    /// The value (real part) as `f64`.
    fn re(&self) -> f64;
    /// A constant (its derivative parts are zero).
    fn cst(x: f64) -> Self;
}

impl Real for f64 {
    #[inline]
    fn re(&self) -> f64 {
        *self
    }
    #[inline]
    fn cst(x: f64) -> Self {
        x
    }
}

/// `Real` for the num-dual number type `$ty` with the generic parameters `$g`.
macro_rules! real_for_dual {
    ($($ty:ty, [$($g:tt)*];)*) => {$(
        impl<$($g)*> Real for $ty
        where
            Self: DualNum<Primitive = f64> + RealField + Copy,
        {
            #[inline]
            fn re(&self) -> f64 {
                DualStruct::re(self)
            }
            #[inline]
            fn cst(x: f64) -> Self {
                Self::from(x)
            }
        }
    )*};
}

// The vector-valued duals are `Copy` only for sizes fixed at compile time.
real_for_dual! {
    num_dual::Real<T>, [T];
    num_dual::Dual<T>, [T];
    num_dual::Dual2<T>, [T];
    num_dual::Dual3<T>, [T];
    num_dual::HyperDual<T>, [T];
    num_dual::HyperHyperDual<T>, [T];
    num_dual::DualVec<T, Const<N>>, [T: Scalar, const N: usize];
    num_dual::Dual2Vec<T, Const<N>>, [T: Scalar, const N: usize];
    num_dual::HyperDualVec<T, Const<M>, Const<N>>, [T: Scalar, const M: usize, const N: usize];
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::{
        Dual2_64, Dual2SVec64, Dual3_64, Dual64, DualSVec64, HyperDual64, HyperDualSVec64,
        HyperHyperDual64,
    };

    fn is_real<T: Real>() {}

    #[test]
    fn every_num_dual_number_over_f64_is_real() {
        is_real::<f64>();
        is_real::<num_dual::Real<f64>>();
        is_real::<Dual64>();
        is_real::<Dual2_64>();
        is_real::<Dual3_64>();
        is_real::<HyperDual64>();
        is_real::<HyperHyperDual64>();
        is_real::<DualSVec64<3>>();
        is_real::<Dual2SVec64<2>>();
        is_real::<HyperDualSVec64<2, 3>>();
        // float literals still infer f64 through a map generic over Real
        fn twice<T: Real>(x: &[T], out: &mut [T]) {
            out[0] = x[0] + x[0];
        }
        let mut out = [0.0; 1];
        twice(&[0.25], &mut out);
        assert!((out[0].abs() - 0.5).abs() < 1e-15);
    }

    /// `f(x) = x sin x`, written once over `Real`.
    fn f<T: Real>(x: T) -> T {
        x * x.sin() + T::cst(0.5)
    }

    #[test]
    fn every_dual_number_is_a_real() {
        let x = 0.7f64;
        let (s, c) = x.sin_cos();
        // f' = sin x + x cos x, f'' = 2 cos x − x sin x, f''' = −3 sin x − x cos x
        let (d1, d2, d3) = (s + x * c, 2.0 * c - x * s, -3.0 * s - x * c);
        assert!((Real::re(&f(x)) - (x * s + 0.5)).abs() < 1e-15);
        assert!((f(Dual64::new(x, 1.0)).eps - d1).abs() < 1e-14);
        assert!((f(HyperDual64::new(x, 1.0, 1.0, 0.0)).eps1eps2 - d2).abs() < 1e-14);
        let y = f(Dual2_64::new(x, 1.0, 0.0));
        assert!((y.v1 - d1).abs() < 1e-14 && (y.v2 - d2).abs() < 1e-14);
        let y = f(Dual3_64::new(x, 1.0, 0.0, 0.0));
        assert!((y.v3 - d3).abs() < 1e-13, "{} vs {d3}", y.v3);
        // constants carry no derivative
        assert_eq!(Dual3_64::cst(2.0).v1, 0.0);
        assert_eq!(Real::re(&Dual2_64::cst(2.0)), 2.0);
    }
}
