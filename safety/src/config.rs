//! Settings of the [`CbfFilter`](crate::CbfFilter), each with its unit, default and the
//! reason for it.

use crate::barrier::Gains;
use formation_core::SafetyError;
use serde::{Deserialize, Serialize};

/// The longest delay \[periods\] that [`CbfConfig::delay_periods`] compensates.
pub const MAX_DELAY_PERIODS: u32 = 100;

/// Settings of the barrier-certificate filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CbfConfig {
    /// The poles `p₁, p₂ > 0` \[1/s\] of `s² + k₁ s + k₀ = (s + p₁)(s + p₂)`: `k₁ = p₁ + p₂`,
    /// `k₀ = p₁p₂`. Larger poles let robots approach faster and closer to the barrier;
    /// smaller ones brake earlier. Default `[2, 2]`: `b` may decay no faster than `e^{−2t}`
    /// (a 0.5 s time constant, five periods of the Pioneer's 0.1 s).
    pub poles: [f64; 2],
    /// The sensing range \[m\]: a pair of robots enters the QP when their output points are
    /// at most this far apart, a robot–obstacle pair when the output point is at most this
    /// far from the obstacle's surface (a disc's rim, a wall). Must exceed every pair's
    /// `D`; see [`min_sensing_range`](crate::barrier::min_sensing_range) for the range that
    /// guarantees the start condition. Default 2 m (`D = 0.84 m` Pioneers closing at
    /// 0.6 m/s need 1.25 m with the default poles).
    pub sensing_range: f64,
    /// Bound `A` [m/s²] on each component of every `υ_i` (rows `|υ_ix|, |υ_iy| ≤ A`), or
    /// infinite for none. Default: none.
    pub accel_max: f64,
    /// Tighten every barrier by its sampled-data margin
    /// ([`hold_margin`](crate::barrier::hold_margin)), so that `b ≥ 0` holds between
    /// samples too while `υ` is held. Needs a finite `accel_max`. Default: off.
    pub hold_margin: bool,
    /// The linear slack weight `ρ₁` [m/s²] of `ρ₁σ + ½ρ₂σ²`: the exact-penalty term that
    /// keeps `σ = 0` whenever the barriers can be met (it must exceed the sum of the
    /// barriers' multipliers, which are accelerations of the order of `|υ_nom|`).
    /// Default 1e3.
    pub slack_linear: f64,
    /// The quadratic slack weight `ρ₂` [–]: makes the relaxed problem strictly convex in
    /// σ. Default 1e4.
    pub slack_quadratic: f64,
    /// The interior-point tolerances (gap and feasibility, absolute and relative).
    /// Default 1e-6: on accelerations of 0.1–1 m/s² an error of about 1e-6 m/s², a
    /// position error of nanometres over a period; about eight iterations (1e-7 costs one
    /// or two more, ≈ 15 % of the time).
    pub tolerance: f64,
    /// The interior-point iteration limit. Default 50.
    pub max_iterations: u32,
    /// The right-hand bias β [m/s²] that resolves symmetric encounters: when `υ_nom`
    /// violates a pair's barrier, the QP's target for each of the two robots becomes
    /// `υ_nom,i + β·r_i`, where `r_i` is the unit vector to the right of the direction
    /// to the other robot. Both veer to their own right, so a head-on pair passes
    /// counter-clockwise about each other instead of braking to a stand-still on the line
    /// of centres (the barrier does not resist motion across that line). Periods in which
    /// no barrier is violated by `υ_nom` are unaffected (`υ_nom` passes unchanged).
    /// Default 0 (off).
    pub right_hand_bias: f64,
    /// The robust (input-to-state-safe) margin ε₀ [m/s²]: a bound on each robot's model
    /// error `δ_i = ḧ_i − υ_i` that does not scale with its speed (gain errors of the
    /// linearization (14), tool forces). Every barrier row is tightened by the bound
    /// `ε_i + ε_j` on `|n·(δ_i − δ_j)|` (`ε_i` for an obstacle), with
    /// `ε_i = ε₀ + ε_v |ḣ_i|` ([`robust_speed_gain`](Self::robust_speed_gain)), so that
    /// `ψ ≥ 0` holds for the true `ḧ = υ + δ` whenever `|δ_i| ≤ ε_i` (see
    /// [`barrier::robust_tightening`](crate::barrier::robust_tightening); at the samples:
    /// the hold margin's inter-sample part stays that of the nominal model). Default 0
    /// (the nominal model is trusted).
    pub robust_margin: f64,
    /// The speed-proportional part ε_v \[1/s\] of the robust margin: model errors that
    /// grow with the robot's speed, as the friction terms `θ₄u`, `θ₆ω` of (7) do when `θ`
    /// is off (±20 % of the Pioneer's θ gives `|δ| ≲ 1.0·|ḣ|`). Default 0.
    pub robust_speed_gain: f64,
    /// The measurement delay d [control periods] to compensate: when d > 0 the filter
    /// predicts each robot's `h`, `ḣ` d periods ahead with the double integrator and the
    /// `υ` it sent in the last d periods, and writes the barriers at the predicted state,
    /// where its command will act. Default 0 (no prediction).
    pub delay_periods: u32,
    /// Leave out the barrier rows that every admissible `υ` meets: a pair row
    /// `−n·(υ_i − υ_j) − σ ≤ rhs` with `rhs ≥ U_i + U_j`, where `U_i` bounds `|υ_i|` over
    /// robot i's own command-limit rows (the parallelogram `lo ≤ M υ + c ≤ hi` of its
    /// `u_ref`, `ω_ref` windows, and `√2·A` with `accel_max`); an obstacle row with
    /// `rhs ≥ U_i`. Since `−n·α ≤ |α| ≤ U_i + U_j` on the feasible set, the QP and its
    /// solution are unchanged (up to the solver's tolerance). The rows left out stay in
    /// the solver's sparsity pattern as vacuous `0·x ≤ 1` rows, so that one that becomes
    /// needed later is written in place (no rebuild, no allocation); the interior point
    /// takes one iteration less (criterion bench `filter`: 106 → 95 µs for 10 robots with
    /// all 45 pairs; 0.72 → 0.71 ms for 50). Default on; `prune_redundant: false` keeps
    /// every row live.
    pub prune_redundant: bool,
}

