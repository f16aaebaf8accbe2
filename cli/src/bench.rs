//! `formation bench`: the closed loop of an n-robot chain, timed, on exactly the
//! workload of `shared/bench/chain_numpy.py`.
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
//! [`FastChain`] runs this loop on structure-of-arrays state in blocks of
//! [`BLOCK`] robots. It takes the library's [`Chain`] and [`Unicycle`] and uses the
//! chain's per-link kernel [`LinkState`] for `z²` and `μ` (the same code as the chain's
//! hand-written `FormationMap::acceleration`), the unicycle's θ and `a` in (7) and (14),
//! and the branch-free trigonometry of [`lanes`], so the compiler vectorizes each
//! block. `sin_cos ψ` is evaluated once per robot per RK4 stage (stage 1 shares it with
//! the controller); `cos θ, sin θ` of a link are `Δx/d, Δy/d`, and the wrapped bearing
//! error is one `atan2`. `μ` is a prefix sum over the links: one thread does each block
//! in one pass; with K threads the robots are split into K parts, a first parallel pass
//! stores each link's term and each part's sum, and a second parallel pass adds the
//! parts' offsets and integrates. The test `fast_path_matches_library_simulator`
//! checks the fast path against [`Simulator`] with the generic controller.

pub mod lanes;

use formation_core::{
    CentralizedController, CommandLimits, ControlMode, FormationMap, Gains, NoObserver,
    ParameterError, PerComponent, Profile, SimConfig, Simulator, wrap_to_pi,
};
use formations::{Chain, LinkState};
use robots::{Unicycle, preset};
use serde::Serialize;
use std::f64::consts::PI;
use std::time::Instant;

/// Robots per block of the fast path (fits the block's scratch in L1).
pub const BLOCK: usize = 256;
/// The state returns to the initial layout every this many steps (60 s simulated).
pub const RESET_EVERY: usize = 6000;
/// Integration and control step [s].
pub const DT: f64 = 0.01;

/// The benchmark's parameters: gains, desired values, limits (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workload {
    /// K1, K2 on x1 and y1 [1/s², 1/s].
    pub pos: (f64, f64),
    /// K1, K2 on each link distance.
    pub dist: (f64, f64),
    /// K1, K2 on each link bearing.
    pub bearing: (f64, f64),
    /// Desired link distance [m].
    pub d: f64,
    /// Desired link bearing [rad].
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
    /// x of h [m].
    pub x: Vec<f64>,
    /// y of h [m].
    pub y: Vec<f64>,
    /// Heading ψ [rad].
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

/// Per-step constants of the fast path.
#[derive(Debug, Clone, Copy)]
struct Ctx {
    a: f64,
    th: [f64; 6],
    inv_th1: f64,
    inv_th2: f64,
    inv_a: f64,
    k1d: f64,
    k2d: f64,
    k1t: f64,
    k2t: f64,
    d_des: f64,
    sin_td: f64,
    cos_td: f64,
    u_max: f64,
    w_max: f64,
    dt: f64,
    /// r of robot 1 = K1 z̃¹ + K2 z̃² (+ ż²_d = 0) for x1, y1.
    r1x: f64,
    r1y: f64,
}

/// Scratch of one block, allocated once (one per thread).
#[derive(Debug, Clone)]
struct Buf {
    hx: Vec<f64>,
    hy: Vec<f64>,
    sb: Vec<f64>,
    cb: Vec<f64>,
    ax: Vec<f64>,
    ay: Vec<f64>,
    mux: Vec<f64>,
    muy: Vec<f64>,
}

impl Buf {
    fn new() -> Self {
        let v = || vec![0.0; BLOCK + 1];
        Self {
            hx: v(),
            hy: v(),
            sb: v(),
            cb: v(),
            ax: v(),
            ay: v(),
            mux: v(),
            muy: v(),
        }
    }
}

