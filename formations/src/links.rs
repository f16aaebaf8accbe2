//! Shared kernels of the distance-and-bearing formations ([`Chain`](crate::Chain),
//! [`LeaderDistanceAngle`](crate::LeaderDistanceAngle)): robot `i+1` placed by a link
//! `(d, θ)` from its parent robot `p(i+1)`,
//!
//! ```text
//! x_{i+1} = x_p − d cos θ,   y_{i+1} = y_p − d sin θ,   θ = f_ζ(x_p − x_{i+1}, y_p − y_{i+1})
//! ```
//!
//! the paper's convention (39)-(41) applied link by link. The parent is `i` for the
//! chain and robot 1 for the leader formation. Every formula here is O(1) per link, so
//! the maps, their Jacobian products and the fused acceleration (31) are O(n).
//!
//! The kernels check slice lengths and the domain of their input, not the robot count:
//! `n ≥ 2` is guaranteed once, by the maps' constructors ([`validate`]).

use crate::MIN_DISTANCE;
use formation_core::angle_on_branch_lane;
use formation_core::fastmath::{sin_cos, sin_cos_any};
use formation_core::simd::{Isa, LANES, Lane};
use formation_core::{FormationError, LANE_ZETA_MAX, Real, angle_on_branch, angle_on_branch_f64};
use formation_core::{dispatch, isa_variants};

/// How a robot's parent is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Topology {
    /// Robot `i+1` hangs on robot `i`.
    Chain,
    /// Every robot hangs on robot 1.
    Star,
}

impl Topology {
    /// The parent (0-based) of robot `j ≥ 1` (0-based).
    #[inline]
    pub(crate) fn parent(self, j: usize) -> usize {
        match self {
            Topology::Chain => j - 1,
            Topology::Star => 0,
        }
    }
}

/// One link's formation state and rates, computed from the relative position
/// `(Δx, Δy) = h_p − h_j` \[m\] and relative velocity `(Δẋ, Δẏ)` [m/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkState {
    /// Distance `d = |h_p − h_j|` \[m\].
    pub d: f64,
    /// `cos θ = Δx / d`.
    pub cos: f64,
    /// `sin θ = Δy / d`.
    pub sin: f64,
    /// `ḋ = (Δx Δẋ + Δy Δẏ) / d` [m/s].
    pub d_dot: f64,
    /// `θ̇ = (Δx Δẏ − Δy Δẋ) / d²` [rad/s].
    pub theta_dot: f64,
}

impl LinkState {
    /// The link's `d, cos θ, sin θ, ḋ, θ̇` (rows of `z² = J ξ̇`, eqs. 27 and 38, for
    /// one link). Singular at `d = 0`: the caller checks `d ≥ MIN_DISTANCE`.
    #[inline(always)]
    pub fn new(dx: f64, dy: f64, dvx: f64, dvy: f64) -> Self {
        let d2 = dx * dx + dy * dy;
        let d = d2.sqrt();
        let inv_d = 1.0 / d;
        let inv_d2 = inv_d * inv_d;
        Self {
            d,
            cos: dx * inv_d,
            sin: dy * inv_d,
            d_dot: (dx * dvx + dy * dvy) * inv_d,
            theta_dot: (dx * dvy - dy * dvx) * inv_d2,
        }
    }

    /// The link from its formation state: distance `d` \[m\], bearing `θ` \[rad\] and their
    /// rates `ḋ` [m/s], `θ̇` [rad/s] (the link's rows of z¹ and z²).
    #[inline(always)]
    pub fn polar(d: f64, theta: f64, d_dot: f64, theta_dot: f64) -> Self {
        let (sin, cos) = sin_cos_any(theta);
        Self {
            d,
            cos,
            sin,
            d_dot,
            theta_dot,
        }
    }

