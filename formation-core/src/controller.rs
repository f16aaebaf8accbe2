//! The inverse-dynamics centralized formation controller (31) on the stacked
//! multi-robot system (26).
//!
//! # Math
//! With each robot linearized to `ḧⁱ = υⁱ` by its linearizing input (eq. 14,
//! [`OutputLinearization::linearizing_input`](crate::OutputLinearization::linearizing_input)),
//! the stacked system is `ξ̈ = μ + Π` (26). The controller (31) is
//!
//! ```text
//! μ = J̄(z¹) (K1 z̃¹ + K2 z̃² + ż²_d) + J̄̇(z) z²,   z̃¹ = z¹_d − z¹,  z̃² = z²_d − z²
//! ```
//!
//! with angle components of `z̃¹` wrapped into `(−π, π]`. Without uncertainty (Π = 0)
//! the closed loop is `z̃'' + K2 z̃' + K1 z̃ = 0` (32).
//!
//! The controller measures what a real system measures, the robots' states; it forms
//! `z¹ = φ₁(ξ)` and `z² = J(ξ)ξ̇` (Remark 2, eq. 38) and never inverts a matrix.

use crate::angle::{component_error, component_errors, needs_wrap};
use crate::error::{FormationError, ParameterError, StepError};
use crate::formation_map::{Component, FormationMap, Workspace};
use crate::robot_model::{Command, RobotModel};
use crate::trajectory::DesiredTrajectory;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// A gain matrix K1 or K2 of (31): diagonal (one gain per formation component, the
/// paper's choice) or full. Units: K1 in 1/s², K2 in 1/s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Gains {
    /// `diag(k)`, every entry > 0.
    Diagonal(Vec<f64>),
    /// A full `m × m` matrix, row-major. Must be symmetric positive definite for the
    /// stability analysis of (34)-(36) to apply.
    Full(Vec<Vec<f64>>),
}

impl Gains {
    /// Number of formation components the gain acts on.
    pub fn dim(&self) -> usize {
        match self {
            Gains::Diagonal(d) => d.len(),
            Gains::Full(rows) => rows.len(),
        }
    }

    /// The dense matrix (a missing entry of a short row of an unvalidated `Full` gain is
    /// read as 0, never out of bounds).
    pub fn matrix(&self) -> DMatrix<f64> {
        match self {
            Gains::Diagonal(d) => DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(d)),
            Gains::Full(rows) => {
                let m = rows.len();
                DMatrix::from_fn(m, m, |i, j| rows[i].get(j).copied().unwrap_or(0.0))
            }
        }
    }

    /// Validates dimension `m` and positivity (diagonal: each entry > 0; full: square,
    /// finite, symmetric, positive definite by Cholesky). `field` names it in messages.
    pub fn validate(&self, field: &str, m: usize) -> Result<(), ParameterError> {
        if self.dim() != m {
            return Err(ParameterError::new(
                field,
                format!("{} entries", self.dim()),
                format!("the formation has {m} components"),
            ));
        }
        match self {
            Gains::Diagonal(d) => {
                for (i, &k) in d.iter().enumerate() {
                    crate::error::require_positive(format!("{field}[{i}]"), k)?;
                }
            }
            Gains::Full(rows) => {
                // every row's length first: the symmetry check below reads rows[j][i]
                for (i, r) in rows.iter().enumerate() {
                    if r.len() != m {
                        return Err(ParameterError::new(
                            format!("{field}[{i}]"),
                            format!("{} entries", r.len()),
                            format!("each row of the {m} × {m} matrix needs {m}"),
                        ));
                    }
                }
                for (i, r) in rows.iter().enumerate() {
                    for (j, &v) in r.iter().enumerate() {
                        crate::error::require_finite(format!("{field}[{i}][{j}]"), v)?;
                    }
                }
                for (i, r) in rows.iter().enumerate() {
                    for (j, &v) in r.iter().enumerate() {
                        if (v - rows[j][i]).abs() > 1e-12 * (1.0 + v.abs()) {
                            return Err(ParameterError::new(
                                format!("{field}[{i}][{j}]"),
                                v,
                                format!(
                                    "the gain must be symmetric ({field}[{j}][{i}] = {})",
                                    crate::io::Num(rows[j][i])
                                ),
                            ));
                        }
                    }
                }
                if self.matrix().cholesky().is_none() {
                    return Err(ParameterError::new(
                        field,
                        "full matrix",
                        "must be positive definite",
                    ));
                }
            }
        }
        Ok(())
    }

    /// `out += K x`.
    #[inline]
    fn mul_add(&self, x: &[f64], out: &mut [f64]) {
        match self {
            Gains::Diagonal(d) => {
                for ((o, &k), &v) in out.iter_mut().zip(d).zip(x) {
                    *o += k * v;
                }
            }
            Gains::Full(rows) => {
                for (o, row) in out.iter_mut().zip(rows) {
                    *o += row.iter().zip(x).map(|(k, v)| k * v).sum::<f64>();
                }
            }
        }
    }
}