/// Phase A of one block: `sin_cos ψ`, `ḣ` of robots `lo..=hi` (hi may be the next
/// block's first robot) into `buf`, and each link's acceleration term `(a_x, a_y)` into
/// `buf.ax, buf.ay`. Returns the number of links.
#[inline(always)]
fn links_block(ctx: &Ctx, st: &Soa, lo: usize, hi: usize, buf: &mut Buf) -> usize {
    let n = st.len();
    let last = (hi + 1).min(n); // robots lo..last
    let m = last - lo;
    {
        let (psi, u, w) = (&st.psi[lo..last], &st.u[lo..last], &st.w[lo..last]);
        let (hx, hy) = (&mut buf.hx[..m], &mut buf.hy[..m]);
        let (sb, cb) = (&mut buf.sb[..m], &mut buf.cb[..m]);
        for i in 0..m {
            let (s, c) = lanes::sin_cos(psi[i]);
            let aw = ctx.a * w[i];
            hx[i] = u[i] * c - aw * s;
            hy[i] = u[i] * s + aw * c;
            sb[i] = s;
            cb[i] = c;
        }
    }
    let nl = m - 1; // links lo..lo+nl
    let (x, y) = (&st.x[lo..last], &st.y[lo..last]);
    let (hx, hy) = (&buf.hx[..m], &buf.hy[..m]);
    let (ax, ay) = (&mut buf.ax[..nl], &mut buf.ay[..nl]);
    for i in 0..nl {
        let l = LinkState::new(
            x[i] - x[i + 1],
            y[i] - y[i + 1],
            hx[i] - hx[i + 1],
            hy[i] - hy[i + 1],
        );
        // wrap(θd − θ) = atan2(sin(θd − θ), cos(θd − θ)), with cos θ = Δx/d, sin θ = Δy/d
        let e_th = lanes::atan2(
            ctx.sin_td * l.cos - ctx.cos_td * l.sin,
            ctx.cos_td * l.cos + ctx.sin_td * l.sin,
        );
        let r_d = ctx.k1d * (ctx.d_des - l.d) - ctx.k2d * l.d_dot;
        let r_t = ctx.k1t * e_th - ctx.k2t * l.theta_dot;
        let (a, b) = l.acceleration(r_d, r_t);
        ax[i] = a;
        ay[i] = b;
    }
    nl
}

/// Model (7) with δ = 0 for one robot, given `sin ψ, cos ψ`.
#[inline(always)]
fn model(ctx: &Ctx, s: f64, c: f64, u: f64, w: f64, ur: f64, wr: f64) -> [f64; 5] {
    let [_, _, t3, t4, t5, t6] = ctx.th;
    let aw = ctx.a * w;
    [
        u * c - aw * s,
        u * s + aw * c,
        w,
        (t3 * w * w - t4 * u + ur) * ctx.inv_th1,
        (-t5 * u * w - t6 * w + wr) * ctx.inv_th2,
    ]
}