    /// The link's contribution to the commanded acceleration (31):
    /// `ξ̈_j − ξ̈_p = J̄_link [r_d; r_θ] + (J̄̇ z²)_link`, i.e. the second time derivative
    /// of `−d (cos θ, sin θ)` with `d̈ → r_d`, `θ̈ → r_θ`:
    ///
    /// ```text
    /// a_x = −(r_d cos θ − d sin θ r_θ) + 2 ḋ θ̇ sin θ + d θ̇² cos θ
    /// a_y = −(r_d sin θ + d cos θ r_θ) − 2 ḋ θ̇ cos θ + d θ̇² sin θ
    /// ```
    /// Units: m/s².
    #[inline(always)]
    pub fn acceleration(&self, r_d: f64, r_theta: f64) -> (f64, f64) {
        let (d, c, s, dd, td) = (self.d, self.cos, self.sin, self.d_dot, self.theta_dot);
        let dtt = d * td * td;
        let cross = 2.0 * dd * td;
        (
            -(r_d * c - d * s * r_theta) + cross * s + dtt * c,
            -(r_d * s + d * c * r_theta) - cross * c + dtt * s,
        )
    }
}

/// φ₁: `z = [x1, y1, d_2, θ_2, …, d_n, θ_n]` where link `j` joins robot `j` to its parent.
pub(crate) fn forward<T: Real>(
    top: Topology,
    n: usize,
    zeta: f64,
    xi: &[T],
    z: &mut [T],
) -> Result<(), FormationError> {
    forward_with(top, n, zeta, xi, z, angle_on_branch)
}

/// [`forward`] with the bearing computed by `angle` (the f64 hot path passes
/// [`angle_on_branch_f64`]).
fn forward_with<T: Real>(
    top: Topology,
    n: usize,
    zeta: f64,
    xi: &[T],
    z: &mut [T],
    angle: impl Fn(T, T, f64) -> T,
) -> Result<(), FormationError> {
    FormationError::check_len("ξ", 2 * n, xi.len())?;
    FormationError::check_len("z¹", 2 * n, z.len())?;
    FormationError::check_finite("ξ", xi)?;
    z[0] = xi[0];
    z[1] = xi[1];
    for j in 1..n {
        let p = top.parent(j);
        let dx = xi[2 * p] - xi[2 * j];
        let dy = xi[2 * p + 1] - xi[2 * j + 1];
        let d = (dx * dx + dy * dy).sqrt();
        FormationError::check_separated(p + 1, j + 1, d.re(), MIN_DISTANCE)?;
        z[2 * j] = d;
        z[2 * j + 1] = angle(dx, dy, zeta);
    }
    Ok(())
}

/// Checks the domain of φ₁⁻¹: every distance finite and > 0, every angle finite.
pub(crate) fn check_inverse_domain<T: Real>(n: usize, z: &[T]) -> Result<(), FormationError> {
    FormationError::check_len("z¹", 2 * n, z.len())?;
    FormationError::check_finite("z¹", z)?;
    for j in 1..n {
        let d = z[2 * j].re();
        if !(d > 0.0) {
            return Err(FormationError::OutOfDomain {
                component: 2 * j + 1,
                value: d,
                reason: "a link distance must be > 0",
            });
        }
    }
    Ok(())
}

/// The checks of [`inverse`] alone, in its order: `Ok` exactly when it succeeds.
pub(crate) fn check_inverse(n: usize, z: &[f64], xi: &[f64]) -> Result<(), FormationError> {
    check_inverse_domain(n, z)?;
    FormationError::check_len("ξ", 2 * n, xi.len())
}

/// φ₁⁻¹: `h_j = h_p − d_j (cos θ_j, sin θ_j)`.
pub(crate) fn inverse<T: Real>(
    top: Topology,
    n: usize,
    z: &[T],
    xi: &mut [T],
) -> Result<(), FormationError> {
    check_inverse_domain(n, z)?;
    FormationError::check_len("ξ", 2 * n, xi.len())?;
    xi[0] = z[0];
    xi[1] = z[1];
    for j in 1..n {
        let p = top.parent(j);
        let (d, th) = (z[2 * j], z[2 * j + 1]);
        let (s, c) = th.sin_cos();
        xi[2 * j] = xi[2 * p] - d * c;
        xi[2 * j + 1] = xi[2 * p + 1] - d * s;
    }
    Ok(())
}

