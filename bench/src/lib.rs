//! `formation bench`: the closed loop of an n-robot chain, timed, on exactly the
//! workload of the project's numpy baseline `docs/bench/chain_numpy.py`, through the
//! fused kernel [`FastChain`] (the default) or the generic [`Simulator`]
//! (`formation bench --generic`, [`BenchPath::Generic`]).
//!
//! # Workload
//! Per step (dt = 0.01 s, control every step, zero-order hold): measure the robots'
//! states, form `z¹, z²` of the [`Chain`] map, the controller (31), the linearizing
//! input (14) of each [`Unicycle`], saturation `|u_ref| ≤ 0.75 m/s`,
//! `|ω_ref| ≤ 1.745 rad/s`, and one classical RK4 step of model (7). Desired
//! `x1d = 0.5 + 0.05 t`, `y1d = 0`, every link `d = 1.2 m`, `θ = π`; gains
//! `K1 = 0.25, K2 = 1` on `x1, y1` and on the bearings, `K1 = 0.36, K2 = 1.2` on the
//! distances. The robots start at rest at `x_i = 0.5 + 1.2 (i−1) + U(−0.3, 0.3)`,
//! `y_i = U(−0.3, 0.3)`, `ψ_i = U(−π, π)` (seed 7; the layout rule of the numpy script,
//! not its random numbers), and return there (with t = 0) every 6000 steps.
//!
//! # Fast path
//! [`FastChain`] runs this loop on structure-of-arrays state in blocks of [`BLOCK`]
//! robots, each a whole number of groups of [`LANES`]. It takes the library's [`Chain`]
//! and [`Unicycle`] and runs their own expressions of the mathematics, not copies: the
//! chain's per-link kernel [`LinkState`] for `z²` and `μ` (the same code as the chain's
//! hand-written `FormationMap::acceleration`), the unicycle's (14)
//! ([`eq14_with`]), the robot's [`CommandLimits::apply`] and the unicycle's RK4 of (7)
//! ([`rk4_with`], the step the generic path's fleet kernel takes lane by lane), and the
//! branch-free trigonometry of [`formation_core::fastmath`]. What is its own is the
//! order of work: two passes per block instead of one pass per capability, `sin ψ,
//! cos ψ` shared, and the workload's gains and desired values as numbers.
//! Every loop runs over whole groups (`[f64; LANES]`), which the compiler turns into
//! one vector instruction per operation with no scalar remainder; the state is padded
//! to a multiple of `LANES` with ghost robots after the last one (at the desired links,
//! at rest), which follow the chain but affect no real robot, since robot i's `μ` sums
//! only the links before it. They are not counted in `robot_steps_per_s`. `sin_cos ψ`
//! is evaluated once per robot per RK4 stage (stage 1 shares it with the controller);
//! `cos θ, sin θ` of a link are `Δx/d, Δy/d`, and the wrapped bearing error is one
//! `atan2`. `μ` is a prefix sum over the links: one thread does each block in one pass
//! (links, then μ and the integration). With K threads the robots are split into K
//! parts, one scoped thread each for the whole run: a first pass stores each robot's
//! link term and publishes the part's sum, a spin barrier, a second pass adds the
//! sums of the parts before and integrates, each part publishes its first robot's new
//! state for its neighbour's last link, and a second barrier ends the step. The test
//! `fast_path_matches_library_simulator` checks the fast path against [`Simulator`]
//! with the generic controller, on one and several threads.

/// The branch-free trigonometry the fused kernel shares with the robot models and maps.
pub use formation_core::fastmath as lanes;

use crossbeam_utils::Backoff;
use formation_core::{
    CentralizedController, Command, CommandLimits, ControlMode, FormationMap, Gains, NoObserver,
    OutputLinearization, ParameterError, PerComponent, Profile, SimConfig, Simulator, wrap_to_pi,
};
use formations::{AnyFormation, Chain, LinkState};
use robots::unicycle::{body_to_world, eq14_with, rk4_with};
use robots::{AnyRobot, Unicycle, preset};
use serde::Serialize;
use std::f64::consts::PI;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Instant;

/// Robots per block of the fast path (fits the block's scratch in L1).
pub const BLOCK: usize = 256;
/// Robots per group of the kernels (one AVX-512 vector of `f64`, two AVX2 vectors); the
/// state is padded with ghost robots to a multiple of it.
pub use formation_core::simd::{Isa, LANES};
use formation_core::simd::{Lane, load, store};
use formation_core::{dispatch, isa_variants};
/// The state returns to the initial layout every this many steps (60 s simulated).
pub const RESET_EVERY: usize = 6000;
/// Integration and control step \[s\].
pub const DT: f64 = 0.01;

/// Most robots `formation bench` simulates (about 150 MB of state and scratch).
pub const MAX_ROBOTS: usize = 1_000_000;
/// Most steps `formation bench` times.
pub const MAX_STEPS: usize = 100_000_000;
/// Most robot-steps (`robots × steps`) one benchmark may take: a few minutes at worst.
pub const MAX_ROBOT_STEPS: u64 = 10_000_000_000;
/// Most worker threads `--threads` may ask for. More threads than robot blocks
/// ([`BLOCK`]) are never started: the count in use is then reduced, with a notice.
pub const MAX_THREADS: usize = 256;

/// The benchmark's parameters: gains, desired values, limits (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workload {
    /// K1, K2 on x1 and y1 [1/s², 1/s].
    pub pos: (f64, f64),
    /// K1, K2 on each link distance.
    pub dist: (f64, f64),
    /// K1, K2 on each link bearing.
    pub bearing: (f64, f64),
    /// Desired link distance \[m\].
    pub d: f64,
    /// Desired link bearing \[rad\].
    pub theta: f64,
    /// `x1d = x0 + vx t` [m, m/s].
    pub x0: f64,
    /// Speed of x1d [m/s].
    pub vx: f64,
    /// `|u_ref|` limit [m/s].
    pub u_max: f64,
    /// `|ω_ref|` limit [rad/s].
    pub w_max: f64,
}

impl Default for Workload {
    fn default() -> Self {
        Self {
            pos: (0.25, 1.0),
            dist: (0.36, 1.2),
            bearing: (0.25, 1.0),
            d: 1.2,
            theta: PI,
            x0: 0.5,
            vx: 0.05,
            u_max: 0.75,
            w_max: 1.745,
        }
    }
}

impl Workload {
    /// K1 and K2 as the library's diagonal gains for an n-chain `[x1, y1, d, θ, …]`.
    pub fn gains(&self, n: usize) -> (Gains, Gains) {
        let mut k1 = vec![self.pos.0, self.pos.0];
        let mut k2 = vec![self.pos.1, self.pos.1];
        for _ in 1..n {
            k1.extend([self.dist.0, self.bearing.0]);
            k2.extend([self.dist.1, self.bearing.1]);
        }
        (Gains::Diagonal(k1), Gains::Diagonal(k2))
    }

    /// The desired trajectory as the library's per-component profiles.
    pub fn desired(&self, n: usize) -> PerComponent {
        let mut p = vec![
            Profile::ConstantRate {
                value: self.x0,
                rate: self.vx,
            },
            Profile::ConstantRate {
                value: 0.0,
                rate: 0.0,
            },
        ];
        for _ in 1..n {
            p.push(Profile::ConstantRate {
                value: self.d,
                rate: 0.0,
            });
            p.push(Profile::ConstantRate {
                value: self.theta,
                rate: 0.0,
            });
        }
        PerComponent(p)
    }
}

