//! [`AnyRobot`]: a robot of any model, with the dynamic unicycle (7) as a known type
//! (shared by `Arc`), so that a scenario's fleet (which may mix models)
//! runs the unicycle's fleet kernels whenever every robot is a unicycle, and one virtual
//! call per robot otherwise.
//!
//! A `Vec<Box<dyn RobotModel>>` can only use the per-robot loops of the fleet methods
//! ([`Dynamics::fleet_derivative`], [`Dynamics::fleet_rk4_step`],
//! [`OutputLinearization::fleet_outputs`],
//! [`OutputLinearization::fleet_linearizing_input`], [`TelemetryMap::fleet_telemetry`],
//! [`TelemetryMap::fleet_state_from_telemetry`]): the boxed type is unknown. An
//! `AnyRobot` fleet checks once per call whether every robot is
//! [`AnyRobot::Unicycle`] (one comparison per robot) and then runs the unicycle's
//! vectorized kernels ([`crate::unicycle`]), the same code as a `Vec<Unicycle>` and the
//! same bits as the loops (the conformance suite's `check_fleet_methods` checks fleets
//! of unicycles with different parameters and a mixed fleet).

use crate::unicycle::{
    AsUnicycle, Unicycle, fleet_derivative_groups, fleet_linearizing_input_groups,
    fleet_outputs_groups, fleet_rk4_groups, fleet_state_from_telemetry_unicycles,
    fleet_telemetry_unicycles,
};
use formation_core::nalgebra::Vector2;
use formation_core::simd::Isa;
use formation_core::{
    Command, CommandLimits, Dynamics, Output, OutputLinearization, RobotModel, StateSpace,
    Telemetry, TelemetryMap, fleet_derivative_loop, fleet_linearizing_input_loop,
    fleet_outputs_loop, fleet_rk4_step_each, fleet_state_from_telemetry_loop, fleet_telemetry_loop,
};
use formation_core::{dispatch, isa_variants};
use std::sync::Arc;

/// A robot of any model: the dynamic unicycle (7) shared, any other model boxed.
///
/// The unicycle is held by [`Arc`], so that a fleet of robots with the same model (the
/// common case: n robots of one preset) keeps one copy of its parameters, which the fleet
/// kernels read for every robot: [`AnyRobot::fleet`] shares them. An `AnyRobot` is two
/// words, so the fleet's "all unicycles?" check reads 16 bytes per robot, not a whole
/// model.
pub enum AnyRobot {
    /// The dynamic unicycle (7).
    Unicycle(Arc<Unicycle>),
    /// Any other model (a user's own, the kinematic baseline, the omnidirectional robot).
    Other(Box<dyn RobotModel>),
}

impl std::fmt::Debug for AnyRobot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AnyRobot::Unicycle(u) => f.debug_tuple("Unicycle").field(u).finish(),
            AnyRobot::Other(m) => f.debug_tuple("Other").field(&m.name()).finish(),
        }
    }
}

impl From<Unicycle> for AnyRobot {
    fn from(u: Unicycle) -> Self {
        AnyRobot::Unicycle(Arc::new(u))
    }
}

impl From<Box<dyn RobotModel>> for AnyRobot {
    fn from(m: Box<dyn RobotModel>) -> Self {
        AnyRobot::Other(m)
    }
}

impl AnyRobot {
    /// The model, whatever it is.
    pub fn model(&self) -> &(dyn RobotModel + 'static) {
        match self {
            AnyRobot::Unicycle(u) => u.as_ref(),
            AnyRobot::Other(m) => m.as_ref(),
        }
    }

    /// A fleet of `robots` in order, each unicycle equal to the one before it (the same
    /// parameters, limits and name) sharing that one's [`Arc`]: the same robots, with one
    /// copy of the parameters per run of equal unicycles. O(n) comparisons.
    pub fn fleet(robots: impl IntoIterator<Item = AnyRobot>) -> Vec<AnyRobot> {
        let mut out: Vec<AnyRobot> = Vec::new();
        let mut last: Option<Arc<Unicycle>> = None;
        for r in robots {
            let r = match (r, &last) {
                (AnyRobot::Unicycle(u), Some(prev)) if *u == **prev => {
                    AnyRobot::Unicycle(Arc::clone(prev))
                }
                (AnyRobot::Unicycle(u), _) => {
                    last = Some(Arc::clone(&u));
                    AnyRobot::Unicycle(u)
                }
                (other, _) => other,
            };
            out.push(r);
        }
        out
    }
}

/// An `AnyRobot` reads as its model: `robot.name()`, `robot.limits()` work as on a
/// `Box<dyn RobotModel>`, without the traits in scope.
impl std::ops::Deref for AnyRobot {
    type Target = dyn RobotModel;
    fn deref(&self) -> &Self::Target {
        self.model()
    }
}

impl AsUnicycle for AnyRobot {
    #[inline(always)]
    fn as_unicycle(&self) -> Option<&Unicycle> {
        match self {
            AnyRobot::Unicycle(u) => Some(u),
            AnyRobot::Other(_) => None,
        }
    }
}

/// Whether every robot of the fleet is a unicycle (the kernels' precondition). Every
/// fleet call asks it, so it is one pass without a branch per robot (a fold, which
/// vectorizes; `all` would stop at the first other model, a branch per robot).
#[inline]
fn all_unicycles(robots: &[AnyRobot]) -> bool {
    robots
        .iter()
        .fold(true, |all, r| all & matches!(r, AnyRobot::Unicycle(_)))
}