/// Phase C of one block: `μ` from the prefix sum, (14), saturation, one RK4 step.
/// `mux, muy` hold each robot's μ on entry.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn advance_block(
    ctx: &Ctx,
    mux: &[f64],
    muy: &[f64],
    sn: &[f64],
    cs: &[f64],
    x: &mut [f64],
    y: &mut [f64],
    psi: &mut [f64],
    u: &mut [f64],
    w: &mut [f64],
) {
    let m = x.len();
    let (mux, muy, sn, cs) = (&mux[..m], &muy[..m], &sn[..m], &cs[..m]);
    let (y, psi, u, w) = (&mut y[..m], &mut psi[..m], &mut u[..m], &mut w[..m]);
    let [t1, t2, t3, t4, t5, t6] = ctx.th;
    let (h, dt) = (0.5 * ctx.dt, ctx.dt);
    for i in 0..m {
        let (s, c, ui, wi) = (sn[i], cs[i], u[i], w[i]);
        // (14): diag(θ1, θ2) M⁻¹ (μ − drift) + [−θ3 ω² + θ4 u; θ5 u ω + θ6 ω]
        let aw2 = ctx.a * wi * wi;
        let rx = mux[i] - (-ui * wi * s - aw2 * c);
        let ry = muy[i] - (ui * wi * c - aw2 * s);
        let ur = t1 * (c * rx + s * ry) - t3 * wi * wi + t4 * ui;
        let wr = t2 * ((-s * rx + c * ry) * ctx.inv_a) + t5 * ui * wi + t6 * wi;
        let ur = ur.clamp(-ctx.u_max, ctx.u_max);
        let wr = wr.clamp(-ctx.w_max, ctx.w_max);
        // RK4 of (7)
        let k1 = model(ctx, s, c, ui, wi, ur, wr);
        let (s2, c2) = lanes::sin_cos(psi[i] + h * k1[2]);
        let k2 = model(ctx, s2, c2, ui + h * k1[3], wi + h * k1[4], ur, wr);
        let (s3, c3) = lanes::sin_cos(psi[i] + h * k2[2]);
        let k3 = model(ctx, s3, c3, ui + h * k2[3], wi + h * k2[4], ur, wr);
        let (s4, c4) = lanes::sin_cos(psi[i] + dt * k3[2]);
        let k4 = model(ctx, s4, c4, ui + dt * k3[3], wi + dt * k3[4], ur, wr);
        let g = dt / 6.0;
        x[i] += g * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]);
        y[i] += g * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]);
        psi[i] += g * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]);
        u[i] += g * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]);
        w[i] += g * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]);
    }
}

/// Prefix sum: `mu[0] = carry`, `mu[i+1] = mu[i] + a[i]`; returns the carry after the
/// last link.
#[inline(always)]
fn prefix(carry: f64, a: &[f64], mu: &mut [f64]) -> f64 {
    let mut acc = carry;
    for (m, &v) in mu.iter_mut().zip(a) {
        *m = acc;
        acc += v;
    }
    acc
}

