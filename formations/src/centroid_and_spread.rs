//! Centroid and spread: the group's centroid, its heading, its spread (RMS distance of
//! the robots from the centroid) and `2n − 4` shape coordinates that fix the rest, so
//! that every robot position is recovered exactly.
//!
//! # Math
//! Orthonormal Jacobi coordinates of the points (with `m_k` the mean of `h¹..h^k`):
//!
//! ```text
//! ρ_k = sqrt(k/(k+1)) (h^{k+1} − m_k),  k = 1..n−1,   c = m_n = (1/n) Σ h^i
//! Σ_i |h^i − c|² = Σ_k |ρ_k|² = n s²                 (s: the spread, RMS distance to c)
//! ```
//! `ρ_1 = (h² − h¹)/√2`. The heading is the bearing of robot 1 from robot 2 (the paper's
//! θc convention (40)): `φ = f_ζ(x1 − x2, y1 − y2)`. Rotating by `−φ` and scaling by
//! `1/(s√n)` maps the Jacobi vectors onto the unit sphere, `σ_k = R(−φ) ρ_k / (s√n)`, with
//! `σ_1 = (−√(1 − |q|²), 0)` fixed by the heading; the remaining `σ_2..σ_{n−1}` are the
//! shape coordinates `q ∈ ℝ^{2n−4}`, `|q| < 1`:
//!
//! ```text
//! z¹ = φ₁(ξ) = [c_x, c_y, φ, s, σ_2x, σ_2y, …, σ_{n−1,x}, σ_{n−1,y}]
//! φ₁⁻¹:  ρ_k = s√n R(φ) σ_k,  m_{k} = m_{k+1} − ρ_k/√(k(k+1)),  h^{k+1} = m_k + √((k+1)/k) ρ_k,
//!        from m_n = c down to h¹ = m_1
//! ```
//! Both directions are O(n). For `n = 2`, `z¹ = [c_x, c_y, φ, |h¹ − h²|/2]`. Spread and
//! centroid are what a "move as a group, grow or shrink" task commands (Remark 1); the
//! shape coordinates hold the arrangement. The Jacobians J̄ and J̄̇(z)z² are the exact
//! dual-number defaults of [`FormationMap`] (O(n), since the map is).
//!
//! Units: `c` and `s` in m, φ in rad on `[ζ, ζ + 2π)`, `q` dimensionless.
//!
//! # Domain and singular set
//! The heading and the shape are defined where robots 1 and 2 do not coincide
//! (`ρ_1 ≠ 0`); then `s > 0` and `|q| < 1`. The map is singular where `h¹ = h²`
//! (`|q| → 1`), in particular at zero spread (all robots at one point). `forward` rejects
//! `|h¹ − h²| <` [`MIN_DISTANCE`] and non-finite input; `inverse`
//! rejects `s ≤ 0`, `|q| ≥ 1` and configurations whose robots 1 and 2 would be closer than
//! `MIN_DISTANCE`. Other robots may coincide (the map does not see it). φ jumps by 2π
//! across the direction ζ.

use crate::MIN_DISTANCE;
use formation_core::{
    Component, ComponentKind, FormationError, FormationMap, ParameterError, Real, angle_on_branch,
};

/// The centroid-and-spread formation of `n ≥ 2` robots (module docs give the map).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CentroidAndSpread {
    n: usize,
    zeta: f64,
}

impl CentroidAndSpread {
    /// A formation of `n ≥ 2` robots with heading branch start ζ \[rad\].
    ///
    /// The one place the parameters are checked: every evaluation relies on `n ≥ 2`
    /// and does not check it again.
    ///
    /// # Errors
    /// `n < 2` or ζ not finite ([`ParameterError`] naming `formation.robots` or
    /// `formation.zeta`).
    pub fn new(n: usize, zeta: f64) -> Result<Self, ParameterError> {
        crate::links::validate(n, zeta)?;
        Ok(Self { n, zeta })
    }
    /// ζ \[rad\].
    pub fn zeta(&self) -> f64 {
        self.zeta
    }
}

impl FormationMap for CentroidAndSpread {
    fn robot_count(&self) -> usize {
        self.n
    }

    /// The outline of the group, a closed ring `1–2, 2–3, …, n–1` (just `1–2` for two
    /// robots): the map holds the whole shape rather than particular pairs, and its
    /// first edge `1–2` carries the heading.
    fn links(&self) -> Vec<[usize; 2]> {
        let n = self.n;
        let mut v: Vec<[usize; 2]> = (1..n).map(|i| [i, i + 1]).collect();
        if n > 2 {
            v.push([n, 1]);
        }
        v
    }

