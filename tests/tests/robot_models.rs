//! Robot models: the conformance suite for every preset and every model, and
//! the models driving the unchanged formation controller, alone and mixed.

mod common;
use common::mutants::{RobotDefect, RobotMutant};
use formation_core::nalgebra::Vector2;
use formation_core::testing::robot::{
    check_fleet_derivative, check_fleet_methods, check_linearization, check_output_rate,
    check_robot,
};
use formation_core::testing::{CaseKind, ConformanceError, Method};
use formation_core::{
    Command, CommandLimits, Dynamics, Observer, Output, OutputLinearization, RobotModel, Snapshot,
    StateSpace, Telemetry, TelemetryMap, wrap_to_pi,
};
use formation_scenario::{Scenario, run_scenario};
use robots::presets::PIONEER_LIMITS;
use robots::{KinematicUnicycle, Omnidirectional, TimeConstants, Unicycle, presets};

const CASES: usize = 300;

#[test]
fn linearization_exact_and_limits_respected_for_every_preset() {
    let mut checked = 0;
    for p in presets() {
        for a in [0.12, -0.25, 0.4] {
            let r = p.robot(a).unwrap();
            checked += check_robot(&r, CASES, 11).unwrap_or_else(|e| panic!("{}: {e}", p.name));
            // through the trait object the formation uses
            let b: Box<dyn RobotModel> = Box::new(r);
            checked += check_robot(&b, 20, 12).unwrap();
        }
    }
    assert!(
        checked >= presets().len() * 3 * CASES,
        "the suite ran {checked} cases"
    );
}

/// Unicycles that differ in every parameter, as `Unicycle`s and as `AnyRobot`s (the
/// scenario's fleet: the unicycle's kernels when all are unicycles), and a mixed
/// `AnyRobot` fleet (the loops): every fleet method equals its loop bit for bit, so no
/// kernel mixes up the robots' parameters across vector lanes.
#[test]
fn fleets_of_different_robots_and_any_robots_equal_the_loops() {
    let p = &presets()[0];
    let fleet: Vec<Unicycle> = (0..19)
        .map(|i| {
            let base = p.robot(0.12).unwrap();
            let k = 1.0 + 0.05 * i as f64;
            let th = base.theta().0.map(|t| t * k);
            Unicycle::new(robots::Theta(th), 0.1 + 0.01 * i as f64, *base.limits()).unwrap()
        })
        .collect();
    assert_eq!(check_fleet_methods(&fleet, 40, 5).unwrap(), 40);
    let any: Vec<robots::AnyRobot> = fleet.iter().cloned().map(Into::into).collect();
    assert_eq!(check_fleet_methods(&any, 40, 5).unwrap(), 40);
    let mut mixed: Vec<robots::AnyRobot> = fleet.iter().cloned().map(Into::into).collect();
    let k = KinematicUnicycle::new(0.12, PIONEER_LIMITS).unwrap();
    mixed[7] = robots::AnyRobot::Other(Box::new(k));
    assert_eq!(check_fleet_methods(&mixed, 40, 5).unwrap(), 40);
}