/// One step, one thread: each block in one pass (phase A, prefix, phase C).
#[inline(always)]
fn step_serial(ctx: &Ctx, st: &mut Soa, buf: &mut Buf) {
    let n = st.len();
    let (mut cx, mut cy) = (ctx.r1x, ctx.r1y);
    let mut lo = 0;
    while lo < n {
        let hi = (lo + BLOCK).min(n);
        let nb = hi - lo;
        // links lo..hi−1 (the last one crosses into the next block; none at the end)
        let nl = links_block(ctx, st, lo, hi, buf);
        let ex = prefix(cx, &buf.ax[..nl], &mut buf.mux[..nl]);
        let ey = prefix(cy, &buf.ay[..nl], &mut buf.muy[..nl]);
        if nl < nb {
            buf.mux[nl] = ex;
            buf.muy[nl] = ey;
        }
        (cx, cy) = (ex, ey);
        advance_block(
            ctx,
            &buf.mux[..nb],
            &buf.muy[..nb],
            &buf.sb[..nb],
            &buf.cb[..nb],
            &mut st.x[lo..hi],
            &mut st.y[lo..hi],
            &mut st.psi[lo..hi],
            &mut st.u[lo..hi],
            &mut st.w[lo..hi],
        );
        lo = hi;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn step_serial_avx2(ctx: &Ctx, st: &mut Soa, buf: &mut Buf) {
    step_serial(ctx, st, buf)
}

/// Scratch of the multi-threaded path: per robot `sin ψ, cos ψ`, link terms, μ.
#[derive(Debug, Clone, Default)]
struct Scratch {
    sn: Vec<f64>,
    cs: Vec<f64>,
    ax: Vec<f64>,
    ay: Vec<f64>,
}

/// Phase A over robots `lo..hi` (block by block) into the part's scratch slices;
/// returns the sum of the part's link terms.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn links_part(
    ctx: &Ctx,
    st: &Soa,
    lo: usize,
    hi: usize,
    sn: &mut [f64],
    cs: &mut [f64],
    ax: &mut [f64],
    ay: &mut [f64],
    buf: &mut Buf,
) -> (f64, f64) {
    let n = st.len();
    let mut b = lo;
    while b < hi {
        let e = (b + BLOCK).min(hi);
        let (o, nb) = (b - lo, e - b);
        let nl = links_block(ctx, st, b, e, buf);
        sn[o..o + nb].copy_from_slice(&buf.sb[..nb]);
        cs[o..o + nb].copy_from_slice(&buf.cb[..nb]);
        ax[o..o + nl].copy_from_slice(&buf.ax[..nl]);
        ay[o..o + nl].copy_from_slice(&buf.ay[..nl]);
        b = e;
    }
    let nl = if hi < n { hi - lo } else { hi - lo - 1 };
    (ax[..nl].iter().sum(), ay[..nl].iter().sum())
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
fn links_part_avx2(
    ctx: &Ctx,
    st: &Soa,
    lo: usize,
    hi: usize,
    sn: &mut [f64],
    cs: &mut [f64],
    ax: &mut [f64],
    ay: &mut [f64],
    buf: &mut Buf,
) -> (f64, f64) {
    links_part(ctx, st, lo, hi, sn, cs, ax, ay, buf)
}

/// Phase C over one part: prefix from `carry`, then advance block by block.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn advance_part(
    ctx: &Ctx,
    carry: (f64, f64),
    sn: &[f64],
    cs: &[f64],
    ax: &[f64],
    ay: &[f64],
    x: &mut [f64],
    y: &mut [f64],
    psi: &mut [f64],
    u: &mut [f64],
    w: &mut [f64],
    buf: &mut Buf,
) {
    let len = x.len();
    let (mut cx, mut cy) = carry;
    let Buf { mux, muy, .. } = buf;
    let mut b = 0;
    while b < len {
        let e = (b + BLOCK).min(len);
        let nb = e - b;
        // every robot's μ is the carry plus the links before it within the part
        cx = prefix(cx, &ax[b..e], &mut mux[..nb]);
        cy = prefix(cy, &ay[b..e], &mut muy[..nb]);
        advance_block(
            ctx,
            &mux[..nb],
            &muy[..nb],
            &sn[b..e],
            &cs[b..e],
            &mut x[b..e],
            &mut y[b..e],
            &mut psi[b..e],
            &mut u[b..e],
            &mut w[b..e],
        );
        b = e;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
fn advance_part_avx2(
    ctx: &Ctx,
    carry: (f64, f64),
    sn: &[f64],
    cs: &[f64],
    ax: &[f64],
    ay: &[f64],
    x: &mut [f64],
    y: &mut [f64],
    psi: &mut [f64],
    u: &mut [f64],
    w: &mut [f64],
    buf: &mut Buf,
) {
    advance_part(ctx, carry, sn, cs, ax, ay, x, y, psi, u, w, buf)
}

/// Pass 1 over `parts` (recursively split with `rayon::join`, no allocation): link
/// terms into the scratch slices (which start at `parts[0].0`) and each part's sum.
#[allow(clippy::too_many_arguments)]
fn pass1(
    ctx: &Ctx,
    st: &Soa,
    parts: &[(usize, usize)],
    sn: &mut [f64],
    cs: &mut [f64],
    ax: &mut [f64],
    ay: &mut [f64],
    sums: &mut [(f64, f64)],
    bufs: &mut [Buf],
    avx2: bool,
) {
    if parts.len() == 1 {
        let (lo, hi) = parts[0];
        let buf = &mut bufs[0];
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: AVX2 and FMA were detected at run time in `FastChain::new`.
            sums[0] = unsafe { links_part_avx2(ctx, st, lo, hi, sn, cs, ax, ay, buf) };
            return;
        }
        let _ = avx2;
        sums[0] = links_part(ctx, st, lo, hi, sn, cs, ax, ay, buf);
        return;
    }
    let mid = parts.len() / 2;
    let cut = parts[mid].0 - parts[0].0;
    let (pl, pr) = parts.split_at(mid);
    let (snl, snr) = sn.split_at_mut(cut);
    let (csl, csr) = cs.split_at_mut(cut);
    let (axl, axr) = ax.split_at_mut(cut);
    let (ayl, ayr) = ay.split_at_mut(cut);
    let (sl, sr) = sums.split_at_mut(mid);
    let (bl, br) = bufs.split_at_mut(mid);
    rayon::join(
        || pass1(ctx, st, pl, snl, csl, axl, ayl, sl, bl, avx2),
        || pass1(ctx, st, pr, snr, csr, axr, ayr, sr, br, avx2),
    );
}

type Columns<'a> = (&'a [f64], &'a [f64], &'a [f64], &'a [f64]);
type StateColumns<'a> = (
    &'a mut [f64],
    &'a mut [f64],
    &'a mut [f64],
    &'a mut [f64],
    &'a mut [f64],
);

/// Pass 2 over `parts`: μ from each part's carry, (14), saturation, RK4.
fn pass2(
    ctx: &Ctx,
    parts: &[(usize, usize)],
    carries: &[(f64, f64)],
    scratch: Columns<'_>,
    state: StateColumns<'_>,
    bufs: &mut [Buf],
    avx2: bool,
) {
    let (sn, cs, ax, ay) = scratch;
    let (x, y, psi, u, w) = state;
    if parts.len() == 1 {
        let buf = &mut bufs[0];
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: AVX2 and FMA were detected at run time in `FastChain::new`.
            unsafe { advance_part_avx2(ctx, carries[0], sn, cs, ax, ay, x, y, psi, u, w, buf) };
            return;
        }
        let _ = avx2;
        advance_part(ctx, carries[0], sn, cs, ax, ay, x, y, psi, u, w, buf);
        return;
    }
    let mid = parts.len() / 2;
    let cut = parts[mid].0 - parts[0].0;
    let (pl, pr) = parts.split_at(mid);
    let (cl, cr) = carries.split_at(mid);
    let (snl, snr) = sn.split_at(cut);
    let (csl, csr) = cs.split_at(cut);
    let (axl, axr) = ax.split_at(cut);
    let (ayl, ayr) = ay.split_at(cut);
    let (xl, xr) = x.split_at_mut(cut);
    let (yl, yr) = y.split_at_mut(cut);
    let (pl_, pr_) = psi.split_at_mut(cut);
    let (ul, ur) = u.split_at_mut(cut);
    let (wl, wr) = w.split_at_mut(cut);
    let (bl, br) = bufs.split_at_mut(mid);
    rayon::join(
        || {
            pass2(
                ctx,
                pl,
                cl,
                (snl, csl, axl, ayl),
                (xl, yl, pl_, ul, wl),
                bl,
                avx2,
            )
        },
        || {
            pass2(
                ctx,
                pr,
                cr,
                (snr, csr, axr, ayr),
                (xr, yr, pr_, ur, wr),
                br,
                avx2,
            )
        },
    );
}

