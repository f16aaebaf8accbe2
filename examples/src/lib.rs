#![doc = include_str!("../README.md")]
#![warn(missing_docs)]
// Domain checks are written `!(d >= MIN)` on purpose: they reject NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod triangle;

pub use triangle::Triangle;

use formation_cli::run::{Recorder, Summary};
use formation_cli::scenario::{Bounds, DesiredSpec, Initial, ModelSpec, RobotEntry};
use formation_core::{
    CentralizedController, CommandLimits, ControlMode, DesiredTrajectory, Gains, LoadError,
    PathTrajectory, PerComponent, RobotModel, SimConfig, Simulator, Telemetry,
};
use robots::{Theta, Unicycle, preset};
use serde::Deserialize;
use std::path::Path;

/// A scenario for the [`Triangle`]: the fields of the `formation` CLI's scenario files,
/// with the formation given as `Triangle(zeta: …)` (see `scenarios/examples/triangle.ron`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriangleScenario {
    /// Name.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// The three robots.
    pub robots: Vec<RobotEntry>,
    /// The formation.
    pub formation: TriangleSpec,
    /// z¹_d(t).
    pub desired: DesiredSpec,
    /// K1 [1/s²].
    pub k1: Gains,
    /// K2 [1/s].
    pub k2: Gains,
    /// Control period [s].
    pub control_period: f64,
    /// Integration step [s].
    pub dt: f64,
    /// Duration [s].
    pub duration: f64,
    /// Errors are judged after this time [s].
    pub settle_time: f64,
    /// Default command limits.
    #[serde(default)]
    pub limits: Option<CommandLimits>,
    /// Bounds for the post-settle errors.
    #[serde(default)]
    pub bounds: Option<Bounds>,
}

/// `Triangle(zeta: …)` in a scenario file.
#[derive(Debug, Clone, Copy, Deserialize)]
pub enum TriangleSpec {
    /// The triangle with heading branch start ζ [rad].
    Triangle {
        /// ζ [rad], default 0.
        #[serde(default)]
        zeta: f64,
    },
}

fn robot(e: &RobotEntry, limits: Option<CommandLimits>, i: usize) -> Result<Unicycle, String> {
    let ModelSpec::Unicycle {
        preset: name,
        file: None,
        theta,
        a,
    } = &e.model
    else {
        return Err(format!(
            "robots[{i}].model: the triangle example takes Unicycle robots given by preset or theta"
        ));
    };
    let p = name
        .as_deref()
        .map(|n| preset(n).ok_or(format!("robots[{i}]: unknown preset {n:?}")));
    let p = p.transpose()?;
    let th = match (theta, p) {
        (Some(t), _) => Theta(
            t.as_slice()
                .try_into()
                .map_err(|_| format!("robots[{i}].model.theta: {} numbers, θ has six", t.len()))?,
        ),
        (None, Some(p)) => p.theta,
        (None, None) => return Err(format!("robots[{i}]: give a preset or theta")),
    };
    let lim = e
        .limits
        .or(limits)
        .or(p.map(|p| p.limits))
        .unwrap_or_default();
    Unicycle::new(th, *a, lim).map_err(|err| format!("robots[{i}].model: {err}"))
}

fn state(init: &Initial, r: &Unicycle) -> [f64; 5] {
    let mut s = [0.0; 5];
    let t = Telemetry {
        x: init.x,
        y: init.y,
        psi: init.psi,
        u: init.u,
        w: init.w,
    };
    r.state_from_telemetry(&t, &mut s);
    s
}

impl TriangleScenario {
    /// Reads a scenario file.
    ///
    /// # Errors
    /// I/O or RON errors (with line and column), naming the file.
    pub fn load(path: &Path) -> Result<Self, LoadError> {
        let text = LoadError::read(path)?;
        ron::from_str(&text).map_err(|e| LoadError::Syntax {
            file: path.display().to_string(),
            line: e.span.start.line,
            col: e.span.start.col,
            message: e.code.to_string(),
        })
    }

    /// Runs it with the library's [`Simulator`] and returns the error summary.
    ///
    /// # Errors
    /// Invalid values (naming the field) or a run that leaves the triangle's domain.
    pub fn run(&self) -> Result<Summary, String> {
        let TriangleSpec::Triangle { zeta } = self.formation;
        if self.robots.len() != 3 {
            return Err(format!(
                "robots: {} robots, the triangle needs 3",
                self.robots.len()
            ));
        }
        let robots = (0..3)
            .map(|i| robot(&self.robots[i], self.limits, i))
            .collect::<Result<Vec<_>, _>>()?;
        let x0: Vec<f64> = robots
            .iter()
            .zip(&self.robots)
            .flat_map(|(r, e)| state(&e.initial, r))
            .collect();
        let desired: Box<dyn DesiredTrajectory> = match &self.desired {
            DesiredSpec::PerComponent(p) => Box::new(PerComponent(p.clone())),
            DesiredSpec::Path {
                path,
                reference,
                shape,
            } => Box::new(
                PathTrajectory::new(path.clone(), *reference, shape.clone())
                    .map_err(|e| e.to_string())?,
            ),
        };
        let map = Triangle { zeta };
        let components = formation_core::FormationMap::components(&map);
        let ctrl =
            CentralizedController::new(robots, map, self.k1.clone(), self.k2.clone(), desired)
                .map_err(|e| e.to_string())?;
        let config = SimConfig {
            control_period: self.control_period,
            dt: self.dt,
            duration: self.duration,
            mode: ControlMode::Sampled,
            saturate: true,
        };
        let mut sim = Simulator::new(ctrl, config).map_err(|e| e.to_string())?;
        let mut rec =
            Recorder::new(None, 3, components, self.settle_time).map_err(|e| e.to_string())?;
        let out = sim.run(&x0, &mut rec);
        let err = out.as_ref().err();
        let summary = rec
            .finish(&self.name, self.bounds, err)
            .map_err(|e| e.to_string())?;
        out.map_err(|e| e.to_string())?;
        Ok(summary)
    }
}
