//! A velocity-level barrier certificate: the Robotarium's `barrier_certificate(dxi, x)`
//! for single integrators `ṗ_i = v_i`, solved by Clarabel, and its unicycle variant
//! through the near-identity map of a point ahead of the axle.
//!
//! [`CbfFilter`](crate::CbfFilter) works on the accelerations `υ` of the double
//! integrators `ḧ = υ` of the paper's linearization; this module is for controllers that
//! command velocities of points — the Robotarium's users, whose scripts call
//! `si_barrier_cert(dxi, x)` every period.
//!
//! # Barrier
//! For robots `i < j` with points `p_i`, `p_j` \[m\], `dp = p_i − p_j`, `ℓ = |dp|` and the
//! safety distance `D` \[m\] (the Robotarium's `safety_radius`, a distance between
//! points),
//!
//! ```text
//! h_ij = |dp|² − D²  [m²],     ḣ_ij = 2 dpᵀ(v_i − v_j)
//! ```
//!
//! and the certificate keeps `ḣ_ij ≥ −γ α(h_ij)` for every pair, written as the linear row
//!
//! ```text
//! −2 dpᵀ(v_i − v_j) ≤ γ α(h_ij)      α(h) = h³ (BarrierShape::Cubic) or h (Linear)
//! ```
//!
//! stored divided by `2ℓ` (so that it is in m/s: `−nᵀ(v_i − v_j) − σ_ij ≤ γα(h)/(2ℓ)`,
//! `n = dp/ℓ`), relaxed by a slack `σ_ij ≥ 0` of its own. `γ` \[1/(m⁴·s)\] for the cubic,
//! \[1/s\] for the linear shape.
//!
//! **The default is the cubic, as the Robotarium's** (`γ = 100`): it lets robots close in
//! at full speed while they are far apart (`γh³` is large) and brakes them hard only near
//! `h = 0`, and — the reason that decides it — it is safe at the Robotarium's 33 ms
//! period, where the linear shape with the same gain is not (see *Sampled data*).
//!
//! ## Why `{h ≥ 0}` is forward invariant
//! `α` is continuous, increasing and `α(0) = 0` (an extended class-K function). Along a
//! solution with `ḣ ≥ −γα(h)`, the comparison lemma gives `h(t) ≥ y(t)` where
//! `ẏ = −γα(y)`, `y(0) = h(0)`; `y ≡ 0` is an equilibrium of that scalar ODE and its
//! solutions are unique, so `y(0) ≥ 0` implies `y(t) ≥ 0` for all `t`, hence `h(t) ≥ 0`.
//! (For the cubic, `y(t) = h₀/√(1 + 2γh₀²t)`: it approaches the boundary but does not
//! reach it.)
//!
//! ## Sampled data
//! The controller runs every `T` and holds `v` in between (zero-order hold). With `v`
//! held, `dp(τ) = dp + τ dv` and `h(τ) = h + 2τ dpᵀdv + τ²|dv|²`: a convex quadratic,
//! above its tangent, so the row gives
//!
//! ```text
//! h_{k+1} ≥ h_k + 2T dpᵀdv ≥ h_k − T · min(γα(h_k), 4ℓ_k V̄)
//! ```
//!
//! where `V̄` bounds every speed (`|v_i| ≤ V̄`, so `|dv| ≤ 2V̄`). `h_{k+1} ≥ 0` follows
//! from `h_k ≥ 0` for every state when `T ≤ T̄ = inf_{h>0} h / min(γα(h), 4V̄√(h + D²))`
//! ([`BarrierCertificate::max_safe_period`]). For the linear shape `T̄ = 1/γ` (10 ms at
//! `γ = 100`, shorter than the Robotarium's 33 ms: there the linear barrier lets two
//! robots overlap); for the cubic `T̄` is where `1/(γh²) = h/(4V̄√(h + D²))`, 0.44 s for the
//! defaults. The bound is exact for single integrators; for unicycles the point's
//! velocity turns by `ωT` within the hold, which it does not cover.
//!
//! # The QP
//! Decision `x = [v_1; …; v_n; σ_1; …; σ_P]` (P pairs in range):
//!
//! ```text
//! minimize   ½ Σ_i |v_i − v̂_i|² + Σ_r (ρ₁ σ_r + ½ ρ₂ σ_r²)
//! subject to every barrier row (relaxed by its σ_r), σ_r ≥ 0,
//!            the speed limit of every robot (below)
//! ```
//!
//! `v̂_i` is `dxi_i` scaled to `|v̂_i| ≤ V` as the Robotarium does before its QP
//! ([`VelocityConfig::magnitude_limit`]). The speed limit is hard: a regular polygon
//! inscribed in the disc `|v| ≤ V` ([`SpeedLimit::Polygon`], 8 sides by default: `|v| ≤ V`
//! exactly, down to `V cos(π/8) = 0.92 V` between the vertices), or the box
//! `|v_x|, |v_y| ≤ V` ([`SpeedLimit::Box`], `|v| ≤ √2 V`); the unicycle variant adds
//! `|ω| ≤ ω̄` exactly as the two rows `±e⊥ᵀv ≤ dω̄`. `v = 0` meets every speed row, so the
//! QP is always feasible and, strictly convex, has one solution.
//!
//! The slacks are **per pair**: a pair that no admissible velocity can keep (already
//! inside `D` and unable to part fast enough) is relaxed alone, while every other pair's
//! row still holds. The linear term makes the penalty exact (`σ = 0` whenever the rows can
//! be met and `ρ₁` exceeds the row's multiplier); the report gives the largest slack, the
//! pairs relaxed and the worst one. It never returns zeros or the nominal in place of a
//! solution: a solver failure is an error ([`VelocityError::Solver`]). When `v̂` meets
//! every row it is the unique solution and is returned as it is, without a solve.
//!
//! # Pairs in range
//! A row can bind only if `γα(h)/(2ℓ) < 2V̄` (the most `−nᵀ(v_i − v_j)` can be), and
//! `γα(ℓ² − D²)/(2ℓ)` increases with `ℓ > D`, so pairs farther than the root `R` of
//! `γα(R² − D²) = 4RV̄` are redundant: leaving them out does not change the solution.
//! The certificate finds them with the crate's cell grid ([`CellGrid`]) at that range
//! (0.42 m for the defaults) unless a larger [`VelocityConfig::sensing_range`] is given,
//! so the QP has `2n + P` variables and `P` pairs, not `n(n − 1)/2`. Clarabel's solver is
//! updated in place while the set of pairs in range is unchanged and rebuilt when it
//! changes.
//!
//! # Unicycles
//! A unicycle at `(x, y, θ)` with `(v, ω)` moves the point `p = (x, y) + d e`, `e =
//! (cos θ, sin θ)`, `d > 0` the projection distance, at `ṗ = v e + dω e⊥`: an invertible
//! map, `v = eᵀṗ`, `ω = e⊥ᵀṗ / d` ([`uni_to_si_states`], [`uni_to_si_dynamics`],
//! [`si_to_uni_dynamics`]). [`UnicycleBarrierCertificate`] maps the commands to the
//! points, certifies the points and maps back. Bodies are discs centred on the axles, and
//! `|c_i − c_j| ≥ |p_i − p_j| − 2d`, so the points are kept `D = r + 2d` apart to keep
//! the axles `r` (the unicycle `safety_radius`) apart for every pair of headings.
//!
//! # Example
//! ```
//! use formation_safety::velocity::{BarrierCertificate, VelocityConfig};
//!
//! // two robots 0.3 m apart, driving at each other at 0.2 m/s
//! let x = [[-0.15, 0.0], [0.15, 0.0]];
//! let dxi = [[0.2, 0.0], [-0.2, 0.0]];
//! let mut cert = BarrierCertificate::new(VelocityConfig::default()).unwrap();
//! let mut safe = [[0.0; 2]; 2];
//! let report = cert.filter(&dxi, &x, &mut safe).unwrap();
//! assert!(report.active && report.slack == 0.0);
//! assert!(safe[0][0] < 0.2 && safe[0][0] > 0.0); // slowed, not stopped
//! ```

