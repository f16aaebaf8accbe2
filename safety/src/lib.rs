//! # formation-safety
//!
//! A safety filter between the formation law (31) and the robots: each control period a
//! quadratic program changes the nominal `υ_nom` as little as possible so that no two
//! robots' bodies meet, no body meets an obstacle and every command stays within its
//! limits. [`CbfFilter`] implements [`formation_core::SafetyFilter`] with the
//! interior-point solver Clarabel.
//!
//! # Model
//! After the linearizing input (14) each robot's output point is an exact double
//! integrator, `ḧ_i = υ_i`, and its command is affine in `υ_i`:
//! `(u_ref, ω_ref, v_ref)_i = M_i υ_i + c_i`
//! ([`AffineCommandMap`](formation_core::AffineCommandMap)). The barrier keeps output
//! points `D_ij = r_i + r_j + |a_i| + |a_j|` apart, which keeps the bodies apart for every
//! heading (the geometry is in [`formation_core::safety`]).
//!
//! # Barrier
//! For a pair within the sensing range, `dp = h_i − h_j`, `dv = ḣ_i − ḣ_j`:
//!
//! ```text
//! b = |dp|² − D_ij²,   ḃ = 2 dp·dv,   b̈ = 2|dv|² + 2 dp·(υ_i − υ_j)
//! ```
//!
//! `b` has relative degree two in `υ`. The filter enforces the exponential
//! (high-order) control-barrier condition
//!
//! ```text
//! ψ = b̈ + k₁ ḃ + k₀ b ≥ 0,     s² + k₁ s + k₀ = (s + p₁)(s + p₂),  p₁, p₂ > 0 real
//! ```
//!
//! as the linear row `−n·(υ_i − υ_j) − σ ≤ (2|dv|² + k₁ḃ + k₀b − m)/(2|dp|)` with
//! `n = dp/|dp|` ([`barrier::pair_row`]); obstacles likewise with `υ_j = 0`
//! ([`barrier::obstacle_row`]: a disc's centre moving at constant velocity, or the
//! closest point of a wall, where `b = dist² − D²` is C¹ with the exact piecewise Hessian).
//! Gains: `k₁ = p₁ + p₂`, `k₀ = p₁p₂`, default `p₁ = p₂ = 2 s⁻¹`.
//!
//! ## Why `{b ≥ 0}` is forward invariant
//! Let `ψ₁ = ḃ + p₂ b`. Then `ψ̇₁ + p₁ψ₁ = b̈ + (p₁+p₂)ḃ + p₁p₂ b = ψ ≥ 0`, so by the
//! comparison lemma `ψ₁(t) ≥ ψ₁(0) e^{−p₁t} ≥ 0` if `ψ₁(0) ≥ 0`; then `ḃ + p₂ b ≥ 0` gives
//! `b(t) ≥ b(0) e^{−p₂t} ≥ 0` if `b(0) ≥ 0`. The roles of `p₁, p₂` can be swapped, so the
//! **start condition** is `b ≥ 0` and `ḃ + p_max b ≥ 0` when the barrier enters the QP.
//! Real roots matter: with complex roots `b` would oscillate and could cross zero. The
//! start condition holds at `t = 0` for robots at rest outside each other's `D`
//! ([`check_geometry`](formation_core::safety::check_geometry) rejects the rest), and
//! for a pair entering the sensing range `R` with closing speed at most `w` when
//! `R ≥ (w + √(w² + p_max²D²))/p_max + wT` ([`barrier::min_sensing_range`]). The report
//! counts the barriers where it fails
//! ([`start_condition_violations`](formation_core::SafetyReport::start_condition_violations)).
//!
//! ## Sampled data
//! The filter runs at the samples `t_k`; `υ` is held for `T` (zero-order hold) and `ψ`
//! drifts between samples. With `α = υ_i − υ_j` held, `ψ(τ)` is a quartic in τ whose
//! `|α|²` terms have nonnegative coefficients, so `ψ(τ) ≥ p(τ)`, a cubic *affine in α*
//! ([`barrier::lower_cubic`]). A C² function lies above the chord of its end values less
//! `T²/8 · max|p''|`, and `|p''|` is bounded through the acceleration bound
//! (`|α| ≤ Ā = 2√2 A` for a pair, `√2 A` for an obstacle, from `|υ_ix|, |υ_iy| ≤ A`):
//!
//! ```text
//! M = T²/8 · [2(3k₁|dv|Ā + k₀|dp|Ā + k₀|dv|²) + 6k₀|dv|ĀT]
//! rows:  p(0) = ψ(t_k) ≥ M   and   p(T) ≥ M
//! ```
//!
//! ([`barrier::held_rows`]; a second, end-of-hold row per pair and disc). With
//! [`CbfConfig::hold_margin`] these rows give `ψ ≥ 0` on the whole hold, so the
//! continuous-time argument above holds exactly for the sampled double integrator: `b ≥ 0`
//! between the samples too. The margin is `O(T²)`; a Lipschitz bound on `ψ̇` gives `O(T)`
//! and is used only for walls, whose Hessian switches within a hold
//! ([`barrier::hold_margin`], with `2V²` per reachable end point).
//!
//! Without the margin `ψ` may dip to `−ε_k` within hold k, `ε_k = max(0, −min p_k)`
//! computable from the state and the chosen `υ` ([`barrier::hold_dip`]); the same
//! argument applied to `b + ε̄/k₀` gives `|dp| ≥ √(D² − ε̄/k₀) ≥ D − ε̄/(k₀D)`
//! ([`barrier::distance_bound_without_margin`]). On a real robot the command
//! `(u_ref, ω_ref)`, not `υ`, is held, so `ḧ` drifts from `υ` within the period too; that,
//! slip, noise and delay are not in either bound and must be measured (the closed-loop
//! tests with the Pioneer's dynamics (7), and Monte Carlo).
//!
//! ## Model error and delay
//! The argument above is for the nominal model (14). On a robot whose θ is off, that slips
//! or that is measured late, `ḧ_i = υ_i + δ_i`. With a bound `|δ_i| ≤ ε_i`, the true
//! `b̈` is the nominal one plus `2dp·(δ_i − δ_j) ≥ −2|dp|(ε_i + ε_j)`, so every pair row
//! tightened by `ε_i + ε_j` (an obstacle row by `ε_i`) gives `ψ ≥ 0` for the *true* motion
//! and the invariance argument holds as it stands (a robust CBF; without the tightening the
//! set that stays invariant is the larger input-to-state-safe `{b ≥ −2|dp|ε̄/k₀}` of
//! Kolathaya & Ames, IEEE L-CSS 2019) ([`barrier::robust_tightening`]). The filter uses
//! `ε_i = ε₀ + ε_v|ḣ_i|` ([`CbfConfig::robust_margin`], [`CbfConfig::robust_speed_gain`]):
//! the part of a θ mismatch that the linearization (14) leaves is a velocity feedback,
//! `ḧ − υ ≈ R(ψ)[(θ₄ⁿ − θ₄)/θ₁·u; a(θ₆ⁿ − θ₆)/θ₂·ω]` plus a gain error `(θ₁ⁿ/θ₁ − 1)` on υ,
//! so `|δ| ≲ 1.0·|ḣ| + 0.25|υ|` for ±20 % of the Pioneer's θ; `ε₀` covers the gain part
//! for the accelerations used and the slip forces. With a measurement delay of d periods,
//! [`CbfConfig::delay_periods`] writes the barriers at the state predicted with the
//! double integrator and the `υ` sent in the last d periods (exact for `ḧ = υ`; on a
//! Pioneer the delayed velocities inside (14) are a larger error than the positions, and
//! on `scenarios/swap-uncertain.ron` the prediction alone made contacts more frequent,
//! 15 against 2 in 1000 runs: there the margin, not the prediction, is what works).
//!
//! # The QP
//! Decision `x = [υ_1; …; υ_n; σ]`:
//!
//! ```text
//! minimize   ½ Σ_i |υ_i − υ_nom,i|² + ρ₁ σ + ½ ρ₂ σ²
//! subject to every barrier row (relaxed by σ), σ ≥ 0,
//!            lo_r ≤ M_r υ_i + c_r ≤ hi_r   for each limited command channel r of robot i,
//!            |υ_ix|, |υ_iy| ≤ A            (when A is finite)
//! ```
//!
//! The command windows `[lo, hi]` are the speed limits met with the rate limits around the
//! previous command; they are exact rows through (14), so the actuator will not clamp what
//! the filter sends. The slack σ [m/s²] is shared by all barriers (it minimizes the worst
//! relaxation); the linear term makes the penalty exact: σ = 0 whenever the barriers can
//! be met and `ρ₁` exceeds the sum of their multipliers (a quadratic penalty alone would
//! leave σ = Σz/ρ₂ > 0 whenever a barrier is active). Command and acceleration limits are
//! hard: when they cannot hold together the filter returns
//! [`SafetyError::Solver`](formation_core::SafetyError) — it never sends zeros or the
//! nominal command in place of a solution.
//!
//! When `υ_nom` satisfies every row it is the unique solution (cost 0) and is returned
//! unchanged without a solve ([`FilterStatus::Inactive`](formation_core::safety::FilterStatus)).
//!
//! # Size and cost
//! Pairs within the sensing range are found by a hashed uniform grid
//! ([`neighbours::CellGrid`]), so the QP has `2n + 1` variables and
//! `pairs in range + robot–obstacle pairs in range + 4·(limited channels) + 4n + 1` rows,
//! never the `n(n−1)/2` pairs of a team. With [`CbfConfig::prune_redundant`] (the default) the rows
//! that every `υ` within the robots' own limit rows meets are vacuous as well (exact:
//! the solution does not change beyond the solver's tolerance; one iteration less). The sparsity pattern is kept and the solver
//! updated in place while the set of rows is unchanged or shrinks (the missing rows become
//! `0·x ≤ 1`); it is rebuilt when a new pair enters the range ([`qp`]). A period that does
//! not rebuild allocates nothing of its own; Clarabel 0.11's `solve()` makes one small
//! allocation per call (it resets its internal timer tree, dropping and re-creating one
//! map), which is freed by the next solve, so the heap does not grow. A period whose
//! nominal passes unchanged allocates nothing at all.
//!
//! # Example
//! ```
//! use formation_core::nalgebra::Vector2;
//! use formation_core::safety::{AffineCommandMap, Body, SafetyRobot};
//! use formation_core::{CommandLimits, SafetyFilter, SafetyInput};
//! use formation_safety::{CbfConfig, CbfFilter};
//!
//! // two point robots (command = υ) 1 m apart, driving at each other at 0.5 m/s
//! let robot = |x: f64, v: f64| SafetyRobot {
//!     h: Vector2::new(x, 0.0),
//!     h_dot: Vector2::new(v, 0.0),
//!     psi: 0.0,
//!     map: AffineCommandMap { m: [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]], c: [0.0; 3] },
//!     limits: CommandLimits::unbounded(),
//!     previous: None,
//!     body: Body::new(0.2, 0.0).unwrap(),
//! };
//! let robots = [robot(0.0, 0.5), robot(1.0, -0.5)];
//! let nominal = [0.0; 4]; // keep going
//! let mut filter = CbfFilter::new(CbfConfig::default()).unwrap();
//! let mut upsilon = [0.0; 4];
//! let input = SafetyInput { robots: &robots, obstacles: &[], nominal: &nominal, period: 0.1 };
//! let report = filter.filter(&input, &mut upsilon).unwrap();
//! assert!(report.active && report.slack < 1e-6);
//! assert!(upsilon[0] < 0.0 && upsilon[2] > 0.0); // both brake
//! ```
#![warn(missing_docs)]

pub mod barrier;
pub mod config;
pub mod filter;
pub mod neighbours;
pub mod qp;
pub mod velocity;

pub use barrier::{Gains, Hold};
pub use config::CbfConfig;
pub use filter::{CbfFilter, QpSnapshot, RowKind};
pub use velocity::{BarrierCertificate, UnicycleBarrierCertificate, VelocityConfig};