/// The formation-level controller (31): from `(ξ, ξ̇)` and the desired sample to the
/// stacked acceleration `μ`. Holds its buffers; no allocation per call.
#[derive(Debug, Clone)]
pub struct FormationController<F> {
    map: F,
    components: Vec<Component>,
    /// Whether component k is an angle (its error is wrapped).
    angles: Vec<bool>,
    k1: Gains,
    k2: Gains,
    ws: Workspace,
    /// Formation state z¹, z² and desired z¹_d, z²_d, ż²_d of the last call.
    pub(crate) z1: Vec<f64>,
    pub(crate) z2: Vec<f64>,
    pub(crate) z1d: Vec<f64>,
    pub(crate) z2d: Vec<f64>,
    pub(crate) z2d_dot: Vec<f64>,
    e1: Vec<f64>,
    r: Vec<f64>,
    pub(crate) mu: Vec<f64>,
}

impl<F: FormationMap> FormationController<F> {
    /// A controller for `map` with gains `k1` (1/s²) and `k2` (1/s).
    ///
    /// # Errors
    /// A gain of the wrong dimension, non-positive, non-symmetric or not positive definite.
    pub fn new(map: F, k1: Gains, k2: Gains) -> Result<Self, ParameterError> {
        let m = map.dim();
        k1.validate("k1", m)?;
        k2.validate("k2", m)?;
        let components = map.components();
        if components.len() != m {
            return Err(ParameterError::new(
                "formation.components",
                components.len(),
                format!(
                    "a formation of {} robots has {m} components",
                    map.robot_count()
                ),
            ));
        }
        Ok(Self {
            map,
            angles: components.iter().map(|c| c.kind.is_angle()).collect(),
            components,
            k1,
            k2,
            ws: Workspace::new(m),
            z1: vec![0.0; m],
            z2: vec![0.0; m],
            z1d: vec![0.0; m],
            z2d: vec![0.0; m],
            z2d_dot: vec![0.0; m],
            e1: vec![0.0; m],
            r: vec![0.0; m],
            mu: vec![0.0; m],
        })
    }

    /// The formation map.
    pub fn map(&self) -> &F {
        &self.map
    }
    /// Components of z¹.
    pub fn components(&self) -> &[Component] {
        &self.components
    }
    /// K1.
    pub fn k1(&self) -> &Gains {
        &self.k1
    }
    /// K2.
    pub fn k2(&self) -> &Gains {
        &self.k2
    }

    /// `z¹_d − z¹` for component `k`, wrapped into `(−π, π]` for angles.
    #[inline]
    pub fn error_component(&self, k: usize, desired: f64, actual: f64) -> f64 {
        component_error(self.angles[k], desired, actual)
    }

    /// Eq. (31): computes `z¹, z²` from `(ξ, ξ̇)`, the errors, and `μ`. The desired
    /// values must already be in place (see [`set_desired`](Self::set_desired)).
    pub fn compute(&mut self, xi: &[f64], xi_dot: &[f64]) -> Result<&[f64], FormationError> {
        self.map
            .state(xi, xi_dot, &mut self.z1, &mut self.z2, &mut self.ws)?;
        self.feedback();
        self.map
            .acceleration(&self.z1, &self.z2, &self.r, &mut self.mu, &mut self.ws)?;
        Ok(&self.mu)
    }

