//! An omnidirectional (holonomic) robot whose velocity loop is a first-order lag, and its
//! input-output linearization to `ḧ = υ`.
//!
//! The paper's reference \[10\] controls formations of such robots; here the robot is a
//! second [`RobotModel`](formation_core::RobotModel) driven by the same formations and
//! controller (31).
//!
//! # Math
//! State `X = [x, y, ψ, u, v, ω]`: `h = (x, y)` \[m\] is a point at distance `a` \[m\] ahead
//! of the robot's centre along its heading (`a = 0` allowed: a holonomic robot needs no
//! offset), ψ \[rad\] the heading, `u`, `v` [m/s] the forward and lateral (leftward)
//! velocities in the body frame, ω [rad/s] the turn rate. Inputs are the references
//! `(u_ref, v_ref, ω_ref)` of the robot's own velocity loop, which responds as a
//! first-order lag with time constants `τ_u, τ_v, τ_ω` \[s\]:
//!
//! ```text
//! ḣ = R(ψ) [u; v + a ω]
//! ψ̇ = ω
//! u̇ = (u_ref − u)/τ_u,   v̇ = (v_ref − v)/τ_v,   ω̇ = (ω_ref − ω)/τ_ω
//! ```
//!
//! with `R(ψ)` the rotation by ψ, so that
//! `ḧ = R(ψ) [u̇ − ω(v + aω); v̇ + a ω̇ + ω u]`.
//!
//! # Linearization
//! Three inputs for two outputs: the heading is steered separately,
//! `ω_ref = k_ψ wrap(ψ_d − ψ)` (`k_ψ ≥ 0` [1/s], ψ_d \[rad\]; `k_ψ = 0` lets ω decay to 0),
//! which gives `ω̇`; then with `b = R(ψ)ᵀ υ`
//!
//! ```text
//! u_ref = u + τ_u (b₁ + ω(v + aω)),   v_ref = v + τ_v (b₂ − ω u − a ω̇)
//! ```
//!
//! gives `ḧ = υ` exactly, for every state (no singular set). The internal dynamics are
//! the heading's, `ψ̈ = (k_ψ wrap(ψ_d − ψ) − ω)/τ_ω`: a stable second-order system.
//!
//! # Limits
//! `u_max`, `v_max`, `w_max` bound the three references; `du_max`, `dw_max` their rates
//! (as the simulator applies them; the lateral rate is not limited).

use crate::unicycle::body_to_world;
use formation_core::angle::wrap_to_pi;
use formation_core::error::{require_finite, require_positive};
use formation_core::fastmath::sin_cos_any;
use formation_core::nalgebra::Vector2;
use formation_core::{
    Command, CommandLimits, Dynamics, Output, OutputLinearization, ParameterError, StateSpace,
    Telemetry, TelemetryMap,
};
use serde::{Deserialize, Serialize};

/// Time constants of the velocity loop \[s\], each > 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeConstants {
    /// Forward τ_u \[s\].
    pub u: f64,
    /// Lateral τ_v \[s\].
    pub v: f64,
    /// Rotational τ_ω \[s\].
    pub w: f64,
}

/// The omnidirectional robot with first-order velocity lag (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Omnidirectional {
    tau: TimeConstants,
    a: f64,
    heading: f64,
    heading_gain: f64,
    limits: CommandLimits,
    name: String,
}