/// The paper's robot: Pioneer 3-DX (camera θ), `a = 0.12 m`, speed limits only.
pub fn bench_robot(w: &Workload) -> Unicycle {
    let th = preset("pioneer3dx-camera")
        .expect("the preset exists")
        .theta;
    Unicycle::new(th, 0.12, CommandLimits::speeds(w.u_max, w.w_max))
        .expect("the paper's robot is valid")
}

/// SplitMix64: a seeded uniform generator for the initial layout.
struct SplitMix(u64);
impl SplitMix {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        lo + (hi - lo) * ((z >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// The initial layout (module docs): stacked `[x, y, ψ, u, ω]` per robot.
pub fn initial_layout(n: usize, w: &Workload) -> Vec<f64> {
    let mut rng = SplitMix(7);
    let pert = 0.3;
    let xs: Vec<f64> = (0..n)
        .map(|i| w.x0 + w.d * i as f64 + rng.uniform(-pert, pert))
        .collect();
    let ys: Vec<f64> = (0..n).map(|_| rng.uniform(-pert, pert)).collect();
    let ps: Vec<f64> = (0..n).map(|_| rng.uniform(-PI, PI)).collect();
    (0..n)
        .flat_map(|i| [xs[i], ys[i], ps[i], 0.0, 0.0])
        .collect()
}

/// Structure-of-arrays fleet state.
#[derive(Debug, Clone, PartialEq)]
pub struct Soa {
    /// x of h \[m\].
    pub x: Vec<f64>,
    /// y of h \[m\].
    pub y: Vec<f64>,
    /// Heading ψ \[rad\].
    pub psi: Vec<f64>,
    /// Forward velocity [m/s].
    pub u: Vec<f64>,
    /// Angular velocity [rad/s].
    pub w: Vec<f64>,
}

impl Soa {
    /// From stacked `[x, y, ψ, u, ω]` per robot.
    pub fn from_stacked(s: &[f64]) -> Self {
        let col = |k: usize| s.chunks_exact(5).map(|r| r[k]).collect::<Vec<_>>();
        Self {
            x: col(0),
            y: col(1),
            psi: col(2),
            u: col(3),
            w: col(4),
        }
    }
    /// To stacked `[x, y, ψ, u, ω]` per robot.
    pub fn to_stacked(&self) -> Vec<f64> {
        (0..self.x.len())
            .flat_map(|i| [self.x[i], self.y[i], self.psi[i], self.u[i], self.w[i]])
            .collect()
    }
    fn len(&self) -> usize {
        self.x.len()
    }
}

/// Constants of the fast path's kernels (the workload, the robot), built once.
#[derive(Debug, Clone, Copy)]
struct Ctx {
    a: f64,
    th: [f64; 6],
    /// The coefficients of (7) ([`Unicycle::eq7_coefficients`]).
    eq7: [f64; 6],
    k1p: f64,
    k2p: f64,
    x0: f64,
    vx: f64,
    k1d: f64,
    k2d: f64,
    k1t: f64,
    k2t: f64,
    d_des: f64,
    sin_td: f64,
    cos_td: f64,
    /// The robot's own limits, applied as the generic path's actuator applies them.
    limits: CommandLimits,
    dt: f64,
}

/// The robot after a block: its point `h` \[m\] and `ḣ` [m/s].
#[derive(Debug, Clone, Copy)]
struct Next {
    x: f64,
    y: f64,
    hx: f64,
    hy: f64,
}

impl Ctx {
    fn new(robot: &Unicycle, w: &Workload) -> Self {
        let th = robot.theta().0;
        let a = robot.a();
        let (sin_td, cos_td) = lanes::sin_cos(w.theta);
        Self {
            a,
            th,
            eq7: robot.eq7_coefficients(),
            k1p: w.pos.0,
            k2p: w.pos.1,
            x0: w.x0,
            vx: w.vx,
            k1d: w.dist.0,
            k2d: w.dist.1,
            k1t: w.bearing.0,
            k2t: w.bearing.1,
            d_des: w.d,
            sin_td,
            cos_td,
            limits: *robot.limits(),
            dt: DT,
        }
    }

    /// `sin ψ, cos ψ` and the output point's velocity `ḣ` of (12)-(13) [m/s].
    #[inline(always)]
    fn h_dot(&self, psi: f64, u: f64, w: f64) -> (f64, f64, f64, f64) {
        let (s, c) = lanes::sin_cos(psi);
        let (hx, hy) = body_to_world(s, c, u, self.a * w);
        (s, c, hx, hy)
    }

    /// The robot `[x, y, ψ, u, ω]` as the next robot of a block.
    #[inline(always)]
    fn next_of(&self, r: [f64; 5]) -> Next {
        let (_, _, hx, hy) = self.h_dot(r[2], r[3], r[4]);
        Next {
            x: r[0],
            y: r[1],
            hx,
            hy,
        }
    }

    /// After the last robot (at `(x, y)` with `ḣ`): a sentinel exactly at the desired
    /// link and with the same `ḣ`, so that the last group's extra link is well defined
    /// (its term is dropped).
    #[inline(always)]
    fn sentinel(&self, x: f64, y: f64, hx: f64, hy: f64) -> Next {
        Next {
            x: x - self.d_des * self.cos_td,
            y: y - self.d_des * self.sin_td,
            hx,
            hy,
        }
    }

    /// Robot 1's `r = K1 z̃¹ + K2 z̃² (+ ż²_d = 0)` on `x1, y1` at time `t` [m/s²].
    #[inline(always)]
    fn r1(&self, t: f64, x: f64, y: f64, hx: f64, hy: f64) -> (f64, f64) {
        (
            self.k1p * (self.x0 + self.vx * t - x) + self.k2p * (self.vx - hx),
            self.k1p * (0.0 - y) + self.k2p * (0.0 - hy),
        )
    }

    /// One link's term of `μ = J̄ r + J̄̇ z²` (the chain's per-link kernel): the link
    /// from the robot at `h` to the next at `h − (dx, dy)`, with `ḣ` difference
    /// `(dvx, dvy)`. The wrapped bearing error is `wrap(θd − θ) = atan2(sin(θd − θ),
    /// cos(θd − θ))` with `cos θ = Δx/d`, `sin θ = Δy/d`. Units: m/s².
    #[inline(always)]
    fn link_term(&self, dx: f64, dy: f64, dvx: f64, dvy: f64) -> (f64, f64) {
        let l = LinkState::new(dx, dy, dvx, dvy);
        let e_th = lanes::atan2(
            self.sin_td * l.cos - self.cos_td * l.sin,
            self.cos_td * l.cos + self.sin_td * l.sin,
        );
        let r_d = self.k1d * (self.d_des - l.d) - self.k2d * l.d_dot;
        let r_t = self.k1t * e_th - self.k2t * l.theta_dot;
        l.acceleration(r_d, r_t)
    }

    /// One robot: (14) from its `μ`, the robot's limits, one RK4 step of (7), with the
    /// robot models' own expressions ([`eq14_with`], [`CommandLimits::apply`],
    /// [`rk4_with`]) and `sin ψ, cos ψ` shared by (14) and the first RK4 stage. `r` is
    /// `[x, y, ψ, u, ω]`, updated in place.
    #[inline(always)]
    fn advance(&self, mux: f64, muy: f64, s: f64, c: f64, r: &mut [f64; 5]) {
        let (u_ref, w_ref) = eq14_with(&self.th, self.a, s, c, r[3], r[4], (mux, muy));
        let (cmd, _) = self.limits.apply(Command::new(u_ref, w_ref), None, self.dt);
        (*r, _) = rk4_with(
            &self.eq7,
            self.a,
            *r,
            (s, c),
            (cmd.u_ref, cmd.w_ref),
            self.dt,
        );
    }
}

/// Read-only columns `[x, y, ψ, u, ω]` of some robots.
#[derive(Clone, Copy)]
struct Cols<'a> {
    x: &'a [f64],
    y: &'a [f64],
    psi: &'a [f64],
    u: &'a [f64],
    w: &'a [f64],
}

impl<'a> Cols<'a> {
    fn of(s: &'a Soa) -> Self {
        Self {
            x: &s.x,
            y: &s.y,
            psi: &s.psi,
            u: &s.u,
            w: &s.w,
        }
    }
    fn robot(&self, i: usize) -> [f64; 5] {
        [self.x[i], self.y[i], self.psi[i], self.u[i], self.w[i]]
    }
    fn sub(&self, lo: usize, hi: usize) -> Self {
        Self {
            x: &self.x[lo..hi],
            y: &self.y[lo..hi],
            psi: &self.psi[lo..hi],
            u: &self.u[lo..hi],
            w: &self.w[lo..hi],
        }
    }
}

/// Mutable columns `[x, y, ψ, u, ω]` of some robots.
struct ColsMut<'a> {
    x: &'a mut [f64],
    y: &'a mut [f64],
    psi: &'a mut [f64],
    u: &'a mut [f64],
    w: &'a mut [f64],
}

impl<'a> ColsMut<'a> {
    fn of(s: &'a mut Soa) -> Self {
        Self {
            x: &mut s.x,
            y: &mut s.y,
            psi: &mut s.psi,
            u: &mut s.u,
            w: &mut s.w,
        }
    }
    fn len(&self) -> usize {
        self.x.len()
    }
    fn view(&self) -> Cols<'_> {
        Cols {
            x: self.x,
            y: self.y,
            psi: self.psi,
            u: self.u,
            w: self.w,
        }
    }
    fn sub(&mut self, lo: usize, hi: usize) -> ColsMut<'_> {
        ColsMut {
            x: &mut self.x[lo..hi],
            y: &mut self.y[lo..hi],
            psi: &mut self.psi[lo..hi],
            u: &mut self.u[lo..hi],
            w: &mut self.w[lo..hi],
        }
    }
    fn split_at(self, mid: usize) -> (ColsMut<'a>, ColsMut<'a>) {
        let (x0, x1) = self.x.split_at_mut(mid);
        let (y0, y1) = self.y.split_at_mut(mid);
        let (p0, p1) = self.psi.split_at_mut(mid);
        let (u0, u1) = self.u.split_at_mut(mid);
        let (w0, w1) = self.w.split_at_mut(mid);
        (
            ColsMut {
                x: x0,
                y: y0,
                psi: p0,
                u: u0,
                w: w0,
            },
            ColsMut {
                x: x1,
                y: y1,
                psi: p1,
                u: u1,
                w: w1,
            },
        )
    }
    fn copy_from(&mut self, src: Cols<'_>) {
        self.x.copy_from_slice(src.x);
        self.y.copy_from_slice(src.y);
        self.psi.copy_from_slice(src.psi);
        self.u.copy_from_slice(src.u);
        self.w.copy_from_slice(src.w);
    }
}

