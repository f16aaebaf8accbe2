//! The velocity-input dynamic model of a unicycle-like robot, eq. (7), its
//! parameters (8)-(9) and its input-output linearization (12)-(14).
//!
//! # Math
//! State `X = [x, y, ψ, u, ω]`: `h = (x, y)` \[m\] is the point at distance `a` ahead of
//! the wheel axle's centre, ψ \[rad\] the heading, `u` [m/s] and `ω` [rad/s] the forward
//! and angular velocities. Inputs are the references `(u_ref, ω_ref)` sent to the
//! robot's own PD velocity controller.
//!
//! ```text
//! ẋ = u cos ψ − a ω sin ψ + δx
//! ẏ = u sin ψ + a ω cos ψ + δy
//! ψ̇ = ω
//! u̇ = (θ₃/θ₁) ω² − (θ₄/θ₁) u + u_ref/θ₁ + δu                        (7)
//! ω̇ = −(θ₅/θ₂) u ω − (θ₆/θ₂) ω + ω_ref/θ₂ + δω
//! ```
//!
//! Domain: θ₁, θ₂ > 0 (they are time constants), `a ≠ 0` (else `h` is not
//! controllable through ω: `M(ψ)` of (13) is singular).

use formation_core::error::{require_finite, require_positive};
use formation_core::fastmath::{sin_cos, sin_cos_any};
use formation_core::nalgebra::Vector2;
use formation_core::simd::{Isa, LANES, Lane};
use formation_core::{
    Command, CommandLimits, Dynamics, Output, OutputLinearization, ParameterError, StateSpace,
    Telemetry, TelemetryMap,
};
use formation_core::{dispatch, isa_variants};
use serde::{Deserialize, Serialize};

/// The six parameters θ₁..θ₆ of model (7).
///
/// Units: θ₁ \[s\], θ₂ \[s\], θ₃ [s·m/rad²], θ₄ [–], θ₅ [s/m], θ₆ [–].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Theta(pub [f64; 6]);

impl Theta {
    /// Checks θ₁, θ₂ > 0 and all six finite. `field` names θ in messages (e.g.
    /// `robots[0].theta`).
    pub fn validate(&self, field: &str) -> Result<(), ParameterError> {
        for (i, &v) in self.0.iter().enumerate() {
            require_finite(format!("{field}[{i}] (θ{})", i + 1), v)?;
        }
        require_positive(format!("{field}[0] (θ1)"), self.0[0])?;
        require_positive(format!("{field}[1] (θ2)"), self.0[1])?;
        Ok(())
    }
}

/// Physical parameters from which θ follows by (8)-(9). SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicalParameters {
    /// Mass m \[kg\].
    pub m: f64,
    /// Moment of inertia about the centre of mass G, Iz [kg·m²].
    pub iz: f64,
    /// Wheel radius r \[m\].
    pub r: f64,
    /// Tyre nominal radius Rt \[m\].
    pub rt: f64,
    /// Wheel track d \[m\].
    pub d: f64,
    /// Distance b from the axle centre B to G \[m\].
    pub b: f64,
    /// Motor armature resistance Ra \[Ω\].
    pub ra: f64,
    /// Motor torque constant ka (gear ratio included) [N·m/A].
    pub ka: f64,
    /// Back-EMF constant kb (gear ratio included) [V·s/rad].
    pub kb: f64,
    /// Wheel + rotor inertia Ie [kg·m²].
    pub ie: f64,
    /// Viscous friction Be [N·m·s/rad].
    pub be: f64,
    /// Translational PD gains kPT [–], kDT \[s\].
    pub kpt: f64,
    /// Derivative gain of the translational loop.
    pub kdt: f64,
    /// Rotational PD gains kPR [–], kDR \[s\].
    pub kpr: f64,
    /// Derivative gain of the rotational loop.
    pub kdr: f64,
}

impl PhysicalParameters {
    /// θ₁..θ₆ by eqs. (8)-(9).
    pub fn theta(&self) -> Theta {
        let p = self;
        let rk = p.ra / p.ka;
        let th1 = (rk * (p.m * p.rt * p.r + 2.0 * p.ie) + 2.0 * p.r * p.kdt) / (2.0 * p.r * p.kpt);
        let th2 = (rk * (p.ie * p.d * p.d + 2.0 * p.rt * p.r * (p.iz + p.m * p.b * p.b))
            + 2.0 * p.r * p.d * p.kdr)
            / (2.0 * p.r * p.d * p.kpr);
        let th3 = rk * p.m * p.b * p.rt / (2.0 * p.kpt);
        let friction = p.ka * p.kb / p.ra + p.be;
        let th4 = rk * friction / (p.r * p.kpt) + 1.0;
        let th5 = rk * p.m * p.b * p.rt / (p.d * p.kpr);
        let th6 = rk * friction * p.d / (2.0 * p.r * p.kpr) + 1.0;
        Theta([th1, th2, th3, th4, th5, th6])
    }
}

/// The bound (16) on the offset `a`: `|a| ≥ C_hd / ω_max` keeps `|ω| ≤ ω_max` when
/// `C_hd = max|ḣ| + max|lateral slip|` [m/s]; `w_max` [rad/s]. Returns metres.
///
/// The paper's Section V: `C_hd = 0.2 m/s`, `ω_max = 1.745 rad/s` gives `a ≥ 0.1146 m`,
/// hence its `a = 0.12 m`.
pub fn min_offset_for_turn_rate(c_hd: f64, w_max: f64) -> f64 {
    c_hd / w_max
}

/// The world-frame velocity `R(ψ)[v_f; v_l] = [v_f cos ψ − v_l sin ψ; v_f sin ψ + v_l cos ψ]`
/// [m/s] of a point moving at `forward` and `lateral` (to the left) in the body frame,
/// given `sin ψ` and `cos ψ`. The output point of a unicycle (12) has `forward = u`,
/// `lateral = a ω`; an omnidirectional robot's has `lateral = v + a ω`. Every robot model
/// here (and the benchmark's vectorized loop) computes `ḣ` with it.
#[inline(always)]
pub fn body_to_world(s: f64, c: f64, forward: f64, lateral: f64) -> (f64, f64) {
    (forward * c - lateral * s, forward * s + lateral * c)
}

/// `h = (x, y)` and `ḣ = M(ψ)[u; ω] = [u cos ψ − a ω sin ψ; u sin ψ + a ω cos ψ]` (12) for a
/// unicycle-like state `[x, y, ψ, u, ω, …]` with output offset `a` \[m\]. Shared by every
/// unicycle model.
#[inline]
pub fn point_output(x: &[f64], a: f64) -> Output {
    let (s, c) = sin_cos_any(x[2]);
    let (hx, hy) = body_to_world(s, c, x[3], a * x[4]);
    Output {
        h: Vector2::new(x[0], x[1]),
        h_dot: Vector2::new(hx, hy),
    }
}

/// The accelerations `[u̇; ω̇] = M⁻¹(ψ)(υ − drift)` that give `ḧ = υ` (13), with
/// `drift = [−uω sin ψ − aω² cos ψ; uω cos ψ − aω² sin ψ]` and
/// `M⁻¹ = [[cos ψ, sin ψ], [−sin ψ / a, cos ψ / a]]`. Singular at `a = 0`.
#[inline]
pub fn point_accelerations(x: &[f64], a: f64, upsilon: Vector2<f64>) -> (f64, f64) {
    let (psi, u, w) = (x[2], x[3], x[4]);
    let (s, c) = sin_cos_any(psi);
    accelerations_with(s, c, u, w, a, (upsilon.x, upsilon.y))
}