    /// [`compute`](Self::compute) with the desired sample checked
    /// ([`check_desired`](Self::check_desired)) before any error of the map: the
    /// controller's step. With diagonal gains the feedback's pass tests the sample on the
    /// way (it reads it anyway), instead of three passes of its own before.
    fn compute_checked(&mut self, xi: &[f64], xi_dot: &[f64]) -> Result<(), StepError> {
        let state = self
            .map
            .state(xi, xi_dot, &mut self.z1, &mut self.z2, &mut self.ws);
        if let Err(e) = state {
            self.check_desired()?;
            return Err(e.into());
        }
        if !self.feedback() {
            self.check_desired()?;
        }
        self.map
            .acceleration(&self.z1, &self.z2, &self.r, &mut self.mu, &mut self.ws)?;
        Ok(())
    }

    /// The feedback of (31), `r = ż²_d + K2 z̃² + K1 z̃¹` (units of z̈¹), with
    /// `z̃¹ = z¹_d − z¹` wrapped for angles and `z̃² = z²_d − z²`, from the state and the
    /// desired sample in place. Diagonal gains take one pass over the components (each
    /// `r_k = (ż²_d,k + K2_k z̃²_k) + K1_k z̃¹_k`); full gains two matrix products. Both
    /// are the same operations in the same order, so the same bits. Returns whether the
    /// desired sample is finite.
    fn feedback(&mut self) -> bool {
        if let (Gains::Diagonal(k1), Gains::Diagonal(k2)) = (&self.k1, &self.k2) {
            let law = DiagonalFeedback {
                z1d: &self.z1d,
                z2d: &self.z2d,
                z2d_dot: &self.z2d_dot,
                k1,
                k2,
                angles: &self.angles,
            };
            return crate::dispatch!(
                crate::simd::Isa::for_len(self.r.len()),
                diagonal_feedback,
                diagonal_feedback_avx2,
                diagonal_feedback_avx512,
                (&law, &self.z1, &self.z2, &mut self.r)
            );
        }
        component_errors(&self.angles, &self.z1d, &self.z1, &mut self.e1);
        // r starts as ż²_d + K2 z̃²; K1 z̃¹ is added below
        self.r.copy_from_slice(&self.z2d_dot);
        // reuse mu as scratch for z̃² (overwritten by acceleration)
        for ((m, &d), &z) in self.mu.iter_mut().zip(&self.z2d).zip(&self.z2) {
            *m = d - z;
        }
        self.k2.mul_add(&self.mu, &mut self.r);
        self.k1.mul_add(&self.e1, &mut self.r);
        self.desired_finite()
    }

    /// Whether the desired sample in place is finite: the fast test of
    /// [`check_desired`](Self::check_desired).
    fn desired_finite(&self) -> bool {
        let all_finite = crate::error::all_finite;
        all_finite(&self.z1d) && all_finite(&self.z2d) && all_finite(&self.z2d_dot)
    }

    /// Samples the desired trajectory at `t` into the controller's buffers.
    pub fn set_desired(&mut self, desired: &dyn DesiredTrajectory, t: f64) {
        desired.sample(t, &mut self.z1d, &mut self.z2d, &mut self.z2d_dot);
    }

    /// `Ok` if the desired sample in place (z¹_d, z²_d = ż¹_d, ż²_d = z̈¹_d of (31)) is
    /// finite, else the first value that is not.
    ///
    /// # Errors
    /// [`StepError::DesiredNotFinite`] naming the quantity and the component (1-based).
    pub fn check_desired(&self) -> Result<(), StepError> {
        if self.desired_finite() {
            return Ok(());
        }
        for (what, v) in [
            ("z¹_d", &self.z1d),
            ("ż¹_d", &self.z2d),
            ("z̈¹_d", &self.z2d_dot),
        ] {
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(StepError::DesiredNotFinite {
                    what,
                    component: k + 1,
                    value: v[k],
                });
            }
        }
        Ok(())
    }

    /// z¹ of the last call.
    pub fn z1(&self) -> &[f64] {
        &self.z1
    }
    /// z² of the last call.
    pub fn z2(&self) -> &[f64] {
        &self.z2
    }
    /// z¹_d of the last call.
    pub fn z1_desired(&self) -> &[f64] {
        &self.z1d
    }
    /// z²_d of the last call.
    pub fn z2_desired(&self) -> &[f64] {
        &self.z2d
    }
}