/// Hand-written `z¹ = φ₁(ξ)`, `z² = J(ξ)ξ̇` in one O(n) pass: the links lane-wise
/// ([`state_links`], with the widest instruction set this CPU has) when every input is
/// finite and every link at least [`MIN_DISTANCE`] long; otherwise (and for the error
/// naming what is wrong) the link-by-link [`state_checked`]. Both give the same bits.
pub(crate) fn state(
    top: Topology,
    n: usize,
    zeta: f64,
    xi: &[f64],
    xi_dot: &[f64],
    z1: &mut [f64],
    z2: &mut [f64],
) -> Result<(), FormationError> {
    let m = 2 * n;
    if xi.len() == m && xi_dot.len() == m && z1.len() == m && z2.len() == m {
        let ok = dispatch!(
            Isa::detect(),
            state_links,
            state_links_avx2,
            state_links_avx512,
            (top, n, zeta, xi, xi_dot, z1, z2)
        );
        if ok {
            return Ok(());
        }
    }
    state_checked(top, n, zeta, xi, xi_dot, z1, z2)
}

/// The links of [`state`] without a branch per link: writes `z¹, z²` and returns true if
/// the inputs are in the domain (ξ, ξ̇ finite, every `d ≥ MIN_DISTANCE`, and
/// `|ζ| ≤` [`LANE_ZETA_MAX`] for the branch-free bearing), when the
/// values are those of [`state_checked`]; false (values unspecified) otherwise. Every
/// robot is on a link to robot 1, so finite link differences and a finite robot 1 mean
/// a finite ξ and ξ̇. Slices of length `2n` (the caller checks).
#[inline(always)]
fn state_links(
    top: Topology,
    n: usize,
    zeta: f64,
    xi: &[f64],
    xi_dot: &[f64],
    z1: &mut [f64],
    z2: &mut [f64],
) -> bool {
    let (xi, xi_dot) = (&xi[..2 * n], &xi_dot[..2 * n]);
    let (z1, z2) = (&mut z1[..2 * n], &mut z2[..2 * n]);
    let mut ok = xi[0].is_finite()
        & xi[1].is_finite()
        & xi_dot[0].is_finite()
        & xi_dot[1].is_finite()
        & (zeta.abs() <= LANE_ZETA_MAX);
    z1[0] = xi[0];
    z1[1] = xi[1];
    z2[0] = xi_dot[0];
    z2[1] = xi_dot[1];
    // whole groups of LANES links: gather, compute on columns (which vectorizes), scatter
    let mut j0 = 1;
    while j0 + LANES <= n {
        let (mut dx, mut dy, mut dvx, mut dvy) =
            ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
        for k in 0..LANES {
            (dx[k], dy[k], dvx[k], dvy[k]) = link_differences(top, xi, xi_dot, j0 + k);
        }
        let (mut d, mut th, mut dd, mut td) =
            ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
        let mut good = [true; LANES];
        for k in 0..LANES {
            (d[k], th[k], dd[k], td[k], good[k]) = link_values(dx[k], dy[k], dvx[k], dvy[k], zeta);
        }
        ok &= good.iter().fold(true, |all, &g| all & g);
        for k in 0..LANES {
            let j = j0 + k;
            z1[2 * j] = d[k];
            z1[2 * j + 1] = th[k];
            z2[2 * j] = dd[k];
            z2[2 * j + 1] = td[k];
        }
        j0 += LANES;
    }
    for j in j0..n {
        let (dx, dy, dvx, dvy) = link_differences(top, xi, xi_dot, j);
        let good;
        (z1[2 * j], z1[2 * j + 1], z2[2 * j], z2[2 * j + 1], good) =
            link_values(dx, dy, dvx, dvy, zeta);
        ok &= good;
    }
    ok
}

/// Link `j`'s `Δx, Δy, Δẋ, Δẏ` (its parent's minus robot `j`'s).
#[inline(always)]
fn link_differences(top: Topology, xi: &[f64], xi_dot: &[f64], j: usize) -> (f64, f64, f64, f64) {
    let p = top.parent(j);
    (
        xi[2 * p] - xi[2 * j],
        xi[2 * p + 1] - xi[2 * j + 1],
        xi_dot[2 * p] - xi_dot[2 * j],
        xi_dot[2 * p + 1] - xi_dot[2 * j + 1],
    )
}