/// A mixed fleet runs the unicycle's kernels on each run of unicycles and the models' own
/// methods on the rest: runs of 3, 17 and 9 unicycles (whole groups, half-width groups and
/// single robots) between omnidirectional robots, whose states are 6 long (so each run's
/// part of the stacked state starts at an offset that is not a multiple of 5), give every
/// fleet method the bits of its loop.
#[test]
fn mixed_fleets_take_the_kernels_on_runs_of_unicycles() {
    use formation_core::{
        HELD_RK4_SCRATCH, fleet_derivative_loop, fleet_linearizing_input_loop, fleet_outputs_loop,
        fleet_rk4_step_each, fleet_state_from_telemetry_loop, fleet_telemetry_loop,
    };
    use robots::AnyRobot;
    let p = &presets()[0];
    let tau = TimeConstants {
        u: 0.2,
        v: 0.3,
        w: 0.15,
    };
    let omni = || {
        let limits = CommandLimits {
            v_max: 0.5,
            ..PIONEER_LIMITS
        };
        AnyRobot::Other(Box::new(
            Omnidirectional::new(tau, 0.1, 0.7, 1.0, limits).unwrap(),
        ))
    };
    let uni = |i: usize| AnyRobot::from(p.robot(0.1 + 0.01 * i as f64).unwrap());
    let mut fleet: Vec<AnyRobot> = Vec::new();
    for (k, run) in [3, 17, 0, 9].into_iter().enumerate() {
        fleet.extend((0..run).map(|i| uni(10 * k + i)));
        if k < 3 {
            fleet.push(omni());
        }
    }
    let n = fleet.len();
    let len: usize = fleet.iter().map(|r| r.state_dim()).sum();
    assert_eq!((n, len), (32, 29 * 5 + 3 * 6));
    let draw = |k: usize| ((k as f64 + 0.5) * 0.7548776662466927).fract() * 2.0 - 1.0;
    let states: Vec<f64> = (0..len).map(|k| 3.0 * draw(k)).collect();
    let delta: Vec<f64> = (0..len).map(|k| 0.2 * draw(k + 1000)).collect();
    let mu: Vec<f64> = (0..2 * n).map(|k| draw(k + 2000)).collect();
    let commands: Vec<Command> = (0..n)
        .map(|i| Command {
            u_ref: draw(3000 + i),
            w_ref: 2.0 * draw(4000 + i),
            v_ref: 0.5 * draw(5000 + i),
        })
        .collect();
    let same = |a: &[f64], b: &[f64], what: &str| {
        let first = a
            .iter()
            .zip(b)
            .position(|(x, y)| x.to_bits() != y.to_bits());
        assert!(
            a.len() == b.len() && first.is_none(),
            "{what}: entry {first:?} differs from the loop's"
        );
    };
    let (mut a, mut b) = (vec![0.0; len], vec![0.0; len]);
    AnyRobot::fleet_derivative(&fleet, &states, &commands, &delta, &mut a);
    fleet_derivative_loop(&fleet, &states, &commands, &delta, &mut b);
    same(&a, &b, "fleet_derivative");
    let mut scratch = vec![0.0; HELD_RK4_SCRATCH * len];
    let (mut a, mut b) = (states.clone(), states.clone());
    AnyRobot::fleet_rk4_step(&fleet, &mut a, &commands, 0.01, &mut scratch);
    fleet_rk4_step_each(&fleet, &mut b, &commands, 0.01, &mut scratch);
    same(&a, &b, "fleet_rk4_step");
    let (mut xa, mut va, mut xb, mut vb) = (
        vec![0.0; 2 * n],
        vec![0.0; 2 * n],
        vec![0.0; 2 * n],
        vec![0.0; 2 * n],
    );
    AnyRobot::fleet_outputs(&fleet, &states, &mut xa, &mut va);
    fleet_outputs_loop(&fleet, &states, &mut xb, &mut vb);
    same(&xa, &xb, "fleet_outputs (h)");
    same(&va, &vb, "fleet_outputs (ḣ)");
    let (mut ca, mut cb) = (vec![Command::default(); n], vec![Command::default(); n]);
    AnyRobot::fleet_linearizing_input(&fleet, &states, &mu, &mut ca);
    fleet_linearizing_input_loop(&fleet, &states, &mu, &mut cb);
    let flat = |c: &[Command]| {
        c.iter()
            .flat_map(|c| [c.u_ref, c.w_ref, c.v_ref])
            .collect::<Vec<_>>()
    };
    same(&flat(&ca), &flat(&cb), "fleet_linearizing_input");
    let (mut ta, mut tb) = (vec![Telemetry::default(); n], vec![Telemetry::default(); n]);
    AnyRobot::fleet_telemetry(&fleet, &states, &mut ta);
    fleet_telemetry_loop(&fleet, &states, &mut tb);
    assert_eq!(ta, tb, "fleet_telemetry");
    let (mut sa, mut sb) = (vec![0.0; len], vec![0.0; len]);
    AnyRobot::fleet_state_from_telemetry(&fleet, &ta, &mut sa);
    fleet_state_from_telemetry_loop(&fleet, &ta, &mut sb);
    same(&sa, &sb, "fleet_state_from_telemetry");
}