/// The desired sample and the diagonal gains of the feedback of (31), all of length `m`.
struct DiagonalFeedback<'a> {
    z1d: &'a [f64],
    z2d: &'a [f64],
    z2d_dot: &'a [f64],
    k1: &'a [f64],
    k2: &'a [f64],
    angles: &'a [bool],
}

/// `r_k = (ż²_d,k + K2_k (z²_d,k − z²_k)) + K1_k z̃¹_k` for every component `k` (the
/// feedback of (31) with diagonal gains, units of z̈¹), `z̃¹ = z¹_d − z¹` wrapped into
/// `(−π, π]` for angles: one pass taking every error as it is (which vectorizes; the
/// wrap leaves an error in `(−π, π]` unchanged), then, only if an angle's error needs
/// the wrap ([`needs_wrap`]: it calls the C library's `fmod`, which a vector loop cannot),
/// those components again. The same operations in the same order as the general path of
/// full gains, so the same bits. Returns whether the desired sample is finite (tested on
/// the way).
#[inline(always)]
fn diagonal_feedback(law: &DiagonalFeedback<'_>, z1: &[f64], z2: &[f64], r: &mut [f64]) -> bool {
    let m = r.len();
    let (z1, z1d, angles) = (&z1[..m], &law.z1d[..m], &law.angles[..m]);
    let (z2, z2d, z2d_dot) = (&z2[..m], &law.z2d[..m], &law.z2d_dot[..m]);
    let (k1, k2) = (&law.k1[..m], &law.k2[..m]);
    // component k's feedback with its error e1 = z̃¹_k
    let row = |k: usize, e1: f64| (z2d_dot[k] + k2[k] * (z2d[k] - z2[k])) + k1[k] * e1;
    let (mut wrap, mut finite) = (false, true);
    for (k, rk) in r.iter_mut().enumerate() {
        let e1 = z1d[k] - z1[k];
        wrap |= angles[k] & needs_wrap(e1);
        *rk = row(k, e1);
        // a flag, not a sum: an or of flags may be regrouped, so the loop vectorizes
        finite &= z1d[k].is_finite() & z2d[k].is_finite() & z2d_dot[k].is_finite();
    }
    if wrap {
        for (k, rk) in r.iter_mut().enumerate() {
            if angles[k] && needs_wrap(z1d[k] - z1[k]) {
                *rk = row(k, component_error(true, z1d[k], z1[k]));
            }
        }
    }
    finite
}