/// Per robot: `sin ψ, cos ψ` and the link term `(a_x, a_y)` to the next robot.
struct Terms<'a> {
    sn: &'a mut [f64],
    cs: &'a mut [f64],
    ax: &'a mut [f64],
    ay: &'a mut [f64],
}

impl Terms<'_> {
    fn sub(&mut self, lo: usize, hi: usize) -> Terms<'_> {
        Terms {
            sn: &mut self.sn[lo..hi],
            cs: &mut self.cs[lo..hi],
            ax: &mut self.ax[lo..hi],
            ay: &mut self.ay[lo..hi],
        }
    }
}

/// Read-only [`Terms`].
#[derive(Clone, Copy)]
struct TermsRef<'a> {
    sn: &'a [f64],
    cs: &'a [f64],
    ax: &'a [f64],
    ay: &'a [f64],
}

impl<'a> TermsRef<'a> {
    fn sub(&self, lo: usize, hi: usize) -> TermsRef<'a> {
        TermsRef {
            sn: &self.sn[lo..hi],
            cs: &self.cs[lo..hi],
            ax: &self.ax[lo..hi],
            ay: &self.ay[lo..hi],
        }
    }
}

impl Terms<'_> {
    fn view(&self) -> TermsRef<'_> {
        TermsRef {
            sn: self.sn,
            cs: self.cs,
            ax: self.ax,
            ay: self.ay,
        }
    }
}

/// Per-robot scratch of a whole part (the multi-threaded path).
#[derive(Debug, Clone, Default)]
struct Scratch {
    sn: Vec<f64>,
    cs: Vec<f64>,
    ax: Vec<f64>,
    ay: Vec<f64>,
}

impl Scratch {
    fn new(n: usize) -> Self {
        let v = || vec![0.0; n];
        Self {
            sn: v(),
            cs: v(),
            ax: v(),
            ay: v(),
        }
    }
    fn terms(&mut self) -> Terms<'_> {
        Terms {
            sn: &mut self.sn,
            cs: &mut self.cs,
            ax: &mut self.ax,
            ay: &mut self.ay,
        }
    }
}

/// Scratch of one block, allocated once per thread: `ḣ` of the block's robots and the
/// next robot, and the block's terms on the one-thread path.
#[derive(Debug, Clone)]
struct Buf {
    hx: Vec<f64>,
    hy: Vec<f64>,
    terms: Scratch,
}

impl Buf {
    fn new() -> Self {
        Self {
            hx: vec![0.0; BLOCK + 1],
            hy: vec![0.0; BLOCK + 1],
            terms: Scratch::new(BLOCK),
        }
    }
}

/// Phase A of one block (a whole number of groups): `sin_cos ψ` and `ḣ` of each robot,
/// then each robot's link term to the next robot (`next` after the block's last, or
/// [`Ctx::sentinel`] after the last robot).
/// Returns the sum of the block's link terms.
#[inline(always)]
fn links_block(
    ctx: &Ctx,
    st: Cols<'_>,
    next: Option<Next>,
    hx: &mut [f64],
    hy: &mut [f64],
    out: Terms<'_>,
) -> (f64, f64) {
    let m = st.x.len();
    debug_assert!(m.is_multiple_of(LANES) && m > 0 && hx.len() > m);
    for g in (0..m).step_by(LANES) {
        let (p, u, w) = (load(st.psi, g), load(st.u, g), load(st.w, g));
        let (mut s4, mut c4, mut hx4, mut hy4) =
            ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
        for j in 0..LANES {
            (s4[j], c4[j], hx4[j], hy4[j]) = ctx.h_dot(p[j], u[j], w[j]);
        }
        store(out.sn, g, &s4);
        store(out.cs, g, &c4);
        store(hx, g, &hx4);
        store(hy, g, &hy4);
    }
    let next = next.unwrap_or_else(|| ctx.sentinel(st.x[m - 1], st.y[m - 1], hx[m - 1], hy[m - 1]));
    hx[m] = next.hx;
    hy[m] = next.hy;
    let (mut sx, mut sy) = (0.0, 0.0);
    for g in (0..m).step_by(LANES) {
        let (x0, y0) = (load(st.x, g), load(st.y, g));
        let (x1, y1) = if g + LANES < m {
            (load(st.x, g + 1), load(st.y, g + 1))
        } else {
            // the last group's last link reaches the next robot
            let (mut x1, mut y1) = ([next.x; LANES], [next.y; LANES]);
            x1[..LANES - 1].copy_from_slice(&st.x[g + 1..m]);
            y1[..LANES - 1].copy_from_slice(&st.y[g + 1..m]);
            (x1, y1)
        };
        let (hx0, hy0, hx1, hy1) = (load(hx, g), load(hy, g), load(hx, g + 1), load(hy, g + 1));
        let (mut ax4, mut ay4) = ([0.0; LANES], [0.0; LANES]);
        for j in 0..LANES {
            (ax4[j], ay4[j]) = ctx.link_term(
                x0[j] - x1[j],
                y0[j] - y1[j],
                hx0[j] - hx1[j],
                hy0[j] - hy1[j],
            );
        }
        store(out.ax, g, &ax4);
        store(out.ay, g, &ay4);
        sx += lane_sum(&ax4);
        sy += lane_sum(&ay4);
    }
    (sx, sy)
}