use crate::neighbours::CellGrid;
use crate::qp::{self, Kind, Pattern, Row, key, unkey};
use formation_core::nalgebra::Vector2;
use formation_core::safety::SolverFailure;
use thiserror::Error;

/// The class-K function `α` of the barrier row `ḣ ≥ −γα(h)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BarrierShape {
    /// `α(h) = h³`, the Robotarium's (default).
    #[default]
    Cubic,
    /// `α(h) = h`.
    Linear,
}

impl BarrierShape {
    /// `α(h)` \[m⁶ or m²\].
    pub fn alpha(self, h: f64) -> f64 {
        match self {
            Self::Cubic => h * h * h,
            Self::Linear => h,
        }
    }
}

/// The per-robot speed limit, as linear rows on `v_i`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpeedLimit {
    /// A regular polygon of `sides` (≥ 3) inscribed in the disc `|v| ≤ V`, a vertex
    /// along +x (the octagon's vertices are along the axes and the diagonals).
    Polygon {
        /// Number of sides (3 ..= 64).
        sides: u8,
    },
    /// The box `|v_x| ≤ V`, `|v_y| ≤ V` (so `|v| ≤ √2 V`).
    Box,
}

impl Default for SpeedLimit {
    fn default() -> Self {
        Self::Polygon { sides: 8 }
    }
}

