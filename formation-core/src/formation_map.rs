//! Formation maps φ₁ : ξ ↦ z¹ (27) with inverse φ₁⁻¹ (28), and their derivatives.
//!
//! # Math
//! `ξ = [h¹; …; hⁿ] ∈ ℝ²ⁿ` stacks the robots' output points. A formation map is a
//! diffeomorphism on its domain with
//!
//! ```text
//! z¹ = φ₁(ξ),     z² = J(ξ) ξ̇,        J  = ∂φ₁/∂ξ            (27)
//! ξ  = φ₁⁻¹(z¹),  ξ̇  = J̄(z¹) z²,      J̄ = ∂φ₁⁻¹/∂z¹          (28)
//! ξ̈ = J̄̇(z) z² + J̄(z¹) ż²                                     (29)
//! ```
//!
//! and, by Remark 2 (38), `J̄(z¹) = J(ξ)⁻¹`. `J̄̇(z)z²` is the second directional derivative
//! of φ₁⁻¹ at `z¹` along `z²`.
//!
//! # Derivatives for free
//! An implementor writes only [`FormationMap::forward`] and [`FormationMap::inverse`],
//! generic over [`Real`]. The provided methods then evaluate, exactly and in O(cost of
//! the map):
//! - `z² = J(ξ)ξ̇`: one [`Dual64`] evaluation of φ₁ seeded with `ξ̇` (no matrix inverse);
//! - `J̄(z¹) r`: one [`Dual64`] evaluation of φ₁⁻¹ seeded with `r`;
//! - `J̄̇(z)z²`: one [`HyperDual64`] evaluation of φ₁⁻¹ seeded with `z²` in both parts.
//!
//! Hand-written versions may override these for speed; the derived ones stay callable
//! as the free functions in [`derived`], so tests compare the two.

use crate::error::FormationError;
use crate::scalar::Real;
use nalgebra::DMatrix;
use num_dual::{Dual64, HyperDual64};

/// What a formation-state component measures: fixes its unit and how errors in it are
/// compared.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ComponentKind {
    /// A position coordinate \[m\].
    Position,
    /// A distance, side length or spread \[m\]; must stay positive.
    Length,
    /// An angle \[rad\] on the branch `[zeta, zeta + 2π)`; errors are wrapped into `(−π, π]`.
    Angle {
        /// Start of the branch ζ \[rad\].
        zeta: f64,
    },
    /// A dimensionless shape coordinate.
    Dimensionless,
}

impl ComponentKind {
    /// True for angle components.
    pub fn is_angle(&self) -> bool {
        matches!(self, ComponentKind::Angle { .. })
    }
    /// The unit, for tables and plots.
    pub fn unit(&self) -> &'static str {
        match self {
            ComponentKind::Position | ComponentKind::Length => "m",
            ComponentKind::Angle { .. } => "rad",
            ComponentKind::Dimensionless => "-",
        }
    }
}

/// Name and kind of one component of `z¹`.
#[derive(Debug, Clone, PartialEq)]
pub struct Component {
    /// A short name (e.g. `d12`, `x1`, `theta_c`).
    pub name: String,
    /// What it measures.
    pub kind: ComponentKind,
}

impl Component {
    /// A component named `name` of kind `kind`.
    pub fn new(name: impl Into<String>, kind: ComponentKind) -> Self {
        Self {
            name: name.into(),
            kind,
        }
    }
}

/// Buffers for the dual-number evaluations of the derived Jacobians. Sized on first
/// use; after that no method that takes it allocates.
#[derive(Debug, Default, Clone)]
pub struct Workspace {
    d_in: Vec<Dual64>,
    d_out: Vec<Dual64>,
    h_in: Vec<HyperDual64>,
    h_out: Vec<HyperDual64>,
}

impl Workspace {
    /// A workspace for maps of dimension `m` (grows on demand if larger maps use it).
    pub fn new(m: usize) -> Self {
        Self {
            d_in: Vec::with_capacity(m),
            d_out: Vec::with_capacity(m),
            h_in: Vec::with_capacity(m),
            h_out: Vec::with_capacity(m),
        }
    }
}

fn resize<T: Copy>(v: &mut Vec<T>, n: usize, fill: T) {
    v.clear();
    v.resize(n, fill);
}