/// A link's `d, θ, ḋ, θ̇` from its differences (the bearing branch-free,
/// [`angle_on_branch_lane`]), and whether it is in the domain of the lane-wise
/// [`state_links`]: finite differences, `d ≥ MIN_DISTANCE`.
#[inline(always)]
fn link_values(dx: f64, dy: f64, dvx: f64, dvy: f64, zeta: f64) -> (f64, f64, f64, f64, bool) {
    let l = LinkState::new(dx, dy, dvx, dvy);
    let good =
        dx.is_finite() & dy.is_finite() & dvx.is_finite() & dvy.is_finite() & (l.d >= MIN_DISTANCE);
    let theta = angle_on_branch_lane(dx, dy, zeta);
    (l.d, theta, l.d_dot, l.theta_dot, good)
}

isa_variants!(state_links, state_links_avx2, state_links_avx512,
    (top: Topology, n: usize, zeta: f64, xi: &[f64], xi_dot: &[f64], z1: &mut [f64], z2: &mut [f64]) -> bool);

/// [`state`] link by link, each input and link checked: the reference, and the path that
/// names the first value outside the domain.
fn state_checked(
    top: Topology,
    n: usize,
    zeta: f64,
    xi: &[f64],
    xi_dot: &[f64],
    z1: &mut [f64],
    z2: &mut [f64],
) -> Result<(), FormationError> {
    forward_with(top, n, zeta, xi, z1, angle_on_branch_f64)?;
    FormationError::check_len("ξ̇", 2 * n, xi_dot.len())?;
    FormationError::check_len("z²", 2 * n, z2.len())?;
    FormationError::check_finite("ξ̇", xi_dot)?;
    z2[0] = xi_dot[0];
    z2[1] = xi_dot[1];
    for j in 1..n {
        let p = top.parent(j);
        let l = LinkState::new(
            xi[2 * p] - xi[2 * j],
            xi[2 * p + 1] - xi[2 * j + 1],
            xi_dot[2 * p] - xi_dot[2 * j],
            xi_dot[2 * p + 1] - xi_dot[2 * j + 1],
        );
        z2[2 * j] = l.d_dot;
        z2[2 * j + 1] = l.theta_dot;
    }
    Ok(())
}

/// Hand-written `J̄(z¹) r`: `ξ̇_j = ξ̇_p − ṙ_d (cos θ, sin θ) − d ṙ_θ (−sin θ, cos θ)`.
pub(crate) fn jbar_mul(
    top: Topology,
    n: usize,
    z1: &[f64],
    r: &[f64],
    out: &mut [f64],
) -> Result<(), FormationError> {
    check_inverse_domain(n, z1)?;
    FormationError::check_len("r", 2 * n, r.len())?;
    FormationError::check_len("J̄ r", 2 * n, out.len())?;
    out[0] = r[0];
    out[1] = r[1];
    for j in 1..n {
        let p = top.parent(j);
        let (d, (s, c)) = (z1[2 * j], sin_cos_any(z1[2 * j + 1]));
        let (rd, rt) = (r[2 * j], r[2 * j + 1]);
        out[2 * j] = out[2 * p] - (rd * c - d * s * rt);
        out[2 * j + 1] = out[2 * p + 1] - (rd * s + d * c * rt);
    }
    Ok(())
}

/// Hand-written fused `μ = J̄(z¹) r + J̄̇(z)z²` (31) in one O(n) pass; with `r = 0` it is
/// `J̄̇(z)z²` alone. Each link's term lane-wise and then the sum over the path to robot 1
/// ([`acceleration_links`]) when `z¹` is finite, every distance > 0 and every bearing
/// within the fast `sin_cos`'s range (`|θ| < 1e8` rad); otherwise (and for the error)
/// link by link ([`acceleration_checked`]). Both give the same bits.
pub(crate) fn acceleration(
    top: Topology,
    n: usize,
    z1: &[f64],
    z2: &[f64],
    r: Option<&[f64]>,
    mu: &mut [f64],
) -> Result<(), FormationError> {
    let m = 2 * n;
    if z1.len() == m && z2.len() == m && mu.len() == m && r.is_none_or(|r| r.len() == m) {
        let ok = dispatch!(
            Isa::detect(),
            acceleration_links,
            acceleration_links_avx2,
            acceleration_links_avx512,
            (top, n, z1, z2, r, mu)
        );
        if ok {
            return Ok(());
        }
    }
    acceleration_checked(top, n, z1, z2, r, mu)
}

