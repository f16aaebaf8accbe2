//! The paper's two-robot formation, eqs. (39)-(41).
//!
//! # Math
//! ```text
//! z¹ = φ₁(ξ) = [d12, x1, y1, θc],   d12 = |h² − h¹|,   θc = f_ζ(x1 − x2, y1 − y2)   (39)-(40)
//! φ₁⁻¹(z¹):  h¹ = (x1, y1),  x2 = x1 − d12 cos θc,  y2 = y1 − d12 sin θc
//! J̄ = [[0, 1, 0, 0], [0, 0, 1, 0], [−cos θc, 1, 0, d12 sin θc], [−sin θc, 0, 1, −d12 cos θc]]   (41)
//! ```
//! Units: d12, x1, y1 in m; θc in rad on the branch `[ζ, ζ + 2π)`.
//!
//! # Domain and singular set
//! The paper calls the map a diffeomorphism of ℝ⁸; in fact `det J̄ = d12` (up to sign), so
//! it is singular where the robots' points coincide (`d12 = 0`), and θc jumps by 2π where
//! `h¹ − h²` crosses the direction ζ. `forward` rejects `d12 <` [`MIN_DISTANCE`]; `inverse`
//! rejects `d12 ≤ 0`.

use crate::MIN_DISTANCE;
use crate::links::LinkState;
use formation_core::fastmath::sin_cos_any;
use formation_core::{
    Component, ComponentKind, FormationError, FormationMap, ParameterError, Real, Workspace,
    angle_on_branch,
};

/// The two-robot formation of (39)-(41), with branch start ζ \[rad\] for θc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperPair {
    /// ζ \[rad\]: θc lies in `[ζ, ζ + 2π)`. The paper uses ζ = 0.
    pub zeta: f64,
}

impl Default for PaperPair {
    fn default() -> Self {
        Self { zeta: 0.0 }
    }
}

impl PaperPair {
    /// The pair with branch start ζ \[rad\] for θc.
    ///
    /// # Errors
    /// ζ not finite ([`ParameterError`] naming `formation.zeta`).
    pub fn new(zeta: f64) -> Result<Self, ParameterError> {
        formation_core::error::require_finite("formation.zeta", zeta)?;
        Ok(Self { zeta })
    }

    /// J̄(z¹) of (41), hand-written (row-major 4 × 4).
    pub fn jbar_analytic(z1: &[f64]) -> [[f64; 4]; 4] {
        let (d, th) = (z1[0], z1[3]);
        let (s, c) = th.sin_cos();
        [
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [-c, 1.0, 0.0, d * s],
            [-s, 0.0, 1.0, -d * c],
        ]
    }
}

/// Every slice of the pair holds `2n = 4` values.
fn check_len(what: &'static str, v: usize) -> Result<(), FormationError> {
    FormationError::check_len(what, 4, v)
}

fn check_inverse_domain(d: f64) -> Result<(), FormationError> {
    if d > 0.0 && d.is_finite() {
        Ok(())
    } else {
        Err(FormationError::OutOfDomain {
            component: 1,
            value: d,
            reason: "the distance d12 must be finite and > 0",
        })
    }
}

impl FormationMap for PaperPair {
    fn robot_count(&self) -> usize {
        2
    }

    /// The one link, `d12` and `θc`: `[[1, 2]]`.
    fn links(&self) -> Vec<[usize; 2]> {
        vec![[1, 2]]
    }

    fn components(&self) -> Vec<Component> {
        vec![
            Component::new("d12", ComponentKind::Length),
            Component::new("x1", ComponentKind::Position),
            Component::new("y1", ComponentKind::Position),
            Component::new("theta_c", ComponentKind::Angle { zeta: self.zeta }),
        ]
    }