/// A formation: the map φ₁ from the robots' stacked output points to formation states,
/// and its inverse.
///
/// # Requirements
/// - `forward` and `inverse` are mutually inverse on the domain, smooth there, and
///   generic over [`Real`] (write them with `T` arithmetic only; use
///   [`angle_on_branch`](crate::angle::angle_on_branch) for bearings).
/// - Both report leaving the domain as a [`FormationError`] (never NaN): coincident
///   robots, negative distances, degenerate shapes.
/// - `components()` has length [`dim`](Self::dim) = `2 · robot_count()` and marks every
///   angle with its branch, so the controller wraps its error.
///
/// Only these four are required; the Jacobian methods have exact automatic defaults,
/// and [`links`](Self::links) (what the pictures draw) defaults to a chain.
pub trait FormationMap: Send + Sync {
    /// Number of robots `n`.
    fn robot_count(&self) -> usize;

    /// Names and kinds of the components of `z¹` (length `2n`).
    fn components(&self) -> Vec<Component>;

    /// φ₁ (27): `xi` (length `2n`, metres) to `z` (length `2n`).
    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError>;

    /// φ₁⁻¹ (28): `z` (length `2n`) to `xi` (length `2n`, metres).
    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError>;

    /// Whether `z` (length `2n`) is in the domain of φ₁⁻¹ (28): `Ok` exactly when
    /// [`inverse`](Self::inverse) succeeds on it, else the same error. `xi` (length `2n`)
    /// is scratch and may be written. A scenario checks its desired trajectory with it at
    /// every control period before a run.
    ///
    /// Default: `inverse` itself. Override it where the domain is cheaper to test than the
    /// map is to evaluate (the chain and the leader formation test finiteness and positive
    /// distances, without the trigonometry of their inverse).
    fn check_inverse(&self, z: &[f64], xi: &mut [f64]) -> Result<(), FormationError> {
        self.inverse(z, xi)
    }

    /// Dimension `m = 2n` of `ξ` and `z¹`.
    fn dim(&self) -> usize {
        2 * self.robot_count()
    }

    /// The robot pairs `[i, j]` (1-based, `i ≠ j`, both in `1..=n`) that the formation
    /// links: what the pictures draw between the robots, recorded with every run
    /// (`setup.links` of `summary.json`), so that a run is redrawn without knowing the
    /// map's type.
    ///
    /// Default: a chain `1–2, 2–3, …, (n−1)–n`. Override it to show the map's real
    /// structure: the pairs whose distance or bearing it holds (a star around a leader),
    /// or the outline of a shape (a closed ring `…, n–1`).
    fn links(&self) -> Vec<[usize; 2]> {
        (1..self.robot_count()).map(|i| [i, i + 1]).collect()
    }

    /// `z¹ = φ₁(ξ)` and `z² = J(ξ)ξ̇` (27, 38) at once. Default: one dual evaluation.
    fn state(
        &self,
        xi: &[f64],
        xi_dot: &[f64],
        z1: &mut [f64],
        z2: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        derived::state(self, xi, xi_dot, z1, z2, ws)
    }

    /// `J̄(z¹) r` (28). Default: one dual evaluation of φ₁⁻¹.
    fn jbar_mul(
        &self,
        z1: &[f64],
        r: &[f64],
        out: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        derived::jbar_mul(self, z1, r, out, ws)
    }

    /// `J̄̇(z) z²` (29): the second directional derivative of φ₁⁻¹ at `z¹` along `z²`.
    /// Default: one hyper-dual evaluation of φ₁⁻¹.
    fn jbar_dot_z2(
        &self,
        z1: &[f64],
        z2: &[f64],
        out: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        derived::jbar_dot_z2(self, z1, z2, out, ws)
    }

    /// The commanded acceleration of eq. (31), `μ = J̄(z¹) r + J̄̇(z)z²`, with
    /// `r = K1 z̃¹ + K2 z̃² + ż²_d` already formed. Default: the two calls above.
    /// Override to fuse them (e.g. one pass over a chain).
    fn acceleration(
        &self,
        z1: &[f64],
        z2: &[f64],
        r: &[f64],
        mu: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        self.jbar_dot_z2(z1, z2, mu, ws)?;
        // add J̄ r, reusing the output buffer of the hyper-dual pass
        let m = mu.len();
        resize(&mut ws.d_in, m, Dual64::from_re(0.0));
        resize(&mut ws.d_out, m, Dual64::from_re(0.0));
        for k in 0..m {
            ws.d_in[k] = Dual64::new(z1[k], r[k]);
        }
        self.inverse(&ws.d_in, &mut ws.d_out)?;
        for (o, d) in mu.iter_mut().zip(&ws.d_out) {
            *o += d.eps;
        }
        Ok(())
    }

