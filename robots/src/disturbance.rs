//! The δ terms of the unicycle model (7) as a [`Disturbance`]: slip and tool/castor
//! forces ([`DeltaSpec`], one [`Signal`] per physical cause), applied by
//! [`UnicycleDelta`], and the bound on η of (15) they imply
//! ([`DeltaSpec::eta_bound`]). Specific to the unicycle's state `[x, y, ψ, u, ω]`:
//! [`UnicycleDelta::new`] refuses a fleet with any other state layout.
//!
//! # Math
//! For the unicycle (7) with state `[x, y, ψ, u, ω]`, a longitudinal slip speed `σ_l`
//! [m/s] and a lateral slip speed `ū^s` [m/s] move the point h beside what `u, ω`
//! explain, and the tool and castor forces act on `u̇` and `ω̇`:
//!
//! ```text
//! δx = σ_l cos ψ − ū^s sin ψ,   δy = σ_l sin ψ + ū^s cos ψ,   δψ = 0,
//! δu = f_u(t) [m/s²],   δω = f_ω(t) [rad/s²]
//! ```
//!
//! (the paper's δx = −ū^s sin ψ, δy = ū^s cos ψ below (9), plus a longitudinal term; the
//! forces enter (7) through δ̄u, δ̄ω, given here directly as the accelerations they cause).
//! The linearized output then obeys `ḧ = υ + η` (15) with
//! `η = M(ψ) [δu; δω] + [δ̇x; δ̇y]`, bounded by [`DeltaSpec::eta_bound`].

use formation_core::{Disturbance, LastValue, ParameterError, RobotModel, Signal, Telemetry};
use serde::{Deserialize, Serialize};

/// The δ terms of (7) for a unicycle, one signal per physical cause (all default off).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeltaSpec {
    /// Lateral slip speed ū^s of the wheels [m/s].
    #[serde(default)]
    pub slip_lateral: Signal,
    /// Longitudinal slip speed of h along the heading [m/s].
    #[serde(default)]
    pub slip_longitudinal: Signal,
    /// Acceleration of u caused by tool and castor forces, δu [m/s²].
    #[serde(default)]
    pub du: Signal,
    /// Angular acceleration caused by tool forces and moment, δω [rad/s²].
    #[serde(default)]
    pub dw: Signal,
}

impl DeltaSpec {
    /// True when every channel is off.
    pub fn is_off(&self) -> bool {
        self.slip_lateral.is_off()
            && self.slip_longitudinal.is_off()
            && self.du.is_off()
            && self.dw.is_off()
    }

    /// Checks every signal; `field` prefixes names in messages.
    pub fn validate(&self, field: &str) -> Result<(), ParameterError> {
        self.slip_lateral
            .validate(&format!("{field}.slip_lateral"))?;
        self.slip_longitudinal
            .validate(&format!("{field}.slip_longitudinal"))?;
        self.du.validate(&format!("{field}.du"))?;
        self.dw.validate(&format!("{field}.dw"))
    }

    /// A bound on `‖η‖` of (15) for one robot with offset `a` \[m\] whose angular speed
    /// stays below `w_max` [rad/s]:
    ///
    /// ```text
    /// ‖η‖ ≤ √(δu_max² + a² δω_max²) + √(σ̇_l² + ū̇^s²) + w_max √(σ_l² + ū^s²)
    /// ```
    ///
    /// (`M(ψ)` maps `[δu; δω]` to `δu e_ψ + a δω e_ψ⊥`; the slip vector rotates with ψ).
    /// `None` when a slip rate is unbounded (random slip), or slip is present and
    /// `w_max` infinite.
    pub fn eta_bound(&self, a: f64, w_max: f64) -> Option<f64> {
        let acc = self.du.bound().hypot(a * self.dw.bound());
        let slip = self
            .slip_longitudinal
            .bound()
            .hypot(self.slip_lateral.bound());
        let rate = self
            .slip_longitudinal
            .rate_bound()?
            .hypot(self.slip_lateral.rate_bound()?);
        let rot = if slip == 0.0 {
            0.0
        } else if w_max.is_finite() {
            w_max * slip
        } else {
            return None;
        };
        Some(acc + rate + rot)
    }

    /// The same channels with every amplitude multiplied by `k`.
    pub fn scaled(&self, k: f64) -> DeltaSpec {
        DeltaSpec {
            slip_lateral: self.slip_lateral.scaled(k),
            slip_longitudinal: self.slip_longitudinal.scaled(k),
            du: self.du.scaled(k),
            dw: self.dw.scaled(k),
        }
    }
}

