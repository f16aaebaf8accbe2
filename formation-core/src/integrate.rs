//! One classical Runge–Kutta step (RK4), shared by the simulator, the conformance suite
//! and the robot tools, so every integrator in the workspace computes the same numbers.
//!
//! # Math
//! For `ẋ = f(t, x)` and a step `h` from `(t, x)`:
//! ```text
//! k₁ = f(t,       x)
//! k₂ = f(t + h/2, x + (h/2)·k₁)
//! k₃ = f(t + h/2, x + (h/2)·k₂)
//! k₄ = f(t + h,   x + h·k₃)
//! x ← x + (h/6)·(k₁ + 2·(k₂ + k₃) + k₄)
//! ```
//! evaluated in exactly this order (the stage state is `x` itself for `k₁`, not
//! `x + 0·k`), so a caller that wrote the step out by hand gets the same bits.
//!
//! # Scratch
//! A step needs four derivatives and one stage state of the length `n` of `x`:
//! [`RK4_SCRATCH`]` · n` values, passed in by the caller so a step never allocates
//! (a `[0.0; 5 * N]` array on the stack for a fixed `N`, or a `Vec` allocated once).

/// How many state-sized slices of scratch one step needs: the four derivatives `k₁…k₄`
/// and the stage state.
pub const RK4_SCRATCH: usize = 5;

/// One RK4 step of `ẋ = f(t, x)` from `(t, x)` over `h`, in place: on return `x` holds
/// the state at `t + h`. `f(t, x, out)` writes `ẋ` at `(t, x)` into `out` (both of the
/// length of `x`). See the [module documentation](self) for the formula and its order.
///
/// # Panics
/// `scratch` shorter than [`RK4_SCRATCH`]` · x.len()` (a programming error of the caller).
pub fn rk4_step<F>(mut f: F, t: f64, h: f64, x: &mut [f64], scratch: &mut [f64])
where
    F: FnMut(f64, &[f64], &mut [f64]),
{
    let done: Result<(), std::convert::Infallible> = try_rk4_step(
        |t, x, out| {
            f(t, x, out);
            Ok(())
        },
        t,
        h,
        x,
        scratch,
    );
    match done {
        Ok(()) => {}
        Err(never) => match never {},
    }
}

/// [`rk4_step`] for a derivative that can fail: the first error of `f` is returned at
/// once and `x` is left unchanged (the scratch is then undefined).
///
/// # Errors
/// The first error of `f`.
///
/// # Panics
/// `scratch` shorter than [`RK4_SCRATCH`]` · x.len()` (a programming error of the caller).
pub fn try_rk4_step<F, E>(
    mut f: F,
    t: f64,
    h: f64,
    x: &mut [f64],
    scratch: &mut [f64],
) -> Result<(), E>
where
    F: FnMut(f64, &[f64], &mut [f64]) -> Result<(), E>,
{
    let n = x.len();
    assert!(
        scratch.len() >= RK4_SCRATCH * n,
        "rk4 scratch has {} values, a step of {n} states needs {}",
        scratch.len(),
        RK4_SCRATCH * n
    );
    let (k, rest) = scratch.split_at_mut(4 * n);
    let stage = &mut rest[..n];
    let (k1, k) = k.split_at_mut(n);
    let (k2, k) = k.split_at_mut(n);
    let (k3, k4) = k.split_at_mut(n);
    let half = 0.5 * h;
    f(t, x, k1)?;
    for ((s, xi), ki) in stage.iter_mut().zip(x.iter()).zip(k1.iter()) {
        *s = xi + half * ki;
    }
    f(t + half, stage, k2)?;
    for ((s, xi), ki) in stage.iter_mut().zip(x.iter()).zip(k2.iter()) {
        *s = xi + half * ki;
    }
    f(t + half, stage, k3)?;
    for ((s, xi), ki) in stage.iter_mut().zip(x.iter()).zip(k3.iter()) {
        *s = xi + h * ki;
    }
    f(t + h, stage, k4)?;
    let w = h / 6.0;
    for (j, xj) in x.iter_mut().enumerate() {
        *xj += w * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j]);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ẋ = λx: one step is the degree-4 Taylor polynomial of e^{λh}.
    #[test]
    fn a_step_of_a_linear_system_is_the_fourth_order_taylor_polynomial() {
        let (lambda, h) = (-1.3, 0.1);
        let mut x = [2.0];
        let mut scratch = [0.0; RK4_SCRATCH];
        rk4_step(
            |_, x, out| out[0] = lambda * x[0],
            0.0,
            h,
            &mut x,
            &mut scratch,
        );
        let z: f64 = lambda * h;
        let want = 2.0 * (1.0 + z + z * z / 2.0 + z.powi(3) / 6.0 + z.powi(4) / 24.0);
        assert!((x[0] - want).abs() < 1e-15, "{} vs {want}", x[0]);
    }

    /// ẋ = t³ is integrated exactly (RK4 is Simpson's rule on a pure time integrand),
    /// so the stage times must be t, t + h/2, t + h/2, t + h.
    #[test]
    fn stage_times_integrate_a_cubic_in_time_exactly() {
        let (t0, h) = (1.0, 0.5);
        let mut x = [0.0, 7.0];
        let mut scratch = vec![0.0; RK4_SCRATCH * 2];
        rk4_step(
            |t, _, out| {
                out[0] = t * t * t;
                out[1] = 0.0;
            },
            t0,
            h,
            &mut x,
            &mut scratch,
        );
        let want = ((t0 + h).powi(4) - t0.powi(4)) / 4.0;
        assert!((x[0] - want).abs() < 1e-14, "{} vs {want}", x[0]);
        assert_eq!(x[1], 7.0);
    }

    /// The step is the hand-written formula bit for bit (the order the callers relied on).
    #[test]
    fn the_step_matches_the_written_out_formula_bit_for_bit() {
        let f = |x: &[f64; 2]| [x[1], -x[0].sin() - 0.3 * x[1]];
        let h = 0.037;
        let x0 = [0.9, -0.4];
        let k1 = f(&x0);
        let k2 = f(&std::array::from_fn(|i| x0[i] + 0.5 * h * k1[i]));
        let k3 = f(&std::array::from_fn(|i| x0[i] + 0.5 * h * k2[i]));
        let k4 = f(&std::array::from_fn(|i| x0[i] + h * k3[i]));
        let want: [f64; 2] =
            std::array::from_fn(|i| x0[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]));
        let mut x = x0;
        let mut scratch = [0.0; 2 * RK4_SCRATCH];
        rk4_step(
            |_, s, out| out.copy_from_slice(&f(&[s[0], s[1]])),
            0.0,
            h,
            &mut x,
            &mut scratch,
        );
        assert_eq!(x.map(f64::to_bits), want.map(f64::to_bits));
    }

    #[test]
    fn a_failing_derivative_leaves_the_state_unchanged() {
        let mut x = [1.0, 2.0];
        let mut scratch = [0.0; 2 * RK4_SCRATCH];
        let mut calls = 0;
        let r = try_rk4_step(
            |_, _, out: &mut [f64]| {
                calls += 1;
                out.fill(1.0);
                if calls == 3 { Err("stage 3") } else { Ok(()) }
            },
            0.0,
            0.1,
            &mut x,
            &mut scratch,
        );
        assert_eq!(r, Err("stage 3"));
        assert_eq!(x, [1.0, 2.0]);
    }
}