/// `AnyRobot::fleet` shares one copy of the parameters per run of equal unicycles and
/// nothing else: equal neighbours share, a different robot (or a boxed model) starts a
/// new run, and the shared fleet is the same fleet to every method.
#[test]
fn any_robot_fleet_shares_runs_of_equal_unicycles() {
    use robots::AnyRobot;
    let p = &presets()[0];
    let a = p.robot(0.12).unwrap();
    let b = p.robot(0.15).unwrap();
    let k = KinematicUnicycle::new(0.12, PIONEER_LIMITS).unwrap();
    let models = [
        Some(&a),
        Some(&a),
        Some(&a),
        Some(&b),
        Some(&a),
        None,
        Some(&a),
    ];
    let fleet = AnyRobot::fleet(models.iter().map(|m| match m {
        Some(u) => AnyRobot::from((*u).clone()),
        None => AnyRobot::Other(Box::new(k.clone())),
    }));
    let arc = |i: usize| match &fleet[i] {
        AnyRobot::Unicycle(u) => std::sync::Arc::clone(u),
        AnyRobot::Other(_) => panic!("robot {i} is not a unicycle"),
    };
    let same = |i: usize, j: usize| std::sync::Arc::ptr_eq(&arc(i), &arc(j));
    assert!(same(0, 1) && same(1, 2), "a run of equal unicycles shares");
    assert!(
        !same(2, 3) && !same(3, 4),
        "a different robot starts a new run"
    );
    assert!(matches!(fleet[5], AnyRobot::Other(_)));
    assert!(
        same(4, 6),
        "the last unicycle's copy is shared across a boxed model"
    );
    for (i, m) in models.iter().enumerate() {
        if let Some(u) = m {
            assert_eq!(*arc(i), **u, "robot {i} keeps its own model");
        }
    }
    // an all-unicycle shared fleet is the same fleet to the kernels
    let shared =
        AnyRobot::fleet((0..19).map(|i| AnyRobot::from(if i % 5 == 4 { &b } else { &a }.clone())));
    assert_eq!(check_fleet_methods(&shared, 20, 9).unwrap(), 20);
}

/// Fleets of every remainder size: the unicycle's RK4 takes the last `n mod 8` robots in
/// padded half-width groups (1 to 4 robots, or 4 and 1 to 3), which must equal the
/// stacked step like the whole groups do.
#[test]
fn fleet_methods_hold_for_every_remainder_of_the_groups() {
    let r = presets()[0].robot(0.12).unwrap();
    for copies in (1..=15).chain([21, 23]) {
        assert_eq!(
            check_fleet_derivative(&r, copies, 12, 11).unwrap(),
            12,
            "{copies} robots"
        );
    }
}