/// The fast path: the chain workload on structure-of-arrays state (module docs).
pub struct FastChain {
    chain: Chain,
    robot: Unicycle,
    work: Workload,
    state: Soa,
    scratch: Scratch,
    parts: Vec<(usize, usize)>,
    pool: Option<rayon::ThreadPool>,
    avx2: bool,
    /// Per part: the sum of its link terms, then its carry.
    sums: Vec<(f64, f64)>,
    /// Per part: block scratch.
    bufs: Vec<Buf>,
}

impl FastChain {
    /// A fast chain of `chain.robot_count()` robots of model `robot` from the stacked
    /// initial state, on `threads ≥ 1` threads.
    ///
    /// # Errors
    /// A state of the wrong length, `threads = 0`, or a thread pool that cannot start.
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
        let k = threads.min(n.div_ceil(BLOCK)).max(1);
        let part = n.div_ceil(k).div_ceil(BLOCK) * BLOCK;
        let parts: Vec<(usize, usize)> = (0..k)
            .map(|p| ((p * part).min(n), ((p + 1) * part).min(n)))
            .filter(|(a, b)| a < b)
            .collect();
        let pool = if parts.len() > 1 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(parts.len())
                    .build()
                    .map_err(|e| ParameterError::new("threads", threads, e.to_string()))?,
            )
        } else {
            None
        };
        #[cfg(target_arch = "x86_64")]
        let avx2 = std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma");
        #[cfg(not(target_arch = "x86_64"))]
        let avx2 = false;
        Ok(Self {
            chain,
            robot,
            work,
            state: Soa::from_stacked(initial),
            scratch: Scratch {
                sn: vec![0.0; n],
                cs: vec![0.0; n],
                ax: vec![0.0; n],
                ay: vec![0.0; n],
            },
            sums: vec![(0.0, 0.0); parts.len()],
            bufs: vec![Buf::new(); parts.len()],
            parts,
            pool,
            avx2,
        })
    }

    /// Uses the code compiled for the baseline instruction set even where AVX2 is
    /// available (for testing both paths).
    pub fn portable(mut self) -> Self {
        self.avx2 = false;
        self
    }

    /// The chain map.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }
    /// Number of threads in use.
    pub fn threads(&self) -> usize {
        self.parts.len()
    }
    /// The state.
    pub fn state(&self) -> &Soa {
        &self.state
    }
    /// Replaces the state (stacked `[x, y, ψ, u, ω]`).
    pub fn set_state(&mut self, stacked: &[f64]) {
        self.state = Soa::from_stacked(stacked);
    }
    /// Copies `other` into the state without allocating.
    pub fn copy_state_from(&mut self, other: &Soa) {
        let s = &mut self.state;
        s.x.copy_from_slice(&other.x);
        s.y.copy_from_slice(&other.y);
        s.psi.copy_from_slice(&other.psi);
        s.u.copy_from_slice(&other.u);
        s.w.copy_from_slice(&other.w);
    }

    fn ctx(&self, t: f64) -> Ctx {
        let th = self.robot.theta().0;
        let a = self.robot.a();
        let w = &self.work;
        let st = &self.state;
        // robot 1's z̃ and ż̃ on x1, y1 (needs only its own ḣ)
        let (s, c) = lanes::sin_cos(st.psi[0]);
        let aw = a * st.w[0];
        let (hx, hy) = (st.u[0] * c - aw * s, st.u[0] * s + aw * c);
        let (xd, vxd) = (w.x0 + w.vx * t, w.vx);
        let r1x = w.pos.0 * (xd - st.x[0]) + w.pos.1 * (vxd - hx);
        let r1y = w.pos.0 * (0.0 - st.y[0]) + w.pos.1 * (0.0 - hy);
        let (sin_td, cos_td) = lanes::sin_cos(w.theta);
        Ctx {
            a,
            th,
            inv_th1: 1.0 / th[0],
            inv_th2: 1.0 / th[1],
            inv_a: 1.0 / a,
            k1d: w.dist.0,
            k2d: w.dist.1,
            k1t: w.bearing.0,
            k2t: w.bearing.1,
            d_des: w.d,
            sin_td,
            cos_td,
            u_max: w.u_max,
            w_max: w.w_max,
            dt: DT,
            r1x,
            r1y,
        }
    }

    /// One step at time `t` [s]: control (31)+(14), saturation, RK4 of (7).
    pub fn step(&mut self, t: f64) {
        let ctx = self.ctx(t);
        match &self.pool {
            None => {
                #[cfg(target_arch = "x86_64")]
                if self.avx2 {
                    // SAFETY: AVX2 and FMA were detected at run time in `new`.
                    unsafe { step_serial_avx2(&ctx, &mut self.state, &mut self.bufs[0]) };
                    return;
                }
                step_serial(&ctx, &mut self.state, &mut self.bufs[0])
            }
            Some(_) => {
                let pool = self.pool.take().expect("several parts have a pool");
                pool.install(|| self.step_parallel(&ctx));
                self.pool = Some(pool);
            }
        }
    }

    /// One step on several threads; called inside the thread pool, so that the two
    /// passes' `rayon::join`s only hand work to the pool's other threads.
    fn step_parallel(&mut self, ctx: &Ctx) {
        let Self {
            state,
            scratch,
            parts,
            avx2,
            sums,
            bufs,
            ..
        } = self;
        let avx2 = *avx2;
        let Scratch { sn, cs, ax, ay } = scratch;
        pass1(ctx, state, parts, sn, cs, ax, ay, sums, bufs, avx2);
        // carries: robot 1's r plus the sums of the parts before
        let (mut cx, mut cy) = (ctx.r1x, ctx.r1y);
        for s in sums.iter_mut() {
            let (a, b) = *s;
            *s = (cx, cy);
            cx += a;
            cy += b;
        }
        let Soa { x, y, psi, u, w } = state;
        pass2(
            ctx,
            parts,
            sums,
            (sn, cs, ax, ay),
            (x, y, psi, u, w),
            bufs,
            avx2,
        );
    }

    /// Runs `steps` steps from the current state, returning to `initial` (and t = 0)
    /// every [`RESET_EVERY`] steps, as the numpy benchmark does.
    pub fn run(&mut self, initial: &Soa, steps: usize) {
        match self.pool.take() {
            None => {
                for k in 0..steps {
                    if k > 0 && k % RESET_EVERY == 0 {
                        self.copy_state_from(initial);
                    }
                    self.step((k % RESET_EVERY) as f64 * DT);
                }
            }
            Some(pool) => {
                // the whole run inside the pool: no hand-over to and from the caller's
                // thread per step
                pool.install(|| {
                    for k in 0..steps {
                        if k > 0 && k % RESET_EVERY == 0 {
                            self.copy_state_from(initial);
                        }
                        let ctx = self.ctx((k % RESET_EVERY) as f64 * DT);
                        self.step_parallel(&ctx);
                    }
                });
                self.pool = Some(pool);
            }
        }
    }

    /// The formation error at time `t`: `|x̃1|, |ỹ1|, max |d̃|, max |θ̃|` (numpy's
    /// `form_errors`), from the library's chain map.
    ///
    /// # Errors
    /// The state is outside the chain's domain or not finite.
    pub fn errors(&self, t: f64) -> Result<[f64; 4], formation_core::FormationError> {
        let n = self.state.len();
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

/// The library's generic closed loop on the same workload: [`Simulator`] with a
/// [`CentralizedController`] of [`Chain`] and [`Unicycle`]s, T = dt = 0.01 s.
///
/// # Errors
/// Invalid parameters.
pub fn generic_simulator(
    n: usize,
    work: &Workload,
    duration: f64,
) -> Result<Simulator<Unicycle, Chain>, ParameterError> {
    let chain = Chain::new(n, 0.0)?;
    let (k1, k2) = work.gains(n);
    let robots = vec![bench_robot(work); n];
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

/// The JSON line of `formation bench`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BenchLine {
    /// n.
    pub robots: usize,
    /// Steps timed.
    pub steps: usize,
    /// Threads used.
    pub threads: usize,
    /// Wall-clock time of the timed steps [s].
    pub wall_s: f64,
    /// `robots · steps / wall_s`.
    pub robot_steps_per_s: f64,
}

/// The outcome of a benchmark run.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchResult {
    /// The JSON line.
    pub line: BenchLine,
    /// `|x̃1|, |ỹ1|, max |d̃|, max |θ̃|` at the end (m, m, m, rad).
    pub final_errors: [f64; 4],
    /// Simulated time of the final state within its 60 s segment [s].
    pub final_time: f64,
}