/// [`point_accelerations`] with `sin ψ, cos ψ` given (`s`, `c`), forward and angular
/// velocities `u` [m/s], `w` [rad/s], offset `a` \[m\] (≠ 0) and `υ` [m/s²] as numbers:
/// `[u̇; ω̇]` [m/s², rad/s²] (13). The one expression every evaluation of (13)-(14) uses
/// (per robot, lane-wise, and in the benchmark's fused kernel).
#[inline(always)]
pub fn accelerations_with(
    s: f64,
    c: f64,
    u: f64,
    w: f64,
    a: f64,
    upsilon: (f64, f64),
) -> (f64, f64) {
    let aw2 = a * w * w;
    let rx = upsilon.0 - (-u * w * s - aw2 * c);
    let ry = upsilon.1 - (u * w * c - aw2 * s);
    (c * rx + s * ry, (-s * rx + c * ry) / a)
}

/// Eq. (14) for one unicycle with parameters `theta` = θ₁..θ₆, offset `a` \[m\] (≠ 0),
/// `sin ψ, cos ψ` given (`s`, `c`), velocities `u` [m/s], `w` [rad/s] and the desired
/// acceleration `υ` [m/s²] of its output point: `(u_ref, ω_ref)` [m/s, rad/s] =
/// `diag(θ₁, θ₂) [u̇; ω̇] + [−θ₃ω² + θ₄u; θ₅uω + θ₆ω]`, `[u̇; ω̇]` of
/// [`accelerations_with`]. Exact for δ = 0. The one expression of (14) that
/// [`OutputLinearization::linearizing_input`], the fleet's lanes and the benchmark's
/// fused kernel evaluate.
#[inline(always)]
pub fn eq14_with(
    theta: &[f64; 6],
    a: f64,
    s: f64,
    c: f64,
    u: f64,
    w: f64,
    upsilon: (f64, f64),
) -> (f64, f64) {
    let [t1, t2, t3, t4, t5, t6] = *theta;
    let (du, dw) = accelerations_with(s, c, u, w, a, upsilon);
    (t1 * du - t3 * w * w + t4 * u, t2 * dw + t5 * u * w + t6 * w)
}

/// Telemetry of a unicycle-like state `[x, y, ψ, u, ω, …]`.
#[inline]
pub fn unicycle_telemetry(x: &[f64]) -> Telemetry {
    Telemetry {
        x: x[0],
        y: x[1],
        psi: x[2],
        u: x[3],
        w: x[4],
        v: 0.0,
    }
}

/// The dynamic unicycle (7) with output point at distance `a` ahead of the axle.
#[derive(Debug, Clone, PartialEq)]
pub struct Unicycle {
    theta: Theta,
    /// `[1/θ₁, 1/θ₂, θ₃, θ₄, θ₅, θ₆]`: the coefficients of (7) as every evaluation of
    /// it uses them (a product by the reciprocal instead of a division per stage).
    eq7: [f64; 6],
    a: f64,
    limits: CommandLimits,
    name: String,
}

impl Unicycle {
    /// A unicycle with parameters `theta`, offset `a` \[m\] and command limits.
    ///
    /// # Errors
    /// θ₁ or θ₂ ≤ 0, a non-finite θ, `a = 0` or non-finite, invalid limits.
    pub fn new(theta: Theta, a: f64, limits: CommandLimits) -> Result<Self, ParameterError> {
        theta.validate("theta")?;
        require_finite("a", a)?;
        if a == 0.0 {
            return Err(ParameterError::new(
                "a",
                a,
                "the output point must be off the wheel axle (a ≠ 0): M(ψ) of (13) is singular at a = 0",
            ));
        }
        limits.validate("limits.")?;
        let [t1, t2, t3, t4, t5, t6] = theta.0;
        Ok(Self {
            theta,
            eq7: [1.0 / t1, 1.0 / t2, t3, t4, t5, t6],
            a,
            limits,
            name: "unicycle".into(),
        })
    }

    /// Sets the display name (e.g. the preset's).
    pub fn named(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// θ.
    pub fn theta(&self) -> &Theta {
        &self.theta
    }
    /// The offset a \[m\].
    pub fn a(&self) -> f64 {
        self.a
    }
    /// The coefficients of (7) as [`eq7_with`] takes them: `[1/θ₁, 1/θ₂, θ₃, θ₄, θ₅, θ₆]`
    /// (θ₁, θ₂ \[s\] > 0, so the reciprocals are finite).
    pub fn eq7_coefficients(&self) -> [f64; 6] {
        self.eq7
    }
}

impl StateSpace for Unicycle {
    fn name(&self) -> &str {
        &self.name
    }

    fn state_dim(&self) -> usize {
        5
    }
}

impl Dynamics for Unicycle {
    /// Eq. (7). `delta = [δx, δy, δψ, δu, δω]` (δψ is 0 in the paper).
    #[inline]
    fn derivative(&self, x: &[f64], cmd: Command, delta: &[f64], out: &mut [f64]) {
        let (s, c) = sin_cos_any(x[2]);
        let d = [delta[0], delta[1], delta[2], delta[3], delta[4]];
        out[..5].copy_from_slice(&eq7(self, s, c, x[3], x[4], cmd, d));
    }

    /// One RK4 step of (7) with δ = 0 and the command held, its four stages in registers:
    /// the same operations in the same order as the default (the same bits). Needs no
    /// scratch.
    #[inline]
    fn rk4_step_held(&self, state: &mut [f64], command: Command, h: f64, _scratch: &mut [f64]) {
        rk4_held(self, state, command, h);
    }

    /// One RK4 step of the whole fleet, δ = 0, commands held: groups of robots with their
    /// four stages in vector registers ([`fleet_rk4_groups`], the widest instruction set
    /// this CPU has);
    /// a group whose heading at some stage is beyond the fast `sin_cos`'s range robot by
    /// robot through [`rk4_step_held`](Dynamics::rk4_step_held). Bit for bit the stacked
    /// step (tested).
    #[inline]
    fn fleet_rk4_step(
        robots: &[Self],
        states: &mut [f64],
        commands: &[Command],
        h: f64,
        _scratch: &mut [f64],
    ) {
        dispatch!(
            Isa::detect(),
            fleet_rk4_groups,
            fleet_rk4_avx2,
            fleet_rk4_avx512,
            (robots, states, commands, h)
        )
    }