crate::isa_variants!(diagonal_feedback, diagonal_feedback_avx2, diagonal_feedback_avx512,
    (law: &DiagonalFeedback<'_>, z1: &[f64], z2: &[f64], r: &mut [f64]) -> bool);

/// The robots of a formation, their states stacked in one flat vector (26).
#[derive(Debug, Clone)]
pub struct Fleet<R> {
    robots: Vec<R>,
    offsets: Vec<usize>,
    total: usize,
}

impl<R: RobotModel> Fleet<R> {
    /// A fleet of `robots` (at least one).
    pub fn new(robots: Vec<R>) -> Self {
        let mut offsets = Vec::with_capacity(robots.len() + 1);
        let mut total = 0;
        for r in &robots {
            offsets.push(total);
            total += r.state_dim();
        }
        offsets.push(total);
        Self {
            robots,
            offsets,
            total,
        }
    }
    /// The robots.
    pub fn robots(&self) -> &[R] {
        &self.robots
    }
    /// Number of robots.
    pub fn len(&self) -> usize {
        self.robots.len()
    }
    /// True when there are no robots.
    pub fn is_empty(&self) -> bool {
        self.robots.is_empty()
    }
    /// Length of the stacked state.
    pub fn state_len(&self) -> usize {
        self.total
    }
    /// Robot `i`'s slice (0-based) of the stacked state.
    #[inline]
    pub fn range(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i]..self.offsets[i + 1]
    }

    /// Stacks the outputs: `ξ = [h¹; …; hⁿ]`, `ξ̇ = [ḣ¹; …; ḣⁿ]` (26), by one
    /// [`OutputLinearization::fleet_outputs`](crate::robot_model::OutputLinearization::fleet_outputs) call.
    pub fn outputs(&self, states: &[f64], xi: &mut [f64], xi_dot: &mut [f64]) {
        R::fleet_outputs(&self.robots, states, xi, xi_dot);
    }
}

/// The complete centralized controller: robot models, formation map, gains and the
/// desired trajectory. Each control period it takes the measured robot states and
/// returns each robot's command (14)+(31).
pub struct CentralizedController<R, F> {
    fleet: Fleet<R>,
    formation: FormationController<F>,
    desired: Box<dyn DesiredTrajectory>,
    xi: Vec<f64>,
    xi_dot: Vec<f64>,
    commands: Vec<Command>,
}

impl<R: RobotModel, F: FormationMap> CentralizedController<R, F> {
    /// Builds the controller.
    ///
    /// # Errors
    /// Robot count or trajectory dimension not matching the formation, bad gains.
    pub fn new(
        robots: Vec<R>,
        map: F,
        k1: Gains,
        k2: Gains,
        desired: Box<dyn DesiredTrajectory>,
    ) -> Result<Self, ParameterError> {
        if robots.len() != map.robot_count() {
            return Err(ParameterError::new(
                "robots",
                format!("{} robots", robots.len()),
                format!("the formation is for {} robots", map.robot_count()),
            ));
        }
        if desired.dim() != map.dim() {
            return Err(ParameterError::new(
                "desired",
                format!("{} components", desired.dim()),
                format!("the formation has {} components", map.dim()),
            ));
        }
        let n = robots.len();
        let formation = FormationController::new(map, k1, k2)?;
        Ok(Self {
            fleet: Fleet::new(robots),
            formation,
            desired,
            xi: vec![0.0; 2 * n],
            xi_dot: vec![0.0; 2 * n],
            commands: vec![Command::default(); n],
        })
    }

    /// The robots.
    pub fn fleet(&self) -> &Fleet<R> {
        &self.fleet
    }
    /// The formation-level controller (map, gains, last z¹, z², desired values).
    pub fn formation(&self) -> &FormationController<F> {
        &self.formation
    }
    /// The desired trajectory.
    pub fn desired(&self) -> &dyn DesiredTrajectory {
        self.desired.as_ref()
    }

    /// One control step at time `t` \[s\] from the stacked measured states: eq. (31) for μ,
    /// then eq. (14) per robot. Returns the unsaturated commands (one per robot).
    ///
    /// # Errors
    /// The desired sample z¹_d(t), ż¹_d(t), z̈¹_d(t) not finite
    /// ([`StepError::DesiredNotFinite`], checked first: a trajectory that overflows is an
    /// error, never a run on saturated commands); the configuration outside the
    /// formation map's domain ([`StepError::Formation`]).
    pub fn step(&mut self, t: f64, states: &[f64]) -> Result<&[Command], StepError> {
        self.formation.set_desired(self.desired.as_ref(), t);
        self.fleet.outputs(states, &mut self.xi, &mut self.xi_dot);
        self.formation.compute_checked(&self.xi, &self.xi_dot)?;
        let mu = &self.formation.mu;
        R::fleet_linearizing_input(&self.fleet.robots, states, mu, &mut self.commands);
        Ok(&self.commands)
    }

    /// The commands of the last [`step`](Self::step) (unsaturated).
    pub fn commands(&self) -> &[Command] {
        &self.commands
    }

    /// The commanded accelerations μ of the last step (length 2n).
    pub fn mu(&self) -> &[f64] {
        &self.formation.mu
    }

    /// Evaluates the formation state only (no control), e.g. for logging.
    pub fn measure(&mut self, t: f64, states: &[f64]) -> Result<(), FormationError> {
        self.formation.set_desired(self.desired.as_ref(), t);
        self.fleet.outputs(states, &mut self.xi, &mut self.xi_dot);
        let f = &mut self.formation;
        f.map
            .state(&self.xi, &self.xi_dot, &mut f.z1, &mut f.z2, &mut f.ws)
    }
}