#[test]
fn fleet_derivative_overrides_equal_the_per_robot_loop() {
    for p in presets() {
        let r = p.robot(0.12).unwrap();
        assert_eq!(
            check_fleet_derivative(&r, 19, 50, 3).unwrap(),
            50,
            "{}",
            p.name
        );
    }
    let k = KinematicUnicycle::new(0.12, PIONEER_LIMITS).unwrap();
    assert_eq!(check_fleet_derivative(&k, 19, 20, 3).unwrap(), 20);
    // an override that skips the disturbance of the last robot (`which` 0), one that
    // drops the last robot's ω_ref (1) and one that moves the last robot's ḣ (2) are caught
    #[derive(Clone)]
    struct Skips(Unicycle, u8);
    impl StateSpace for Skips {
        fn name(&self) -> &str {
            "skips"
        }
        fn state_dim(&self) -> usize {
            5
        }
    }
    impl Dynamics for Skips {
        fn derivative(&self, x: &[f64], c: Command, d: &[f64], out: &mut [f64]) {
            self.0.derivative(x, c, d, out)
        }
        fn fleet_derivative(
            robots: &[Self],
            states: &[f64],
            commands: &[Command],
            delta: &[f64],
            out: &mut [f64],
        ) {
            formation_core::fleet_derivative_loop(robots, states, commands, delta, out);
            if robots[0].1 == 0 {
                let last = out.len() - 1;
                out[last] -= delta[last];
            }
        }
    }
    impl OutputLinearization for Skips {
        fn output(&self, x: &[f64]) -> Output {
            self.0.output(x)
        }
        fn linearizing_input(&self, x: &[f64], v: Vector2<f64>) -> Command {
            self.0.linearizing_input(x, v)
        }
        fn limits(&self) -> &CommandLimits {
            self.0.limits()
        }
        fn fleet_outputs(robots: &[Self], states: &[f64], xi: &mut [f64], xi_dot: &mut [f64]) {
            formation_core::fleet_outputs_loop(robots, states, xi, xi_dot);
            if robots[0].1 == 2 {
                let last = xi_dot.len() - 1;
                xi_dot[last] += 1e-12;
            }
        }
        fn fleet_linearizing_input(
            robots: &[Self],
            states: &[f64],
            mu: &[f64],
            out: &mut [Command],
        ) {
            formation_core::fleet_linearizing_input_loop(robots, states, mu, out);
            if robots[0].1 == 1 {
                let last = out.len() - 1;
                out[last].w_ref = 0.0;
            }
        }
    }
    impl TelemetryMap for Skips {
        fn telemetry(&self, x: &[f64]) -> Telemetry {
            self.0.telemetry(x)
        }
        fn state_from_telemetry(&self, t: &Telemetry, out: &mut [f64]) {
            self.0.state_from_telemetry(t, out)
        }
    }
    for (which, method, entry) in [
        (0, "fleet_derivative", 14),
        (1, "fleet_linearizing_input", 7),
        (2, "fleet_outputs (ξ̇)", 5),
    ] {
        let bad = Skips(presets()[0].robot(0.12).unwrap(), which);
        match check_fleet_derivative(&bad, 3, 10, 1) {
            Err(ConformanceError::FleetDerivative {
                method: m, index, ..
            }) => {
                assert_eq!((m, index), (method, entry))
            }
            other => panic!("{method} not caught: {other:?}"),
        }
    }
}

#[test]
fn linearization_exact_and_limits_respected_for_every_other_model() {
    let tau = TimeConstants {
        u: 0.2,
        v: 0.3,
        w: 0.15,
    };
    let omni_limits = CommandLimits {
        v_max: 0.5,
        ..PIONEER_LIMITS
    };
    let mut models: Vec<Box<dyn RobotModel>> = Vec::new();
    for (a, gain) in [(0.0, 1.0), (0.2, 0.0), (-0.1, 2.5)] {
        models.push(Box::new(
            Omnidirectional::new(tau, a, 0.7, gain, omni_limits).unwrap(),
        ));
    }
    for a in [0.12, -0.3] {
        models.push(Box::new(KinematicUnicycle::new(a, PIONEER_LIMITS).unwrap()));
        models.push(Box::new(
            KinematicUnicycle::new(a, CommandLimits::unbounded()).unwrap(),
        ));
    }
    for m in &models {
        assert_eq!(check_robot(m, CASES, 5).unwrap(), CASES, "{}", m.name());
    }
    assert_eq!(
        check_robot(&models[0], 0, 5),
        Err(ConformanceError::NoCases(CaseKind::RobotState)),
        "no cases must be an error"
    );
}

