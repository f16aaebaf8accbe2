//! [`AnyRobot`]: a robot of any model, with the dynamic unicycle (7) as a known type
//! (shared by `Arc`), so that a scenario's fleet (which may mix models)
//! runs the unicycle's fleet kernels on its unicycles, and one virtual call per robot on
//! the others.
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
//! of unicycles with different parameters and a mixed fleet). A mixed fleet is split
//! into its runs of consecutive unicycles and of other models (O(n), no allocation):
//! each run of unicycles takes the kernels on its part of the stacked vectors, each
//! run of other models the loops, again with the loops' bits (tested with runs of 3, 17
//! and 9 unicycles between robots of another state dimension). A slice shorter than the
//! whole fleet needs takes the loop over the whole fleet, which ends early.

use crate::unicycle::{
    AsUnicycle, HALF, Unicycle, fleet_derivative_groups, fleet_linearizing_input_groups,
    fleet_linearizing_input_groups_by, fleet_outputs_groups, fleet_rk4_groups, fleet_rk4_groups_by,
    fleet_state_from_telemetry_unicycles, fleet_telemetry_unicycles,
};
use formation_core::nalgebra::Vector2;
use formation_core::simd::{Isa, LANES};
use formation_core::{
    Command, CommandLimits, Dynamics, Output, OutputLinearization, RobotModel, StateSpace,
    Telemetry, TelemetryMap, fleet_derivative_loop, fleet_linearizing_input_loop,
    fleet_outputs_loop, fleet_rk4_step_each, fleet_state_from_telemetry_loop, fleet_telemetry_loop,
};
use formation_core::{dispatch, isa_variants};
use std::ops::Range;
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

/// A maximal run of consecutive robots of a fleet that are all unicycles or all other
/// models: their indices `robots` and their entries `states` in the stacked state.
#[derive(Debug, Clone, PartialEq)]
struct Run {
    robots: Range<usize>,
    states: Range<usize>,
    unicycles: bool,
}

impl Run {
    /// The run's rows of a per-robot array of `per` entries per robot (commands: 1,
    /// outputs: 2).
    fn rows(&self, per: usize) -> Range<usize> {
        per * self.robots.start..per * self.robots.end
    }
}

/// The fleet's runs of unicycles and of other models, in order (no allocation: an
/// iterator). O(n): one `state_dim` per robot (a virtual call for a boxed model).
fn runs(robots: &[AnyRobot]) -> impl Iterator<Item = Run> + '_ {
    let (mut i, mut at) = (0, 0);
    std::iter::from_fn(move || {
        let unicycles = matches!(robots.get(i)?, AnyRobot::Unicycle(_));
        let (first, start) = (i, at);
        while let Some(r) = robots.get(i) {
            if matches!(r, AnyRobot::Unicycle(_)) != unicycles {
                break;
            }
            at += r.state_dim();
            i += 1;
        }
        Some(Run {
            robots: first..i,
            states: start..at,
            unicycles,
        })
    })
}

/// A mixed fleet's runs ([`runs`]), if every slice holds what the whole fleet needs:
/// the `stacked` slices' lengths at least the fleet's stacked state, and each of `rows`
/// (a length and the entries per robot) at least that many per robot. Then each run of
/// unicycles takes the unicycle's kernel on its part of the slices and each run of other
/// models the loop. `None` (take the loop over the whole fleet, which ends early on a
/// short slice) otherwise.
fn mixed_runs<'a>(
    robots: &'a [AnyRobot],
    stacked: &[usize],
    rows: &[(usize, usize)],
) -> Option<impl Iterator<Item = Run> + 'a> {
    let total: usize = robots.iter().map(|r| r.state_dim()).sum();
    let n = robots.len();
    (stacked.iter().all(|&len| len >= total) && rows.iter().all(|&(len, per)| len >= per * n))
        .then(|| runs(robots))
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
isa_variants!(fleet_rk4_groups_by, rk4_avx2::<AnyRobot, HALF>, rk4_avx512::<AnyRobot, LANES>,
    (robots: &[AnyRobot], states: &mut [f64], commands: &[Command], h: f64));