    /// Eq. (7) for the whole fleet in one pass over the stacked state, five entries per
    /// robot, bit for bit the per-robot loop (tested): groups of [`LANES`] robots are
    /// evaluated lane-wise ([`fleet_derivative_groups`]) with the widest instruction set
    /// this CPU has ([`Isa::detect`]); the last `n mod LANES` robots, and a group with a
    /// heading beyond the fast `sin_cos`'s range (`|ψ| ≥ 1e8` rad, or not finite), one at
    /// a time through [`derivative`](Dynamics::derivative).
    #[inline]
    fn fleet_derivative(
        robots: &[Self],
        states: &[f64],
        commands: &[Command],
        delta: &[f64],
        out: &mut [f64],
    ) {
        dispatch!(
            Isa::detect(),
            fleet_derivative_groups,
            fleet_derivative_avx2,
            fleet_derivative_avx512,
            (robots, states, commands, delta, out)
        )
    }
}

/// A robot that may be a [`Unicycle`]: what the unicycle's fleet kernels are generic
/// over, so that a fleet of [`AnyRobot`](crate::AnyRobot)s that are all unicycles runs
/// them as a fleet of `Unicycle`s does (no box, no virtual call per robot).
pub trait AsUnicycle {
    /// The unicycle, if this robot is one.
    fn as_unicycle(&self) -> Option<&Unicycle>;
}

impl AsUnicycle for Unicycle {
    #[inline(always)]
    fn as_unicycle(&self) -> Option<&Unicycle> {
        Some(self)
    }
}

/// Robot `i` of a fleet the kernels run on.
///
/// # Panics
/// If it is not a unicycle (the kernels' precondition: every robot is one).
#[inline(always)]
fn uni<U: AsUnicycle>(robots: &[U], i: usize) -> &Unicycle {
    robots[i]
        .as_unicycle()
        .expect("the unicycle's fleet kernels run on fleets of unicycles only")
}

/// The [`LANES`] robots of a fleet from `g` as unicycles (one check each, then plain
/// references).
///
/// # Panics
/// As [`uni`].
#[inline(always)]
fn group<U: AsUnicycle, const W: usize>(robots: &[U], g: usize) -> [&Unicycle; W] {
    // a plain loop: `array::from_fn` with a panicking closure was left out of line
    let r = &robots[g..g + W];
    let mut out = [uni(r, 0); W];
    for (j, o) in out.iter_mut().enumerate().skip(1) {
        *o = uni(r, j);
    }
    out
}

/// Eq. (7) for one robot with `sin ψ, cos ψ` given (`s`, `c`), forward and angular
/// velocities `u` [m/s], `w` [rad/s], the command held and the additive `δ`: `Ẋ`. The one
/// expression of the model every evaluation uses (per robot, lane-wise, in RK4 stages).
#[inline(always)]
fn eq7(r: &Unicycle, s: f64, c: f64, u: f64, w: f64, cmd: Command, d: [f64; 5]) -> [f64; 5] {
    eq7_with(&r.eq7, r.a, s, c, u, w, cmd.u_ref, cmd.w_ref, d)
}

/// Eq. (7) for one unicycle with `sin ψ, cos ψ` given (`s`, `c`), the coefficients
/// `p = [1/θ₁, 1/θ₂, θ₃, θ₄, θ₅, θ₆]` ([`Unicycle::eq7_coefficients`]), offset `a` \[m\],
/// velocities `u` [m/s], `w` [rad/s], the held command's `u_ref`, `ω_ref` and the
/// additive `δ` as numbers: `Ẋ = [ẋ, ẏ, ψ̇, u̇, ω̇]` with
/// `u̇ = (θ₃ω² − θ₄u + u_ref)·(1/θ₁)`, `ω̇ = (−θ₅uω − θ₆ω + ω_ref)·(1/θ₂)`. The
/// reciprocals are computed once per robot (θ₁, θ₂ > 0), not once per stage. The one
/// expression of (7) that every evaluation runs (per robot, lane-wise, in RK4 stages,
/// and in the benchmark's fused kernel).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn eq7_with(
    p: &[f64; 6],
    a: f64,
    s: f64,
    c: f64,
    u: f64,
    w: f64,
    u_ref: f64,
    w_ref: f64,
    d: [f64; 5],
) -> [f64; 5] {
    let [i1, i2, t3, t4, t5, t6] = *p;
    let (hx, hy) = body_to_world(s, c, u, a * w);
    [
        hx + d[0],
        hy + d[1],
        w + d[2],
        (t3 * w * w - t4 * u + u_ref) * i1 + d[3],
        (-t5 * u * w - t6 * w + w_ref) * i2 + d[4],
    ]
}

/// The robot of each lane of a group kernel: one robot for the whole group ([`One`],
/// whose parameters the kernel loads once and broadcasts) or one per lane (gathered
/// lane by lane).
trait Lanes {
    fn robot(&self, j: usize) -> &Unicycle;
}

/// One model for every lane of a group (see [`one_model`]).
struct One<'a>(&'a Unicycle);

impl Lanes for One<'_> {
    #[inline(always)]
    fn robot(&self, _: usize) -> &Unicycle {
        self.0
    }
}

impl<const W: usize> Lanes for [&Unicycle; W] {
    #[inline(always)]
    fn robot(&self, j: usize) -> &Unicycle {
        self[j]
    }
}

/// Whether the robots of a group have the same parameters θ and offset `a`, bit for bit
/// (and so the same coefficients of (7), which are computed from θ): the same robot (a
/// fleet sharing one model, as [`AnyRobot::fleet`] builds it: `W` pointer
/// comparisons), or equal numbers. The group's kernel then holds them as numbers
/// instead of a column per parameter. (θ, not the coefficients: two θ₁ may have the
/// same rounded 1/θ₁, and (14) takes θ₁ itself.)
///
/// [`AnyRobot::fleet`]: crate::AnyRobot::fleet
#[inline(always)]
fn one_model<const W: usize>(r: &[&Unicycle; W]) -> bool {
    let first = r[0];
    let same = |u: &&Unicycle| {
        u.a.to_bits() == first.a.to_bits()
            && (0..6).all(|k| u.theta.0[k].to_bits() == first.theta.0[k].to_bits())
    };
    r.iter().fold(true, |all, u| all & std::ptr::eq(*u, first)) || r.iter().all(same)
}

/// [`Dynamics::rk4_step_held`] of the unicycle: one RK4 step of (7) with δ = 0 and the
/// command held, written out (no closures, so it inlines into the group kernels).
///
/// # Panics
/// `state` shorter than 5.
#[inline(always)]
fn rk4_held(r: &Unicycle, state: &mut [f64], command: Command, h: f64) {
    #[inline(always)]
    fn f(r: &Unicycle, y: &[f64; 5], c: Command) -> [f64; 5] {
        let (s, co) = sin_cos_any(y[2]);
        eq7(r, s, co, y[3], y[4], c, [0.0; 5])
    }
    #[inline(always)]
    fn stage(x: &[f64; 5], k: &[f64; 5], step: f64) -> [f64; 5] {
        [
            x[0] + step * k[0],
            x[1] + step * k[1],
            x[2] + step * k[2],
            x[3] + step * k[3],
            x[4] + step * k[4],
        ]
    }
    let x: &mut [f64; 5] = (&mut state[..5]).try_into().expect("five states");
    let half = 0.5 * h;
    let k1 = f(r, x, command);
    let k2 = f(r, &stage(x, &k1, half), command);
    let k3 = f(r, &stage(x, &k2, half), command);
    let k4 = f(r, &stage(x, &k3, h), command);
    let w = h / 6.0;
    for k in 0..5 {
        x[k] += w * (k1[k] + 2.0 * (k2[k] + k3[k]) + k4[k]);
    }
}

/// One RK4 step (δ = 0, commands held) of a fleet of unicycles stacked `[x, y, ψ, u, ω]`
/// per robot: the whole groups of [`LANES`] robots in vector groups of `LANES / 2`, each
/// gathered into columns once, its four stages evaluated lane-wise (model (7), fast
/// `sin_cos`) and scattered back; the last `n mod LANES` robots the same way (the last
/// group padded with copies of its first robot, whose lanes are computed and dropped: a
/// scalar robot costs about as much as four lanes); a group whose heading at a stage is
/// `|ψ| ≥ 1e8` rad (or not finite) robot by robot ([`Dynamics::rk4_step_held`]). The same
/// operations in the same order as the stacked step, so the same bits. This is the
/// baseline build; the AVX2 build takes groups of `LANES / 2` as well and the AVX-512
/// build groups of `LANES` (one vector), the widths that ran fastest: with 16 vector
/// registers (baseline, AVX2) a group of 8 robots spilled its RK4 stages to memory
/// (1000 unicycles on AVX2: 20.5 ns per robot against 24.5).
///
/// # Panics
/// If `states` holds fewer than five values per robot or `commands` fewer than one.
#[inline(always)]
pub fn fleet_rk4_groups<U: AsUnicycle>(
    robots: &[U],
    states: &mut [f64],
    commands: &[Command],
    h: f64,
) {
    fleet_rk4_groups_by::<U, HALF>(robots, states, commands, h)
}