/// Settings of a [`BarrierCertificate`]. The defaults are the Robotarium's
/// (`create_single_integrator_barrier_certificate`): `D = 0.17` m, `γ = 100`, cubic,
/// `V = 0.2` m/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityConfig {
    /// `D` \[m\] > 0: the distance kept between the points.
    pub safety_radius: f64,
    /// `γ` > 0 (units of `1/(s·m^(2k−2))` for `α(h) = h^k`).
    pub barrier_gain: f64,
    /// `α`.
    pub shape: BarrierShape,
    /// `V` \[m/s\] > 0, finite: every nominal is scaled to `|v̂| ≤ V` and the output kept in
    /// [`speed_limit`](Self::speed_limit).
    pub magnitude_limit: f64,
    /// The shape of the speed limit.
    pub speed_limit: SpeedLimit,
    /// Pairs farther apart than this \[m\] are left out. `None`: the range beyond which no
    /// row can bind (exact). A smaller value than that is refused.
    pub sensing_range: Option<f64>,
    /// Deadlock breaking \[m/s\] ≥ 0: every pair whose row the nominal violates steers
    /// both robots to their right by this speed in the QP's target (0, the Robotarium's
    /// behaviour, is the least change).
    pub right_hand_bias: f64,
    /// `ρ₁` \[1\] > 0: linear cost of a slack \[m/s\].
    pub slack_linear: f64,
    /// `ρ₂` > 0: quadratic cost of a slack.
    pub slack_quadratic: f64,
    /// Clarabel's tolerances (gap and feasibility), in (0, 1e-2].
    pub tolerance: f64,
    /// Clarabel's iteration limit ≥ 1.
    pub max_iterations: u32,
}

impl Default for VelocityConfig {
    fn default() -> Self {
        Self {
            safety_radius: 0.17,
            barrier_gain: 100.0,
            shape: BarrierShape::Cubic,
            magnitude_limit: 0.2,
            speed_limit: SpeedLimit::default(),
            sensing_range: None,
            right_hand_bias: 0.0,
            slack_linear: 1e3,
            slack_quadratic: 1e2,
            tolerance: 1e-8,
            max_iterations: 100,
        }
    }
}

/// Why a certificate could not be built or a call failed. Nothing is returned in place
/// of a solution.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum VelocityError {
    /// A setting out of its domain.
    #[error("invalid {field} = {value}: {reason}")]
    Config {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The requirement.
        reason: &'static str,
    },
    /// Arrays of different robot counts.
    #[error("{what} has {got} robots, expected {expected}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// Robots of the first argument.
        expected: usize,
        /// Robots of this one.
        got: usize,
    },
    /// A value that is not finite.
    #[error("{what} of robot {robot} is not finite: {value}")]
    NotFinite {
        /// Which argument.
        what: &'static str,
        /// The robot (0-based).
        robot: usize,
        /// The value.
        value: f64,
    },
    /// Clarabel gave no solution.
    #[error("the barrier QP failed ({failure:?}) with {robots} robots and {pairs} pairs in range")]
    Solver {
        /// Why.
        failure: SolverFailure,
        /// Robots.
        robots: usize,
        /// Pairs in range.
        pairs: usize,
    },
}

/// What one call did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityReport {
    /// Whether the QP was solved (`false`: the scaled nominal met every row and was
    /// returned unchanged).
    pub active: bool,
    /// Clarabel reached only its reduced accuracy (100× the tolerance).
    pub almost_solved: bool,
    /// Pairs within the sensing range (rows of the QP).
    pub pairs: usize,
    /// The largest slack `σ_r` \[m/s\] (0 when every row holds).
    pub slack: f64,
    /// Pairs whose row the solution violates by more than `10·tolerance` (relaxed).
    pub relaxed: usize,
    /// The pair `(i, j)` of the largest slack, when one is relaxed.
    pub worst_pair: Option<(usize, usize)>,
    /// The smallest point distance `|p_i − p_j|` \[m\] over the pairs in range (∞ if none).
    pub min_distance: f64,
    /// The pair of [`min_distance`](Self::min_distance).
    pub closest_pair: Option<(usize, usize)>,
    /// Pairs already closer than `D` (`h < 0`).
    pub inside: usize,
    /// Nominal velocities scaled down to the magnitude limit.
    pub scaled: usize,
    /// `(Σ |v_i − v̂_i|²)^½` \[m/s\], the change made (to the scaled nominal).
    pub correction: f64,
    /// Clarabel's iterations (0 when not solved).
    pub iterations: u32,
    /// Whether the solver was (re)built for a new set of pairs.
    pub rebuilt: bool,
}

impl Default for VelocityReport {
    fn default() -> Self {
        Self {
            active: false,
            almost_solved: false,
            pairs: 0,
            slack: 0.0,
            relaxed: 0,
            worst_pair: None,
            min_distance: f64::INFINITY,
            closest_pair: None,
            inside: 0,
            scaled: 0,
            correction: 0.0,
            iterations: 0,
            rebuilt: false,
        }
    }
}