/// The δ of (7) for every robot of a fleet of unicycles (state exactly `[x, y, ψ, u, ω]`,
/// checked by [`new`](Self::new)). Random channels are independent across robots.
#[derive(Debug, Clone, PartialEq)]
pub struct UnicycleDelta {
    spec: DeltaSpec,
    seed: u64,
    /// Robots of the fleet checked at construction.
    robots: usize,
    /// The last value of each robot's four channels (lateral, longitudinal, δu, δω).
    last: Vec<[LastValue; 4]>,
}

/// The state length of the unicycle layout `[x, y, ψ, u, ω]`.
const UNICYCLE_STATE: usize = 5;

/// Why `robot` does not have the unicycle's state layout `[x, y, ψ, u, ω]`, if it does
/// not: its `state_dim` must be 5, it must have no lateral velocity, and its telemetry
/// must read the five state components back as `x, y, ψ, u, ω` (and
/// `state_from_telemetry` write them back), probed at one state with distinct entries.
pub fn unicycle_layout_mismatch<R: RobotModel + ?Sized>(robot: &R) -> Option<String> {
    let n = robot.state_dim();
    if n != UNICYCLE_STATE {
        return Some(format!("state_dim {n}, not 5"));
    }
    if robot.lateral() {
        return Some("it has a lateral velocity v".into());
    }
    let probe = [1.25, -2.5, 0.75, 0.375, -0.625];
    let t = robot.telemetry(&probe);
    let want = Telemetry {
        x: probe[0],
        y: probe[1],
        psi: probe[2],
        u: probe[3],
        w: probe[4],
        v: 0.0,
    };
    if t != want {
        return Some(format!(
            "its telemetry of the state {probe:?} is {t:?}, not x, y, ψ, u, ω in that order"
        ));
    }
    let mut back = [0.0; UNICYCLE_STATE];
    robot.state_from_telemetry(&want, &mut back);
    if back != probe {
        return Some(format!(
            "state_from_telemetry of {want:?} gives the state {back:?}, not {probe:?}"
        ));
    }
    None
}

impl UnicycleDelta {
    /// The disturbance `spec` applied to every robot of `fleet` (the plant the simulator
    /// integrates, in its order), random streams from `seed`.
    ///
    /// # Errors
    /// An invalid signal (field `disturbance.…`), or a robot of `fleet` whose state is not
    /// the unicycle's `[x, y, ψ, u, ω]` (field `disturbance`, value `robots[i] (name)`,
    /// the reason from [`unicycle_layout_mismatch`]).
    pub fn new<R: RobotModel>(
        spec: DeltaSpec,
        seed: u64,
        fleet: &[R],
    ) -> Result<Self, ParameterError> {
        spec.validate("disturbance")?;
        for (i, r) in fleet.iter().enumerate() {
            if let Some(why) = unicycle_layout_mismatch(r) {
                return Err(ParameterError::new(
                    "disturbance",
                    format!("robots[{i}] ({})", r.name()),
                    format!(
                        "the δ of (7) needs the unicycle state [x, y, ψ, u, ω]; {}: {why}",
                        r.name()
                    ),
                ));
            }
        }
        Ok(Self {
            spec,
            seed,
            robots: fleet.len(),
            last: vec![[LastValue::default(); 4]; fleet.len()],
        })
    }
}