/// [`fleet_rk4_groups`] with the whole groups of [`LANES`] robots taken `G` at a time
/// (`G` divides `LANES`).
#[inline(always)]
pub(crate) fn fleet_rk4_groups_by<U: AsUnicycle, const G: usize>(
    robots: &[U],
    states: &mut [f64],
    commands: &[Command],
    h: f64,
) {
    const { assert!(G > 0 && LANES.is_multiple_of(G), "G divides LANES") };
    let n = robots.len();
    assert!(
        states.len() >= 5 * n && commands.len() >= n,
        "fleet_rk4_step: {n} robots need 5n states and n commands"
    );
    let whole = n - n % LANES;
    let each = |states: &mut [f64], robots_range: std::ops::Range<usize>| {
        for i in robots_range {
            rk4_held(
                uni(robots, i),
                &mut states[5 * i..5 * i + 5],
                commands[i],
                h,
            );
        }
    };
    for g in (0..whole).step_by(G) {
        let x = &mut states[5 * g..5 * (g + G)];
        let cols: [[f64; G]; 5] = std::array::from_fn(|k| column(x, k));
        let c = commands[g..g + G].try_into().expect("a whole group");
        let (out, ok) = rk4_lanes(group(robots, g), c, &cols, h);
        if ok {
            scatter(&out, x);
        } else {
            each(states, g..g + G);
        }
    }
    // the last n mod LANES robots in half-width groups, the last one padded with copies of
    // its first robot (lanes are independent: a lane's result does not depend on the
    // others) whose lanes are dropped
    let mut rest = whole;
    while rest < n {
        let k = (n - rest).min(HALF);
        let lane = |j: usize| half_lane(rest, k, j);
        let mut r = [uni(robots, rest); HALF];
        let mut c = [commands[rest]; HALF];
        let mut cols = [[0.0; HALF]; 5];
        for j in 0..HALF {
            r[j] = uni(robots, lane(j));
            c[j] = commands[lane(j)];
            for (m, col) in cols.iter_mut().enumerate() {
                col[j] = states[5 * lane(j) + m];
            }
        }
        let (out, ok) = rk4_lanes(r, &c, &cols, h);
        if ok {
            scatter(&out, &mut states[5 * rest..5 * (rest + k)]);
        } else {
            each(states, rest..rest + k);
        }
        rest += k;
    }
}

/// Robots per half-width group (the remainder of a fleet's groups of [`LANES`]).
pub(crate) const HALF: usize = LANES / 2;

isa_variants!(fleet_rk4_groups_by, fleet_rk4_avx2::<Unicycle, HALF>,
    fleet_rk4_avx512::<Unicycle, LANES>,
    (robots: &[Unicycle], states: &mut [f64], commands: &[Command], h: f64));

/// One classical RK4 step of length `h` \[s\] of (7) with δ = 0 and the command
/// `(u_ref, ω_ref)` held, for one unicycle with the coefficients `p` and offset `a` of
/// [`eq7_with`], from `x0 = [x, y, ψ, u, ω]` with `start = (sin ψ, cos ψ)` of `x0` given
/// (the caller may share it, as the benchmark's fused kernel shares it with (14)); the
/// other stages' `sin_cos` is [`fastmath::sin_cos`](formation_core::fastmath::sin_cos).
/// Returns the new state and whether every stage's heading was in that function's
/// range (`|ψ| < 1e8` rad, not NaN); outside it the state is not meaningful (take the
/// step with [`Dynamics::rk4_step_held`] instead). The one RK4 of (7) that the fleet's
/// lanes and the fused kernel run; the same operations in the same order as
/// [`Dynamics::rk4_step_held`] and the stacked step.
#[inline(always)]
pub fn rk4_with(
    p: &[f64; 6],
    a: f64,
    x0: [f64; 5],
    start: (f64, f64),
    command: (f64, f64),
    h: f64,
) -> ([f64; 5], bool) {
    /// `Ẋ` of (7) (δ = 0) at `y = [ψ, u, ω]` with `sin ψ, cos ψ` (x and y do not enter (7)).
    #[inline(always)]
    fn f(p: &[f64; 6], a: f64, sc: (f64, f64), y: [f64; 3], cmd: (f64, f64)) -> [f64; 5] {
        eq7_with(p, a, sc.0, sc.1, y[1], y[2], cmd.0, cmd.1, [0.0; 5])
    }
    /// `[ψ, u, ω]` of the stage `x0 + step · k`.
    #[inline(always)]
    fn stage(x0: [f64; 5], k: [f64; 5], step: f64) -> [f64; 3] {
        [
            x0[2] + step * k[2],
            x0[3] + step * k[3],
            x0[4] + step * k[4],
        ]
    }
    #[inline(always)]
    fn in_range(psi: f64) -> bool {
        psi.abs() < 1e8
    }
    let (half, w6) = (0.5 * h, h / 6.0);
    let y1 = [x0[2], x0[3], x0[4]];
    let k1 = f(p, a, start, y1, command);
    let y2 = stage(x0, k1, half);
    let k2 = f(p, a, sin_cos(y2[0]), y2, command);
    let y3 = stage(x0, k2, half);
    let k3 = f(p, a, sin_cos(y3[0]), y3, command);
    let y4 = stage(x0, k3, h);
    let k4 = f(p, a, sin_cos(y4[0]), y4, command);
    let ok = in_range(y1[0]) & in_range(y2[0]) & in_range(y3[0]) & in_range(y4[0]);
    let x1 = std::array::from_fn(|k| x0[k] + w6 * (k1[k] + 2.0 * (k2[k] + k3[k]) + k4[k]));
    (x1, ok)
}

/// The RK4 step of one group of `W` robots from the columns `x`: the new columns, and
/// false when a stage's heading leaves the fast `sin_cos`'s range (`|ψ| ≥ 1e8` rad, or
/// not finite), when they are not meaningful (the caller then takes the group's robots
/// one by one from their stacked states).
///
/// Written lane by lane: each lane's four stages are one expression over scalars, which
/// the compiler evaluates for all lanes at once with vector instructions (a little
/// faster than the stages as whole `[[f64; W]; 5]` arrays, which it stored between
/// stages). The same operations in the same order as [`rk4_held`] and the stacked step,
/// so the same bits; a stage's heading is checked after the lane has been computed (the
/// fast `sin_cos` returns a number for any input, and the group's result is then
/// dropped).
#[inline(always)]
fn rk4_lanes<const W: usize>(
    r: [&Unicycle; W],
    c: &[Command; W],
    x: &[[f64; W]; 5],
    h: f64,
) -> ([[f64; W]; 5], bool) {
    if one_model(&r) {
        rk4_lanes_with(&One(r[0]), c, x, h)
    } else {
        rk4_lanes_with(&r, c, x, h)
    }
}

/// [`rk4_lanes`] with the robot of each lane from `r`.
#[inline(always)]
fn rk4_lanes_with<const W: usize>(
    r: &impl Lanes,
    c: &[Command; W],
    x: &[[f64; W]; 5],
    h: f64,
) -> ([[f64; W]; 5], bool) {
    let mut out = [[0.0; W]; 5];
    let mut ok = [true; W];
    for j in 0..W {
        let x0: [f64; 5] = std::array::from_fn(|k| x[k][j]);
        let r = r.robot(j);
        let start = sin_cos(x0[2]);
        let x1;
        (x1, ok[j]) = rk4_with(&r.eq7, r.a, x0, start, (c[j].u_ref, c[j].w_ref), h);
        for k in 0..5 {
            out[k][j] = x1[k];
        }
    }
    (out, ok.iter().fold(true, |all, &o| all & o))
}

isa_variants!(fleet_derivative_groups::<Unicycle>, fleet_derivative_avx2, fleet_derivative_avx512,
    (robots: &[Unicycle], states: &[f64], commands: &[Command], delta: &[f64], out: &mut [f64]));