/// A copy of the last QP solved (for checking its optimality conditions):
/// `min ½xᵀPx + qᵀx` s.t. `Ax + s = b`, `s ≥ 0`, multipliers `z ≥ 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityQp {
    /// Diagonal of `P`.
    pub p_diag: Vec<f64>,
    /// `q`.
    pub q: Vec<f64>,
    /// `A` (CSC): column pointers.
    pub colptr: Vec<usize>,
    /// Row of each nonzero.
    pub rowval: Vec<usize>,
    /// Value of each nonzero.
    pub nzval: Vec<f64>,
    /// `b`.
    pub b: Vec<f64>,
    /// The pair `(i, j)` of each barrier row, `None` for the other rows.
    pub pair: Vec<Option<(usize, usize)>>,
    /// Solution `x = [v; σ]`.
    pub x: Vec<f64>,
    /// Multipliers.
    pub z: Vec<f64>,
    /// Slacks `b − Ax`.
    pub s: Vec<f64>,
}

/// A unicycle's velocity frame for the rows `|e⊥ᵀv| ≤ across` (the angular limit through
/// the point ahead): `e = (cos θ, sin θ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    cos: f64,
    sin: f64,
    across: f64,
}

/// Upper end of a row index within a robot's limit rows: frame rows follow the polygon's.
const FRAME_ROWS: usize = 64;

/// Below this distance two points have no direction between them; `+x` is used.
const COINCIDENT: f64 = 1e-12;

/// The single-integrator barrier certificate (see the [module documentation](self)).
///
/// Allocates when built, when the number of robots grows and when the set of pairs in
/// range changes (the QP is rebuilt); otherwise a call reuses its buffers and Clarabel's.
pub struct BarrierCertificate {
    config: VelocityConfig,
    range: f64,
    /// Unit normals of the polygon's sides (or the box's) and the face distance.
    faces: Vec<[f64; 2]>,
    face: f64,
    grid: CellGrid,
    nominal: Vec<[f64; 2]>,
    rows: Vec<Row>,
    /// Per pair row: the robots.
    pair_of: Vec<(u32, u32)>,
    map: Vec<u32>,
    mark: Vec<bool>,
    x_nom: Vec<f64>,
    q: Vec<f64>,
    p_diag: Vec<f64>,
    pattern: Option<Pattern>,
    last_solved: bool,
    rebuilds: usize,
}

impl std::fmt::Debug for BarrierCertificate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BarrierCertificate")
            .field("config", &self.config)
            .field("range", &self.range)
            .field("rebuilds", &self.rebuilds)
            .finish_non_exhaustive()
    }
}

fn config_error(field: &'static str, value: f64, reason: &'static str) -> VelocityError {
    VelocityError::Config {
        field,
        value,
        reason,
    }
}

impl VelocityConfig {
    /// Checks every setting.
    ///
    /// # Errors
    /// [`VelocityError::Config`] naming the first bad one.
    pub fn validate(&self) -> Result<(), VelocityError> {
        let positive = |field, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(config_error(field, v, "must be finite and > 0"))
            }
        };
        positive("safety_radius", self.safety_radius)?;
        positive("barrier_gain", self.barrier_gain)?;
        positive("magnitude_limit", self.magnitude_limit)?;
        positive("slack_linear", self.slack_linear)?;
        positive("slack_quadratic", self.slack_quadratic)?;
        if !(self.right_hand_bias.is_finite() && self.right_hand_bias >= 0.0) {
            return Err(config_error(
                "right_hand_bias",
                self.right_hand_bias,
                "must be finite and >= 0",
            ));
        }
        if !(self.tolerance > 0.0 && self.tolerance <= 1e-2) {
            return Err(config_error(
                "tolerance",
                self.tolerance,
                "must be in (0, 1e-2]",
            ));
        }
        if self.max_iterations == 0 {
            return Err(config_error("max_iterations", 0.0, "must be >= 1"));
        }
        if let SpeedLimit::Polygon { sides } = self.speed_limit
            && !(3..=FRAME_ROWS as u8).contains(&sides)
        {
            return Err(config_error(
                "speed_limit sides",
                f64::from(sides),
                "a polygon needs 3 to 64 sides",
            ));
        }
        if let Some(r) = self.sensing_range {
            let exact = self.exact_range();
            if !(r.is_finite() && r >= exact) {
                return Err(config_error(
                    "sensing_range",
                    r,
                    "must be finite and at least the range beyond which no row can bind (leave it unset for that range)",
                ));
            }
        }
        Ok(())
    }

    /// The largest speed `V̄` \[m/s\] the speed rows allow.
    pub fn max_speed(&self) -> f64 {
        match self.speed_limit {
            SpeedLimit::Polygon { .. } => self.magnitude_limit,
            SpeedLimit::Box => std::f64::consts::SQRT_2 * self.magnitude_limit,
        }
    }

    /// `γα(ℓ² − D²)/(2ℓ)` \[m/s\]: the right side of a normalized row at distance `ℓ`.
    fn rhs_at(&self, l: f64) -> f64 {
        let d = self.safety_radius;
        self.barrier_gain * self.shape.alpha(l * l - d * d) / (2.0 * l)
    }

    /// The range `R` \[m\] beyond which no row can bind: the root of
    /// `γα(R² − D²) = 4RV̄` above `D` (bisection to 1e-12 relative).
    pub fn exact_range(&self) -> f64 {
        let target = 2.0 * self.max_speed();
        let mut lo = self.safety_radius;
        let mut hi = 2.0 * lo;
        while self.rhs_at(hi) < target {
            hi *= 2.0;
        }
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if self.rhs_at(mid) < target {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo <= 1e-12 * hi {
                break;
            }
        }
        hi
    }

    /// `T̄` \[s\]: the longest zero-order-hold period for which the rows keep `h ≥ 0` at
    /// every sample, `inf_{h>0} h / min(γα(h), 4V̄√(h + D²))` (see the
    /// [module documentation](self)).
    pub fn max_safe_period(&self) -> f64 {
        let gamma = self.barrier_gain;
        let v4 = 4.0 * self.max_speed();
        let d2 = self.safety_radius * self.safety_radius;
        match self.shape {
            // h / min(γh, ·) ≥ 1/γ, reached as h → 0
            BarrierShape::Linear => 1.0 / gamma,
            BarrierShape::Cubic => {
                // max(1/(γh²), h/(4V̄√(h + D²))): the first falls, the second rises; the
                // infimum is at their crossing
                let f = |h: f64| 1.0 / (gamma * h * h) - h / (v4 * (h + d2).sqrt());
                let (mut lo, mut hi) = (1e-12, 1.0);
                while f(hi) > 0.0 {
                    hi *= 2.0;
                }
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    if f(mid) > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                1.0 / (gamma * hi * hi)
            }
        }
    }
}