/// Phase C of one block: each robot's `μ` (the carry plus the link terms before it,
/// a prefix sum), (14), saturation, one RK4 step of (7). Returns the carry after the
/// block's last link.
#[inline(always)]
fn advance_block(ctx: &Ctx, carry: (f64, f64), terms: TermsRef<'_>, st: ColsMut<'_>) -> (f64, f64) {
    let m = st.x.len();
    debug_assert!(m.is_multiple_of(LANES));
    let (mut cx, mut cy) = carry;
    for g in (0..m).step_by(LANES) {
        let (ax, ay) = (load(terms.ax, g), load(terms.ay, g));
        let (mut mux, mut muy) = ([0.0; LANES], [0.0; LANES]);
        for j in 0..LANES {
            (mux[j], muy[j]) = (cx, cy);
            cx += ax[j];
            cy += ay[j];
        }
        let (s, c) = (load(terms.sn, g), load(terms.cs, g));
        let mut r = [
            load(st.x, g),
            load(st.y, g),
            load(st.psi, g),
            load(st.u, g),
            load(st.w, g),
        ];
        for j in 0..LANES {
            let mut rj = [r[0][j], r[1][j], r[2][j], r[3][j], r[4][j]];
            ctx.advance(mux[j], muy[j], s[j], c[j], &mut rj);
            for k in 0..5 {
                r[k][j] = rj[k];
            }
        }
        store(st.x, g, &r[0]);
        store(st.y, g, &r[1]);
        store(st.psi, g, &r[2]);
        store(st.u, g, &r[3]);
        store(st.w, g, &r[4]);
    }
    (cx, cy)
}

/// The sum of a group's lanes, pairwise (a tree the compiler keeps in registers).
#[inline(always)]
fn lane_sum(v: &Lane) -> f64 {
    let mut w = *v;
    let mut width = LANES;
    while width > 1 {
        width /= 2;
        for j in 0..width {
            w[j] += w[j + width];
        }
    }
    w[0]
}

/// One step, one thread, at time `t`: each block in one pass (phase A, phase C), so
/// that its scratch stays in L1.
#[inline(always)]
fn step_serial(ctx: &Ctx, t: f64, mut st: ColsMut<'_>, buf: &mut Buf) {
    let n = st.len();
    let mut carry = None;
    let mut lo = 0;
    while lo < n {
        let hi = (lo + BLOCK).min(n);
        let m = hi - lo;
        let next = (hi < n).then(|| ctx.next_of(st.view().robot(hi)));
        let Buf { hx, hy, terms } = buf;
        let mut terms = terms.terms();
        links_block(ctx, st.view().sub(lo, hi), next, hx, hy, terms.sub(0, m));
        let c = carry.unwrap_or_else(|| ctx.r1(t, st.x[0], st.y[0], hx[0], hy[0]));
        carry = Some(advance_block(
            ctx,
            c,
            terms.view().sub(0, m),
            st.sub(lo, hi),
        ));
        lo = hi;
    }
}

isa_variants!(step_serial, step_serial_avx2, step_serial_avx512,
    (ctx: &Ctx, t: f64, st: ColsMut<'_>, buf: &mut Buf));

/// Pass 1 over one part (block by block): the terms of its robots, the sum of its link
/// terms, and its first robot's `ḣ`.
#[inline(always)]
fn pass1(
    ctx: &Ctx,
    st: Cols<'_>,
    next: Option<Next>,
    mut out: Terms<'_>,
    buf: &mut Buf,
) -> ((f64, f64), (f64, f64)) {
    let n = st.x.len();
    let (mut sx, mut sy) = (0.0, 0.0);
    let mut h0 = (0.0, 0.0);
    let mut lo = 0;
    while lo < n {
        let hi = (lo + BLOCK).min(n);
        let nx = if hi < n {
            Some(ctx.next_of(st.robot(hi)))
        } else {
            next
        };
        let (a, b) = links_block(
            ctx,
            st.sub(lo, hi),
            nx,
            &mut buf.hx,
            &mut buf.hy,
            out.sub(lo, hi),
        );
        if lo == 0 {
            h0 = (buf.hx[0], buf.hy[0]);
        }
        sx += a;
        sy += b;
        lo = hi;
    }
    ((sx, sy), h0)
}

isa_variants!(pass1, pass1_avx2, pass1_avx512,
    (ctx: &Ctx, st: Cols<'_>, next: Option<Next>, out: Terms<'_>, buf: &mut Buf)
    -> ((f64, f64), (f64, f64)));

/// Pass 2 over one part: μ from the part's carry, (14), saturation, RK4.
#[inline(always)]
fn pass2(ctx: &Ctx, carry: (f64, f64), terms: TermsRef<'_>, mut st: ColsMut<'_>) {
    let n = st.len();
    let mut c = carry;
    let mut lo = 0;
    while lo < n {
        let hi = (lo + BLOCK).min(n);
        c = advance_block(ctx, c, terms.sub(lo, hi), st.sub(lo, hi));
        lo = hi;
    }
}

isa_variants!(pass2, pass2_avx2, pass2_avx512,
    (ctx: &Ctx, carry: (f64, f64), terms: TermsRef<'_>, st: ColsMut<'_>));

/// A sense-counting barrier that spins (then yields, `crossbeam_utils::Backoff`)
/// instead of sleeping: a step of a part takes tens of microseconds, and waking a
/// sleeping thread in this VM costs about as much.
struct SpinBarrier {
    n: usize,
    count: AtomicUsize,
    generation: AtomicUsize,
}

impl SpinBarrier {
    fn new(n: usize) -> Self {
        Self {
            n,
            count: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
        }
    }
    /// Returns when all `n` threads have called it; everything written before the
    /// call by any of them is visible after it to all.
    fn wait(&self) {
        let generation = self.generation.load(Ordering::Acquire);
        if self.count.fetch_add(1, Ordering::AcqRel) + 1 == self.n {
            self.count.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
        } else {
            let backoff = Backoff::new();
            while self.generation.load(Ordering::Acquire) == generation {
                backoff.snooze();
            }
        }
    }
}

/// An `f64` shared between the parts' threads (ordered by the barrier).
#[derive(Default)]
struct Shared(AtomicU64);

impl Shared {
    fn set(&self, v: f64) {
        self.0.store(v.to_bits(), Ordering::Relaxed);
    }
    fn get(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::Relaxed))
    }
}