/// Eq. (7) for a fleet of unicycles, stacked `[x, y, ψ, u, ω]` per robot in `states`,
/// `delta` and `out`: whole groups of [`LANES`] robots lane by lane (gathered into
/// `[f64; LANES]` columns, which the compiler evaluates with vector instructions), the
/// rest robot by robot. The same operations in the same order as
/// [`Dynamics::derivative`], so the same bits.
///
/// # Panics
/// If `states`, `delta` or `out` hold fewer than five values per robot or `commands`
/// fewer than one per robot.
#[inline(always)]
pub fn fleet_derivative_groups<U: AsUnicycle>(
    robots: &[U],
    states: &[f64],
    commands: &[Command],
    delta: &[f64],
    out: &mut [f64],
) {
    let n = robots.len();
    assert!(
        states.len() >= 5 * n && delta.len() >= 5 * n && out.len() >= 5 * n && commands.len() >= n,
        "fleet_derivative: {n} robots need 5n states, deltas and outputs and n commands"
    );
    let one = |i: usize, out: &mut [f64]| {
        let rg = 5 * i..5 * i + 5;
        uni(robots, i).derivative(
            &states[rg.clone()],
            commands[i],
            &delta[rg.clone()],
            &mut out[rg],
        );
    };
    for span in Spans::<LANES>::new(n, states) {
        match span {
            Span::One(i) => one(i, out),
            // the derivative is not the sampled simulator's hot path: its remainder stays
            // robot by robot
            Span::Half { first, count, .. } => (first..first + count).for_each(|i| one(i, out)),
            Span::Group(g) => {
                let x = &states[5 * g..5 * (g + LANES)];
                let psi: Lane = column(x, 2);
                let d = &delta[5 * g..5 * (g + LANES)];
                let (r, c): ([&Unicycle; LANES], _) = (group(robots, g), &commands[g..g + LANES]);
                let mut o: [Lane; 5] = [[0.0; LANES]; 5];
                for j in 0..LANES {
                    let (s, co) = sin_cos(psi[j]);
                    let dj = std::array::from_fn(|k| d[5 * j + k]);
                    let v = eq7(r[j], s, co, x[5 * j + 3], x[5 * j + 4], c[j], dj);
                    for (k, ok) in o.iter_mut().enumerate() {
                        ok[j] = v[k];
                    }
                }
                scatter(&o, &mut out[5 * g..5 * (g + LANES)]);
            }
        }
    }
}

impl OutputLinearization for Unicycle {
    /// `h = (x, y)`, `ḣ = [u cos ψ − a ω sin ψ; u sin ψ + a ω cos ψ]` (12).
    #[inline]
    fn output(&self, x: &[f64]) -> Output {
        point_output(x, self.a)
    }

    /// Eq. (14): `[u_ref; ω_ref] = diag(θ₁, θ₂) M⁻¹(ψ) (υ − drift) + [−θ₃ω² + θ₄u; θ₅uω + θ₆ω]`
    /// with `M⁻¹ = [[cos ψ, sin ψ], [−sin ψ / a, cos ψ / a]]`. Exact for δ = 0.
    #[inline]
    fn linearizing_input(&self, x: &[f64], upsilon: Vector2<f64>) -> Command {
        let (s, c) = sin_cos_any(x[2]);
        let (u_ref, w_ref) = eq14_with(
            &self.theta.0,
            self.a,
            s,
            c,
            x[3],
            x[4],
            (upsilon.x, upsilon.y),
        );
        Command::new(u_ref, w_ref)
    }

    fn limits(&self) -> &CommandLimits {
        &self.limits
    }

    /// Eq. (12) for the whole fleet, in groups of [`LANES`] robots with the widest
    /// instruction set ([`fleet_outputs_groups`]); bit for bit the per-robot loop.
    #[inline]
    fn fleet_outputs(robots: &[Self], states: &[f64], xi: &mut [f64], xi_dot: &mut [f64]) {
        dispatch!(
            Isa::detect(),
            fleet_outputs_groups,
            fleet_outputs_avx2,
            fleet_outputs_avx512,
            (robots, states, xi, xi_dot)
        )
    }

    /// Eq. (14) for the whole fleet, in groups of [`LANES`] robots with the widest
    /// instruction set ([`fleet_linearizing_input_groups`]); bit for bit the per-robot
    /// loop.
    #[inline]
    fn fleet_linearizing_input(robots: &[Self], states: &[f64], mu: &[f64], out: &mut [Command]) {
        dispatch!(
            Isa::detect(),
            fleet_linearizing_input_groups,
            fleet_linearizing_input_avx2,
            fleet_linearizing_input_avx512,
            (robots, states, mu, out)
        )
    }
}

isa_variants!(fleet_outputs_groups::<Unicycle>, fleet_outputs_avx2, fleet_outputs_avx512,
    (robots: &[Unicycle], states: &[f64], xi: &mut [f64], xi_dot: &mut [f64]));
isa_variants!(fleet_linearizing_input_groups_by, fleet_linearizing_input_avx2::<Unicycle, HALF>,
    fleet_linearizing_input_avx512::<Unicycle, LANES>,
    (robots: &[Unicycle], states: &[f64], mu: &[f64], out: &mut [Command]));

/// Whether the headings `ψ` of the `G` robots from `g` in the stacked unicycle
/// states `x` are all within the fast [`sin_cos`]'s range (`|ψ| < 1e8` rad, finite);
/// if not, the caller takes those robots one at a time. (A test, not the headings: a
/// group of headings handed back through memory, stored lane by lane and loaded as a
/// vector, stalled the kernels' first load of it.)
#[inline(always)]
fn group_in_range<const G: usize>(x: &[f64], g: usize) -> bool {
    (0..G).fold(true, |all, j| all & (x[5 * (g + j) + 2].abs() < 1e8))
}

/// Entry `k` of each of the [`LANES`] robots of the stacked `x` (five per robot).
#[inline(always)]
fn column<const W: usize>(x: &[f64], k: usize) -> [f64; W] {
    std::array::from_fn(|j| x[5 * j + k])
}

/// The inverse of [`column`] for all five entries: the columns `cols` of a group of `W`
/// robots into the stacked `x` of its first `x.len() / 5` (at most `W`; a padded group's
/// extra lanes are dropped).
#[inline(always)]
fn scatter<const W: usize>(cols: &[[f64; W]; 5], x: &mut [f64]) {
    for (j, robot) in x.chunks_exact_mut(5).take(W).enumerate() {
        for (k, col) in cols.iter().enumerate() {
            robot[k] = col[j];
        }
    }
}

/// A piece of a fleet for the group kernels: a group of `G` robots (see [`Spans`]) from `g`,
/// `count ≤ HALF` robots of the fleet's remainder from `first` as a half-width group
/// padded with copies of robot `first` (whose lanes are computed and dropped), or one
/// robot. Every heading of a group is within the fast `sin_cos`'s range.
enum Span {
    Group(usize),
    Half { first: usize, count: usize },
    One(usize),
}

/// The robot of lane `j` of a [`Span::Half`]: `first + j` for the first `count` lanes,
/// `first` for the padding.
#[inline(always)]
fn half_lane(first: usize, count: usize, j: usize) -> usize {
    first + if j < count { j } else { 0 }
}

/// The fleet of `n` unicycles (stacked states `states`) in order: the whole groups of
/// [`LANES`] robots, `G` at a time (`G` divides `LANES`), each as a [`Span::Group`] when
/// [`group_in_range`] allows, else its robots one by one, and the last `n mod LANES`
/// robots in padded half-width groups
/// ([`Span::Half`], a scalar robot costing about as much as four lanes) when their
/// headings allow, else one by one. An iterator, not a callback,
/// so that a kernel's group code is compiled inside the kernel, with its instruction set
/// (a closure's body is a function of its own, compiled for the baseline).
struct Spans<'a, const G: usize> {
    states: &'a [f64],
    n: usize,
    whole: usize,
    next: usize,
    /// Robots of a group refused by [`group_in_range`] still to hand out one by one.
    single_until: usize,
}

impl<'a, const G: usize> Spans<'a, G> {
    #[inline(always)]
    fn new(n: usize, states: &'a [f64]) -> Self {
        Self {
            states,
            n,
            whole: n - n % LANES,
            next: 0,
            single_until: 0,
        }
    }
}

impl<const G: usize> Iterator for Spans<'_, G> {
    type Item = Span;

    #[inline(always)]
    fn next(&mut self) -> Option<Span> {
        let i = self.next;
        if i >= self.n {
            return None;
        }
        if i < self.single_until {
            self.next += 1;
            return Some(Span::One(i));
        }
        if i >= self.whole {
            let count = (self.n - i).min(HALF);
            let in_range = (0..HALF).fold(true, |all, j| {
                all & (self.states[5 * half_lane(i, count, j) + 2].abs() < 1e8)
            });
            if in_range {
                self.next += count;
                return Some(Span::Half { first: i, count });
            }
            self.single_until = i + count;
            self.next += 1;
            return Some(Span::One(i));
        }
        if group_in_range::<G>(self.states, i) {
            self.next += G;
            Some(Span::Group(i))
        } else {
            self.single_until = i + G;
            self.next += 1;
            Some(Span::One(i))
        }
    }
}

