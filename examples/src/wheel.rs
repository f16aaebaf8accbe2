//! A user-defined robot model: a differential-drive unicycle whose two wheels are
//! speed-controlled, each by its own first-order loop, up to a wheel-speed bound. It is
//! not in the `robots` crate; it needs `formation-core` alone, whose four capability
//! traits (`StateSpace`, `Dynamics`, `OutputLinearization`, `TelemetryMap`) it implements
//! and so is a `formation_core::RobotModel`.
//!
//! # Math
//! State `X = [x, y, ψ, u, ω]`: the output point `h = (x, y)` \[m\] at distance `a` ahead
//! of the wheel axle, the heading ψ \[rad\], the forward and angular velocities `u` [m/s],
//! `ω` [rad/s]. The wheels (radius `r`, track width `b`, both \[m\]) turn at
//!
//! ```text
//! φ̇_R = (u + b ω/2)/r,   φ̇_L = (u − b ω/2)/r        [rad/s]        (W⁻¹)
//! u = r (φ̇_R + φ̇_L)/2,   ω = r (φ̇_R − φ̇_L)/b                       (W)
//! ```
//!
//! The robot is commanded by wheel-speed references `φ̇_R,ref, φ̇_L,ref`, which its wheel
//! loops follow with time constants `τ_R`, `τ_L` \[s\]:
//!
//! ```text
//! φ̈_j = (φ̇_j,ref − φ̇_j)/τ_j   (j = R, L),   cut to 0 when |φ̇_j| ≥ φ̇_max pushes outward
//! u̇ = r (φ̈_R + φ̈_L)/2,   ω̇ = r (φ̈_R − φ̈_L)/b
//! ẋ = u cos ψ − a ω sin ψ,   ẏ = u sin ψ + a ω cos ψ,   ψ̇ = ω              (12)
//! ```
//!
//! The formation framework speaks one [`Command`] for every unicycle-like robot, the
//! velocity pair `(u_ref, ω_ref)`: for this robot it is the pair of wheel-speed
//! references expressed by the exact map `W`, `(u_ref, ω_ref) = W(φ̇_R,ref, φ̇_L,ref)`, so
//! limits, logs, pictures and the `formation control` replies keep their units; a robot
//! stack sends the wheels [`WheelUnicycle::wheel_speeds`] of it.
//!
//! ## Its linearizing input, the counterpart of (14)
//! With `ḣ = M(ψ)[u; ω]`, `M(ψ) = [cos ψ, −a sin ψ; sin ψ, a cos ψ]` (13), `ḧ = υ` needs
//! the body accelerations `[u̇*; ω̇*] = M⁻¹(ψ)(υ − Ṁ[u; ω])`, i.e.
//!
//! ```text
//! u̇* = υx cos ψ + υy sin ψ + a ω²,    ω̇* = (−υx sin ψ + υy cos ψ − u ω)/a
//! ```
//!
//! and so the wheel accelerations `φ̈_R* = (u̇* + b ω̇*/2)/r`, `φ̈_L* = (u̇* − b ω̇*/2)/r`.
//! A wheel loop gives `φ̈_j = φ̈_j*` for the reference `φ̇_j,ref = φ̇_j + τ_j φ̈_j*`. Mapped
//! by `W`, with `τ̄ = (τ_R + τ_L)/2` and `Δ = (τ_R − τ_L)/2`:
//!
//! ```text
//! u_ref = u + τ̄ u̇* + (b/2) Δ ω̇*,     ω_ref = ω + (2/b) Δ u̇* + τ̄ ω̇*
//! ```
//!
//! exact (`ḧ = υ`) wherever no wheel is at its bound `φ̇_max`. Unequal wheel loops
//! (`Δ ≠ 0`) couple the two velocities; with `Δ = 0` it is (14) of a robot with
//! θ = [τ̄, τ̄, 0, 1, 0, 1]. The radius `r` cancels from the input; it sets, with `b`, which
//! body velocities the wheel bound allows (`|u| + b|ω|/2 ≤ r φ̇_max`).
//!
//! # Domain
//! `a ≠ 0` (`M(ψ)` is singular at `a = 0`), `r, b, τ_R, τ_L > 0`, `φ̇_max > 0` or none.

use formation_core::nalgebra::Vector2;
use formation_core::{
    Command, CommandLimits, Dynamics, Output, OutputLinearization, ParameterError, StateSpace,
    Telemetry, TelemetryMap,
};

/// The wheel-speed unicycle (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct WheelUnicycle {
    radius: f64,
    track: f64,
    tau_right: f64,
    tau_left: f64,
    a: f64,
    max_wheel_speed: f64,
    limits: CommandLimits,
    name: String,
}

/// Wheel parameters of a [`WheelUnicycle`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wheels {
    /// Wheel radius r \[m\].
    pub radius: f64,
    /// Track width b (distance between the wheels) \[m\].
    pub track: f64,
    /// Time constant τ_R of the right wheel's speed loop \[s\].
    pub tau_right: f64,
    /// Time constant τ_L of the left wheel's speed loop \[s\].
    pub tau_left: f64,
    /// Largest wheel speed φ̇_max [rad/s] (`f64::INFINITY`: none).
    pub max_wheel_speed: f64,
}

fn positive(field: &str, v: f64) -> Result<(), ParameterError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ParameterError::new(field, v, "must be finite and > 0"))
    }
}