impl BarrierCertificate {
    /// A certificate with `config`.
    ///
    /// # Errors
    /// [`VelocityError::Config`] for an invalid setting.
    pub fn new(config: VelocityConfig) -> Result<Self, VelocityError> {
        config.validate()?;
        let v = config.magnitude_limit;
        let (faces, face) = match config.speed_limit {
            SpeedLimit::Polygon { sides } => {
                let m = usize::from(sides);
                let step = std::f64::consts::TAU / m as f64;
                let faces = (0..m)
                    .map(|k| {
                        let a = step * (k as f64 + 0.5);
                        [a.cos(), a.sin()]
                    })
                    .collect();
                (faces, v * (std::f64::consts::PI / m as f64).cos())
            }
            SpeedLimit::Box => (vec![[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]], v),
        };
        Ok(Self {
            range: config.sensing_range.unwrap_or_else(|| config.exact_range()),
            config,
            faces,
            face,
            grid: CellGrid::new(),
            nominal: Vec::new(),
            rows: Vec::new(),
            pair_of: Vec::new(),
            map: Vec::new(),
            mark: Vec::new(),
            x_nom: Vec::new(),
            q: Vec::new(),
            p_diag: Vec::new(),
            pattern: None,
            last_solved: false,
            rebuilds: 0,
        })
    }

    /// The settings.
    pub fn config(&self) -> &VelocityConfig {
        &self.config
    }

    /// The sensing range in use \[m\].
    pub fn sensing_range(&self) -> f64 {
        self.range
    }

    /// `T̄` \[s\] ([`VelocityConfig::max_safe_period`]).
    pub fn max_safe_period(&self) -> f64 {
        self.config.max_safe_period()
    }

    /// How many times the QP has been (re)built.
    pub fn rebuilds(&self) -> usize {
        self.rebuilds
    }

    /// The QP of the last call if it was solved (`None` after a pass-through).
    /// Allocates: for tests and diagnostics.
    pub fn last_qp(&self) -> Option<VelocityQp> {
        let p = self.pattern.as_ref().filter(|_| self.last_solved)?;
        let sol = p.solution();
        let pairs = self.pair_of.len();
        Some(VelocityQp {
            p_diag: p.p_diag.clone(),
            q: p.q.clone(),
            colptr: p.colptr.clone(),
            rowval: p.rowval.clone(),
            nzval: p.nzval.clone(),
            b: p.b.clone(),
            pair: (0..p.keys.len())
                .map(|r| {
                    (r < pairs).then(|| (self.pair_of[r].0 as usize, self.pair_of[r].1 as usize))
                })
                .collect(),
            x: sol.x.to_vec(),
            z: sol.z.to_vec(),
            s: sol.s.to_vec(),
        })
    }

    /// Safe velocities `out` \[m/s\] for the nominal `dxi` \[m/s\] of the points `x` \[m\]
    /// (one `[x, y]` per robot): the QP's solution, or the scaled nominal when it meets
    /// every row.
    ///
    /// # Errors
    /// [`VelocityError::Dimension`] when the slices differ in length,
    /// [`VelocityError::NotFinite`] for a value that is not finite,
    /// [`VelocityError::Solver`] when Clarabel gives no solution (`out` is then
    /// unchanged).
    pub fn filter(
        &mut self,
        dxi: &[[f64; 2]],
        x: &[[f64; 2]],
        out: &mut [[f64; 2]],
    ) -> Result<VelocityReport, VelocityError> {
        self.filter_framed(dxi, x, &[], out)
    }