/// Eq. (12) for a fleet of unicycles (stacked `[x, y, ψ, u, ω]` per robot): `h` into
/// `xi`, `ḣ` into `xi_dot`, whole groups of [`LANES`] robots lane by lane and the last
/// `n mod LANES` in padded half-width groups (a group whose headings are
/// beyond the fast `sin_cos`'s range robot by robot), with the same operations as
/// [`point_output`] (the same bits).
///
/// # Panics
/// If `states` holds fewer than five values per robot or `xi`, `xi_dot` fewer than two.
#[inline(always)]
pub fn fleet_outputs_groups<U: AsUnicycle>(
    robots: &[U],
    states: &[f64],
    xi: &mut [f64],
    xi_dot: &mut [f64],
) {
    let n = robots.len();
    assert!(
        states.len() >= 5 * n && xi.len() >= 2 * n && xi_dot.len() >= 2 * n,
        "fleet_outputs: {n} robots need 5n states and 2n outputs"
    );
    for span in Spans::<LANES>::new(n, states) {
        match span {
            Span::One(i) => {
                let o = point_output(&states[5 * i..5 * i + 5], uni(robots, i).a);
                xi[2 * i..2 * i + 2].copy_from_slice(&[o.h.x, o.h.y]);
                xi_dot[2 * i..2 * i + 2].copy_from_slice(&[o.h_dot.x, o.h_dot.y]);
            }
            Span::Group(g) => {
                let x = &states[5 * g..5 * (g + LANES)];
                // gather, then compute on whole columns (which vectorizes), then scatter
                let (psi, u, w): (Lane, Lane, Lane) = (column(x, 2), column(x, 3), column(x, 4));
                let (hx, hy) = outputs_lanes(group(robots, g), psi, u, w);
                for j in 0..LANES {
                    xi[2 * (g + j)] = x[5 * j];
                    xi[2 * (g + j) + 1] = x[5 * j + 1];
                    xi_dot[2 * (g + j)] = hx[j];
                    xi_dot[2 * (g + j) + 1] = hy[j];
                }
            }
            Span::Half { first, count } => {
                let lane = |j| half_lane(first, count, j);
                let col =
                    |k: usize| -> [f64; HALF] { std::array::from_fn(|j| states[5 * lane(j) + k]) };
                let r = std::array::from_fn(|j| uni(robots, lane(j)));
                let (hx, hy) = outputs_lanes(r, col(2), col(3), col(4));
                for j in 0..count {
                    let i = first + j;
                    xi[2 * i] = states[5 * i];
                    xi[2 * i + 1] = states[5 * i + 1];
                    xi_dot[2 * i] = hx[j];
                    xi_dot[2 * i + 1] = hy[j];
                }
            }
        }
    }
}

/// `ḣ` of (12) for the robots `r` of `W` lanes from columns (headings `psi` in the fast
/// `sin_cos`'s range, velocities `u`, `w`), lane by lane with the operations of
/// [`point_output`] (which the compiler evaluates with vector instructions).
#[inline(always)]
fn outputs_lanes<const W: usize>(
    r: [&Unicycle; W],
    psi: [f64; W],
    u: [f64; W],
    w: [f64; W],
) -> ([f64; W], [f64; W]) {
    #[inline(always)]
    fn with<const W: usize>(
        r: &impl Lanes,
        psi: [f64; W],
        u: [f64; W],
        w: [f64; W],
    ) -> ([f64; W], [f64; W]) {
        let (mut hx, mut hy) = ([0.0; W], [0.0; W]);
        for j in 0..W {
            let (s, c) = sin_cos(psi[j]);
            (hx[j], hy[j]) = body_to_world(s, c, u[j], r.robot(j).a * w[j]);
        }
        (hx, hy)
    }
    if one_model(&r) {
        with(&One(r[0]), psi, u, w)
    } else {
        with(&r, psi, u, w)
    }
}

/// Eq. (14) for a fleet of unicycles (stacked `[x, y, ψ, u, ω]` per robot, `υ_i =
/// (mu[2i], mu[2i+1])`): the whole groups of [`LANES`] robots lane by lane, `LANES / 2`
/// at a time, and the last `n mod LANES` in padded half-width groups (a group whose
/// headings are beyond the fast `sin_cos`'s range robot by robot), with the same
/// operations as [`OutputLinearization::linearizing_input`] (the same bits). This is the
/// baseline build; the AVX2 build takes groups of `LANES / 2` as well and the AVX-512
/// build groups of `LANES`, the widths that ran fastest (1000 unicycles on AVX2: 6.9 ns
/// per robot against 8.0 in groups of 8; baseline 11.1 against 12.5).
///
/// # Panics
/// If `states` holds fewer than five values per robot, `mu` fewer than two or `out`
/// fewer than one.
#[inline(always)]
pub fn fleet_linearizing_input_groups<U: AsUnicycle>(
    robots: &[U],
    states: &[f64],
    mu: &[f64],
    out: &mut [Command],
) {
    fleet_linearizing_input_groups_by::<U, HALF>(robots, states, mu, out)
}

/// [`fleet_linearizing_input_groups`] with the whole groups of [`LANES`] robots taken
/// `G` at a time (`G` divides `LANES`).
#[inline(always)]
pub(crate) fn fleet_linearizing_input_groups_by<U: AsUnicycle, const G: usize>(
    robots: &[U],
    states: &[f64],
    mu: &[f64],
    out: &mut [Command],
) {
    const { assert!(G > 0 && LANES.is_multiple_of(G), "G divides LANES") };
    let n = robots.len();
    assert!(
        states.len() >= 5 * n && mu.len() >= 2 * n && out.len() >= n,
        "fleet_linearizing_input: {n} robots need 5n states, 2n accelerations and n commands"
    );
    for span in Spans::<G>::new(n, states) {
        match span {
            Span::One(i) => {
                let ups = Vector2::new(mu[2 * i], mu[2 * i + 1]);
                out[i] = uni(robots, i).linearizing_input(&states[5 * i..5 * i + 5], ups);
            }
            Span::Group(g) => {
                let x = &states[5 * g..5 * (g + G)];
                // gather, then compute on whole columns (which vectorizes), then scatter
                let m = &mu[2 * g..2 * (g + G)];
                let cols = LinearizingColumns::<G> {
                    psi: column(x, 2),
                    u: column(x, 3),
                    w: column(x, 4),
                    mx: std::array::from_fn(|j| m[2 * j]),
                    my: std::array::from_fn(|j| m[2 * j + 1]),
                };
                let (cu, cw) = linearizing_lanes(group(robots, g), &cols);
                for j in 0..G {
                    out[g + j] = Command::new(cu[j], cw[j]);
                }
            }
            Span::Half { first, count } => {
                let lane = |j| half_lane(first, count, j);
                let col =
                    |k: usize| -> [f64; HALF] { std::array::from_fn(|j| states[5 * lane(j) + k]) };
                let cols = LinearizingColumns {
                    psi: col(2),
                    u: col(3),
                    w: col(4),
                    mx: std::array::from_fn(|j| mu[2 * lane(j)]),
                    my: std::array::from_fn(|j| mu[2 * lane(j) + 1]),
                };
                let r = std::array::from_fn(|j| uni(robots, lane(j)));
                let (cu, cw) = linearizing_lanes(r, &cols);
                for j in 0..count {
                    out[first + j] = Command::new(cu[j], cw[j]);
                }
            }
        }
    }
}

/// The inputs of (14) for `W` robots as columns: headings (in the fast `sin_cos`'s
/// range), velocities and the accelerations `υ = (mx, my)`.
struct LinearizingColumns<const W: usize> {
    psi: [f64; W],
    u: [f64; W],
    w: [f64; W],
    mx: [f64; W],
    my: [f64; W],
}