isa_variants!(fleet_outputs_groups::<AnyRobot>, outputs_avx2, outputs_avx512,
    (robots: &[AnyRobot], states: &[f64], xi: &mut [f64], xi_dot: &mut [f64]));
isa_variants!(fleet_linearizing_input_groups_by, linearizing_avx2::<AnyRobot, HALF>,
    linearizing_avx512::<AnyRobot, LANES>,
    (robots: &[AnyRobot], states: &[f64], mu: &[f64], out: &mut [Command]));

/// The unicycle's kernel on a fleet (or a run) of unicycles, with the widest instruction
/// set this CPU has.
#[inline]
fn derivative_kernel(r: &[AnyRobot], x: &[f64], c: &[Command], d: &[f64], o: &mut [f64]) {
    dispatch!(
        Isa::detect(),
        fleet_derivative_groups,
        derivative_avx2,
        derivative_avx512,
        (r, x, c, d, o)
    )
}

/// The unicycle's kernel on a fleet (or a run) of unicycles, with the widest instruction
/// set this CPU has.
#[inline]
fn rk4_kernel(r: &[AnyRobot], x: &mut [f64], c: &[Command], h: f64) {
    dispatch!(
        Isa::detect(),
        fleet_rk4_groups,
        rk4_avx2,
        rk4_avx512,
        (r, x, c, h)
    )
}

/// The unicycle's kernel on a fleet (or a run) of unicycles, with the widest instruction
/// set this CPU has.
#[inline]
fn outputs_kernel(r: &[AnyRobot], x: &[f64], h: &mut [f64], h_dot: &mut [f64]) {
    dispatch!(
        Isa::detect(),
        fleet_outputs_groups,
        outputs_avx2,
        outputs_avx512,
        (r, x, h, h_dot)
    )
}

/// The unicycle's kernel on a fleet (or a run) of unicycles, with the widest instruction
/// set this CPU has.
#[inline]
fn linearizing_kernel(r: &[AnyRobot], x: &[f64], m: &[f64], o: &mut [Command]) {
    dispatch!(
        Isa::detect(),
        fleet_linearizing_input_groups,
        linearizing_avx2,
        linearizing_avx512,
        (r, x, m, o)
    )
}

/// [`fleet_derivative`](Dynamics::fleet_derivative) of a fleet that is not all
/// unicycles: the kernel on each run of unicycles, the models' loop on each run of
/// other models (out of line, so that the all-unicycle call stays small).
#[inline(never)]
fn mixed_derivative(
    robots: &[AnyRobot],
    states: &[f64],
    commands: &[Command],
    delta: &[f64],
    out: &mut [f64],
) {
    let stacked = [states.len(), delta.len(), out.len()];
    let Some(runs) = mixed_runs(robots, &stacked, &[(commands.len(), 1)]) else {
        return fleet_derivative_loop(robots, states, commands, delta, out);
    };
    for run in runs {
        let (r, c) = (&robots[run.robots.clone()], &commands[run.robots.clone()]);
        let (x, d) = (&states[run.states.clone()], &delta[run.states.clone()]);
        let o = &mut out[run.states.clone()];
        if run.unicycles {
            derivative_kernel(r, x, c, d, o);
        } else {
            fleet_derivative_loop(r, x, c, d, o);
        }
    }
}