/// Runs the benchmark: builds the fast chain, warms it up briefly, times `steps` steps.
///
/// # Errors
/// `robots < 2`, `steps = 0`, `threads = 0`, or a non-finite / out-of-domain final state.
pub fn run_bench(robots: usize, steps: usize, threads: usize) -> Result<BenchResult, String> {
    if steps == 0 {
        return Err("invalid --steps = 0: must be at least 1".into());
    }
    if threads == 0 {
        return Err("invalid --threads = 0: must be at least 1".into());
    }
    let work = Workload::default();
    let chain = Chain::new(robots, 0.0).map_err(|e| format!("invalid --robots: {e}"))?;
    let init = initial_layout(robots, &work);
    let mut fast = FastChain::new(chain, bench_robot(&work), work, &init, threads)
        .map_err(|e| e.to_string())?;
    let s0 = Soa::from_stacked(&init);
    // warm-up (pages, caches, thread pool), then back to the initial layout
    fast.run(&s0, steps.min(20));
    fast.copy_state_from(&s0);
    let t0 = Instant::now();
    fast.run(&s0, steps);
    let wall = t0.elapsed().as_secs_f64();
    let final_time = ((steps - 1) % RESET_EVERY + 1) as f64 * DT;
    let final_errors = fast
        .errors(final_time)
        .map_err(|e| format!("the final state left the chain's domain: {e}"))?;
    if final_errors.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "the final formation error is not finite: {final_errors:?}"
        ));
    }
    Ok(BenchResult {
        line: BenchLine {
            robots,
            steps,
            threads: fast.threads(),
            wall_s: wall,
            robot_steps_per_s: robots as f64 * steps as f64 / wall,
        },
        final_errors,
        final_time,
    })
}