/// Eq. (14) for the robots `r` of `W` lanes, lane by lane with the operations of
/// [`OutputLinearization::linearizing_input`] ([`point_accelerations`] inlined):
/// `(u_ref, ω_ref)` as columns.
#[inline(always)]
fn linearizing_lanes<const W: usize>(
    r: [&Unicycle; W],
    x: &LinearizingColumns<W>,
) -> ([f64; W], [f64; W]) {
    if one_model(&r) {
        linearizing_lanes_with(&One(r[0]), x)
    } else {
        linearizing_lanes_with(&r, x)
    }
}

/// [`linearizing_lanes`] with the robot of each lane from `r`.
#[inline(always)]
fn linearizing_lanes_with<const W: usize>(
    r: &impl Lanes,
    x: &LinearizingColumns<W>,
) -> ([f64; W], [f64; W]) {
    let (mut cu, mut cw) = ([0.0; W], [0.0; W]);
    for j in 0..W {
        let (s, c) = sin_cos(x.psi[j]);
        let r = r.robot(j);
        (cu[j], cw[j]) = eq14_with(&r.theta.0, r.a, s, c, x.u[j], x.w[j], (x.mx[j], x.my[j]));
    }
    (cu, cw)
}

impl TelemetryMap for Unicycle {
    fn telemetry(&self, x: &[f64]) -> Telemetry {
        unicycle_telemetry(x)
    }

    fn state_from_telemetry(&self, t: &Telemetry, out: &mut [f64]) {
        out[..5].copy_from_slice(&unicycle_state_of(t));
    }

    /// [`fleet_telemetry_unicycles`]: written in place, the same values as the loop.
    #[inline]
    fn fleet_telemetry(robots: &[Self], states: &[f64], out: &mut [Telemetry]) {
        fleet_telemetry_unicycles(robots.len(), states, out);
    }

    /// [`fleet_state_from_telemetry_unicycles`]: the same values as the loop.
    #[inline]
    fn fleet_state_from_telemetry(robots: &[Self], telemetry: &[Telemetry], out: &mut [f64]) {
        fleet_state_from_telemetry_unicycles(robots.len(), telemetry, out);
    }
}

/// The telemetry of `n` unicycles stacked `[x, y, ψ, u, ω]` in `states`, robot by robot
/// into `out` ([`unicycle_telemetry`], written in place: no per-robot call or copy
/// through the stack). The parameters play no part. Stops at the shorter slice.
#[inline]
pub fn fleet_telemetry_unicycles(n: usize, states: &[f64], out: &mut [Telemetry]) {
    for (x, tel) in states.chunks_exact(5).zip(out.iter_mut()).take(n) {
        *tel = unicycle_telemetry(x);
    }
}

/// The inverse of [`fleet_telemetry_unicycles`]: `[x, y, ψ, u, ω]` of each of the first
/// `n` telemetries into the stacked `out`. Stops at the shorter slice.
#[inline]
pub fn fleet_state_from_telemetry_unicycles(n: usize, telemetry: &[Telemetry], out: &mut [f64]) {
    for (t, x) in telemetry.iter().zip(out.chunks_exact_mut(5)).take(n) {
        x.copy_from_slice(&unicycle_state_of(t));
    }
}