/// Model (7) with the published bug: θ₂ where 1/θ₂ belongs in the ω equation.
struct Theta2Bug(Unicycle);

impl StateSpace for Theta2Bug {
    fn name(&self) -> &str {
        "unicycle with θ₂ for 1/θ₂"
    }

    fn state_dim(&self) -> usize {
        5
    }
}

impl Dynamics for Theta2Bug {
    fn derivative(&self, x: &[f64], cmd: Command, delta: &[f64], out: &mut [f64]) {
        self.0.derivative(x, cmd, delta, out);
        let [_, t2, _, _, t5, t6] = self.0.theta().0;
        out[4] = (-t5 * x[3] * x[4] - t6 * x[4] + cmd.w_ref) * t2 + delta[4];
    }
}

impl OutputLinearization for Theta2Bug {
    fn output(&self, x: &[f64]) -> Output {
        self.0.output(x)
    }

    fn linearizing_input(&self, x: &[f64], v: Vector2<f64>) -> Command {
        self.0.linearizing_input(x, v)
    }

    fn limits(&self) -> &CommandLimits {
        self.0.limits()
    }
}

impl TelemetryMap for Theta2Bug {
    fn telemetry(&self, x: &[f64]) -> Telemetry {
        self.0.telemetry(x)
    }

    fn state_from_telemetry(&self, t: &Telemetry, out: &mut [f64]) {
        self.0.state_from_telemetry(t, out)
    }
}

#[test]
fn the_check_catches_the_published_theta2_bug() {
    for p in presets() {
        let bug = Theta2Bug(p.robot(0.12).unwrap());
        let e = check_robot(&bug, 50, 1).unwrap_err();
        assert!(
            matches!(e.innermost(), ConformanceError::Linearization { .. }),
            "{}: {e}",
            p.name
        );
        assert!(e.to_string().contains("ḧ"), "{}: {e}", p.name);
    }
    // and a single state where ω̇ matters
    let bug = Theta2Bug(presets()[0].robot(0.12).unwrap());
    let x = [0.0, 0.0, 0.3, 0.2, 0.5];
    assert!(check_linearization(&bug, &x, Vector2::new(0.5, -0.2), 1e-7).is_err());
}

fn mutant(defect: RobotDefect) -> RobotMutant<Unicycle> {
    RobotMutant {
        robot: presets()[0].robot(0.12).unwrap(),
        defect,
    }
}

/// A panic in a model's method does not escape `check_robot`: it is a failed case with
/// the model, the case, the seed, the method, its input and the panic message.
#[test]
fn a_panicking_robot_method_is_a_failed_case() {
    let m = mutant(RobotDefect::LinearizingPanicsBeyond { heading: 5.0 });
    let e = check_robot(&m, 200, 3).unwrap_err();
    let ConformanceError::Robot {
        robot, case, seed, ..
    } = &e
    else {
        panic!("not a robot case: {e}");
    };
    assert_eq!((robot.as_str(), *seed), ("mutant", 3), "{e}");
    let ConformanceError::Panicked { call, message } = e.innermost() else {
        panic!("not a panic: {e}");
    };
    assert_eq!(call.method, Method::LinearizingInput, "{e}");
    assert!(message.contains("is beyond 5"), "{message}");
    let state = call.get("state").unwrap();
    assert!(state[2] > 5.0, "{state:?}");
    // reproducible from (seed, case): the cases before it pass
    assert_eq!(check_robot(&m, *case, 3), Ok(*case));
}