/// The links of [`acceleration`] without a branch per link: each link's term into its
/// rows of `μ`, then `μ_j += μ_{p(j)}` in robot order; true if `z¹` is in the domain
/// (finite, distances > 0, `|θ| < 1e8`), when `μ` is that of [`acceleration_checked`]
/// (`a + b = b + a` exactly); false (values unspecified) otherwise. Slices of length
/// `2n` (the caller checks).
#[inline(always)]
fn acceleration_links(
    top: Topology,
    n: usize,
    z1: &[f64],
    z2: &[f64],
    r: Option<&[f64]>,
    mu: &mut [f64],
) -> bool {
    let (z1, z2, mu) = (&z1[..2 * n], &z2[..2 * n], &mut mu[..2 * n]);
    let mut ok = z1[0].is_finite() & z1[1].is_finite();
    (mu[0], mu[1]) = r.map_or((0.0, 0.0), |r| (r[0], r[1]));
    let rr = |j: usize| r.map_or((0.0, 0.0), |r| (r[2 * j], r[2 * j + 1]));
    // whole groups of LANES links: gather, compute on columns (which vectorizes), scatter
    let mut j0 = 1;
    while j0 + LANES <= n {
        let z = |k: usize| -> Lane { std::array::from_fn(|i| z1[2 * (j0 + i) + k]) };
        let v = |k: usize| -> Lane { std::array::from_fn(|i| z2[2 * (j0 + i) + k]) };
        let (d, th, dd, td) = (z(0), z(1), v(0), v(1));
        let (rd, rt): (Lane, Lane) = (
            std::array::from_fn(|i| rr(j0 + i).0),
            std::array::from_fn(|i| rr(j0 + i).1),
        );
        let (mut ax, mut ay) = ([0.0; LANES], [0.0; LANES]);
        for i in 0..LANES {
            (ax[i], ay[i]) = link_term(d[i], th[i], dd[i], td[i], rd[i], rt[i]);
        }
        // the domain over the group with one test per lane folded into one flag (an
        // array of flags was assembled byte by byte)
        ok &= (0..LANES).fold(true, |all, i| all & in_acceleration_domain(d[i], th[i]));
        for i in 0..LANES {
            mu[2 * (j0 + i)] = ax[i];
            mu[2 * (j0 + i) + 1] = ay[i];
        }
        j0 += LANES;
    }
    for j in j0..n {
        let (d, th) = (z1[2 * j], z1[2 * j + 1]);
        let (rd, rt) = rr(j);
        (mu[2 * j], mu[2 * j + 1]) = link_term(d, th, z2[2 * j], z2[2 * j + 1], rd, rt);
        ok &= in_acceleration_domain(d, th);
    }
    // the sum along the path to robot 1, carried in registers (not re-read from memory)
    let (mut cx, mut cy) = (mu[0], mu[1]);
    for j in 1..n {
        if top == Topology::Star {
            (cx, cy) = (mu[0], mu[1]);
        }
        cx += mu[2 * j];
        cy += mu[2 * j + 1];
        mu[2 * j] = cx;
        mu[2 * j + 1] = cy;
    }
    ok
}

/// One link's term of `μ` (31) from its rows `d, θ` of `z¹`, `ḋ, θ̇` of `z²` and `r_d, r_θ`
/// of `r` ([`LinkState::acceleration`] with the fast `sin_cos`, valid for `|θ| < 1e8`).
#[inline(always)]
fn link_term(d: f64, th: f64, d_dot: f64, theta_dot: f64, rd: f64, rt: f64) -> (f64, f64) {
    let (sin, cos) = sin_cos(th);
    let l = LinkState {
        d,
        cos,
        sin,
        d_dot,
        theta_dot,
    };
    l.acceleration(rd, rt)
}

/// Whether a link's `d, θ` are in the domain of the lane-wise [`acceleration_links`]:
/// `d` finite and > 0, `|θ| < 1e8` (the fast `sin_cos`'s range; NaN fails).
#[inline(always)]
fn in_acceleration_domain(d: f64, th: f64) -> bool {
    d.is_finite() & (d > 0.0) & (th.abs() < 1e8)
}