/// [`fleet_rk4_step`](Dynamics::fleet_rk4_step) of a fleet that is not all
/// unicycles: the kernel on each run of unicycles, the models' loop on each run of
/// other models (out of line, so that the all-unicycle call stays small).
#[inline(never)]
fn mixed_rk4(
    robots: &[AnyRobot],
    states: &mut [f64],
    commands: &[Command],
    h: f64,
    scratch: &mut [f64],
) {
    let Some(runs) = mixed_runs(robots, &[states.len()], &[(commands.len(), 1)]) else {
        return fleet_rk4_step_each(robots, states, commands, h, scratch);
    };
    for run in runs {
        let (r, c) = (&robots[run.robots.clone()], &commands[run.robots.clone()]);
        let x = &mut states[run.states.clone()];
        if run.unicycles {
            rk4_kernel(r, x, c, h);
        } else {
            fleet_rk4_step_each(r, x, c, h, scratch);
        }
    }
}

/// [`fleet_outputs`](OutputLinearization::fleet_outputs) of a fleet that is not all
/// unicycles: the kernel on each run of unicycles, the models' loop on each run of
/// other models (out of line, so that the all-unicycle call stays small).
#[inline(never)]
fn mixed_outputs(robots: &[AnyRobot], states: &[f64], xi: &mut [f64], xi_dot: &mut [f64]) {
    let rows = [(xi.len(), 2), (xi_dot.len(), 2)];
    let Some(runs) = mixed_runs(robots, &[states.len()], &rows) else {
        return fleet_outputs_loop(robots, states, xi, xi_dot);
    };
    for run in runs {
        let (r, x) = (&robots[run.robots.clone()], &states[run.states.clone()]);
        let (h, h_dot) = (&mut xi[run.rows(2)], &mut xi_dot[run.rows(2)]);
        if run.unicycles {
            outputs_kernel(r, x, h, h_dot);
        } else {
            fleet_outputs_loop(r, x, h, h_dot);
        }
    }
}

/// [`fleet_linearizing_input`](OutputLinearization::fleet_linearizing_input) of a fleet
/// that is not all unicycles: the kernel on each run of unicycles, the models' loop on
/// each run of other models (out of line, so that the all-unicycle call stays small).
#[inline(never)]
fn mixed_linearizing(robots: &[AnyRobot], states: &[f64], mu: &[f64], out: &mut [Command]) {
    let rows = [(mu.len(), 2), (out.len(), 1)];
    let Some(runs) = mixed_runs(robots, &[states.len()], &rows) else {
        return fleet_linearizing_input_loop(robots, states, mu, out);
    };
    for run in runs {
        let (r, x) = (&robots[run.robots.clone()], &states[run.states.clone()]);
        let (m, o) = (&mu[run.rows(2)], &mut out[run.rows(1)]);
        if run.unicycles {
            linearizing_kernel(r, x, m, o);
        } else {
            fleet_linearizing_input_loop(r, x, m, o);
        }
    }
}

/// [`fleet_telemetry`](TelemetryMap::fleet_telemetry) of a fleet that is not all
/// unicycles: the unicycle's loop on each run of unicycles, the models' loop on each run of
/// other models (out of line, so that the all-unicycle call stays small).
#[inline(never)]
fn mixed_telemetry(robots: &[AnyRobot], states: &[f64], out: &mut [Telemetry]) {
    let Some(runs) = mixed_runs(robots, &[states.len()], &[(out.len(), 1)]) else {
        return fleet_telemetry_loop(robots, states, out);
    };
    for run in runs {
        let (r, x) = (&robots[run.robots.clone()], &states[run.states.clone()]);
        let o = &mut out[run.rows(1)];
        if run.unicycles {
            fleet_telemetry_unicycles(r.len(), x, o);
        } else {
            fleet_telemetry_loop(r, x, o);
        }
    }
}