    fn filter_framed(
        &mut self,
        dxi: &[[f64; 2]],
        x: &[[f64; 2]],
        frames: &[Frame],
        out: &mut [[f64; 2]],
    ) -> Result<VelocityReport, VelocityError> {
        self.last_solved = false;
        let n = x.len();
        for (what, got) in [("dxi", dxi.len()), ("output", out.len())] {
            if got != n {
                return Err(VelocityError::Dimension {
                    what,
                    expected: n,
                    got,
                });
            }
        }
        if n >= 1 << 29 {
            return Err(VelocityError::Dimension {
                what: "x (at most 2^29 - 1 robots)",
                expected: (1 << 29) - 1,
                got: n,
            });
        }
        for (what, arr) in [("x", x), ("dxi", dxi)] {
            for (i, p) in arr.iter().enumerate() {
                if let Some(&v) = p.iter().find(|v| !v.is_finite()) {
                    return Err(VelocityError::NotFinite {
                        what,
                        robot: i,
                        value: v,
                    });
                }
            }
        }
        let mut report = VelocityReport::default();
        let limit = self.config.magnitude_limit;
        self.nominal.clear();
        for d in dxi {
            let norm = d[0].hypot(d[1]);
            if norm > limit {
                report.scaled += 1;
                let k = limit / norm;
                self.nominal.push([d[0] * k, d[1] * k]);
            } else {
                self.nominal.push(*d);
            }
        }
        self.build_rows(x, frames, &mut report);
        let pairs = self.pair_of.len();
        let vars = 2 * n + pairs;

        self.x_nom.clear();
        self.x_nom.extend(self.nominal.iter().flatten());
        self.x_nom.resize(vars, 0.0);
        let x_nom = &self.x_nom;
        if self.rows.iter().all(|r| r.dot(x_nom) <= r.rhs) {
            out.copy_from_slice(&self.nominal);
            return Ok(report);
        }

        self.q.clear();
        self.q.extend(self.x_nom[..2 * n].iter().map(|v| -v));
        self.q.resize(vars, self.config.slack_linear);
        let beta = self.config.right_hand_bias;
        if beta > 0.0 {
            for (r, &(i, j)) in self.rows[..pairs].iter().zip(&self.pair_of) {
                if r.dot(x_nom) > r.rhs {
                    let (i, j) = (i as usize, j as usize);
                    // coef = [−n, n, −1], n = (p_i − p_j)/ℓ: i looks along −n, its right is
                    // (−n_y, n_x); j's is the opposite
                    let (nx, ny) = (-r.coef[0], -r.coef[1]);
                    self.q[2 * i] -= beta * -ny;
                    self.q[2 * i + 1] -= beta * nx;
                    self.q[2 * j] -= beta * ny;
                    self.q[2 * j + 1] -= beta * -nx;
                }
            }
        }
        self.p_diag.clear();
        self.p_diag.resize(2 * n, 1.0);
        self.p_diag.resize(vars, self.config.slack_quadratic);

        let failed = |failure| VelocityError::Solver {
            failure,
            robots: n,
            pairs,
        };
        let reusable = match &self.pattern {
            Some(p) => {
                p.vars == vars
                    && p.keys.len() == self.rows.len()
                    && p.locate(&self.rows, &mut self.map)
            }
            None => false,
        };
        if reusable {
            let p = self.pattern.as_mut().expect("checked above");
            p.update(&self.rows, &self.map, &self.q, &mut self.mark)
                .map_err(failed)?;
        } else {
            self.pattern = None;
            let settings = qp::settings(self.config.tolerance, self.config.max_iterations);
            let p = Pattern::build(&self.rows, vars, &self.p_diag, &self.q, settings)
                .map_err(failed)?;
            self.pattern = Some(p);
            self.map.clear();
            self.map.extend(0..self.rows.len() as u32);
            self.mark.clear();
            self.mark.resize(self.rows.len(), false);
            self.rebuilds += 1;
            report.rebuilt = true;
        }
        let pattern = self.pattern.as_mut().expect("built above");
        let sol = pattern.solve().map_err(failed)?;
        if let Some(&v) = sol.x.iter().find(|v| !v.is_finite()) {
            // never hand on a NaN as a velocity
            let _ = v;
            return Err(failed(SolverFailure::Numerical));
        }
        for (i, o) in out.iter_mut().enumerate() {
            *o = [sol.x[2 * i], sol.x[2 * i + 1]];
        }
        report.active = true;
        report.almost_solved = sol.almost;
        report.iterations = sol.iterations;
        let tol = 10.0 * self.config.tolerance;
        let mut worst = 0.0;
        for (r, row) in self.rows[..pairs].iter().enumerate() {
            let sigma = sol.x[2 * n + r].max(0.0);
            // the row without its slack, at the solution
            let excess = row.dot(sol.x) + sigma - row.rhs;
            if excess > tol {
                report.relaxed += 1;
                if sigma > worst {
                    worst = sigma;
                    let (i, j) = self.pair_of[r];
                    report.worst_pair = Some((i as usize, j as usize));
                }
            }
        }
        report.slack = if report.relaxed > 0 { worst } else { 0.0 };
        report.correction = out
            .iter()
            .zip(&self.nominal)
            .map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2))
            .sum::<f64>()
            .sqrt();
        self.last_solved = true;
        Ok(report)
    }

    /// The rows of one call into `self.rows` (sorted: pairs first, then limits, then the
    /// slacks' `σ ≥ 0`), the pairs into `self.pair_of`.
    fn build_rows(&mut self, x: &[[f64; 2]], frames: &[Frame], report: &mut VelocityReport) {
        let n = x.len();
        let config = self.config;
        let d = config.safety_radius;
        let Self {
            grid,
            rows,
            pair_of,
            ..
        } = self;
        rows.clear();
        pair_of.clear();
        let point = |i: usize| Vector2::new(x[i][0], x[i][1]);
        grid.build(n, self.range, point);
        grid.for_each_pair(point, |i, j| {
            let dp = point(i) - point(j);
            let l = dp.norm();
            let h = l * l - d * d;
            if l < report.min_distance {
                report.min_distance = l;
                report.closest_pair = Some((i, j));
            }
            if h < 0.0 {
                report.inside += 1;
            }
            let nrm = if l > COINCIDENT {
                dp / l
            } else {
                Vector2::new(1.0, 0.0)
            };
            // the row −2dpᵀ(v_i − v_j) ≤ γα(h) over 2ℓ (ℓ floored so that coincident
            // points give a finite, if unreachable, right side)
            let l_eff = l.max(1e-3 * d);
            let rhs = config.barrier_gain * config.shape.alpha(h) / (2.0 * l_eff);
            let (ci, cj) = (2 * i as u32, 2 * j as u32);
            rows.push(Row {
                key: key(Kind::Pair, i, j),
                cols: [ci, ci + 1, cj, cj + 1, 0],
                coef: [-nrm.x, -nrm.y, nrm.x, nrm.y, -1.0],
                len: 5,
                rhs,
            });
        });
        rows.sort_unstable_by_key(|r| r.key);
        let pairs = rows.len();
        let sigma0 = 2 * n;
        for (r, row) in rows.iter_mut().enumerate() {
            row.cols[4] = (sigma0 + r) as u32;
            let (_, i, j) = unkey(row.key);
            pair_of.push((i as u32, j as u32));
        }
        for i in 0..n {
            let c = 2 * i as u32;
            for (k, f) in self.faces.iter().enumerate() {
                rows.push(Row {
                    key: key(Kind::Limit, i, k),
                    cols: [c, c + 1, 0, 0, 0],
                    coef: [f[0], f[1], 0.0, 0.0, 0.0],
                    len: 2,
                    rhs: self.face,
                });
            }
            if let Some(f) = frames.get(i) {
                for (k, sign) in [(0, 1.0), (1, -1.0)] {
                    rows.push(Row {
                        key: key(Kind::Limit, i, FRAME_ROWS + k),
                        cols: [c, c + 1, 0, 0, 0],
                        coef: [-sign * f.sin, sign * f.cos, 0.0, 0.0, 0.0],
                        len: 2,
                        rhs: f.across,
                    });
                }
            }
        }
        for r in 0..pairs {
            rows.push(Row {
                key: key(Kind::Slack, r, 0),
                cols: [(sigma0 + r) as u32, 0, 0, 0, 0],
                coef: [-1.0, 0.0, 0.0, 0.0, 0.0],
                len: 1,
                rhs: 0.0,
            });
        }
        report.pairs = pairs;
    }
}