impl Omnidirectional {
    /// A robot with time constants `tau` \[s\], output offset `a` \[m\], heading set-point
    /// `heading` \[rad\] held with gain `heading_gain` [1/s] (≥ 0), and command limits.
    ///
    /// # Errors
    /// A time constant ≤ 0, a non-finite value, a negative gain, invalid limits.
    pub fn new(
        tau: TimeConstants,
        a: f64,
        heading: f64,
        heading_gain: f64,
        limits: CommandLimits,
    ) -> Result<Self, ParameterError> {
        require_positive("tau.u", tau.u)?;
        require_positive("tau.v", tau.v)?;
        require_positive("tau.w", tau.w)?;
        require_finite("a", a)?;
        require_finite("heading", heading)?;
        require_finite("heading_gain", heading_gain)?;
        if heading_gain < 0.0 {
            return Err(ParameterError::new(
                "heading_gain",
                heading_gain,
                "must be ≥ 0 [1/s] (a negative gain destabilizes the heading)",
            ));
        }
        limits.validate("limits.")?;
        Ok(Self {
            tau,
            a,
            heading,
            heading_gain,
            limits,
            name: "omnidirectional".into(),
        })
    }

    /// Sets the display name.
    pub fn named(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// The time constants.
    pub fn tau(&self) -> TimeConstants {
        self.tau
    }
    /// The offset a \[m\].
    pub fn a(&self) -> f64 {
        self.a
    }
}

impl StateSpace for Omnidirectional {
    fn name(&self) -> &str {
        &self.name
    }

    fn state_dim(&self) -> usize {
        6
    }
}

impl Dynamics for Omnidirectional {
    /// `delta = [δx, δy, δψ, δu, δv, δω]`.
    #[inline]
    fn derivative(&self, x: &[f64], cmd: Command, delta: &[f64], out: &mut [f64]) {
        let (psi, u, v, w) = (x[2], x[3], x[4], x[5]);
        let (s, c) = sin_cos_any(psi);
        let (hx, hy) = body_to_world(s, c, u, v + self.a * w);
        out[0] = hx + delta[0];
        out[1] = hy + delta[1];
        out[2] = w + delta[2];
        out[3] = (cmd.u_ref - u) / self.tau.u + delta[3];
        out[4] = (cmd.v_ref - v) / self.tau.v + delta[4];
        out[5] = (cmd.w_ref - w) / self.tau.w + delta[5];
    }
}

impl OutputLinearization for Omnidirectional {
    /// `h = (x, y)`, `ḣ = R(ψ)[u; v + aω]`.
    #[inline]
    fn output(&self, x: &[f64]) -> Output {
        let (s, c) = sin_cos_any(x[2]);
        let (hx, hy) = body_to_world(s, c, x[3], x[4] + self.a * x[5]);
        Output {
            h: Vector2::new(x[0], x[1]),
            h_dot: Vector2::new(hx, hy),
        }
    }

    /// See the module docs ("Linearization").
    #[inline]
    fn linearizing_input(&self, x: &[f64], upsilon: Vector2<f64>) -> Command {
        let (psi, u, v, w) = (x[2], x[3], x[4], x[5]);
        let (s, c) = sin_cos_any(psi);
        let w_ref = self.heading_gain * wrap_to_pi(self.heading - psi);
        let w_dot = (w_ref - w) / self.tau.w;
        let b1 = c * upsilon.x + s * upsilon.y;
        let b2 = -s * upsilon.x + c * upsilon.y;
        let u_dot = b1 + w * (v + self.a * w);
        let v_dot = b2 - w * u - self.a * w_dot;
        Command {
            u_ref: u + self.tau.u * u_dot,
            w_ref,
            v_ref: v + self.tau.v * v_dot,
        }
    }

    fn limits(&self) -> &CommandLimits {
        &self.limits
    }
}

impl TelemetryMap for Omnidirectional {
    /// Pose, forward, turn and lateral velocity.
    fn telemetry(&self, x: &[f64]) -> Telemetry {
        Telemetry {
            x: x[0],
            y: x[1],
            psi: x[2],
            u: x[3],
            w: x[5],
            v: x[4],
        }
    }

    fn state_from_telemetry(&self, t: &Telemetry, out: &mut [f64]) {
        out[..6].copy_from_slice(&[t.x, t.y, t.psi, t.u, t.v, t.w]);
    }

    fn lateral(&self) -> bool {
        true
    }
}