    /// Eqs. (39)-(40).
    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
        check_len("ξ", xi.len())?;
        check_len("z¹", z.len())?;
        let (dx, dy) = (xi[0] - xi[2], xi[1] - xi[3]);
        let d = (dx * dx + dy * dy).sqrt();
        FormationError::check_separated(1, 2, d.re(), MIN_DISTANCE)?;
        z[0] = d;
        z[1] = xi[0];
        z[2] = xi[1];
        z[3] = angle_on_branch(dx, dy, self.zeta);
        Ok(())
    }

    /// The inverse of (39)-(40).
    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
        check_len("z¹", z.len())?;
        check_len("ξ", xi.len())?;
        check_inverse_domain(z[0].re())?;
        let (d, th) = (z[0], z[3]);
        xi[0] = z[1];
        xi[1] = z[2];
        xi[2] = z[1] - d * th.cos();
        xi[3] = z[2] - d * th.sin();
        Ok(())
    }

    /// Hand-written `z² = J ξ̇`: `ḋ = (Δx Δẋ + Δy Δẏ)/d`, `θ̇ = (Δx Δẏ − Δy Δẋ)/d²`.
    fn state(
        &self,
        xi: &[f64],
        xi_dot: &[f64],
        z1: &mut [f64],
        z2: &mut [f64],
        _ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        self.forward(xi, z1)?;
        check_len("ξ̇", xi_dot.len())?;
        check_len("z²", z2.len())?;
        let l = LinkState::new(
            xi[0] - xi[2],
            xi[1] - xi[3],
            xi_dot[0] - xi_dot[2],
            xi_dot[1] - xi_dot[3],
        );
        z2[0] = l.d_dot;
        z2[1] = xi_dot[0];
        z2[2] = xi_dot[1];
        z2[3] = l.theta_dot;
        Ok(())
    }

    /// Hand-written `J̄(z¹) r` from (41).
    fn jbar_mul(
        &self,
        z1: &[f64],
        r: &[f64],
        out: &mut [f64],
        _ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        check_len("z¹", z1.len())?;
        check_len("r", r.len())?;
        check_len("J̄ r", out.len())?;
        check_inverse_domain(z1[0])?;
        let (d, (s, c)) = (z1[0], sin_cos_any(z1[3]));
        out[0] = r[1];
        out[1] = r[2];
        out[2] = -c * r[0] + r[1] + d * s * r[3];
        out[3] = -s * r[0] + r[2] - d * c * r[3];
        Ok(())
    }

    /// Hand-written `J̄̇(z)z²`: the second time derivative of φ₁⁻¹ along z²,
    /// `[0, 0, 2ḋθ̇ sin θ + dθ̇² cos θ, −2ḋθ̇ cos θ + dθ̇² sin θ]`.
    fn jbar_dot_z2(
        &self,
        z1: &[f64],
        z2: &[f64],
        out: &mut [f64],
        _ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        check_len("z¹", z1.len())?;
        check_len("z²", z2.len())?;
        check_len("J̄̇ z²", out.len())?;
        check_inverse_domain(z1[0])?;
        // robot 2's row is the link's acceleration with d̈ = θ̈ = 0
        let (ax, ay) = LinkState::polar(z1[0], z1[3], z2[0], z2[3]).acceleration(0.0, 0.0);
        out[0] = 0.0;
        out[1] = 0.0;
        out[2] = ax;
        out[3] = ay;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use formation_core::derived;

    #[test]
    fn hand_written_match_derived() {
        let map = PaperPair { zeta: 0.0 };
        let xi = [0.4, -0.3, 1.5, 0.2];
        let xid = [0.1, 0.05, -0.2, 0.3];
        let mut ws = Workspace::new(4);
        let (mut z1, mut z2, mut z1b, mut z2b) = ([0.0; 4], [0.0; 4], [0.0; 4], [0.0; 4]);
        map.state(&xi, &xid, &mut z1, &mut z2, &mut ws).unwrap();
        derived::state(&map, &xi, &xid, &mut z1b, &mut z2b, &mut ws).unwrap();
        for k in 0..4 {
            assert_relative_eq!(z1[k], z1b[k], epsilon = 1e-14);
            assert_relative_eq!(z2[k], z2b[k], epsilon = 1e-12);
        }
        let (mut a, mut b) = ([0.0; 4], [0.0; 4]);
        map.jbar_dot_z2(&z1, &z2, &mut a, &mut ws).unwrap();
        derived::jbar_dot_z2(&map, &z1, &z2, &mut b, &mut ws).unwrap();
        for k in 0..4 {
            assert_relative_eq!(a[k], b[k], epsilon = 1e-12);
        }
        let j = PaperPair::jbar_analytic(&z1);
        let jd = map.jbar(&z1).unwrap();
        for i in 0..4 {
            for c in 0..4 {
                assert_relative_eq!(j[i][c], jd[(i, c)], epsilon = 1e-14);
            }
        }
    }
}