    /// The dense `J̄(z¹)` (`2n × 2n`), column by column. For small `n` and tests; the
    /// controller never forms it.
    fn jbar(&self, z1: &[f64]) -> Result<DMatrix<f64>, FormationError> {
        let m = self.dim();
        let mut ws = Workspace::new(m);
        let mut j = DMatrix::zeros(m, m);
        let mut e = vec![0.0; m];
        let mut col = vec![0.0; m];
        for c in 0..m {
            e.iter_mut().for_each(|v| *v = 0.0);
            e[c] = 1.0;
            self.jbar_mul(z1, &e, &mut col, &mut ws)?;
            j.column_mut(c).copy_from_slice(&col);
        }
        Ok(j)
    }

    /// The dense `J(ξ) = ∂φ₁/∂ξ` (`2n × 2n`), column by column, via [`state`](Self::state).
    fn jacobian(&self, xi: &[f64]) -> Result<DMatrix<f64>, FormationError> {
        let m = self.dim();
        let mut ws = Workspace::new(m);
        let mut j = DMatrix::zeros(m, m);
        let mut e = vec![0.0; m];
        let mut z1 = vec![0.0; m];
        let mut col = vec![0.0; m];
        for c in 0..m {
            e.iter_mut().for_each(|v| *v = 0.0);
            e[c] = 1.0;
            self.state(xi, &e, &mut z1, &mut col, &mut ws)?;
            j.column_mut(c).copy_from_slice(&col);
        }
        Ok(j)
    }
}

/// The automatically derived Jacobian products, callable even where a map overrides
/// the trait's methods with hand-written ones.
pub mod derived {
    use super::*;

    /// `z¹ = φ₁(ξ)`, `z² = J(ξ)ξ̇` by one dual evaluation of `forward` seeded with `ξ̇`.
    pub fn state<F: FormationMap + ?Sized>(
        map: &F,
        xi: &[f64],
        xi_dot: &[f64],
        z1: &mut [f64],
        z2: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        let m = map.dim();
        FormationError::check_len("ξ", m, xi.len())?;
        FormationError::check_len("ξ̇", m, xi_dot.len())?;
        resize(&mut ws.d_in, m, Dual64::from_re(0.0));
        resize(&mut ws.d_out, m, Dual64::from_re(0.0));
        for k in 0..m {
            ws.d_in[k] = Dual64::new(xi[k], xi_dot[k]);
        }
        map.forward(&ws.d_in, &mut ws.d_out)?;
        for k in 0..m {
            z1[k] = ws.d_out[k].re;
            z2[k] = ws.d_out[k].eps;
        }
        Ok(())
    }

    /// `J̄(z¹) r` by one dual evaluation of `inverse` seeded with `r`.
    pub fn jbar_mul<F: FormationMap + ?Sized>(
        map: &F,
        z1: &[f64],
        r: &[f64],
        out: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        let m = map.dim();
        FormationError::check_len("z¹", m, z1.len())?;
        FormationError::check_len("r", m, r.len())?;
        resize(&mut ws.d_in, m, Dual64::from_re(0.0));
        resize(&mut ws.d_out, m, Dual64::from_re(0.0));
        for k in 0..m {
            ws.d_in[k] = Dual64::new(z1[k], r[k]);
        }
        map.inverse(&ws.d_in, &mut ws.d_out)?;
        for (o, d) in out.iter_mut().zip(&ws.d_out) {
            *o = d.eps;
        }
        Ok(())
    }

    /// `J̄̇(z)z²` by one hyper-dual evaluation of `inverse` seeded with `z²` in both
    /// infinitesimal parts: the `ε₁ε₂` part is `Σ_jk ∂²φ₁⁻¹/∂z_j∂z_k z²_j z²_k`.
    pub fn jbar_dot_z2<F: FormationMap + ?Sized>(
        map: &F,
        z1: &[f64],
        z2: &[f64],
        out: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        let m = map.dim();
        FormationError::check_len("z¹", m, z1.len())?;
        FormationError::check_len("z²", m, z2.len())?;
        let zero = HyperDual64::from_re(0.0);
        resize(&mut ws.h_in, m, zero);
        resize(&mut ws.h_out, m, zero);
        for k in 0..m {
            ws.h_in[k] = HyperDual64::new(z1[k], z2[k], z2[k], 0.0);
        }
        map.inverse(&ws.h_in, &mut ws.h_out)?;
        for (o, h) in out.iter_mut().zip(&ws.h_out) {
            *o = h.eps1eps2;
        }
        Ok(())
    }
}