isa_variants!(acceleration_links, acceleration_links_avx2, acceleration_links_avx512,
    (top: Topology, n: usize, z1: &[f64], z2: &[f64], r: Option<&[f64]>, mu: &mut [f64]) -> bool);

/// [`acceleration`] link by link with its domain checked first: the reference, and the
/// path that names the first value outside the domain.
fn acceleration_checked(
    top: Topology,
    n: usize,
    z1: &[f64],
    z2: &[f64],
    r: Option<&[f64]>,
    mu: &mut [f64],
) -> Result<(), FormationError> {
    check_inverse_domain(n, z1)?;
    FormationError::check_len("z²", 2 * n, z2.len())?;
    FormationError::check_len("μ", 2 * n, mu.len())?;
    if let Some(r) = r {
        FormationError::check_len("r", 2 * n, r.len())?;
        mu[0] = r[0];
        mu[1] = r[1];
    } else {
        mu[0] = 0.0;
        mu[1] = 0.0;
    }
    for j in 1..n {
        let p = top.parent(j);
        let l = LinkState::polar(z1[2 * j], z1[2 * j + 1], z2[2 * j], z2[2 * j + 1]);
        let (rd, rt) = r.map_or((0.0, 0.0), |r| (r[2 * j], r[2 * j + 1]));
        let (ax, ay) = l.acceleration(rd, rt);
        mu[2 * j] = mu[2 * p] + ax;
        mu[2 * j + 1] = mu[2 * p + 1] + ay;
    }
    Ok(())
}

/// The linked pairs `[p(j), j]` (1-based), one per link `d{p}_{j}, theta{p}_{j}`.
pub(crate) fn pairs(top: Topology, n: usize) -> Vec<[usize; 2]> {
    (1..n).map(|j| [top.parent(j) + 1, j + 1]).collect()
}

/// Components `x1, y1, d{p}_{j}, theta{p}_{j}` (1-based robot numbers).
pub(crate) fn components(top: Topology, n: usize, zeta: f64) -> Vec<formation_core::Component> {
    use formation_core::{Component, ComponentKind};
    let mut v = Vec::with_capacity(2 * n);
    v.push(Component::new("x1", ComponentKind::Position));
    v.push(Component::new("y1", ComponentKind::Position));
    for j in 1..n {
        let p = top.parent(j);
        v.push(Component::new(
            format!("d{}_{}", p + 1, j + 1),
            ComponentKind::Length,
        ));
        v.push(Component::new(
            format!("theta{}_{}", p + 1, j + 1),
            ComponentKind::Angle { zeta },
        ));
    }
    v
}

