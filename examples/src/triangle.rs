//! A user-defined formation: three robots as a triangle, described by its centroid,
//! heading, two side lengths and the included angle. Only the map and its inverse are
//! written; the exact Jacobians J̄ and J̄̇(z)z² come from dual numbers (28)-(29).
//!
//! # Math
//! ```text
//! z¹ = [cx, cy, φ, a, b, γ]
//! c = (h¹ + h² + h³)/3,  a = |h² − h¹|,  b = |h³ − h¹|,
//! φ = f_ζ(x2 − x1, y2 − y1)        (bearing of side 1→2, eq. 40's convention)
//! γ = atan2((h²−h¹) × (h³−h¹), (h²−h¹) · (h³−h¹))   (angle at robot 1, from side 1→2 to 1→3)
//! φ₁⁻¹:  e(α) = (cos α, sin α),  h¹ = c − (a e(φ) + b e(φ+γ))/3,  h² = h¹ + a e(φ),  h³ = h¹ + b e(φ+γ)
//! ```
//! Units: m and rad.
//!
//! # Domain and singular set
//! Counter-clockwise triangles: `a, b > 0` and `0 < γ < π`. The map is singular where a
//! side vanishes (`det J̄ ∝ a b`) and γ is undefined for collinear robots; `forward`
//! rejects sides shorter than 1e-6 m and collinear or clockwise triangles
//! (`(h²−h¹) × (h³−h¹) ≤ 0`); `inverse` rejects `a, b ≤ 0` and `γ ∉ (0, π)`.

use formation_core::{
    Component, ComponentKind, FormationError, FormationMap, Real, angle_on_branch,
};

/// The triangle formation of three robots; `zeta` is the branch start of φ \[rad\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Triangle {
    /// φ lies in `[zeta, zeta + 2π)`.
    pub zeta: f64,
}

fn out_of_domain(component: usize, value: f64, reason: &'static str) -> FormationError {
    FormationError::OutOfDomain {
        component,
        value,
        reason,
    }
}

impl FormationMap for Triangle {
    fn robot_count(&self) -> usize {
        3
    }

    fn components(&self) -> Vec<Component> {
        vec![
            Component::new("cx", ComponentKind::Position),
            Component::new("cy", ComponentKind::Position),
            Component::new("heading", ComponentKind::Angle { zeta: self.zeta }),
            Component::new("a", ComponentKind::Length),
            Component::new("b", ComponentKind::Length),
            Component::new("gamma", ComponentKind::Angle { zeta: 0.0 }),
        ]
    }

    /// The triangle's three sides, drawn by the pictures.
    fn links(&self) -> Vec<[usize; 2]> {
        vec![[1, 2], [2, 3], [3, 1]]
    }

    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
        FormationError::check_finite("ξ", xi)?;
        let (ux, uy) = (xi[2] - xi[0], xi[3] - xi[1]);
        let (vx, vy) = (xi[4] - xi[0], xi[5] - xi[1]);
        let (a, b) = ((ux * ux + uy * uy).sqrt(), (vx * vx + vy * vy).sqrt());
        for (j, d) in [(2, a), (3, b)] {
            FormationError::check_separated(1, j, d.re(), 1e-6)?;
        }
        let cross = ux * vy - uy * vx;
        if !(cross.re() > 0.0) {
            return Err(FormationError::Degenerate {
                robots: vec![1, 2, 3],
                value: cross.re(),
                reason: "the triangle must be counter-clockwise and not collinear",
            });
        }
        let third = T::cst(1.0 / 3.0);
        z[0] = (xi[0] + xi[2] + xi[4]) * third;
        z[1] = (xi[1] + xi[3] + xi[5]) * third;
        z[2] = angle_on_branch(ux, uy, self.zeta);
        z[3] = a;
        z[4] = b;
        z[5] = cross.atan2(ux * vx + uy * vy);
        Ok(())
    }

    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
        FormationError::check_finite("z¹", z)?;
        let (a, b, g) = (z[3], z[4], z[5]);
        if !(a.re() > 0.0) {
            return Err(out_of_domain(4, a.re(), "side a must be > 0"));
        }
        if !(b.re() > 0.0) {
            return Err(out_of_domain(5, b.re(), "side b must be > 0"));
        }
        if !(g.re() > 0.0 && g.re() < std::f64::consts::PI) {
            return Err(out_of_domain(6, g.re(), "the angle must lie in (0, π)"));
        }
        let (su, cu) = z[2].sin_cos();
        let (sv, cv) = (z[2] + g).sin_cos();
        let third = T::cst(1.0 / 3.0);
        xi[0] = z[0] - (a * cu + b * cv) * third;
        xi[1] = z[1] - (a * su + b * sv) * third;
        xi[2] = xi[0] + a * cu;
        xi[3] = xi[1] + a * su;
        xi[4] = xi[0] + b * cv;
        xi[5] = xi[1] + b * sv;
        Ok(())
    }
}
