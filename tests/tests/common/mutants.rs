//! Formation maps with one deliberate defect, to check that the conformance checks
//! catch it: a map `F` that answers like `F` except for its [`Defect`].

use formation_core::{Component, FormationError, FormationMap, Real, Workspace};

/// What is wrong with a [`Mutant`].
#[derive(Clone, Copy, Debug)]
pub enum Defect {
    /// J̄̇z² has component `component` (every component if `None`) multiplied by
    /// `factor`.
    ScaledJbarDotZ2 {
        /// The wrong component, or all of them.
        component: Option<usize>,
        /// The factor it is off by.
        factor: f64,
    },
    /// `inverse` accepts every z¹: where `F` rejects one it answers `Ok` (ξ left as
    /// it was) instead of the error.
    InverseAcceptsAll,
}

/// `map` with `defect`. Only `robot_count`, `components`, `forward`, `inverse` and
/// `jbar_dot_z2` are forwarded; the rest are the trait's derived defaults.
#[derive(Clone, Copy, Debug)]
pub struct Mutant<F> {
    /// The correct map.
    pub map: F,
    /// What this copy gets wrong.
    pub defect: Defect,
}

impl<F> Mutant<F> {
    /// `map` with `defect`.
    pub fn new(map: F, defect: Defect) -> Self {
        Mutant { map, defect }
    }
}

impl<F: FormationMap> FormationMap for Mutant<F> {
    fn robot_count(&self) -> usize {
        self.map.robot_count()
    }
    fn components(&self) -> Vec<Component> {
        self.map.components()
    }
    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
        self.map.forward(xi, z)
    }
    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
        match (self.map.inverse(z, xi), self.defect) {
            (Err(_), Defect::InverseAcceptsAll) => Ok(()),
            (r, _) => r,
        }
    }
    fn jbar_dot_z2(
        &self,
        z1: &[f64],
        z2: &[f64],
        out: &mut [f64],
        ws: &mut Workspace,
    ) -> Result<(), FormationError> {
        self.map.jbar_dot_z2(z1, z2, out, ws)?;
        if let Defect::ScaledJbarDotZ2 { component, factor } = self.defect {
            match component {
                Some(i) => out[i] *= factor,
                None => out.iter_mut().for_each(|v| *v *= factor),
            }
        }
        Ok(())
    }
}
