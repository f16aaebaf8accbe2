//! The actuator stage shared by the [`Simulator`](crate::Simulator) and the
//! [`ControlLoop`](crate::ControlLoop): each robot's [`CommandLimits`] (speed limits, and
//! rate limits against the previously sent command over the time elapsed since it).
//!
//! # Math
//! For robot i with limits `L_i`, the command `c` computed at time `t` is sent as
//! `L_i.apply(c, previous_i, Δt)` ([`CommandLimits::apply`]): clamped to the speed limits,
//! then to `|c − previous_i| ≤ rate · Δt`. The first command after construction or
//! [`reset`](Actuator::reset) has no previous command (speed limits only). `Δt` is
//! - [`Elapsed::Measured`]: `t − t_prev`, the time since the last committed command
//!   (the nominal period for the first) — a real robot's loop, whose periods jitter;
//! - [`Elapsed::Nominal`]: always the nominal period — the simulator's, whose commands
//!   are one period apart by construction (`t − t_prev` in floating point would add
//!   rounding noise), and whose continuous mode re-evaluates the command at every
//!   integrator stage.
//!
//! # Two phases
//! [`propose`](Actuator::propose) limits the commands of a period into a [`Proposal`]
//! without changing the actuator; only [`Proposal::commit`] makes them the previous
//! commands and `t` the previous time. A caller that rejects a period (e.g. a command
//! that is not finite) drops the proposal and the actuator is exactly as before.
//! [`apply`](Actuator::apply) proposes and commits at once. No method allocates after
//! construction.

use crate::error::{ParameterError, require_positive};
use crate::robot_model::{Command, CommandLimits, limit_command};

/// What `Δt` of the rate limits is (see the [module documentation](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Elapsed {
    /// The time since the last committed command (the nominal period for the first).
    Measured,
    /// Always the nominal period.
    Nominal,
}

/// Limits per robot, the previously sent commands and their time.
#[derive(Debug, Clone, PartialEq)]
pub struct Actuator {
    limits: Vec<CommandLimits>,
    /// The same limits as columns, for [`limit_columns`].
    columns: LimitColumns,
    period: f64,
    saturate: bool,
    elapsed: Elapsed,
    /// Time of the last committed command \[s\].
    last: Option<f64>,
    sent: Vec<Command>,
    sent_saturated: Vec<bool>,
    proposed: Vec<Command>,
    proposed_saturated: Vec<bool>,
}

impl Actuator {
    /// An actuator for robots with `limits` (one per robot, in the formation's order),
    /// the nominal control `period` \[s\], and whether to apply the limits at all
    /// (`saturate = false` sends every command as computed).
    ///
    /// # Errors
    /// A non-positive or non-finite `period`.
    pub fn new(
        limits: Vec<CommandLimits>,
        period: f64,
        saturate: bool,
        elapsed: Elapsed,
    ) -> Result<Self, ParameterError> {
        require_positive("control_period", period)?;
        let n = limits.len();
        Ok(Self {
            columns: LimitColumns::of(&limits),
            limits,
            period,
            saturate,
            elapsed,
            last: None,
            sent: vec![Command::default(); n],
            sent_saturated: vec![false; n],
            proposed: vec![Command::default(); n],
            proposed_saturated: vec![false; n],
        })
    }

    /// Number of robots.
    pub fn robots(&self) -> usize {
        self.limits.len()
    }

    /// Forgets the previous commands and time: as freshly built (commands zero, flags
    /// false, the next command limited by the speed limits only).
    pub fn reset(&mut self) {
        self.last = None;
        self.sent.iter_mut().for_each(|c| *c = Command::default());
        self.sent_saturated.iter_mut().for_each(|s| *s = false);
    }

    /// Replaces each robot's limits (one per robot, as many as before) and forgets the
    /// previous commands and time ([`reset`](Self::reset)).
    ///
    /// # Errors
    /// Not one limit per robot; the actuator is then unchanged.
    pub fn set_limits(&mut self, limits: Vec<CommandLimits>) -> Result<(), ParameterError> {
        if limits.len() != self.limits.len() {
            return Err(ParameterError::new(
                "limits",
                format!("{} robots", limits.len()),
                format!("the actuator drives {} robots", self.limits.len()),
            ));
        }
        self.columns = LimitColumns::of(&limits);
        self.limits = limits;
        self.reset();
        Ok(())
    }