/// The unicycle state `[x, y, ψ, u, ω]` of a telemetry (the inverse of
/// [`unicycle_telemetry`]; `v` is not part of the model).
#[inline]
pub(crate) fn unicycle_state_of(t: &Telemetry) -> [f64; 5] {
    [t.x, t.y, t.psi, t.u, t.w]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::preset;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    /// ḧ from the model: d/dt of ḣ(X) along Ẋ, by the chain rule on (12).
    fn h_ddot(r: &Unicycle, x: &[f64], cmd: Command) -> Vector2<f64> {
        let mut xd = [0.0; 5];
        r.derivative(x, cmd, &[0.0; 5], &mut xd);
        let (s, c) = x[2].sin_cos();
        let (u, w) = (x[3], x[4]);
        let (psid, ud, wd) = (xd[2], xd[3], xd[4]);
        let a = r.a();
        Vector2::new(
            ud * c - u * s * psid - a * wd * s - a * w * c * psid,
            ud * s + u * c * psid + a * wd * c - a * w * s * psid,
        )
    }

    proptest! {
        #[test]
        fn fleet_derivative_is_the_per_robot_loop_bit_for_bit(
            states in proptest::collection::vec(-20.0..20.0f64, 15),
            delta in proptest::collection::vec(-1.0..1.0f64, 15),
            cmds in proptest::collection::vec(-2.0..2.0f64, 6),
        ) {
            let robots: Vec<Unicycle> = ["pioneer3dx-camera", "pioneer3dx-no-laser", "khepera3"]
                .iter()
                .map(|n| preset(n).unwrap().robot(0.12).unwrap())
                .collect();
            let commands: Vec<Command> =
                cmds.chunks(2).map(|c| Command::new(c[0], c[1])).collect();
            let (mut fleet, mut each) = (vec![0.0; 15], vec![0.0; 15]);
            Unicycle::fleet_derivative(&robots, &states, &commands, &delta, &mut fleet);
            formation_core::fleet_derivative_loop(&robots, &states, &commands, &delta, &mut each);
            prop_assert_eq!(
                fleet.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                each.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
            // and the loop is the per-robot derivative
            let mut one = [0.0; 5];
            robots[1].derivative(&states[5..10], commands[1], &delta[5..10], &mut one);
            prop_assert_eq!(&each[5..10], &one[..]);
        }

        #[test]
        fn linearization_is_exact(psi in -10.0..10.0f64, u in -1.0..1.0f64, w in -2.0..2.0f64,
                                  vx in -3.0..3.0f64, vy in -3.0..3.0f64) {
            for name in ["pioneer3dx-camera", "pioneer3dx-no-laser", "khepera3"] {
                let r = preset(name).unwrap().robot(0.12).unwrap();
                let x = [0.3, -0.2, psi, u, w];
                let cmd = r.linearizing_input(&x, Vector2::new(vx, vy));
                let hdd = h_ddot(&r, &x, cmd);
                prop_assert!((hdd.x - vx).abs() < 1e-9 && (hdd.y - vy).abs() < 1e-9,
                    "{name}: ḧ = {hdd:?}, υ = ({vx}, {vy})");
            }
        }
    }

    #[test]
    fn shared_expressions_give_the_bits_of_the_robot_methods() {
        // rk4_with and eq14_with, which the fused kernel runs, against the per-robot
        // rk4_step_held_default (the stacked RK4 over `derivative`) and linearizing_input
        let r = preset("khepera3").unwrap().robot(0.07).unwrap();
        let mut scratch = vec![0.0; formation_core::HELD_RK4_SCRATCH * 5];
        for (k, psi) in [0.3, -2.9, 3.2, 40.0, -1e7].into_iter().enumerate() {
            let x0 = [
                0.5 - k as f64,
                0.1,
                psi,
                0.2 + 0.1 * k as f64,
                -0.7 + 0.3 * k as f64,
            ];
            let cmd = Command::new(0.15 - 0.05 * k as f64, 0.4 * k as f64 - 0.6);
            let mut want = x0;
            formation_core::robot_model::rk4_step_held_default(
                &r,
                &mut want,
                cmd,
                0.01,
                &mut scratch,
            );
            let start = sin_cos(psi);
            let (got, ok) = rk4_with(
                &r.eq7_coefficients(),
                r.a(),
                x0,
                start,
                (cmd.u_ref, cmd.w_ref),
                0.01,
            );
            assert!(ok, "ψ = {psi}");
            assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "ψ = {psi}");
            let ups = (0.3 * k as f64 - 0.5, 0.2);
            let want = r.linearizing_input(&x0, Vector2::new(ups.0, ups.1));
            let (u_ref, w_ref) =
                eq14_with(&r.theta().0, r.a(), start.0, start.1, x0[3], x0[4], ups);
            assert_eq!(
                (u_ref.to_bits(), w_ref.to_bits()),
                (want.u_ref.to_bits(), want.w_ref.to_bits())
            );
        }
        // a heading beyond the fast sin_cos's range at some stage is flagged
        for psi in [1e8, -2e9, f64::NAN] {
            let x0 = [0.0, 0.0, psi, 0.1, 0.2];
            let (_, ok) = rk4_with(
                &r.eq7_coefficients(),
                r.a(),
                x0,
                sin_cos(0.0),
                (0.0, 0.0),
                0.01,
            );
            assert!(!ok, "ψ = {psi}");
        }
    }

    #[test]
    fn rejects_bad_parameters() {
        let th = preset("pioneer3dx-camera").unwrap().theta;
        assert!(Unicycle::new(th, 0.0, CommandLimits::default()).is_err());
        let mut bad = th;
        bad.0[0] = -0.1;
        let e = Unicycle::new(bad, 0.12, CommandLimits::default()).unwrap_err();
        assert!(e.field.contains("θ1"), "{e}");
        bad = th;
        bad.0[1] = 0.0;
        assert!(Unicycle::new(bad, 0.12, CommandLimits::default()).is_err());
        bad = th;
        bad.0[4] = f64::NAN;
        assert!(Unicycle::new(bad, 0.12, CommandLimits::default()).is_err());
    }

    #[test]
    fn physical_parameters_give_theta() {
        // Independent recomputation of (8)-(9) for a made-up robot, term by term.
        let p = PhysicalParameters {
            m: 10.0,
            iz: 0.5,
            r: 0.1,
            rt: 0.1,
            d: 0.35,
            b: 0.05,
            ra: 0.7,
            ka: 0.02,
            kb: 0.02,
            ie: 0.001,
            be: 0.0005,
            kpt: 20.0,
            kdt: 0.5,
            kpr: 20.0,
            kdr: 0.5,
        };
        let th = p.theta().0;
        let rk: f64 = 0.7 / 0.02; // 35
        assert_relative_eq!(
            th[0],
            (rk * (10.0 * 0.1 * 0.1 + 0.002) + 2.0 * 0.1 * 0.5) / (2.0 * 0.1 * 20.0),
            epsilon = 1e-12
        );
        assert_relative_eq!(th[2], rk * 10.0 * 0.05 * 0.1 / 40.0, epsilon = 1e-12);
        assert_relative_eq!(
            th[3],
            rk * (0.02 * 0.02 / 0.7 + 0.0005) / (0.1 * 20.0) + 1.0,
            epsilon = 1e-12
        );
        assert_relative_eq!(
            th[4],
            rk * 10.0 * 0.05 * 0.1 / (0.35 * 20.0),
            epsilon = 1e-12
        );
        assert!(th[0] > 0.0 && th[1] > 0.0);
    }

    #[test]
    fn every_group_width_gives_the_bits_of_each_robot() {
        // the baseline and AVX2 builds take groups of LANES / 2 for the RK4 and (14), the
        // AVX-512 build groups of LANES; this machine's dispatch tests one of them, so each
        // width is run here in the baseline build, on fleets with every remainder, robots
        // of three models and one heading beyond the fast sin_cos's range
        let models: Vec<Unicycle> = ["pioneer3dx-camera", "pioneer3dx-no-laser", "khepera3"]
            .iter()
            .map(|n| preset(n).unwrap().robot(0.12).unwrap())
            .collect();
        for n in [1, 3, 4, 5, 8, 9, 12, 17, 21] {
            let robots: Vec<Unicycle> = (0..n).map(|i| models[i % 3].clone()).collect();
            let mut x0: Vec<f64> = (0..5 * n)
                .map(|k| ((k * 7 % 11) as f64 - 5.0) * 0.3)
                .collect();
            if n > 4 {
                x0[5 * 4 + 2] = 3e8;
            }
            let commands: Vec<Command> = (0..n)
                .map(|i| Command::new(0.1 * i as f64 - 0.5, 0.3 - 0.05 * i as f64))
                .collect();
            let mut want = x0.clone();
            for (i, r) in robots.iter().enumerate() {
                rk4_held(r, &mut want[5 * i..5 * i + 5], commands[i], 0.05);
            }
            let want: Vec<u64> = want.iter().map(|v| v.to_bits()).collect();
            let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            let mut half = x0.clone();
            fleet_rk4_groups(&robots, &mut half, &commands, 0.05);
            assert_eq!(bits(&half), want, "{n} robots, groups of LANES / 2");
            let mut whole = x0.clone();
            fleet_rk4_groups_by::<_, LANES>(&robots, &mut whole, &commands, 0.05);
            assert_eq!(bits(&whole), want, "{n} robots, groups of LANES");
            let mut two = x0.clone();
            fleet_rk4_groups_by::<_, 2>(&robots, &mut two, &commands, 0.05);
            assert_eq!(bits(&two), want, "{n} robots, groups of 2");
            // the linearizing input (14), which takes the same widths
            let mu: Vec<f64> = (0..2 * n).map(|k| 0.4 - 0.07 * k as f64).collect();
            let want: Vec<(u64, u64)> = robots
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let ups = Vector2::new(mu[2 * i], mu[2 * i + 1]);
                    let c = r.linearizing_input(&x0[5 * i..5 * i + 5], ups);
                    (c.u_ref.to_bits(), c.w_ref.to_bits())
                })
                .collect();
            let cmd_bits = |c: &[Command]| {
                c.iter()
                    .map(|c| (c.u_ref.to_bits(), c.w_ref.to_bits()))
                    .collect::<Vec<_>>()
            };
            let mut out = vec![Command::default(); n];
            fleet_linearizing_input_groups(&robots, &x0, &mu, &mut out);
            assert_eq!(
                cmd_bits(&out),
                want,
                "{n} robots, (14) in groups of LANES / 2"
            );
            fleet_linearizing_input_groups_by::<_, LANES>(&robots, &x0, &mu, &mut out);
            assert_eq!(cmd_bits(&out), want, "{n} robots, (14) in groups of LANES");
            fleet_linearizing_input_groups_by::<_, 2>(&robots, &x0, &mu, &mut out);
            assert_eq!(cmd_bits(&out), want, "{n} robots, (14) in groups of 2");
        }
    }

    #[test]
    fn one_model_is_bitwise_equality_of_the_parameters() {
        let r = preset("khepera3").unwrap().robot(0.07).unwrap();
        let copy = r.clone();
        assert!(one_model(&[&r; 4]), "the same robot");
        assert!(one_model(&[&r, &copy, &r, &copy]), "equal numbers");
        let other_a = preset("khepera3").unwrap().robot(0.08).unwrap();
        assert!(!one_model(&[&r, &r, &other_a, &r]), "another offset");
        let mut th = r.theta().0;
        th[5] = f64::from_bits(th[5].to_bits() + 1);
        let next = Unicycle::new(Theta(th), 0.07, *r.limits()).unwrap();
        assert!(
            !one_model(&[&r, &r, &r, &next]),
            "one coefficient one ulp apart"
        );
        // −0 and +0 are equal numbers but not the same bits: not one model
        let (mut zp, mut zm) = (r.theta().0, r.theta().0);
        (zp[2], zm[2]) = (0.0, -0.0);
        let plus = Unicycle::new(Theta(zp), 0.07, *r.limits()).unwrap();
        let minus = Unicycle::new(Theta(zm), 0.07, *r.limits()).unwrap();
        assert!(!one_model(&[&plus, &minus]));
    }

    #[test]
    fn paper_offset_bound() {
        // Section V: C_hd = 0.2 m/s, ω_max = 1.745 rad/s → a ≥ 0.1146 m; the paper uses 0.12 m.
        let a = min_offset_for_turn_rate(0.2, 1.745);
        assert_relative_eq!(a, 0.114613, epsilon = 1e-5);
        assert!(0.12 >= a);
    }
}