impl WheelUnicycle {
    /// A wheel-speed unicycle with output point `a` \[m\] ahead of the axle and command
    /// limits `limits` (on `u_ref` [m/s], `ω_ref` [rad/s], as for every unicycle).
    ///
    /// # Errors
    /// A wheel parameter not finite and positive (`radius`, `track`, `tau_right`,
    /// `tau_left`; `max_wheel_speed` may also be infinite), `a` zero or not finite, or
    /// invalid limits (field `limits.…`).
    pub fn new(wheels: Wheels, a: f64, limits: CommandLimits) -> Result<Self, ParameterError> {
        positive("radius", wheels.radius)?;
        positive("track", wheels.track)?;
        positive("tau_right", wheels.tau_right)?;
        positive("tau_left", wheels.tau_left)?;
        if !(wheels.max_wheel_speed > 0.0) {
            return Err(ParameterError::new(
                "max_wheel_speed",
                wheels.max_wheel_speed,
                "must be > 0 (or omitted for no bound)",
            ));
        }
        if !(a.is_finite() && a != 0.0) {
            return Err(ParameterError::new(
                "a",
                a,
                "the output point must be off the wheel axle (finite a ≠ 0): M(ψ) of (13) is singular at a = 0",
            ));
        }
        limits.validate("limits.")?;
        Ok(Self {
            radius: wheels.radius,
            track: wheels.track,
            tau_right: wheels.tau_right,
            tau_left: wheels.tau_left,
            a,
            max_wheel_speed: wheels.max_wheel_speed,
            limits,
            name: "wheel-speed unicycle".into(),
        })
    }

    /// The offset a \[m\] of the output point ahead of the axle.
    pub fn a(&self) -> f64 {
        self.a
    }

    /// The wheel speeds `[φ̇_R, φ̇_L]` [rad/s] of the body velocities `(u, ω)` (W⁻¹).
    pub fn wheels_of(&self, u: f64, w: f64) -> [f64; 2] {
        let half = 0.5 * self.track * w;
        [(u + half) / self.radius, (u - half) / self.radius]
    }

    /// The wheel-speed references `[φ̇_R,ref, φ̇_L,ref]` [rad/s] a command stands for:
    /// what a robot stack sends to the wheels (W⁻¹ of `(u_ref, ω_ref)`).
    pub fn wheel_speeds(&self, cmd: Command) -> [f64; 2] {
        self.wheels_of(cmd.u_ref, cmd.w_ref)
    }
}

/// A wheel acceleration that would push the wheel speed beyond `±max` is cut to 0.
#[inline]
fn saturated(speed: f64, accel: f64, max: f64) -> f64 {
    if (speed >= max && accel > 0.0) || (speed <= -max && accel < 0.0) {
        0.0
    } else {
        accel
    }
}

// The four capabilities of `formation_core::RobotModel` (implemented for it by the
// library): the state's layout, the dynamics the simulator integrates, what the controller
// needs (output point, linearizing input, limits), what the control loop and logs need.

impl StateSpace for WheelUnicycle {
    fn name(&self) -> &str {
        &self.name
    }

    fn state_dim(&self) -> usize {
        5
    }
}

impl Dynamics for WheelUnicycle {
    /// The model of the module docs; `delta = [δx, δy, δψ, δu, δω]` is added.
    fn derivative(&self, x: &[f64], cmd: Command, delta: &[f64], out: &mut [f64]) {
        let (psi, u, w) = (x[2], x[3], x[4]);
        let [right, left] = self.wheels_of(u, w);
        let [right_ref, left_ref] = self.wheel_speeds(cmd);
        let max = self.max_wheel_speed;
        let acc_r = saturated(right, (right_ref - right) / self.tau_right, max);
        let acc_l = saturated(left, (left_ref - left) / self.tau_left, max);
        let (s, c) = psi.sin_cos();
        out[0] = u * c - self.a * w * s + delta[0];
        out[1] = u * s + self.a * w * c + delta[1];
        out[2] = w + delta[2];
        out[3] = 0.5 * self.radius * (acc_r + acc_l) + delta[3];
        out[4] = self.radius * (acc_r - acc_l) / self.track + delta[4];
    }
}

impl OutputLinearization for WheelUnicycle {
    /// `h = (x, y)`, `ḣ = M(ψ)[u; ω]` (12).
    fn output(&self, x: &[f64]) -> Output {
        let (psi, u, w) = (x[2], x[3], x[4]);
        let (s, c) = psi.sin_cos();
        Output {
            h: Vector2::new(x[0], x[1]),
            h_dot: Vector2::new(u * c - self.a * w * s, u * s + self.a * w * c),
        }
    }

    /// `u_ref = u + τ̄ u̇* + (b/2) Δ ω̇*`, `ω_ref = ω + (2/b) Δ u̇* + τ̄ ω̇*` (module docs).
    fn linearizing_input(&self, x: &[f64], upsilon: Vector2<f64>) -> Command {
        let (psi, u, w) = (x[2], x[3], x[4]);
        let (s, c) = psi.sin_cos();
        let du = upsilon.x * c + upsilon.y * s + self.a * w * w;
        let dw = (-upsilon.x * s + upsilon.y * c - u * w) / self.a;
        let mean = 0.5 * (self.tau_right + self.tau_left);
        let diff = 0.5 * (self.tau_right - self.tau_left);
        Command::new(
            u + mean * du + 0.5 * self.track * diff * dw,
            w + 2.0 * diff * du / self.track + mean * dw,
        )
    }

    fn limits(&self) -> &CommandLimits {
        &self.limits
    }
}

impl TelemetryMap for WheelUnicycle {
    fn telemetry(&self, x: &[f64]) -> Telemetry {
        Telemetry {
            x: x[0],
            y: x[1],
            psi: x[2],
            u: x[3],
            w: x[4],
            v: 0.0,
        }
    }

    fn state_from_telemetry(&self, t: &Telemetry, out: &mut [f64]) {
        out[..5].copy_from_slice(&[t.x, t.y, t.psi, t.u, t.w]);
    }
}