    /// Limits `commands` (one per robot) computed at time `t` \[s\]; the actuator does not
    /// change until the returned proposal is [committed](Proposal::commit).
    ///
    /// # Errors
    /// `commands` has not one entry per robot.
    pub fn propose(
        &mut self,
        t: f64,
        commands: &[Command],
    ) -> Result<Proposal<'_>, ParameterError> {
        if commands.len() != self.limits.len() {
            return Err(ParameterError::new(
                "commands",
                format!("{} commands", commands.len()),
                format!("the actuator drives {} robots", self.limits.len()),
            ));
        }
        let elapsed = match (self.elapsed, self.last) {
            (Elapsed::Measured, Some(prev)) => t - prev,
            _ => self.period,
        };
        if self.saturate {
            // `CommandLimits::apply`'s expression over the limits' columns (tested bit for
            // bit); a team shorter than `SHORT` takes it in line, as baseline code
            let previous = self.last.is_some().then_some(&self.sent[..]);
            crate::dispatch!(
                crate::simd::Isa::for_len(commands.len()),
                limit_columns,
                limit_columns_avx2,
                limit_columns_avx512,
                (
                    &self.columns,
                    commands,
                    previous,
                    elapsed,
                    &mut self.proposed,
                    &mut self.proposed_saturated
                )
            );
        } else {
            self.proposed.copy_from_slice(commands);
            self.proposed_saturated.fill(false);
        }
        Ok(Proposal { actuator: self, t })
    }

    /// [`propose`](Self::propose) and [`commit`](Proposal::commit) at once: returns
    /// whether a limit clipped each robot's command.
    ///
    /// # Errors
    /// As [`propose`](Self::propose); the actuator is then unchanged.
    pub fn apply(&mut self, t: f64, commands: &[Command]) -> Result<&[bool], ParameterError> {
        Ok(self.propose(t, commands)?.commit())
    }

    /// The last committed commands (all zero before the first and after a reset).
    pub fn commands(&self) -> &[Command] {
        &self.sent
    }
    /// Whether a limit clipped each robot's last committed command.
    pub fn saturated(&self) -> &[bool] {
        &self.sent_saturated
    }
    /// Time of the last committed command \[s\] (`None` before the first and after a reset).
    pub fn time(&self) -> Option<f64> {
        self.last
    }
    /// Each robot's limits.
    pub fn limits(&self) -> &[CommandLimits] {
        &self.limits
    }
}

/// The limited commands of one period, not yet sent: [`commit`](Self::commit) sends them,
/// dropping the proposal leaves the [`Actuator`] as it was.
#[derive(Debug)]
pub struct Proposal<'a> {
    actuator: &'a mut Actuator,
    t: f64,
}

impl<'a> Proposal<'a> {
    /// The commands after the limits, one per robot.
    pub fn commands(&self) -> &[Command] {
        &self.actuator.proposed
    }
    /// Whether a limit clipped each robot's command.
    pub fn saturated(&self) -> &[bool] {
        &self.actuator.proposed_saturated
    }
    /// Sends the commands: they become the previous commands of the rate limits and the
    /// proposal's time the previous time. Returns the saturation flags.
    pub fn commit(self) -> &'a [bool] {
        let a = self.actuator;
        std::mem::swap(&mut a.sent, &mut a.proposed);
        std::mem::swap(&mut a.sent_saturated, &mut a.proposed_saturated);
        a.last = Some(self.t);
        &a.sent_saturated
    }
}

/// The robots' [`CommandLimits`] as columns (one value per robot), an absent rate limit
/// as `has_du`/`has_dw` false: what [`limit_columns`] reads.
#[derive(Debug, Clone, PartialEq)]
struct LimitColumns {
    u_max: Vec<f64>,
    w_max: Vec<f64>,
    v_max: Vec<f64>,
    du_max: Vec<f64>,
    dw_max: Vec<f64>,
    has_du: Vec<bool>,
    has_dw: Vec<bool>,
}

impl LimitColumns {
    fn of(limits: &[CommandLimits]) -> Self {
        let col = |f: fn(&CommandLimits) -> f64| limits.iter().map(f).collect();
        Self {
            u_max: col(|l| l.u_max),
            w_max: col(|l| l.w_max),
            v_max: col(|l| l.v_max),
            du_max: col(|l| l.du_max.unwrap_or(0.0)),
            dw_max: col(|l| l.dw_max.unwrap_or(0.0)),
            has_du: limits.iter().map(|l| l.du_max.is_some()).collect(),
            has_dw: limits.iter().map(|l| l.dw_max.is_some()).collect(),
        }
    }
}