impl Disturbance for UnicycleDelta {
    /// δ of (7) for robot `robot`. Defined only for the fleet given to
    /// [`new`](UnicycleDelta::new): for a robot index past it or a state that is not five
    /// long, `out` is filled with NaN, so the simulator stops with its non-finite-state
    /// error instead of running on without the disturbance.
    #[inline]
    fn delta(&mut self, t: f64, robot: usize, state: &[f64], out: &mut [f64]) {
        if robot >= self.robots || out.len() != UNICYCLE_STATE || state.len() != UNICYCLE_STATE {
            out.fill(f64::NAN);
            return;
        }
        let (s, seed, last) = (&self.spec, self.seed, &mut self.last[robot]);
        let (lat, lon) = (
            s.slip_lateral.value_cached(t, seed, robot, 0, &mut last[0]),
            s.slip_longitudinal
                .value_cached(t, seed, robot, 1, &mut last[1]),
        );
        let (sn, cs) = formation_core::fastmath::sin_cos_any(state[2]);
        out[0] = lon * cs - lat * sn;
        out[1] = lon * sn + lat * cs;
        out[2] = 0.0;
        out[3] = s.du.value_cached(t, seed, robot, 2, &mut last[2]);
        out[4] = s.dw.value_cached(t, seed, robot, 3, &mut last[3]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{KinematicUnicycle, Omnidirectional, TimeConstants, Unicycle, preset};
    use formation_core::nalgebra::Vector2;
    use formation_core::{
        Command, CommandLimits, Dynamics, Output, OutputLinearization, StateSpace, TelemetryMap,
    };

    fn pioneer() -> Unicycle {
        preset("pioneer3dx-camera").unwrap().robot(0.2).unwrap()
    }

    /// A unicycle whose state stores ω before u: five entries, not the layout of (7).
    struct SwappedVelocities(Unicycle);

    impl SwappedVelocities {
        fn unicycle_state(x: &[f64]) -> [f64; 5] {
            [x[0], x[1], x[2], x[4], x[3]]
        }
    }

    impl StateSpace for SwappedVelocities {
        fn name(&self) -> &str {
            "swapped"
        }

        fn state_dim(&self) -> usize {
            5
        }
    }

    impl Dynamics for SwappedVelocities {
        fn derivative(&self, state: &[f64], command: Command, delta: &[f64], out: &mut [f64]) {
            let mut d = [0.0; 5];
            self.0.derivative(
                &Self::unicycle_state(state),
                command,
                &Self::unicycle_state(delta),
                &mut d,
            );
            out.copy_from_slice(&Self::unicycle_state(&d));
        }
    }

    impl OutputLinearization for SwappedVelocities {
        fn output(&self, state: &[f64]) -> Output {
            self.0.output(&Self::unicycle_state(state))
        }

        fn linearizing_input(&self, state: &[f64], upsilon: Vector2<f64>) -> Command {
            self.0
                .linearizing_input(&Self::unicycle_state(state), upsilon)
        }

        fn limits(&self) -> &CommandLimits {
            self.0.limits()
        }
    }

    impl TelemetryMap for SwappedVelocities {
        fn telemetry(&self, state: &[f64]) -> Telemetry {
            self.0.telemetry(&Self::unicycle_state(state))
        }

        fn state_from_telemetry(&self, telemetry: &Telemetry, out: &mut [f64]) {
            let mut x = [0.0; 5];
            self.0.state_from_telemetry(telemetry, &mut x);
            out.copy_from_slice(&Self::unicycle_state(&x));
        }
    }

    fn du() -> DeltaSpec {
        DeltaSpec {
            du: Signal::Constant(0.1),
            ..Default::default()
        }
    }

    #[test]
    fn accepts_unicycles_and_kinematic_unicycles() {
        let fleet: Vec<Box<dyn RobotModel>> = vec![
            Box::new(pioneer()),
            Box::new(KinematicUnicycle::new(0.2, CommandLimits::unbounded()).unwrap()),
        ];
        let mut d = UnicycleDelta::new(du(), 3, &fleet).unwrap();
        let mut out = [9.0; 5];
        d.delta(0.0, 1, &[0.0; 5], &mut out);
        assert_eq!(out, [0.0, 0.0, 0.0, 0.1, 0.0]);
    }

    #[test]
    fn refuses_a_robot_with_another_state_layout() {
        let omni = Omnidirectional::new(
            TimeConstants {
                u: 0.2,
                v: 0.2,
                w: 0.2,
            },
            0.1,
            0.0,
            1.0,
            CommandLimits::unbounded(),
        )
        .unwrap();
        let fleet: Vec<Box<dyn RobotModel>> = vec![Box::new(pioneer()), Box::new(omni)];
        let e = UnicycleDelta::new(du(), 3, &fleet).unwrap_err();
        assert_eq!(e.field, "disturbance", "{e}");
        assert!(e.value.starts_with("robots[1]"), "{e}");
        assert!(e.reason.contains("state_dim 6"), "{e}");

        // five entries are not enough: the order must be x, y, ψ, u, ω
        let swapped = SwappedVelocities(pioneer());
        let e = UnicycleDelta::new(du(), 3, &[swapped]).unwrap_err();
        assert!(e.value.starts_with("robots[0] (swapped)"), "{e}");
        assert!(e.reason.contains("telemetry"), "{e}");
        assert!(unicycle_layout_mismatch(&pioneer()).is_none());
    }

    #[test]
    fn a_robot_past_the_checked_fleet_gets_nan_not_zero() {
        let mut d = UnicycleDelta::new(du(), 3, &[pioneer()]).unwrap();
        let mut out = [0.0; 5];
        d.delta(0.0, 1, &[0.0; 5], &mut out);
        assert!(out.iter().all(|v| v.is_nan()), "{out:?}");
        let mut long = [0.0; 6];
        d.delta(0.0, 0, &[0.0; 6], &mut long);
        assert!(long.iter().all(|v| v.is_nan()), "{long:?}");
    }

    #[test]
    fn slip_rotates_with_heading() {
        let spec = DeltaSpec {
            slip_lateral: Signal::Constant(0.1),
            ..Default::default()
        };
        let mut d = UnicycleDelta::new(spec, 0, &[pioneer()]).unwrap();
        let mut out = [9.0; 5];
        d.delta(
            0.0,
            0,
            &[0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0],
            &mut out,
        );
        assert!((out[0] + 0.1).abs() < 1e-15 && out[1].abs() < 1e-15);
        assert_eq!(&out[2..], &[0.0, 0.0, 0.0]);
    }
}