    fn components(&self) -> Vec<Component> {
        let mut v = vec![
            Component::new("cx", ComponentKind::Position),
            Component::new("cy", ComponentKind::Position),
            Component::new("heading", ComponentKind::Angle { zeta: self.zeta }),
            Component::new("spread", ComponentKind::Length),
        ];
        for k in 2..self.n {
            v.push(Component::new(
                format!("q{k}x"),
                ComponentKind::Dimensionless,
            ));
            v.push(Component::new(
                format!("q{k}y"),
                ComponentKind::Dimensionless,
            ));
        }
        v
    }

    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
        let n = self.n;
        FormationError::check_len("ξ", 2 * n, xi.len())?;
        FormationError::check_len("z¹", 2 * n, z.len())?;
        FormationError::check_finite("ξ", xi)?;
        let (dx, dy) = (xi[0] - xi[2], xi[1] - xi[3]);
        let d12 = (dx * dx + dy * dy).sqrt();
        FormationError::check_separated(1, 2, d12.re(), MIN_DISTANCE)?;
        // Jacobi vectors; ρ_k for k ≥ 2 are parked in z[2k..2k+2] until s and φ are known.
        let (mut sx, mut sy) = (xi[0], xi[1]);
        let mut sum2 = T::cst(0.0);
        for k in 1..n {
            let kf = k as f64;
            let w = T::cst((kf / (kf + 1.0)).sqrt());
            let (mx, my) = (sx / T::cst(kf), sy / T::cst(kf));
            let (rx, ry) = (w * (xi[2 * k] - mx), w * (xi[2 * k + 1] - my));
            sum2 += rx * rx + ry * ry;
            if k >= 2 {
                z[2 * k] = rx;
                z[2 * k + 1] = ry;
            }
            sx += xi[2 * k];
            sy += xi[2 * k + 1];
        }
        let nf = T::cst(n as f64);
        let s = (sum2 / nf).sqrt();
        // cos φ, sin φ of the direction h¹ − h² (exact, no trigonometry)
        let (c, sn) = (dx / d12, dy / d12);
        let scale = T::cst(1.0) / (s * nf.sqrt());
        for k in 2..n {
            let (rx, ry) = (z[2 * k], z[2 * k + 1]);
            z[2 * k] = (c * rx + sn * ry) * scale;
            z[2 * k + 1] = (-sn * rx + c * ry) * scale;
        }
        z[0] = sx / nf;
        z[1] = sy / nf;
        z[2] = angle_on_branch(dx, dy, self.zeta);
        z[3] = s;
        Ok(())
    }

    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
        let n = self.n;
        FormationError::check_len("z¹", 2 * n, z.len())?;
        FormationError::check_len("ξ", 2 * n, xi.len())?;
        FormationError::check_finite("z¹", z)?;
        let s = z[3];
        if !(s.re() > 0.0) {
            return Err(FormationError::OutOfDomain {
                component: 4,
                value: s.re(),
                reason: "the spread must be > 0",
            });
        }
        let mut q2 = T::cst(0.0);
        for k in 4..2 * n {
            q2 += z[k] * z[k];
        }
        if !(q2.re() < 1.0) {
            return Err(FormationError::OutOfDomain {
                component: 5,
                value: q2.re().sqrt(),
                reason: "the shape coordinates must satisfy |q| < 1",
            });
        }
        let nf = T::cst(n as f64);
        let scale = s * nf.sqrt();
        let sigma1 = (T::cst(1.0) - q2).sqrt();
        let d12 = T::cst(2f64.sqrt()) * scale * sigma1;
        FormationError::check_separated(1, 2, d12.re(), MIN_DISTANCE)?;
        let (sn, c) = z[2].sin_cos();
        // ρ_k = s√n R(φ) σ_k; σ_1 = (−σ1, 0)
        let rho = |k: usize| -> (T, T) {
            if k == 1 {
                (-scale * sigma1 * c, -scale * sigma1 * sn)
            } else {
                let (qx, qy) = (z[2 * k], z[2 * k + 1]);
                (scale * (c * qx - sn * qy), scale * (sn * qx + c * qy))
            }
        };
        let (mut mx, mut my) = (z[0], z[1]);
        for k in (1..n).rev() {
            let kf = k as f64;
            let (rx, ry) = rho(k);
            let a = T::cst(1.0 / (kf * (kf + 1.0)).sqrt());
            mx -= a * rx;
            my -= a * ry;
            let b = T::cst(((kf + 1.0) / kf).sqrt());
            xi[2 * k] = mx + b * rx;
            xi[2 * k + 1] = my + b * ry;
        }
        xi[0] = mx;
        xi[1] = my;
        Ok(())
    }
}