/// The points `(x, y) + d (cos θ, sin θ)` \[m\] of unicycle poses `[x, y, θ]`.
///
/// # Panics
/// Never; `out` receives `min(poses.len(), out.len())` points.
pub fn uni_to_si_states(poses: &[[f64; 3]], d: f64, out: &mut [[f64; 2]]) {
    for (o, p) in out.iter_mut().zip(poses) {
        *o = [p[0] + d * p[2].cos(), p[1] + d * p[2].sin()];
    }
}

/// The point velocities `ṗ = v e + dω e⊥` \[m/s\] of unicycle commands `[v, ω]` at
/// `poses`.
pub fn uni_to_si_dynamics(dxu: &[[f64; 2]], poses: &[[f64; 3]], d: f64, out: &mut [[f64; 2]]) {
    for ((o, u), p) in out.iter_mut().zip(dxu).zip(poses) {
        let (s, c) = p[2].sin_cos();
        *o = [c * u[0] - d * s * u[1], s * u[0] + d * c * u[1]];
    }
}

/// The unicycle commands `[v, ω] = [eᵀṗ, e⊥ᵀṗ/d]` \[m/s, rad/s\] that move the points
/// `d` > 0 ahead at `dxi`: the inverse of [`uni_to_si_dynamics`].
pub fn si_to_uni_dynamics(dxi: &[[f64; 2]], poses: &[[f64; 3]], d: f64, out: &mut [[f64; 2]]) {
    for ((o, v), p) in out.iter_mut().zip(dxi).zip(poses) {
        let (s, c) = p[2].sin_cos();
        *o = [c * v[0] + s * v[1], (-s * v[0] + c * v[1]) / d];
    }
}

