//! The scalar type that formation maps and trajectories are written over.
//!
//! Maps written once as `fn forward<T: Real>(..)` run unchanged on `f64` (values),
//! on [`Dual64`] (first directional derivatives, exact) and on [`HyperDual64`]
//! (second directional derivatives, exact). This is how `formation-core` derives
//! J̄ and J̄̇(z)z² of eqs. (28)-(29) without hand-written derivatives.

use nalgebra::RealField;
use num_dual::{Dual64, HyperDual64};

/// A real scalar usable in formation maps: `f64` or a forward-mode dual number.
///
/// Everything `nalgebra::RealField` offers (`sin`, `atan2`, `sqrt`, comparisons, ...) is
/// available; comparisons of dual numbers compare their real parts, so domain checks
/// written with `<` behave the same for every scalar.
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

impl Real for Dual64 {
    #[inline]
    fn re(&self) -> f64 {
        self.re
    }
    #[inline]
    fn cst(x: f64) -> Self {
        Dual64::from_re(x)
    }
}

impl Real for HyperDual64 {
    #[inline]
    fn re(&self) -> f64 {
        self.re
    }
    #[inline]
    fn cst(x: f64) -> Self {
        HyperDual64::from_re(x)
    }
}