/// What the parts' threads exchange each step.
struct Exchange {
    barrier: SpinBarrier,
    /// Per part: its link sum (part 0: plus robot 1's r), written in pass 1.
    sums: Vec<[Shared; 2]>,
    /// Per part: its first robot `[x, y, ψ, u, ω]` after the step.
    edges: Vec<[Shared; 5]>,
}

/// One part's thread: `steps` steps, returning to `reset` (the part's slice of the
/// padded initial layout) every [`RESET_EVERY`] steps.
#[allow(clippy::too_many_arguments)]
fn part_worker(
    ctx: &Ctx,
    p: usize,
    ex: &Exchange,
    mut st: ColsMut<'_>,
    reset: Cols<'_>,
    mut scratch: Terms<'_>,
    buf: &mut Buf,
    steps: usize,
    isa: Isa,
) {
    let k = ex.sums.len();
    let len = st.len();
    let publish_edge = |st: &ColsMut<'_>| {
        for (e, v) in ex.edges[p].iter().zip(st.view().robot(0)) {
            e.set(v);
        }
    };
    for step in 0..steps {
        let t = (step % RESET_EVERY) as f64 * DT;
        let next =
            (p + 1 < k).then(|| ctx.next_of(std::array::from_fn(|i| ex.edges[p + 1][i].get())));
        let terms = scratch.sub(0, len);
        let (sum, h0) = dispatch!(
            isa,
            pass1,
            pass1_avx2,
            pass1_avx512,
            (ctx, st.view(), next, terms, buf)
        );
        let r1 = (p == 0).then(|| ctx.r1(t, st.x[0], st.y[0], h0.0, h0.1));
        let own = r1.map_or(sum, |r| (r.0 + sum.0, r.1 + sum.1));
        ex.sums[p][0].set(own.0);
        ex.sums[p][1].set(own.1);
        ex.barrier.wait();
        let carry = r1.unwrap_or_else(|| {
            ex.sums[..p]
                .iter()
                .fold((0.0, 0.0), |(a, b), s| (a + s[0].get(), b + s[1].get()))
        });
        let tc = scratch.view();
        dispatch!(
            isa,
            pass2,
            pass2_avx2,
            pass2_avx512,
            (ctx, carry, tc, st.sub(0, len))
        );
        if (step + 1) % RESET_EVERY == 0 && step + 1 < steps {
            st.copy_from(reset);
        }
        publish_edge(&st);
        ex.barrier.wait();
    }
}

/// The fast path: the chain workload on structure-of-arrays state (module docs).
pub struct FastChain {
    chain: Chain,
    work: Workload,
    ctx: Ctx,
    /// The state of the n robots and the ghost robots that pad it to whole groups.
    state: Soa,
    /// The padded state that [`FastChain::run`] returns to.
    reset: Soa,
    /// Part boundaries (multiples of [`LANES`]), one part per thread.
    parts: Vec<(usize, usize)>,
    /// The instruction set the kernels run with.
    isa: Isa,
    scratch: Scratch,
    /// Per part: block scratch.
    bufs: Vec<Buf>,
}

impl FastChain {
    /// A fast chain of `chain.robot_count()` robots of model `robot` from the stacked
    /// initial state, on `threads ≥ 1` threads (at most one per [`BLOCK`] robots).
    ///
    /// # Errors
    /// A state of the wrong length, `threads = 0`, or a robot with rate limits (the fused
    /// kernel applies the speed limits only: it keeps no previous command).
    pub fn new(
        chain: Chain,
        robot: Unicycle,
        work: Workload,
        initial: &[f64],
        threads: usize,
    ) -> Result<Self, ParameterError> {
        let n = chain.robot_count();
        if initial.len() != 5 * n {
            return Err(ParameterError::new(
                "initial state",
                format!("{} values", initial.len()),
                format!("{n} unicycles need {}", 5 * n),
            ));
        }
        if threads == 0 {
            return Err(ParameterError::new("threads", 0, "must be at least 1"));
        }
        let limits = robot.limits();
        if let Some((field, rate)) = [
            ("limits.du_max", limits.du_max),
            ("limits.dw_max", limits.dw_max),
        ]
        .into_iter()
        .find_map(|(f, r)| r.map(|r| (f, r)))
        {
            return Err(ParameterError::new(
                field,
                rate,
                "the fused kernel applies speed limits only (it keeps no previous command): use the generic simulator for rate limits",
            ));
        }
        let padded = n.next_multiple_of(LANES);
        let k = threads.min(n.div_ceil(BLOCK)).max(1);
        let part = padded.div_ceil(k).next_multiple_of(LANES);
        let parts: Vec<(usize, usize)> = (0..k)
            .map(|p| ((p * part).min(padded), ((p + 1) * part).min(padded)))
            .filter(|(a, b)| a < b)
            .collect();
        let isa = Isa::detect();
        let ctx = Ctx::new(&robot, &work);
        let zeros = || vec![0.0; padded];
        let mut state = Soa {
            x: zeros(),
            y: zeros(),
            psi: zeros(),
            u: zeros(),
            w: zeros(),
        };
        let s0 = Soa::from_stacked(initial);
        place(&ctx, n, &s0, &mut state);
        Ok(Self {
            chain,
            work,
            ctx,
            reset: state.clone(),
            state,
            bufs: vec![Buf::new(); parts.len()],
            scratch: if parts.len() > 1 {
                Scratch::new(padded)
            } else {
                Scratch::default()
            },
            parts,
            isa,
        })
    }

    /// Uses the code compiled for the baseline instruction set even where AVX2 or AVX-512 is
    /// available (for testing both paths).
    pub fn portable(mut self) -> Self {
        self.isa = Isa::Portable;
        self
    }

    /// Uses at most the instruction set `isa` (never more than the CPU has), e.g. AVX2
    /// on an AVX-512 machine, for testing every path.
    pub fn limited_to(mut self, isa: Isa) -> Self {
        self.isa = self.isa.min(isa);
        self
    }

    /// The instruction set the kernels run with.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Number of threads in use.
    pub fn threads(&self) -> usize {
        self.parts.len()
    }
    /// The state of the n robots (without the ghosts).
    pub fn state(&self) -> Soa {
        let n = self.chain.robot_count();
        let s = &self.state;
        Soa {
            x: s.x[..n].to_vec(),
            y: s.y[..n].to_vec(),
            psi: s.psi[..n].to_vec(),
            u: s.u[..n].to_vec(),
            w: s.w[..n].to_vec(),
        }
    }
    /// Replaces the state (stacked `[x, y, ψ, u, ω]` of the n robots).
    ///
    /// # Panics
    /// If `stacked` does not hold 5n values.
    pub fn set_state(&mut self, stacked: &[f64]) {
        self.copy_state_from(&Soa::from_stacked(stacked));
    }
    /// Copies the n robots' state `other` in (and places the ghosts) without allocating.
    ///
    /// # Panics
    /// If `other` does not hold n robots.
    pub fn copy_state_from(&mut self, other: &Soa) {
        place(&self.ctx, self.chain.robot_count(), other, &mut self.state);
    }

    /// One step at time `t` \[s\] on one thread: control (31)+(14), saturation, RK4 of (7).
    pub fn step(&mut self, t: f64) {
        let (ctx, buf) = (&self.ctx, &mut self.bufs[0]);
        let st = ColsMut::of(&mut self.state);
        dispatch!(
            self.isa,
            step_serial,
            step_serial_avx2,
            step_serial_avx512,
            (ctx, t, st, buf)
        )
    }

