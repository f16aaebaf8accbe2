//! The kinematic unicycle: velocities follow their references instantly (no dynamics),
//! with a dynamic extension so that it is linearized to `ḧ = υ` like the others.
//!
//! # Math
//! The kinematic unicycle with output point `h` at distance `a ≠ 0` ahead of the axle is
//! `ḣ = M(ψ)[u; ω]`, `ψ̇ = ω` (eqs. 12-13 without (7)'s velocity dynamics: θ₁ = θ₂ = 0,
//! θ₃ = θ₅ = 0, θ₄ = θ₆ = 1, so `u = u_ref`, `ω = ω_ref`).
//!
//! From velocity references to `h` the relative degree is one, but the formation
//! controller (31) commands accelerations `ḧ = υ` (relative degree two), and a model's
//! output `ḣ` ([`OutputLinearization::output`]) must be a function of its state. So this
//! model carries the
//! standard *dynamic extension*: the velocity references are states `(u, ω)`, integrated
//! from the command, which for this model is the **rate of the velocity references**:
//!
//! ```text
//! ẋ = u cos ψ − a ω sin ψ,  ẏ = u sin ψ + a ω cos ψ,  ψ̇ = ω,
//! u̇ = Command::u_ref  [m/s²],   ω̇ = Command::w_ref  [rad/s²]
//! ```
//!
//! and the linearizing input is `[u̇; ω̇] = M⁻¹(ψ)(υ − drift)`, i.e. (14) with θ₁ = θ₂ = 1,
//! θ₃..θ₆ = 0, exact for every state when `a ≠ 0`. On a real kinematic robot, the
//! controller integrates these rates and sends `(u, ω)` as velocity commands.
//!
//! # Limits
//! Given [`CommandLimits`] in the robot's usual meaning (`u_max`, `w_max` speeds,
//! `du_max`, `dw_max` accelerations), [`limits`](OutputLinearization::limits) returns the
//! bounds on this model's command, the accelerations (`u_max ← du_max`, `w_max ← dw_max`), and the
//! speed bounds are enforced by the integrator itself: at a speed bound, a rate pushing
//! outward is set to 0 (a saturated integrator; an integrator step that crosses the bound
//! overshoots it by at most |rate|·dt). Inside the speed bounds the linearization is exact.

use crate::unicycle::{
    body_to_world, point_accelerations, point_output, unicycle_state_of, unicycle_telemetry,
};
use formation_core::error::require_finite;
use formation_core::fastmath::sin_cos_any;
use formation_core::nalgebra::Vector2;
use formation_core::{
    Command, CommandLimits, Dynamics, Output, OutputLinearization, ParameterError, StateSpace,
    Telemetry, TelemetryMap,
};

/// The kinematic unicycle with dynamic extension (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicUnicycle {
    a: f64,
    speed: CommandLimits,
    command_limits: CommandLimits,
    name: String,
}

impl KinematicUnicycle {
    /// A kinematic unicycle with offset `a` \[m\] (≠ 0) and limits in the usual meaning
    /// (speeds `u_max` [m/s], `w_max` [rad/s]; accelerations `du_max` [m/s²],
    /// `dw_max` [rad/s²]).
    ///
    /// # Errors
    /// `a = 0` or non-finite, invalid limits.
    pub fn new(a: f64, limits: CommandLimits) -> Result<Self, ParameterError> {
        require_finite("a", a)?;
        if a == 0.0 {
            return Err(ParameterError::new(
                "a",
                a,
                "the output point must be off the wheel axle (a ≠ 0): M(ψ) of (13) is singular at a = 0",
            ));
        }
        limits.validate("limits.")?;
        Ok(Self {
            a,
            speed: limits,
            command_limits: CommandLimits {
                u_max: limits.du_max.unwrap_or(f64::INFINITY),
                w_max: limits.dw_max.unwrap_or(f64::INFINITY),
                v_max: f64::INFINITY,
                du_max: None,
                dw_max: None,
            },
            name: "kinematic-unicycle".into(),
        })
    }

    /// Sets the display name.
    pub fn named(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// The offset a \[m\].
    pub fn a(&self) -> f64 {
        self.a
    }

    /// The speed limits (`u_max` [m/s], `w_max` [rad/s]) enforced by the integrator.
    pub fn speed_limits(&self) -> (f64, f64) {
        (self.speed.u_max, self.speed.w_max)
    }
}

/// A rate that would push `value` beyond `±max` is cut to 0.
#[inline]
fn saturated_rate(value: f64, rate: f64, max: f64) -> f64 {
    if (value >= max && rate > 0.0) || (value <= -max && rate < 0.0) {
        0.0
    } else {
        rate
    }
}

impl StateSpace for KinematicUnicycle {
    fn name(&self) -> &str {
        &self.name
    }

    fn state_dim(&self) -> usize {
        5
    }
}

impl Dynamics for KinematicUnicycle {
    /// `delta = [δx, δy, δψ, δu, δω]`.
    #[inline]
    fn derivative(&self, x: &[f64], cmd: Command, delta: &[f64], out: &mut [f64]) {
        let (psi, u, w) = (x[2], x[3], x[4]);
        let (s, c) = sin_cos_any(psi);
        let (hx, hy) = body_to_world(s, c, u, self.a * w);
        out[0] = hx + delta[0];
        out[1] = hy + delta[1];
        out[2] = w + delta[2];
        out[3] = saturated_rate(u, cmd.u_ref, self.speed.u_max) + delta[3];
        out[4] = saturated_rate(w, cmd.w_ref, self.speed.w_max) + delta[4];
    }
}

impl OutputLinearization for KinematicUnicycle {
    /// `h = (x, y)`, `ḣ = M(ψ)[u; ω]` (12).
    #[inline]
    fn output(&self, x: &[f64]) -> Output {
        point_output(x, self.a)
    }

    /// `[u̇; ω̇] = M⁻¹(ψ)(υ − drift)`, `drift = [−uω sin ψ − aω² cos ψ; uω cos ψ − aω² sin ψ]`.
    #[inline]
    fn linearizing_input(&self, x: &[f64], upsilon: Vector2<f64>) -> Command {
        let (du, dw) = point_accelerations(x, self.a, upsilon);
        Command::new(du, dw)
    }

    /// Bounds on the command, i.e. on the accelerations (see the module docs).
    fn limits(&self) -> &CommandLimits {
        &self.command_limits
    }
}

impl TelemetryMap for KinematicUnicycle {
    fn telemetry(&self, x: &[f64]) -> Telemetry {
        unicycle_telemetry(x)
    }

    fn state_from_telemetry(&self, t: &Telemetry, out: &mut [f64]) {
        out[..5].copy_from_slice(&unicycle_state_of(t));
    }
}