/// [`CommandLimits::apply`] of every robot over the elapsed time `elapsed` against the
/// `previous` commands (`None`: the first period, speed limits only), into `out` and
/// `active`: [`limit_command`], the expression of `apply`, robot by robot over the
/// columns of the limits, so that the loop vectorizes; for the instruction set of its caller
/// (dispatched in [`Actuator::propose`]).
#[inline(always)]
fn limit_columns(
    l: &LimitColumns,
    commands: &[Command],
    previous: Option<&[Command]>,
    elapsed: f64,
    out: &mut [Command],
    active: &mut [bool],
) {
    /// Robot `i`'s row of the columns, through the one expression of the limits (a
    /// function, not a closure: a closure's body was left out of line, as baseline code).
    #[inline(always)]
    fn row(
        l: &LimitColumns,
        i: usize,
        c: Command,
        previous: Option<Command>,
        elapsed: f64,
    ) -> (Command, bool) {
        limit_command(
            [l.u_max[i], l.w_max[i], l.v_max[i]],
            [(l.du_max[i], l.has_du[i]), (l.dw_max[i], l.has_dw[i])],
            c,
            previous,
            elapsed,
        )
    }
    let n = commands.len();
    let (out, active) = (&mut out[..n], &mut active[..n]);
    assert!(
        l.u_max.len() >= n,
        "limit_columns: {n} commands, fewer limits"
    );
    // the first period or the next, decided once for the whole loop
    match previous {
        None => {
            for i in 0..n {
                (out[i], active[i]) = row(l, i, commands[i], None, elapsed);
            }
        }
        Some(previous) => {
            let previous = &previous[..n];
            for i in 0..n {
                (out[i], active[i]) = row(l, i, commands[i], Some(previous[i]), elapsed);
            }
        }
    }
}