/// The unicycle barrier certificate: commands `[v, ω]` are mapped to the points `d`
/// ahead, certified with `D = safety_radius + 2d` (which keeps the axles
/// `safety_radius` apart for every heading) and mapped back (see the
/// [module documentation](self)).
pub struct UnicycleBarrierCertificate {
    si: BarrierCertificate,
    d: f64,
    angular_limit: Option<f64>,
    points: Vec<[f64; 2]>,
    dxi: Vec<[f64; 2]>,
    safe: Vec<[f64; 2]>,
    frames: Vec<Frame>,
}

impl std::fmt::Debug for UnicycleBarrierCertificate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UnicycleBarrierCertificate")
            .field("si", &self.si)
            .field("projection_distance", &self.d)
            .field("angular_limit", &self.angular_limit)
            .finish_non_exhaustive()
    }
}

impl UnicycleBarrierCertificate {
    /// A certificate for unicycles: `config.safety_radius` is the distance kept between
    /// the axles \[m\], `projection_distance` `d` \[m\] > 0 the point ahead,
    /// `angular_limit` `ω̄` \[rad/s\] > 0 an optional exact bound on `|ω|`;
    /// `config.magnitude_limit` bounds the point's speed.
    ///
    /// # Errors
    /// [`VelocityError::Config`] for an invalid setting.
    pub fn new(
        config: VelocityConfig,
        projection_distance: f64,
        angular_limit: Option<f64>,
    ) -> Result<Self, VelocityError> {
        let d = projection_distance;
        if !(d.is_finite() && d > 0.0) {
            return Err(config_error(
                "projection_distance",
                d,
                "must be finite and > 0",
            ));
        }
        if let Some(w) = angular_limit
            && !(w.is_finite() && w > 0.0)
        {
            return Err(config_error(
                "angular_velocity_limit",
                w,
                "must be finite and > 0",
            ));
        }
        config.validate()?;
        let si = BarrierCertificate::new(VelocityConfig {
            safety_radius: config.safety_radius + 2.0 * d,
            ..config
        })?;
        Ok(Self {
            si,
            d,
            angular_limit,
            points: Vec::new(),
            dxi: Vec::new(),
            safe: Vec::new(),
            frames: Vec::new(),
        })
    }

    /// The single-integrator certificate of the points (its `safety_radius` is `r + 2d`).
    pub fn points(&self) -> &BarrierCertificate {
        &self.si
    }

    /// The projection distance `d` \[m\].
    pub fn projection_distance(&self) -> f64 {
        self.d
    }

    /// Safe commands `out` `[v, ω]` \[m/s, rad/s\] for the nominal `dxu` at `poses`
    /// `[x, y, θ]` \[m, m, rad\].
    ///
    /// # Errors
    /// As [`BarrierCertificate::filter`] (a pose that is not finite is reported as `x`).
    pub fn filter(
        &mut self,
        dxu: &[[f64; 2]],
        poses: &[[f64; 3]],
        out: &mut [[f64; 2]],
    ) -> Result<VelocityReport, VelocityError> {
        let n = poses.len();
        for (what, got) in [("dxu", dxu.len()), ("output", out.len())] {
            if got != n {
                return Err(VelocityError::Dimension {
                    what,
                    expected: n,
                    got,
                });
            }
        }
        for (i, p) in poses.iter().enumerate() {
            if let Some(&v) = p.iter().find(|v| !v.is_finite()) {
                return Err(VelocityError::NotFinite {
                    what: "x",
                    robot: i,
                    value: v,
                });
            }
        }
        for (i, u) in dxu.iter().enumerate() {
            if let Some(&v) = u.iter().find(|v| !v.is_finite()) {
                return Err(VelocityError::NotFinite {
                    what: "dxu",
                    robot: i,
                    value: v,
                });
            }
        }
        self.points.resize(n, [0.0; 2]);
        self.dxi.resize(n, [0.0; 2]);
        self.safe.resize(n, [0.0; 2]);
        uni_to_si_states(poses, self.d, &mut self.points);
        uni_to_si_dynamics(dxu, poses, self.d, &mut self.dxi);
        self.frames.clear();
        if let Some(w) = self.angular_limit {
            self.frames.extend(poses.iter().map(|p| {
                let (sin, cos) = p[2].sin_cos();
                Frame {
                    cos,
                    sin,
                    across: self.d * w,
                }
            }));
        }
        let report =
            self.si
                .filter_framed(&self.dxi, &self.points, &self.frames, &mut self.safe)?;
        si_to_uni_dynamics(&self.safe, poses, self.d, out);
        Ok(report)
    }
}