    /// Runs `steps` steps from the current state, returning to `initial` (the n robots,
    /// and t = 0) every [`RESET_EVERY`] steps, as the numpy benchmark does. With several
    /// parts, one scoped thread per part runs all the steps, two spin barriers per step.
    ///
    /// # Panics
    /// If `initial` does not hold n robots.
    pub fn run(&mut self, initial: &Soa, steps: usize) {
        place(
            &self.ctx,
            self.chain.robot_count(),
            initial,
            &mut self.reset,
        );
        if self.parts.len() == 1 {
            for k in 0..steps {
                if k > 0 && k % RESET_EVERY == 0 {
                    let r = Cols::of(&self.reset);
                    ColsMut::of(&mut self.state).copy_from(r);
                }
                self.step((k % RESET_EVERY) as f64 * DT);
            }
            return;
        }
        let k = self.parts.len();
        let ex = Exchange {
            barrier: SpinBarrier::new(k),
            sums: (0..k).map(|_| Default::default()).collect(),
            edges: (0..k).map(|_| Default::default()).collect(),
        };
        let (ctx, isa) = (&self.ctx, self.isa);
        // split the state, the reset state and the scratch into the parts
        let mut rest = ColsMut::of(&mut self.state);
        let mut rest_terms = self.scratch.terms();
        let reset = Cols::of(&self.reset);
        let mut pieces = Vec::with_capacity(k);
        for &(lo, hi) in &self.parts {
            let (part, r) = rest.split_at(hi - lo);
            rest = r;
            let Terms { sn, cs, ax, ay } = rest_terms;
            let (sn0, sn1) = sn.split_at_mut(hi - lo);
            let (cs0, cs1) = cs.split_at_mut(hi - lo);
            let (ax0, ax1) = ax.split_at_mut(hi - lo);
            let (ay0, ay1) = ay.split_at_mut(hi - lo);
            rest_terms = Terms {
                sn: sn1,
                cs: cs1,
                ax: ax1,
                ay: ay1,
            };
            for (e, v) in ex.edges[pieces.len()].iter().zip(part.view().robot(0)) {
                e.set(v);
            }
            let terms = Terms {
                sn: sn0,
                cs: cs0,
                ax: ax0,
                ay: ay0,
            };
            pieces.push((part, reset.sub(lo, hi), terms));
        }
        let ex = &ex;
        std::thread::scope(|s| {
            let mut work = pieces.into_iter().zip(self.bufs.iter_mut()).enumerate();
            let (_, ((st0, r0, t0), b0)) = work.next().expect("at least two parts");
            for (p, ((st, r, t), b)) in work {
                s.spawn(move || part_worker(ctx, p, ex, st, r, t, b, steps, isa));
            }
            part_worker(ctx, 0, ex, st0, r0, t0, b0, steps, isa);
        });
    }

    /// The formation error at time `t`: `|x̃1|, |ỹ1|, max |d̃|, max |θ̃|` (numpy's
    /// `form_errors`), from the library's chain map.
    ///
    /// # Errors
    /// The state is outside the chain's domain or not finite.
    pub fn errors(&self, t: f64) -> Result<[f64; 4], formation_core::FormationError> {
        let n = self.chain.robot_count();
        let mut xi = vec![0.0; 2 * n];
        for i in 0..n {
            xi[2 * i] = self.state.x[i];
            xi[2 * i + 1] = self.state.y[i];
        }
        let mut z = vec![0.0; 2 * n];
        self.chain.forward(&xi, &mut z)?;
        let w = &self.work;
        let mut e = [(w.x0 + w.vx * t - z[0]).abs(), z[1].abs(), 0.0f64, 0.0f64];
        for j in 1..n {
            e[2] = e[2].max((w.d - z[2 * j]).abs());
            e[3] = e[3].max(wrap_to_pi(w.theta - z[2 * j + 1]).abs());
        }
        Ok(e)
    }
}

/// Copies the n robots of `src` into the padded `dst` and places the ghost robots after
/// the last one, at the desired links and at rest. Ghosts follow the chain but no real
/// robot depends on them (a robot's μ sums only the links before it).
///
/// # Panics
/// If `src` does not hold n robots.
fn place(ctx: &Ctx, n: usize, src: &Soa, dst: &mut Soa) {
    assert_eq!(
        src.len(),
        n,
        "the state holds {} robots, not {n}",
        src.len()
    );
    for (d, s) in [
        (&mut dst.x, &src.x),
        (&mut dst.y, &src.y),
        (&mut dst.psi, &src.psi),
        (&mut dst.u, &src.u),
        (&mut dst.w, &src.w),
    ] {
        d[..n].copy_from_slice(s);
    }
    for i in n..dst.len() {
        let f = (i + 1 - n) as f64 * ctx.d_des;
        dst.x[i] = src.x[n - 1] - f * ctx.cos_td;
        dst.y[i] = src.y[n - 1] - f * ctx.sin_td;
        dst.psi[i] = src.psi[n - 1];
        dst.u[i] = 0.0;
        dst.w[i] = 0.0;
    }
}

/// The library's generic closed loop on the same workload, built as a scenario's is
/// (`formation_scenario::BuiltSimulator`): [`Simulator`] with a [`CentralizedController`]
/// of the [`Chain`] as an [`AnyFormation`] and the [`Unicycle`]s as [`AnyRobot`]s,
/// T = dt = 0.01 s.
///
/// # Errors
/// Invalid parameters.
pub fn generic_simulator(
    n: usize,
    work: &Workload,
    duration: f64,
) -> Result<Simulator<AnyRobot, AnyFormation>, ParameterError> {
    let chain = AnyFormation::Chain(Chain::new(n, 0.0)?);
    let (k1, k2) = work.gains(n);
    let robots = AnyRobot::fleet(vec![bench_robot(work); n].into_iter().map(AnyRobot::from));
    let ctrl = CentralizedController::new(robots, chain, k1, k2, Box::new(work.desired(n)))?;
    Simulator::new(
        ctrl,
        SimConfig {
            control_period: DT,
            dt: DT,
            duration,
            mode: ControlMode::Sampled,
            saturate: true,
        },
    )
}

/// Runs the generic simulator for `steps` steps from `initial` and returns the final
/// stacked state (used to check the fast path).
///
/// # Errors
/// Leaving the domain or invalid parameters.
pub fn generic_run(
    n: usize,
    work: &Workload,
    initial: &[f64],
    steps: usize,
) -> Result<Vec<f64>, formation_core::SimError> {
    let mut sim = generic_simulator(n, work, steps as f64 * DT)?;
    sim.run(initial, &mut NoObserver)?;
    Ok(sim.state().to_vec())
}

/// The formation error `|x̃1|, |ỹ1|, max |d̃|, max |θ̃|` (m, m, m, rad) of the stacked
/// state `stacked` (`[x, y, ψ, u, ω]` per robot) at time `t` \[s\], from the library's
/// chain map (numpy's `form_errors`).
///
/// # Errors
/// The state does not hold the chain's robots, is outside its domain or not finite.
pub fn stacked_errors(
    chain: &Chain,
    work: &Workload,
    stacked: &[f64],
    t: f64,
) -> Result<[f64; 4], formation_core::FormationError> {
    let n = chain.robot_count();
    let xi: Vec<f64> = stacked.chunks_exact(5).flat_map(|r| [r[0], r[1]]).collect();
    let mut z = vec![0.0; 2 * n];
    chain.forward(&xi, &mut z)?;
    let mut e = [
        (work.x0 + work.vx * t - z[0]).abs(),
        z[1].abs(),
        0.0f64,
        0.0f64,
    ];
    for j in 1..n {
        e[2] = e[2].max((work.d - z[2 * j]).abs());
        e[3] = e[3].max(wrap_to_pi(work.theta - z[2 * j + 1]).abs());
    }
    Ok(e)
}