crate::isa_variants!(limit_columns, limit_columns_avx2, limit_columns_avx512,
    (l: &LimitColumns, commands: &[Command], previous: Option<&[Command]>, elapsed: f64,
     out: &mut [Command], active: &mut [bool]));

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// The columns kernel gives the bits and the flags of each robot's
        /// `CommandLimits::apply`, for a team shorter than `SHORT` (in line) and one of at
        /// least `SHORT` robots (dispatched): speed limits, rate limits present, absent and
        /// infinite, the first period and the next, commands beyond every limit, NaN.
        #[test]
        fn the_columns_of_a_team_are_each_robots_limits_bit_for_bit(
            seed in proptest::collection::vec(-3.0..3.0f64, 9 * 21),
            period in proptest::sample::select(vec![0.0, 0.01, 0.1, 1.0]),
            n in proptest::sample::select(vec![6, 21]),
        ) {
            const { assert!(6 < crate::simd::SHORT && 21 >= crate::simd::SHORT) };
            let v = |i: usize, k: usize| seed[9 * i + k];
            let rate = |x: f64| match (x * 10.0) as i64 % 4 {
                0 => None,
                1 => Some(f64::INFINITY),
                _ => Some(x.abs()),
            };
            let limits: Vec<CommandLimits> = (0..n)
                .map(|i| CommandLimits {
                    du_max: rate(v(i, 3)),
                    dw_max: rate(v(i, 4)),
                    ..CommandLimits::speeds(v(i, 0).abs(), v(i, 1).abs())
                })
                .collect();
            let command = |i: usize, k: usize| {
                let c = Command::new(2.0 * v(i, k), 2.0 * v(i, k + 1));
                if i == 5 { Command { u_ref: f64::NAN, ..c } } else { c }
            };
            let mut a = Actuator::new(limits.clone(), 0.1, true, Elapsed::Measured).unwrap();
            let mut previous: Option<Vec<Command>> = None;
            // the first period's Δt is the nominal one, the next's the time since it
            for (t, k, dt) in [(0.0, 5, 0.1), (period, 7, period)] {
                let cmds: Vec<Command> = (0..n).map(|i| command(i, k)).collect();
                let got = a.propose(t, &cmds).unwrap();
                let (out, act) = (got.commands().to_vec(), got.saturated().to_vec());
                got.commit();
                for i in 0..n {
                    let (want, flag) =
                        limits[i].apply(cmds[i], previous.as_ref().map(|p| p[i]), dt);
                    let bits = |c: Command| [c.u_ref, c.w_ref, c.v_ref].map(f64::to_bits);
                    proptest::prop_assert_eq!(bits(out[i]), bits(want), "robot {}", i);
                    proptest::prop_assert_eq!(act[i], flag, "robot {}", i);
                }
                previous = Some(out);
            }
        }
    }

    fn limits() -> CommandLimits {
        CommandLimits {
            du_max: Some(1.0),
            dw_max: Some(2.0),
            ..CommandLimits::speeds(0.5, 1.0)
        }
    }

    #[test]
    fn the_first_command_has_speed_limits_only_then_rates_apply_over_the_elapsed_time() {
        let mut a = Actuator::new(vec![limits()], 0.1, true, Elapsed::Measured).unwrap();
        assert_eq!(a.apply(0.0, &[Command::new(0.4, 0.0)]).unwrap(), &[false]);
        assert_eq!(a.commands()[0], Command::new(0.4, 0.0));
        // 0.3 s later: u may move 0.3 m/s towards −0.5 (clipped by the rate, then speed)
        assert_eq!(a.apply(0.3, &[Command::new(-0.5, 0.0)]).unwrap(), &[true]);
        assert!((a.commands()[0].u_ref - 0.1).abs() < 1e-15);
        assert_eq!(a.time(), Some(0.3));
        let mut n = Actuator::new(vec![limits()], 0.1, true, Elapsed::Nominal).unwrap();
        n.apply(0.0, &[Command::new(0.4, 0.0)]).unwrap();
        n.apply(0.3, &[Command::new(-0.5, 0.0)]).unwrap();
        assert!(
            (n.commands()[0].u_ref - 0.3).abs() < 1e-15,
            "one nominal period"
        );
    }

    #[test]
    fn a_dropped_proposal_changes_nothing_and_reset_forgets() {
        let mut a = Actuator::new(vec![limits(); 2], 0.1, true, Elapsed::Measured).unwrap();
        a.apply(0.0, &[Command::new(0.2, 0.1); 2]).unwrap();
        let before = a.clone();
        {
            let p = a.propose(0.1, &[Command::new(3.0, 0.0); 2]).unwrap();
            assert_eq!(p.saturated(), &[true, true]);
            assert!((p.commands()[0].u_ref - 0.3).abs() < 1e-15);
        }
        assert_eq!(a.commands(), before.commands());
        assert_eq!(a.saturated(), before.saturated());
        assert_eq!(a.time(), before.time());
        assert!(a.propose(0.2, &[Command::default()]).is_err());
        a.reset();
        assert_eq!(a.time(), None);
        assert_eq!(a.commands(), &[Command::default(); 2]);
        // no previous command: speed limits only
        a.apply(5.0, &[Command::new(-3.0, 0.0); 2]).unwrap();
        assert_eq!(a.commands()[1].u_ref, -0.5);
    }

    #[test]
    fn new_limits_apply_from_a_fresh_start_and_must_cover_every_robot() {
        let mut a = Actuator::new(vec![limits(); 2], 0.1, true, Elapsed::Nominal).unwrap();
        a.apply(0.0, &[Command::new(0.4, 0.0); 2]).unwrap();
        let before = a.clone();
        assert!(a.set_limits(vec![CommandLimits::speeds(0.2, 1.0)]).is_err());
        assert_eq!(a, before, "a refused set_limits changes nothing");
        a.set_limits(vec![CommandLimits::speeds(0.2, 1.0); 2])
            .unwrap();
        assert_eq!(a.time(), None);
        assert_eq!(
            a.apply(0.1, &[Command::new(0.4, 0.0); 2]).unwrap(),
            &[true, true]
        );
        assert_eq!(a.commands()[0].u_ref, 0.2);
    }

    #[test]
    fn without_saturation_commands_pass_unchanged() {
        let mut a = Actuator::new(vec![limits()], 0.1, false, Elapsed::Measured).unwrap();
        assert_eq!(a.apply(0.0, &[Command::new(9.0, -9.0)]).unwrap(), &[false]);
        assert_eq!(a.commands()[0], Command::new(9.0, -9.0));
        assert!(Actuator::new(vec![], 0.0, true, Elapsed::Nominal).is_err());
    }
}