impl Default for CbfConfig {
    fn default() -> Self {
        Self {
            poles: [2.0, 2.0],
            sensing_range: 2.0,
            accel_max: f64::INFINITY,
            hold_margin: false,
            slack_linear: 1e3,
            slack_quadratic: 1e4,
            tolerance: 1e-6,
            max_iterations: 50,
            right_hand_bias: 0.0,
            robust_margin: 0.0,
            robust_speed_gain: 0.0,
            delay_periods: 0,
            prune_redundant: true,
        }
    }
}

fn invalid(field: &'static str, value: f64, reason: &'static str) -> SafetyError {
    SafetyError::Config {
        field,
        value,
        reason,
    }
}

impl CbfConfig {
    /// Checks every setting.
    ///
    /// # Errors
    /// [`SafetyError::Config`] naming the first invalid setting.
    pub fn validate(&self) -> Result<(), SafetyError> {
        for p in self.poles {
            if !(p.is_finite() && p > 0.0) {
                return Err(invalid(
                    "poles",
                    p,
                    "the poles must be finite and > 0 (real negative roots −p)",
                ));
            }
        }
        let positive_finite: [(&'static str, f64); 4] = [
            ("sensing_range", self.sensing_range),
            ("slack_linear", self.slack_linear),
            ("slack_quadratic", self.slack_quadratic),
            ("tolerance", self.tolerance),
        ];
        for (field, v) in positive_finite {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(field, v, "must be finite and > 0"));
            }
        }
        if self.tolerance > 1e-3 {
            return Err(invalid("tolerance", self.tolerance, "must be ≤ 1e-3"));
        }
        if self.accel_max.is_nan() || self.accel_max <= 0.0 {
            return Err(invalid(
                "accel_max",
                self.accel_max,
                "must be > 0 (infinite for no bound)",
            ));
        }
        if self.hold_margin && !self.accel_max.is_finite() {
            return Err(invalid(
                "accel_max",
                self.accel_max,
                "the sampled-data margin needs a finite acceleration bound",
            ));
        }
        if !(self.right_hand_bias.is_finite() && self.right_hand_bias >= 0.0) {
            return Err(invalid(
                "right_hand_bias",
                self.right_hand_bias,
                "must be finite and ≥ 0",
            ));
        }
        for (field, v) in [
            ("robust_margin", self.robust_margin),
            ("robust_speed_gain", self.robust_speed_gain),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(field, v, "must be finite and ≥ 0"));
            }
        }
        if self.delay_periods > MAX_DELAY_PERIODS {
            return Err(invalid(
                "delay_periods",
                f64::from(self.delay_periods),
                "must be ≤ 100 (the prediction integrates the held commands of every period)",
            ));
        }
        if self.max_iterations == 0 {
            return Err(invalid("max_iterations", 0.0, "must be ≥ 1"));
        }
        Ok(())
    }

    /// The barrier gains of [`poles`](Self::poles).
    pub fn gains(&self) -> Gains {
        Gains::from_poles(self.poles[0], self.poles[1])
    }

    /// The robust margin `ε_i = ε₀ + ε_v |ḣ_i|` [m/s²] of a robot moving at `speed` [m/s]
    /// ([`robust_margin`](Self::robust_margin), [`robust_speed_gain`](Self::robust_speed_gain)).
    pub fn robust_bound(&self, speed: f64) -> f64 {
        self.robust_margin + self.robust_speed_gain * speed
    }
}