/// Which implementation of the workload `formation bench` times.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BenchPath {
    /// The fused structure-of-arrays kernel [`FastChain`] (the default).
    Fused,
    /// The library's generic [`Simulator`] with a [`CentralizedController`] of the
    /// [`Chain`] and [`Unicycle`]s, built as a scenario's is ([`AnyFormation`],
    /// [`AnyRobot`]; [`generic_simulator`]), on one thread: what `formation run` executes
    /// (`formation bench --generic`).
    Generic,
}

/// The JSON line of `formation bench`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BenchLine {
    /// n.
    pub robots: usize,
    /// Steps timed.
    pub steps: usize,
    /// Threads used.
    pub threads: usize,
    /// Wall-clock time of the timed steps \[s\].
    pub wall_s: f64,
    /// `robots · steps / wall_s`.
    pub robot_steps_per_s: f64,
    /// The implementation timed: `"fused"` or `"generic"`.
    pub path: BenchPath,
}

/// The outcome of a benchmark run.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchResult {
    /// The JSON line.
    pub line: BenchLine,
    /// `|x̃1|, |ỹ1|, max |d̃|, max |θ̃|` at the end (m, m, m, rad).
    pub final_errors: [f64; 4],
    /// Simulated time of the final state within its 60 s segment \[s\].
    pub final_time: f64,
}