/// A NaN from `derivative` is blamed on `derivative`; an unwritten state entry on
/// `state_from_telemetry`.
#[test]
fn bad_robot_outputs_are_blamed_on_their_method() {
    let e = check_robot(&mutant(RobotDefect::DerivativeNan { component: 4 }), 20, 1).unwrap_err();
    match e.innermost() {
        ConformanceError::NonFinite {
            call,
            output,
            index,
            ..
        } => {
            assert_eq!(
                (call.method, *output, *index),
                (Method::Derivative, "Ẋ", 4),
                "{e}"
            );
        }
        other => panic!("{other}"),
    }
    let e = check_robot(&mutant(RobotDefect::ShortStateFromTelemetry), 20, 1).unwrap_err();
    match e.innermost() {
        ConformanceError::Unwritten {
            call, index, len, ..
        } => {
            assert_eq!(
                (call.method, *index, *len),
                (Method::StateFromTelemetry, 3, 5),
                "{e}"
            );
        }
        other => panic!("{other}"),
    }
}

/// The requirements of the capability traits that `check_robot` adds: δ enters additively,
/// `ḣ` is the rate of `h` along the model's `Ẋ`, and a model without a lateral channel
/// does not use `v_ref`.
#[test]
fn the_robot_check_enforces_the_trait_requirements() {
    let e = check_robot(&mutant(RobotDefect::DoubleDelta), 20, 1).unwrap_err();
    assert!(
        matches!(e.innermost(), ConformanceError::NotAdditive { .. }),
        "{e}"
    );
    let e = check_robot(&mutant(RobotDefect::LateralLeak), 20, 1).unwrap_err();
    assert!(
        matches!(
            e.innermost(),
            ConformanceError::LateralUsed {
                method: Method::LinearizingInput,
                ..
            }
        ),
        "{e}"
    );
    let fast = mutant(RobotDefect::FastOutputRate);
    let x = [0.1, 0.2, 0.3, 0.4, -0.5];
    let e = check_output_rate(&fast, &x, Command::new(0.2, 0.1), 1e-7).unwrap_err();
    assert!(matches!(e, ConformanceError::OutputRate { .. }), "{e}");
    // the correct model passes each of them
    let ok = presets()[0].robot(0.12).unwrap();
    assert!(check_output_rate(&ok, &x, Command::new(0.2, 0.1), 1e-7).is_ok());
}

/// Records `z̃ = z¹_d − z¹` (angles wrapped) and `z̃' = z²_d − z²` at each control period.
#[derive(Default)]
struct Errors {
    t: Vec<f64>,
    e: Vec<Vec<f64>>,
    de0: Vec<f64>,
}

impl Observer for Errors {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), formation_core::ObserverError> {
        let e: Vec<f64> =
            s.z1.iter()
                .zip(s.z1_desired)
                .enumerate()
                .map(|(k, (z, zd))| if k == 3 { wrap_to_pi(zd - z) } else { zd - z })
                .collect();
        if self.t.is_empty() {
            self.de0 =
                s.z2.iter()
                    .zip(s.z2_desired)
                    .map(|(z, zd)| zd - z)
                    .collect();
        }
        self.t.push(s.t);
        self.e.push(e);
        Ok(())
    }
}

/// The paper's scenario with other robot models; `continuous`: continuous control without
/// saturation for 12 s.
fn paper_with(models: [&str; 2], continuous: bool) -> Scenario {
    let text = include_str!("../../scenarios/paper.ron")
        .replacen(
            "model: Unicycle(preset: Some(\"pioneer3dx-camera\"), a: 0.12)",
            &format!("model: {}", models[0]),
            1,
        )
        .replacen(
            "model: Unicycle(preset: Some(\"pioneer3dx-camera\"), a: 0.12)",
            &format!("model: {}", models[1]),
            1,
        );
    let text = if continuous {
        text.replacen("control_mode: Sampled,", "control_mode: Continuous,", 1)
            .replacen("duration: 30.0,", "duration: 12.0,", 1)
            .replacen("settle_time: 17.5,", "settle_time: 5.0,", 1)
            .replacen("saturate: true,", "saturate: false,", 1)
    } else {
        text
    };
    Scenario::from_ron(&text, "paper variant").unwrap_or_else(|e| panic!("{e}\n{text}"))
}