/// [`fleet_state_from_telemetry`](TelemetryMap::fleet_state_from_telemetry) of a fleet
/// that is not all unicycles: the unicycle's loop on each run of unicycles, the models'
/// loop on each run of other models (out of line, so that the all-unicycle call stays
/// small).
#[inline(never)]
fn mixed_state_from_telemetry(robots: &[AnyRobot], telemetry: &[Telemetry], out: &mut [f64]) {
    let Some(runs) = mixed_runs(robots, &[out.len()], &[(telemetry.len(), 1)]) else {
        return fleet_state_from_telemetry_loop(robots, telemetry, out);
    };
    for run in runs {
        let (r, t) = (&robots[run.robots.clone()], &telemetry[run.rows(1)]);
        let o = &mut out[run.states.clone()];
        if run.unicycles {
            fleet_state_from_telemetry_unicycles(r.len(), t, o);
        } else {
            fleet_state_from_telemetry_loop(r, t, o);
        }
    }
}

impl Dynamics for AnyRobot {
    #[inline]
    fn derivative(&self, state: &[f64], command: Command, delta: &[f64], out: &mut [f64]) {
        forward!(self, m => m.derivative(state, command, delta, out))
    }

    #[inline]
    fn rk4_step_held(&self, state: &mut [f64], command: Command, h: f64, scratch: &mut [f64]) {
        forward!(self, m => m.rk4_step_held(state, command, h, scratch))
    }

    /// The unicycle's kernel when every robot is a unicycle; in a mixed fleet the kernel on
    /// each run of unicycles and the loop on each run of other models.
    fn fleet_derivative(
        robots: &[Self],
        states: &[f64],
        commands: &[Command],
        delta: &[f64],
        out: &mut [f64],
    ) {
        if all_unicycles(robots) {
            derivative_kernel(robots, states, commands, delta, out);
        } else {
            mixed_derivative(robots, states, commands, delta, out);
        }
    }

    /// The unicycle's kernel when every robot is a unicycle; in a mixed fleet the kernel on
    /// each run of unicycles and each robot's own step in each run of other models.
    fn fleet_rk4_step(
        robots: &[Self],
        states: &mut [f64],
        commands: &[Command],
        h: f64,
        scratch: &mut [f64],
    ) {
        if all_unicycles(robots) {
            rk4_kernel(robots, states, commands, h);
        } else {
            mixed_rk4(robots, states, commands, h, scratch);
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

    /// The unicycle's kernel when every robot is a unicycle; in a mixed fleet the kernel on
    /// each run of unicycles and the loop on each run of other models.
    fn fleet_outputs(robots: &[Self], states: &[f64], xi: &mut [f64], xi_dot: &mut [f64]) {
        if all_unicycles(robots) {
            outputs_kernel(robots, states, xi, xi_dot);
        } else {
            mixed_outputs(robots, states, xi, xi_dot);
        }
    }

    /// The unicycle's kernel when every robot is a unicycle; in a mixed fleet the kernel on
    /// each run of unicycles and the loop on each run of other models.
    fn fleet_linearizing_input(robots: &[Self], states: &[f64], mu: &[f64], out: &mut [Command]) {
        if all_unicycles(robots) {
            linearizing_kernel(robots, states, mu, out);
        } else {
            mixed_linearizing(robots, states, mu, out);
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

    /// The unicycle's in-place loop when every robot is a unicycle; in a mixed fleet that
    /// loop on each run of unicycles and the models' own on each run of other models.
    fn fleet_telemetry(robots: &[Self], states: &[f64], out: &mut [Telemetry]) {
        if all_unicycles(robots) {
            fleet_telemetry_unicycles(robots.len(), states, out);
        } else {
            mixed_telemetry(robots, states, out);
        }
    }

    /// The unicycle's loop when every robot is a unicycle; in a mixed fleet that loop on
    /// each run of unicycles and the models' own on each run of other models.
    fn fleet_state_from_telemetry(robots: &[Self], telemetry: &[Telemetry], out: &mut [f64]) {
        if all_unicycles(robots) {
            fleet_state_from_telemetry_unicycles(robots.len(), telemetry, out);
        } else {
            mixed_state_from_telemetry(robots, telemetry, out);
        }
    }
}