/// Why [`run_bench`] failed: an argument out of range (naming the flag, its value and
/// the limit) or a failed run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BenchError {
    /// `--steps` or `--threads` is 0.
    #[error("invalid --{flag} = 0: must be at least 1")]
    Zero {
        /// The flag (`steps`, `threads`).
        flag: &'static str,
    },
    /// A count above its limit.
    #[error("invalid --{flag} = {value}: above the limit of {limit} {flag} ({constant})")]
    AboveLimit {
        /// The flag (`robots`, `steps`, `threads`).
        flag: &'static str,
        /// The value asked for.
        value: usize,
        /// The largest value allowed.
        limit: usize,
        /// The constant that sets it ([`MAX_ROBOTS`], [`MAX_STEPS`], [`MAX_THREADS`]).
        constant: &'static str,
    },
    /// `robots × steps` above [`MAX_ROBOT_STEPS`].
    #[error(
        "invalid --robots = {robots} with --steps = {steps}: {robot_steps} robot-steps, above the limit of {MAX_ROBOT_STEPS} (MAX_ROBOT_STEPS)"
    )]
    TooMuchWork {
        /// `--robots`.
        robots: usize,
        /// `--steps`.
        steps: usize,
        /// Their product.
        robot_steps: u64,
    },
    /// `--robots` is not a valid chain (fewer than 2 robots).
    #[error("invalid --robots: {0}")]
    Robots(#[source] ParameterError),
    /// The fast chain could not be set up.
    #[error(transparent)]
    Parameter(#[from] ParameterError),
    /// The final state left the chain's domain.
    #[error("the final state left the chain's domain: {0}")]
    LeftDomain(#[source] formation_core::FormationError),
    /// The final formation error `|x̃1|, |ỹ1|, max |d̃|, max |θ̃|` is not finite.
    #[error("the final formation error is not finite: {0:?}")]
    NotFinite([f64; 4]),
    /// The generic simulator failed (`--generic`): its message.
    #[error("the generic simulation failed: {0}")]
    Simulation(String),
}

/// Runs the benchmark: builds the fast chain, warms it up briefly, times `steps` steps.
///
/// # Errors
/// `robots < 2` or above [`MAX_ROBOTS`], `steps = 0` or above [`MAX_STEPS`], `robots ×
/// steps` above [`MAX_ROBOT_STEPS`], `threads = 0` or above [`MAX_THREADS`], or a
/// non-finite / out-of-domain final state ([`BenchError`]: each message names the flag,
/// its value and the limit).
pub fn run_bench(robots: usize, steps: usize, threads: usize) -> Result<BenchResult, BenchError> {
    run_bench_on(robots, steps, threads, BenchPath::Fused)
}

/// Runs the benchmark on `path`: the fused kernel as [`run_bench`], or the generic
/// [`Simulator`] on the same workload (same layout, resets every [`RESET_EVERY`] steps,
/// same final-error report). The generic path runs on one thread whatever `threads`
/// says (the line's `threads` is then 1); each of its 60 s segments is one
/// [`Simulator::run`], which also evaluates the controller once at the segment's end
/// (one extra control evaluation per segment, included in the time).
///
/// # Errors
/// As [`run_bench`]; on the generic path also a failed simulation
/// ([`BenchError::Simulation`]).
pub fn run_bench_on(
    robots: usize,
    steps: usize,
    threads: usize,
    path: BenchPath,
) -> Result<BenchResult, BenchError> {
    let above = |flag, value, limit, constant| BenchError::AboveLimit {
        flag,
        value,
        limit,
        constant,
    };
    if steps == 0 {
        return Err(BenchError::Zero { flag: "steps" });
    }
    if steps > MAX_STEPS {
        return Err(above("steps", steps, MAX_STEPS, "MAX_STEPS"));
    }
    if robots > MAX_ROBOTS {
        return Err(above("robots", robots, MAX_ROBOTS, "MAX_ROBOTS"));
    }
    let robot_steps = robots as u64 * steps as u64;
    if robot_steps > MAX_ROBOT_STEPS {
        return Err(BenchError::TooMuchWork {
            robots,
            steps,
            robot_steps,
        });
    }
    if threads == 0 {
        return Err(BenchError::Zero { flag: "threads" });
    }
    if threads > MAX_THREADS {
        return Err(above("threads", threads, MAX_THREADS, "MAX_THREADS"));
    }
    let work = Workload::default();
    let chain = Chain::new(robots, 0.0).map_err(BenchError::Robots)?;
    let init = initial_layout(robots, &work);
    if path == BenchPath::Generic {
        return generic_bench(&chain, &work, &init, steps);
    }
    let mut fast = FastChain::new(chain, bench_robot(&work), work, &init, threads)?;
    let s0 = Soa::from_stacked(&init);
    // warm-up (pages, caches, thread pool), then back to the initial layout
    fast.run(&s0, steps.min(20));
    fast.copy_state_from(&s0);
    let t0 = Instant::now();
    fast.run(&s0, steps);
    let wall = t0.elapsed().as_secs_f64();
    let final_time = ((steps - 1) % RESET_EVERY + 1) as f64 * DT;
    let final_errors = fast.errors(final_time).map_err(BenchError::LeftDomain)?;
    if final_errors.iter().any(|v| !v.is_finite()) {
        return Err(BenchError::NotFinite(final_errors));
    }
    Ok(BenchResult {
        line: BenchLine {
            robots,
            steps,
            threads: fast.threads(),
            wall_s: wall,
            robot_steps_per_s: robots as f64 * steps as f64 / wall,
            path: BenchPath::Fused,
        },
        final_errors,
        final_time,
    })
}

/// The generic path of [`run_bench_on`]: `steps` steps from `init` in segments of at
/// most [`RESET_EVERY`] steps, each one [`Simulator::run`] from the initial layout.
fn generic_bench(
    chain: &Chain,
    work: &Workload,
    init: &[f64],
    steps: usize,
) -> Result<BenchResult, BenchError> {
    let robots = chain.robot_count();
    let sim_err = |e: formation_core::SimError| BenchError::Simulation(e.to_string());
    let full = steps / RESET_EVERY;
    let tail = steps % RESET_EVERY;
    // both simulators are built before the clock starts
    let mut full_sim = if full > 0 {
        Some(generic_simulator(robots, work, RESET_EVERY as f64 * DT)?)
    } else {
        None
    };
    let mut tail_sim = if tail > 0 {
        Some(generic_simulator(robots, work, tail as f64 * DT)?)
    } else {
        None
    };
    // warm-up (pages, caches) on a short run
    generic_simulator(robots, work, steps.min(20) as f64 * DT)?
        .run(init, &mut NoObserver)
        .map_err(sim_err)?;
    let t0 = Instant::now();
    if let Some(sim) = full_sim.as_mut() {
        for _ in 0..full {
            sim.run(init, &mut NoObserver).map_err(sim_err)?;
        }
    }
    if let Some(sim) = tail_sim.as_mut() {
        sim.run(init, &mut NoObserver).map_err(sim_err)?;
    }
    let wall = t0.elapsed().as_secs_f64();
    let last = tail_sim
        .as_ref()
        .or(full_sim.as_ref())
        .map(Simulator::state);
    let last = last.ok_or(BenchError::Zero { flag: "steps" })?;
    let final_time = ((steps - 1) % RESET_EVERY + 1) as f64 * DT;
    let final_errors =
        stacked_errors(chain, work, last, final_time).map_err(BenchError::LeftDomain)?;
    if final_errors.iter().any(|v| !v.is_finite()) {
        return Err(BenchError::NotFinite(final_errors));
    }
    Ok(BenchResult {
        line: BenchLine {
            robots,
            steps,
            threads: 1,
            wall_s: wall,
            robot_steps_per_s: robots as f64 * steps as f64 / wall,
            path: BenchPath::Generic,
        },
        final_errors,
        final_time,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The benchmark's fast chain of `n` robots from `init` on `threads` threads.
    fn fast_chain(n: usize, init: &[f64], threads: usize) -> FastChain {
        let work = Workload::default();
        FastChain::new(
            Chain::new(n, 0.0).unwrap(),
            bench_robot(&work),
            work,
            init,
            threads,
        )
        .unwrap()
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
    }

    /// The fast path against the library's generic Simulator (CentralizedController of
    /// Chain and Unicycle, T = dt), from the benchmark's layout, for several sizes
    /// (one block, several blocks, a partial last block) and thread counts.
    #[test]
    fn fast_path_matches_library_simulator() {
        let work = Workload::default();
        for (n, threads) in [
            (2, 1),
            (7, 1),
            (256, 1),
            (257, 2),
            (300, 1),
            (300, 2),
            (600, 3),
            (513, 2),
        ] {
            let init = initial_layout(n, &work);
            let steps = 400;
            let want = generic_run(n, &work, &init, steps).unwrap();
            let mut fast = fast_chain(n, &init, threads);
            let mut avx2 = fast_chain(n, &init, threads).limited_to(Isa::Avx2);
            let mut portable = fast_chain(n, &init, threads).portable();
            assert_eq!(portable.isa(), Isa::Portable);
            assert!(avx2.isa() <= Isa::Avx2 && fast.isa() >= avx2.isa());
            fast.run(&Soa::from_stacked(&init), steps);
            avx2.run(&Soa::from_stacked(&init), steps);
            portable.run(&Soa::from_stacked(&init), steps);
            for (path, f) in [("widest", &fast), ("avx2", &avx2), ("portable", &portable)] {
                let got = f.state().to_stacked();
                let d = max_diff(&got, &want);
                assert!(
                    d < 1e-9,
                    "{path}: n = {n}, threads = {threads}: max |Δstate| = {d:e}"
                );
            }
        }
    }

    #[test]
    fn fast_path_refuses_rate_limits() {
        let work = Workload::default();
        let init = initial_layout(4, &work);
        let base = bench_robot(&work);
        let limits = CommandLimits {
            dw_max: Some(2.0),
            ..*base.limits()
        };
        let robot = Unicycle::new(*base.theta(), base.a(), limits).unwrap();
        let chain = Chain::new(4, 0.0).unwrap();
        let e = FastChain::new(chain, robot, work, &init, 1).err().unwrap();
        assert_eq!(e.field, "limits.dw_max", "{e}");
    }

    #[test]
    fn converges_like_numpy() {
        // numpy's check: n = 10, 60 s, final formation error < 1e-3
        let r = run_bench(10, RESET_EVERY, 1).unwrap();
        assert!(
            r.final_errors.iter().all(|&e| e < 1e-3),
            "{:?}",
            r.final_errors
        );
        assert!((r.final_time - 60.0).abs() < 1e-9);
    }

    #[test]
    fn rejects_bad_arguments() {
        let msg = |r, s, t| run_bench(r, s, t).unwrap_err().to_string();
        assert!(msg(1, 10, 1).contains("--robots"));
        assert!(matches!(
            run_bench(1, 10, 1),
            Err(BenchError::Robots(ref e)) if e.field == "formation.robots"
        ));
        assert_eq!(
            run_bench(5, 0, 1).unwrap_err(),
            BenchError::Zero { flag: "steps" }
        );
        assert_eq!(msg(5, 0, 1), "invalid --steps = 0: must be at least 1");
        assert_eq!(
            run_bench(5, 10, 0).unwrap_err(),
            BenchError::Zero { flag: "threads" }
        );
        for (r, s, t, flag) in [
            (MAX_ROBOTS + 1, 1, 1, "--robots"),
            (5, MAX_STEPS + 1, 1, "--steps"),
            (5, usize::MAX, 1, "--steps"),
            (100_000, 1_000_000, 1, "robot-steps"),
            (5, 10, MAX_THREADS + 1, "--threads"),
        ] {
            let e = msg(r, s, t);
            assert!(e.contains(flag) && e.contains("limit"), "{e}");
        }
        assert_eq!(
            msg(5, MAX_STEPS + 1, 1),
            format!(
                "invalid --steps = {}: above the limit of {MAX_STEPS} steps (MAX_STEPS)",
                MAX_STEPS + 1
            )
        );
        assert_eq!(
            run_bench(100_000, 1_000_000, 1).unwrap_err(),
            BenchError::TooMuchWork {
                robots: 100_000,
                steps: 1_000_000,
                robot_steps: 100_000_000_000
            }
        );
    }

    #[test]
    fn reset_restores_the_layout() {
        // one thread, and two parts (each resets its own robots and its ghosts)
        let work = Workload::default();
        for (n, threads) in [(5, 1), (600, 2)] {
            let init = initial_layout(n, &work);
            let s0 = Soa::from_stacked(&init);
            let (mut a, mut b) = (fast_chain(n, &init, threads), fast_chain(n, &init, threads));
            assert_eq!(a.threads(), threads);
            a.run(&s0, RESET_EVERY + 10);
            b.run(&s0, 10);
            let d = max_diff(&a.state().to_stacked(), &b.state().to_stacked());
            assert!(d == 0.0, "n = {n}, threads = {threads}: {d:e}");
            // and the 10 steps moved the robots
            assert!(max_diff(&b.state().to_stacked(), &init) > 1e-4);
        }
    }
}
