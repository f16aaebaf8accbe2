//! What a scenario file needs to know of the user's formation, robot model and safety
//! filter: the spec types written after `formation:`, `model:` and `safety.filter:`, how
//! their values are checked (naming the field) and what they build.

use crate::{SeparationFilter, Triangle, WheelUnicycle, Wheels};
use formation_core::io::Num;
use formation_core::{ParameterError, SafetyError, SafetyFilter, error::require_finite};
use formation_scenario::safety::FilterSource;
use formation_scenario::scenario::{BuiltRobot, FormationSource, RobotContext, RobotSource};
use serde::{Deserialize, Serialize};

/// `formation: Triangle(zeta: …)` in a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum TriangleSpec {
    /// The [`Triangle`] with heading branch start ζ \[rad\].
    Triangle {
        /// ζ \[rad\], default 0.
        #[serde(default)]
        zeta: f64,
    },
}

impl FormationSource for TriangleSpec {
    type Map = Triangle;
    fn validate(&self) -> Result<(), ParameterError> {
        let Self::Triangle { zeta } = *self;
        require_finite("formation.zeta", zeta)
    }
    fn build(&self) -> Triangle {
        let Self::Triangle { zeta } = *self;
        Triangle { zeta }
    }
    fn robot_count(&self) -> Option<usize> {
        Some(3)
    }
}

/// `model: WheelSpeed(radius: …, track: …, tau_right: …, tau_left: …, a: …)` in a
/// scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum WheelSpec {
    /// The [`WheelUnicycle`]: a unicycle commanded by wheel speeds.
    WheelSpeed {
        /// Wheel radius r \[m\].
        radius: f64,
        /// Track width b \[m\].
        track: f64,
        /// Time constant τ_R of the right wheel's speed loop \[s\].
        tau_right: f64,
        /// Time constant τ_L of the left wheel's speed loop \[s\].
        tau_left: f64,
        /// Offset a \[m\] of the output point ahead of the axle (≠ 0).
        a: f64,
        /// Largest wheel speed φ̇_max [rad/s]. Default: none. Like every limit it is
        /// dropped with the scenario's `saturate: false`.
        #[serde(default)]
        max_wheel_speed: Option<f64>,
    },
}

impl RobotSource for WheelSpec {
    fn build(&self, ctx: &RobotContext<'_>) -> Result<BuiltRobot, ParameterError> {
        let Self::WheelSpeed {
            radius,
            track,
            tau_right,
            tau_left,
            a,
            max_wheel_speed,
        } = *self;
        let wheels = Wheels {
            radius,
            track,
            tau_right,
            tau_left,
            max_wheel_speed: max_wheel_speed
                .filter(|_| ctx.saturate)
                .unwrap_or(f64::INFINITY),
        };
        // errors name `robots[i].model.radius`, `robots[i].limits.u_max`, …
        let robot = WheelUnicycle::new(wheels, a, ctx.limits().unwrap_or_default())
            .map_err(|e| ctx.prefix(e))?;
        Ok(BuiltRobot::Other {
            offset: Some(robot.a()),
            model: Box::new(robot),
        })
    }

    fn help() -> String {
        "This program's own: WheelSpeed(radius: .., track: .., tau_right: .., tau_left: .., a: .., max_wheel_speed: Some(..))\n\
         (a unicycle commanded by wheel speeds, formation_examples::WheelUnicycle).\n"
            .to_string()
    }
}

/// `safety: Some((filter: Separation(gain: …, range: …)))` in a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum SeparationSpec {
    /// The [`SeparationFilter`]: pairwise exponential barriers on the gaps.
    Separation {
        /// Barrier gain k [1/s] > 0.
        gain: f64,
        /// Sensing range \[m\] > 0: gaps at least this wide are not looked at. Default 0.5.
        #[serde(default = "half_metre")]
        range: f64,
    },
}

fn half_metre() -> f64 {
    0.5
}

impl Default for SeparationSpec {
    /// `Separation(gain: 2.0, range: 0.5)`.
    fn default() -> Self {
        Self::Separation {
            gain: 2.0,
            range: half_metre(),
        }
    }
}

impl FilterSource for SeparationSpec {
    fn build(&self) -> Result<Option<Box<dyn SafetyFilter>>, ParameterError> {
        let Self::Separation { gain, range } = *self;
        match SeparationFilter::new(gain, range) {
            Ok(f) => Ok(Some(Box::new(f))),
            Err(SafetyError::Config {
                field,
                value,
                reason,
            }) => Err(ParameterError::new(
                format!("safety.filter.{field}"),
                Num(value),
                reason,
            )),
            Err(e) => Err(ParameterError::new("safety.filter", "", e.to_string())),
        }
    }
}