const OMNI: &str =
    "Omnidirectional(tau: (u: 0.2, v: 0.25, w: 0.15), a: 0.0, heading: 0.0, heading_gain: 1.0)";
const OMNI_OFFSET: &str = "Omnidirectional(tau: (u: 0.3, v: 0.2, w: 0.2), a: 0.1)";
const KIN: &str = "KinematicUnicycle(a: 0.12)";

#[test]
fn every_model_gives_the_linear_error_dynamics_32() {
    // Continuous control, no saturation: each z̃ obeys z̃'' + K2 z̃' + K1 z̃ = 0 (32).
    // The paper's gains are critically damped (K2² = 4 K1), with closed form
    // z̃(t) = (z̃₀ + (z̃'₀ + k2/2 z̃₀) t) e^{−k2 t / 2}.
    let pairs = [
        [
            "Unicycle(preset: Some(\"pioneer3dx-camera\"), a: 0.12)",
            OMNI,
        ],
        [KIN, "Unicycle(preset: Some(\"khepera3\"), a: 0.05)"],
        [OMNI_OFFSET, KIN],
        [
            "Unicycle(preset: Some(\"wheelchair-125kg\"), a: 0.3)",
            "Unicycle(preset: Some(\"pioneer2\"), a: -0.15)",
        ],
    ];
    for models in pairs {
        let sc = paper_with(models, true);
        assert_eq!(sc.control_mode, formation_core::ControlMode::Continuous);
        let k1: [f64; 4] = [0.36, 0.25, 0.25, 0.25];
        let k2: [f64; 4] = [1.2, 1.0, 1.0, 1.0];
        let (mut sim, x0) = sc.build().unwrap();
        let mut obs = Errors::default();
        sim.run(&x0, &mut obs).unwrap();
        assert!(obs.t.len() > 100);
        let e0 = obs.e[0].clone();
        let mut worst: f64 = 0.0;
        for (t, e) in obs.t.iter().zip(&obs.e) {
            for k in 0..4 {
                assert!((k2[k] * k2[k] - 4.0 * k1[k]).abs() < 1e-12);
                let c = obs.de0[k] + 0.5 * k2[k] * e0[k];
                let want = (e0[k] + c * t) * (-0.5 * k2[k] * t).exp();
                worst = worst.max((e[k] - want).abs());
            }
        }
        assert!(
            worst < 1e-6,
            "{models:?}: largest deviation from (32) {worst:.3e}"
        );
        // and the errors did go from large to small
        assert!(e0.iter().map(|v| v.abs()).fold(0.0, f64::max) > 0.5);
    }
}

/// Checks each command sent against its robot's limits and the robots' speeds.
struct LimitWatch {
    limits: Vec<CommandLimits>,
    previous: Option<Vec<Command>>,
    period: f64,
    speed_bounds: Vec<(f64, f64)>,
    lateral_used: bool,
    saturated: usize,
}

impl Observer for LimitWatch {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), formation_core::ObserverError> {
        for (i, c) in s.commands.iter().enumerate() {
            let l = &self.limits[i];
            let eps = 1e-12;
            if c.u_ref.abs() > l.u_max + eps
                || c.w_ref.abs() > l.w_max + eps
                || c.v_ref.abs() > l.v_max + eps
            {
                return Err(formation_core::ObserverError::failed(format!(
                    "t = {}: robot {i} command {c:?} beyond {l:?}",
                    s.t
                )));
            }
            if let Some(p) = &self.previous {
                if let Some(du) = l.du_max
                    && (c.u_ref - p[i].u_ref).abs() > du * self.period + eps
                {
                    return Err(formation_core::ObserverError::failed(format!(
                        "t = {}: robot {i} u_ref rate",
                        s.t
                    )));
                }
                if let Some(dw) = l.dw_max
                    && (c.w_ref - p[i].w_ref).abs() > dw * self.period + eps
                {
                    return Err(formation_core::ObserverError::failed(format!(
                        "t = {}: robot {i} w_ref rate",
                        s.t
                    )));
                }
            }
            let (umax, wmax) = self.speed_bounds[i];
            let tel = s.telemetry[i];
            if tel.u.abs() > umax + 1e-9 || tel.w.abs() > wmax + 1e-9 {
                return Err(formation_core::ObserverError::failed(format!(
                    "t = {}: robot {i} speed {tel:?} beyond bounds",
                    s.t
                )));
            }
            self.lateral_used |= c.v_ref.abs() > 1e-3;
        }
        self.saturated += s.saturated.iter().filter(|b| **b).count();
        self.previous = Some(s.commands.to_vec());
        Ok(())
    }
}