/// `formation bench`: prints the JSON line on stdout and the final formation error on
/// stderr; exit status 2 on bad arguments or a failed run.
pub fn main(robots: usize, steps: usize, threads: usize) -> std::process::ExitCode {
    match run_bench(robots, steps, threads) {
        Ok(r) => {
            let line = BenchLine {
                threads,
                ..r.line.clone()
            };
            println!(
                "{}",
                serde_json::to_string(&line).expect("the bench line serializes")
            );
            let [ex, ey, ed, et] = r.final_errors;
            eprintln!(
                "final formation error at t = {:.2} s: |x1 err| = {ex:.3e} m, |y1 err| = {ey:.3e} m, max |d err| = {ed:.3e} m, max |theta err| = {et:.3e} rad{}",
                r.final_time,
                if r.line.threads != threads {
                    format!(
                        " ({} thread(s) used: {} robots make {} block(s) of {BLOCK})",
                        r.line.threads,
                        robots,
                        robots.div_ceil(BLOCK)
                    )
                } else {
                    String::new()
                }
            );
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
            let mut fast = FastChain::new(
                Chain::new(n, 0.0).unwrap(),
                bench_robot(&work),
                work,
                &init,
                threads,
            )
            .unwrap();
            let mut portable = FastChain::new(
                Chain::new(n, 0.0).unwrap(),
                bench_robot(&work),
                work,
                &init,
                threads,
            )
            .unwrap()
            .portable();
            fast.run(&Soa::from_stacked(&init), steps);
            portable.run(&Soa::from_stacked(&init), steps);
            for (path, f) in [("vector", &fast), ("portable", &portable)] {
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
        assert!(run_bench(1, 10, 1).unwrap_err().contains("--robots"));
        assert!(run_bench(5, 0, 1).unwrap_err().contains("--steps"));
        assert!(run_bench(5, 10, 0).unwrap_err().contains("--threads"));
    }

    #[test]
    fn reset_restores_the_layout() {
        let work = Workload::default();
        let n = 5;
        let init = initial_layout(n, &work);
        let s0 = Soa::from_stacked(&init);
        let mut a = FastChain::new(
            Chain::new(n, 0.0).unwrap(),
            bench_robot(&work),
            work,
            &init,
            1,
        )
        .unwrap();
        a.run(&s0, RESET_EVERY + 10);
        let mut b = FastChain::new(
            Chain::new(n, 0.0).unwrap(),
            bench_robot(&work),
            work,
            &init,
            1,
        )
        .unwrap();
        b.run(&s0, 10);
        assert!(max_diff(&a.state().to_stacked(), &b.state().to_stacked()) < 1e-15);
    }
}