/// The constructors' check: `n ≥ 2` robots and a finite branch start ζ \[rad\].
pub(crate) fn validate(n: usize, zeta: f64) -> Result<(), formation_core::ParameterError> {
    if n < 2 {
        return Err(formation_core::ParameterError::new(
            "formation.robots",
            n,
            "a formation needs at least 2 robots",
        ));
    }
    formation_core::error::require_finite("formation.zeta", zeta)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reproducible value in (−m, m) for case `c`, entry `k`.
    fn draw(c: u64, k: u64, m: f64) -> f64 {
        m * formation_core::uncertainty::uniform_pm1(0, c, k, 0)
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// `check_inverse` accepts exactly what `inverse` accepts and refuses the rest with
    /// the same error: valid states, a zero or negative distance, NaN and infinite
    /// entries, a short `ξ`.
    #[test]
    fn check_inverse_agrees_with_inverse() {
        for top in [Topology::Chain, Topology::Star] {
            for n in [2, 5, 12] {
                for case in 0..30u64 {
                    let m = 2 * n;
                    let c = case + 100 * n as u64;
                    let mut z: Vec<f64> = (0..m).map(|k| draw(c, k as u64, 4.0)).collect();
                    for j in 1..n {
                        z[2 * j] = z[2 * j].abs() + 0.1;
                    }
                    let k = (case as usize * 7) % m;
                    match case % 6 {
                        1 => z[2 * (1 + case as usize % (n - 1))] = 0.0,
                        2 => z[2 * (1 + case as usize % (n - 1))] = -0.5,
                        3 => z[k] = f64::NAN,
                        4 => z[k] = f64::INFINITY,
                        _ => {}
                    }
                    let len = if case % 6 == 5 { m - 1 } else { m };
                    let (a, mut b) = (vec![0.0; len], vec![0.0; len]);
                    let got = check_inverse(n, &z, &a);
                    let want = inverse(top, n, &z, &mut b);
                    assert_eq!(
                        format!("{got:?}"),
                        format!("{want:?}"),
                        "{top:?} n = {n} case {case}"
                    );
                }
            }
        }
    }

    /// The lane-wise links equal the checked link-by-link path bit for bit, inside the
    /// domain, and hand over to it (same error) outside: a coincident pair, a NaN or
    /// infinite input, a bearing beyond the fast range, a zero distance.
    #[test]
    fn lane_wise_links_equal_the_checked_path() {
        for top in [Topology::Chain, Topology::Star] {
            for n in [2, 3, 9, 17, 40] {
                for case in 0..40u64 {
                    let c = case + 1000 * n as u64;
                    let m = 2 * n;
                    let mut xi: Vec<f64> = (0..m).map(|k| draw(c, k as u64, 20.0)).collect();
                    let mut xi_dot: Vec<f64> =
                        (0..m).map(|k| draw(c, (m + k) as u64, 2.0)).collect();
                    let r: Vec<f64> = (0..m).map(|k| draw(c, (2 * m + k) as u64, 3.0)).collect();
                    match case % 8 {
                        1 => {
                            let j = 1 + case as usize % (n - 1);
                            let p = top.parent(j);
                            xi[2 * j] = xi[2 * p] + 1e-12;
                            xi[2 * j + 1] = xi[2 * p + 1];
                        }
                        2 => xi[(case as usize * 7) % m] = f64::NAN,
                        3 => xi_dot[(case as usize * 5) % m] = f64::INFINITY,
                        4 => xi[(case as usize * 3) % m] = f64::NEG_INFINITY,
                        _ => {}
                    }
                    let zeta = draw(c, 4 * m as u64, 3.0);
                    let (mut z1, mut z2) = (vec![0.0; m], vec![0.0; m]);
                    let (mut w1, mut w2) = (vec![0.0; m], vec![0.0; m]);
                    let got = state(top, n, zeta, &xi, &xi_dot, &mut z1, &mut z2);
                    let want = state_checked(top, n, zeta, &xi, &xi_dot, &mut w1, &mut w2);
                    // Debug text: a NaN value in the error is not == itself
                    assert_eq!(
                        format!("{got:?}"),
                        format!("{want:?}"),
                        "{top:?} n = {n} case {case}"
                    );
                    if want.is_ok() {
                        assert_eq!(bits(&z1), bits(&w1), "z¹ {top:?} n = {n} case {case}");
                        assert_eq!(bits(&z2), bits(&w2), "z² {top:?} n = {n} case {case}");
                    }
                    // the acceleration from a z¹ given directly (any bearing)
                    let mut zz: Vec<f64> =
                        (0..m).map(|k| draw(c, (5 * m + k) as u64, 9.0)).collect();
                    for j in 1..n {
                        zz[2 * j] = zz[2 * j].abs() + 0.1;
                    }
                    match case % 8 {
                        5 => zz[2 * (1 + case as usize % (n - 1)) + 1] = 3e8,
                        6 => zz[2 * (1 + case as usize % (n - 1))] = 0.0,
                        7 => zz[(case as usize) % m] = f64::NAN,
                        _ => {}
                    }
                    for rr in [Some(r.as_slice()), None] {
                        let (mut mu, mut mu_ref) = (vec![0.0; m], vec![0.0; m]);
                        let got = acceleration(top, n, &zz, &xi_dot, rr, &mut mu);
                        let want = acceleration_checked(top, n, &zz, &xi_dot, rr, &mut mu_ref);
                        assert_eq!(
                            format!("{got:?}"),
                            format!("{want:?}"),
                            "μ {top:?} n = {n} case {case}"
                        );
                        if want.is_ok() {
                            assert_eq!(bits(&mu), bits(&mu_ref), "μ {top:?} n = {n} case {case}");
                        }
                    }
                }
            }
        }
    }
}