fn watch(sc: &Scenario, speed_bounds: Vec<(f64, f64)>) -> LimitWatch {
    LimitWatch {
        limits: (0..sc.robots.len())
            .map(|i| *sc.robot(i).unwrap().limits())
            .collect(),
        previous: None,
        period: sc.control_period,
        speed_bounds,
        lateral_used: false,
        saturated: 0,
    }
}

#[test]
fn mixed_scenario_meets_the_paper_bounds_within_limits() {
    let sc = Scenario::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/mixed.ron"
    )))
    .unwrap();
    assert_eq!(sc.robot(0).unwrap().state_dim(), 5);
    assert_eq!(
        sc.robot(1).unwrap().state_dim(),
        6,
        "robot 2 is omnidirectional"
    );
    let report = run_scenario(&sc, None).unwrap();
    assert_eq!(
        report.summary.within_bounds,
        Some(true),
        "{:?}",
        report.summary
    );
    let (mut sim, x0) = sc.build().unwrap();
    // the dynamic robots' speeds follow the commands with a lag; bound them loosely
    let mut w = watch(&sc, vec![(0.8, 1.9), (0.8, 1.9)]);
    sim.run(&x0, &mut w).unwrap();
    assert!(
        w.lateral_used,
        "the omnidirectional robot never used its lateral velocity"
    );
    assert!(
        w.saturated > 0,
        "the scenario is meant to exercise the limits"
    );
}

#[test]
fn kinematic_robots_keep_their_speed_bounds_under_saturation() {
    let sc = paper_with([KIN, KIN], false);
    let (mut sim, x0) = sc.build().unwrap();
    // paper.ron's limits: |u| ≤ 0.75 m/s, |ω| ≤ 1.745 rad/s (no acceleration limits given);
    // the saturated integrator may overshoot by one integration step's change
    let mut w = watch(&sc, vec![(0.751, 1.75), (0.751, 1.75)]);
    let out = sim.run(&x0, &mut w).unwrap();
    assert_eq!(out.periods, 300);
    // and the formation still converges to the paper's bounds
    let report = run_scenario(&sc, None).unwrap();
    assert_eq!(
        report.summary.within_bounds,
        Some(true),
        "{:?}",
        report.summary
    );
}

#[test]
fn bad_model_parameters_name_their_field() {
    for (model, field) in [
        (
            "Omnidirectional(tau: (u: 0.0, v: 0.2, w: 0.2))",
            "robots[0].model.tau.u",
        ),
        (
            "Omnidirectional(tau: (u: 0.2, v: 0.2, w: 0.2), heading_gain: -1.0)",
            "robots[0].model.heading_gain",
        ),
        ("KinematicUnicycle(a: 0.0)", "robots[0].model.a"),
    ] {
        let text = include_str!("../../scenarios/paper.ron").replacen(
            "Unicycle(preset: Some(\"pioneer3dx-camera\"), a: 0.12)",
            model,
            1,
        );
        let e = Scenario::from_ron(&text, "s.ron").unwrap_err().to_string();
        assert!(e.contains(field), "{model}: {e}");
    }
}