/// Forwards a per-robot method to the model.
macro_rules! forward {
    ($self:ident, $m:ident => $e:expr) => {
        match $self {
            AnyRobot::Unicycle($m) => $e,
            AnyRobot::Other($m) => $e,
        }
    };
}

impl StateSpace for AnyRobot {
    fn name(&self) -> &str {
        forward!(self, m => m.name())
    }
    #[inline]
    fn state_dim(&self) -> usize {
        forward!(self, m => m.state_dim())
    }
}

isa_variants!(fleet_derivative_groups::<AnyRobot>, derivative_avx2, derivative_avx512,
    (robots: &[AnyRobot], states: &[f64], commands: &[Command], delta: &[f64], out: &mut [f64]));
isa_variants!(fleet_rk4_groups::<AnyRobot>, rk4_avx2, rk4_avx512,
    (robots: &[AnyRobot], states: &mut [f64], commands: &[Command], h: f64));
isa_variants!(fleet_outputs_groups::<AnyRobot>, outputs_avx2, outputs_avx512,
    (robots: &[AnyRobot], states: &[f64], xi: &mut [f64], xi_dot: &mut [f64]));
isa_variants!(fleet_linearizing_input_groups::<AnyRobot>, linearizing_avx2, linearizing_avx512,
    (robots: &[AnyRobot], states: &[f64], mu: &[f64], out: &mut [Command]));

impl Dynamics for AnyRobot {
    #[inline]
    fn derivative(&self, state: &[f64], command: Command, delta: &[f64], out: &mut [f64]) {
        forward!(self, m => m.derivative(state, command, delta, out))
    }

    #[inline]
    fn rk4_step_held(&self, state: &mut [f64], command: Command, h: f64, scratch: &mut [f64]) {
        forward!(self, m => m.rk4_step_held(state, command, h, scratch))
    }

    /// The unicycle's kernel when every robot is a unicycle, else the loop.
    fn fleet_derivative(
        robots: &[Self],
        states: &[f64],
        commands: &[Command],
        delta: &[f64],
        out: &mut [f64],
    ) {
        if all_unicycles(robots) {
            dispatch!(
                Isa::detect(),
                fleet_derivative_groups,
                derivative_avx2,
                derivative_avx512,
                (robots, states, commands, delta, out)
            )
        } else {
            fleet_derivative_loop(robots, states, commands, delta, out);
        }
    }

    /// The unicycle's kernel when every robot is a unicycle, else each robot's own step.
    fn fleet_rk4_step(
        robots: &[Self],
        states: &mut [f64],
        commands: &[Command],
        h: f64,
        scratch: &mut [f64],
    ) {
        if all_unicycles(robots) {
            dispatch!(
                Isa::detect(),
                fleet_rk4_groups,
                rk4_avx2,
                rk4_avx512,
                (robots, states, commands, h)
            )
        } else {
            fleet_rk4_step_each(robots, states, commands, h, scratch);
        }
    }
}

impl OutputLinearization for AnyRobot {
    #[inline]
    fn output(&self, state: &[f64]) -> Output {
        forward!(self, m => m.output(state))
    }
    #[inline]
    fn linearizing_input(&self, state: &[f64], upsilon: Vector2<f64>) -> Command {
        forward!(self, m => m.linearizing_input(state, upsilon))
    }
    fn limits(&self) -> &CommandLimits {
        forward!(self, m => m.limits())
    }

    /// The unicycle's kernel when every robot is a unicycle, else the loop.
    fn fleet_outputs(robots: &[Self], states: &[f64], xi: &mut [f64], xi_dot: &mut [f64]) {
        if all_unicycles(robots) {
            dispatch!(
                Isa::detect(),
                fleet_outputs_groups,
                outputs_avx2,
                outputs_avx512,
                (robots, states, xi, xi_dot)
            )
        } else {
            fleet_outputs_loop(robots, states, xi, xi_dot);
        }
    }

    /// The unicycle's kernel when every robot is a unicycle, else the loop.
    fn fleet_linearizing_input(robots: &[Self], states: &[f64], mu: &[f64], out: &mut [Command]) {
        if all_unicycles(robots) {
            dispatch!(
                Isa::detect(),
                fleet_linearizing_input_groups,
                linearizing_avx2,
                linearizing_avx512,
                (robots, states, mu, out)
            )
        } else {
            fleet_linearizing_input_loop(robots, states, mu, out);
        }
    }
}

impl TelemetryMap for AnyRobot {
    #[inline]
    fn telemetry(&self, state: &[f64]) -> Telemetry {
        forward!(self, m => m.telemetry(state))
    }
    #[inline]
    fn state_from_telemetry(&self, telemetry: &Telemetry, out: &mut [f64]) {
        forward!(self, m => m.state_from_telemetry(telemetry, out))
    }
    fn lateral(&self) -> bool {
        forward!(self, m => m.lateral())
    }

    /// The unicycle's in-place loop when every robot is a unicycle, else the loop.
    fn fleet_telemetry(robots: &[Self], states: &[f64], out: &mut [Telemetry]) {
        if all_unicycles(robots) {
            fleet_telemetry_unicycles(robots.len(), states, out);
        } else {
            fleet_telemetry_loop(robots, states, out);
        }
    }

    /// The unicycle's loop when every robot is a unicycle, else the loop.
    fn fleet_state_from_telemetry(robots: &[Self], telemetry: &[Telemetry], out: &mut [f64]) {
        if all_unicycles(robots) {
            fleet_state_from_telemetry_unicycles(robots.len(), telemetry, out);
        } else {
            fleet_state_from_telemetry_loop(robots, telemetry, out);
        }
    }
}
