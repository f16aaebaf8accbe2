//! The user's wheel-speed unicycle through the shared robot conformance suite, its
//! linearizing input against a derivation in wheel coordinates, and its spec type in
//! scenario files beside the built-in models (field names and `line:column` of errors).

use formation_core::nalgebra::Vector2;
use formation_core::testing::ConformanceError;
use formation_core::testing::robot::{check_linearization, check_robot};
use formation_core::{
    Command, CommandLimits, Dynamics, LoadError, Output, OutputLinearization, StateSpace,
    Telemetry, TelemetryMap,
};
use formation_examples::{ExampleScenario, WheelUnicycle, Wheels};
use std::path::Path;

fn wheels(tau_right: f64, tau_left: f64) -> Wheels {
    Wheels {
        radius: 0.0975,
        track: 0.33,
        tau_right,
        tau_left,
        max_wheel_speed: f64::INFINITY,
    }
}

fn robot(tau_right: f64, tau_left: f64, a: f64) -> WheelUnicycle {
    WheelUnicycle::new(
        wheels(tau_right, tau_left),
        a,
        CommandLimits::speeds(0.75, 1.745),
    )
    .unwrap()
}

#[test]
fn the_wheel_unicycle_passes_the_robot_conformance_suite() {
    for (tr, tl, a) in [
        (0.15, 0.2, 0.15),
        (0.2, 0.15, -0.1),
        (0.1, 0.1, 0.3),
        (0.05, 0.4, 0.08),
    ] {
        let r = robot(tr, tl, a);
        assert_eq!(
            check_robot(&r, 400, 17).unwrap(),
            400,
            "τ = ({tr}, {tl}), a = {a}"
        );
    }
    // within the wheel bound (the suite's velocities stay below 0.5 m/s, 0.5 rad/s)
    let bounded = WheelUnicycle::new(
        Wheels {
            max_wheel_speed: 12.0,
            ..wheels(0.15, 0.2)
        },
        0.15,
        CommandLimits::unbounded(),
    )
    .unwrap();
    assert_eq!(check_robot(&bounded, 200, 3).unwrap(), 200);
}

/// The same robot with the input of equal wheel loops ((14) with θ = [τ̄, τ̄, 0, 1, 0, 1]):
/// it ignores the coupling of unequal loops, so ḧ ≠ υ.
struct Uncoupled(WheelUnicycle, f64);

impl StateSpace for Uncoupled {
    fn name(&self) -> &str {
        "uncoupled"
    }
    fn state_dim(&self) -> usize {
        5
    }
}

impl Dynamics for Uncoupled {
    fn derivative(&self, x: &[f64], cmd: Command, delta: &[f64], out: &mut [f64]) {
        self.0.derivative(x, cmd, delta, out)
    }
}

impl OutputLinearization for Uncoupled {
    fn output(&self, x: &[f64]) -> Output {
        self.0.output(x)
    }
    fn linearizing_input(&self, x: &[f64], upsilon: Vector2<f64>) -> Command {
        let (psi, u, w, a, tau) = (x[2], x[3], x[4], self.0.a(), self.1);
        let (s, c) = psi.sin_cos();
        let du = upsilon.x * c + upsilon.y * s + a * w * w;
        let dw = (-upsilon.x * s + upsilon.y * c - u * w) / a;
        Command::new(u + tau * du, w + tau * dw)
    }
    fn limits(&self) -> &CommandLimits {
        self.0.limits()
    }
}

impl TelemetryMap for Uncoupled {
    fn telemetry(&self, x: &[f64]) -> Telemetry {
        self.0.telemetry(x)
    }
    fn state_from_telemetry(&self, t: &Telemetry, out: &mut [f64]) {
        self.0.state_from_telemetry(t, out)
    }
}

#[test]
fn unequal_wheel_loops_need_the_coupled_input() {
    // equal loops: the uncoupled input is exact, so the wrapper passes
    let equal = Uncoupled(robot(0.2, 0.2, 0.15), 0.2);
    assert!(check_robot(&equal, 100, 5).is_ok());
    // unequal loops: it is not, and the suite says so
    let unequal = Uncoupled(robot(0.1, 0.3, 0.15), 0.2);
    let e = check_robot(&unequal, 100, 5).unwrap_err();
    assert!(
        matches!(e.innermost(), ConformanceError::Linearization { .. }),
        "{e}"
    );
}

#[test]
fn the_input_is_the_wheel_reference_of_the_wanted_wheel_accelerations() {
    // an independent derivation in wheel coordinates: body accelerations from
    // ḧ = M u̇ + Ṁ u, wheel accelerations, references φ̇ + τ φ̈, then W
    let (r, b, tr, tl, a) = (0.0975, 0.33, 0.12, 0.31, 0.2);
    let m = robot(tr, tl, a);
    let x: [f64; 5] = [0.3, -1.2, 2.1, 0.4, -0.35];
    let ups = Vector2::new(0.7, -1.1);
    let (psi, u, w) = (x[2], x[3], x[4]);
    let mm =
        formation_core::nalgebra::Matrix2::new(psi.cos(), -a * psi.sin(), psi.sin(), a * psi.cos());
    let mdot_v = Vector2::new(
        -u * w * psi.sin() - a * w * w * psi.cos(),
        u * w * psi.cos() - a * w * w * psi.sin(),
    );
    let acc = mm.try_inverse().unwrap() * (ups - mdot_v);
    let [wr, wl] = m.wheels_of(u, w);
    let (ar, al) = ((acc.x + b * acc.y / 2.0) / r, (acc.x - b * acc.y / 2.0) / r);
    let (rr, rl) = (wr + tr * ar, wl + tl * al);
    let cmd = m.linearizing_input(&x, ups);
    assert!((cmd.u_ref - r * (rr + rl) / 2.0).abs() < 1e-12, "{cmd:?}");
    assert!((cmd.w_ref - r * (rr - rl) / b).abs() < 1e-12, "{cmd:?}");
    // what a robot stack sends its wheels
    let [sr, sl] = m.wheel_speeds(cmd);
    assert!((sr - rr).abs() < 1e-12 && (sl - rl).abs() < 1e-12);
    check_linearization(&m, &x, ups, 1e-7).unwrap();
}

#[test]
fn a_wheel_at_its_bound_is_not_driven_beyond_it() {
    let m = WheelUnicycle::new(
        Wheels {
            max_wheel_speed: 10.0,
            ..wheels(0.15, 0.15)
        },
        0.15,
        CommandLimits::unbounded(),
    )
    .unwrap();
    // both wheels at +10 rad/s: u = r · 10, ω = 0; a faster reference changes nothing
    let u = 0.0975 * 10.0;
    let x = [0.0, 0.0, 0.0, u, 0.0];
    let mut out = [0.0; 5];
    m.derivative(&x, Command::new(2.0 * u, 0.0), &[0.0; 5], &mut out);
    assert_eq!(out[3], 0.0, "{out:?}");
    assert_eq!(out[4], 0.0, "{out:?}");
    // a slower one is followed
    m.derivative(&x, Command::new(0.5 * u, 0.0), &[0.0; 5], &mut out);
    assert!(out[3] < 0.0, "{out:?}");
}

#[test]
fn bad_parameters_are_refused_naming_them() {
    let limits = CommandLimits::unbounded();
    for (w, a, field) in [
        (
            Wheels {
                radius: 0.0,
                ..wheels(0.1, 0.1)
            },
            0.1,
            "radius",
        ),
        (
            Wheels {
                track: f64::NAN,
                ..wheels(0.1, 0.1)
            },
            0.1,
            "track",
        ),
        (wheels(-0.1, 0.1), 0.1, "tau_right"),
        (wheels(0.1, f64::INFINITY), 0.1, "tau_left"),
        (
            Wheels {
                max_wheel_speed: 0.0,
                ..wheels(0.1, 0.1)
            },
            0.1,
            "max_wheel_speed",
        ),
        (wheels(0.1, 0.1), 0.0, "a"),
    ] {
        let e = WheelUnicycle::new(w, a, limits).unwrap_err();
        assert_eq!(e.field, field, "{e}");
    }
}

const WHEEL: &str =
    "WheelSpeed(radius: 0.0975, track: 0.33, tau_right: 0.15, tau_left: 0.2, a: 0.15)";

/// A scenario of a pair of robots (`first`, `second` are their `model:` values).
fn pair(first: &str, second: &str, formation: &str) -> String {
    format!(
        "Scenario(\n    name: \"pair\",\n    robots: [\n        (model: {first}, initial: (x: 0.0, y: -0.3)),\n        (model: {second}, initial: (x: -1.0, y: 1.5)),\n    ],\n    formation: {formation},\n    desired: PerComponent([ConstantRate(value: 1.2), ConstantRate(value: 0.5, rate: 0.05), ConstantRate(value: 0.0), ConstantRate(value: 3.141592653589793)]),\n    k1: Diagonal([0.36, 0.25, 0.25, 0.25]),\n    k2: Diagonal([1.2, 1.0, 1.0, 1.0]),\n    control_period: 0.1,\n    dt: 0.01,\n    duration: 30.0,\n    settle_time: 17.5,\n    limits: Some((u_max: 0.75, w_max: 1.745)),\n)\n"
    )
}

fn parse(text: &str) -> Result<ExampleScenario, LoadError> {
    ExampleScenario::parse(text, "pair.ron", None)
}

#[test]
fn built_in_and_own_models_share_one_scenario() {
    let pioneer = "Unicycle(preset: Some(\"pioneer3dx-camera\"), a: 0.12)";
    let sc = parse(&pair(pioneer, WHEEL, "PaperPair(zeta: 0.0)")).unwrap();
    assert_eq!(sc.robot(0).unwrap().name(), "pioneer3dx-camera");
    assert_eq!(sc.robot(1).unwrap().name(), "wheel-speed unicycle");
    // the scenario's limits reach the user's model
    assert_eq!(sc.robot(1).unwrap().limits().u_max, 0.75);
    let report = formation_scenario::run::run_scenario(&sc, None).unwrap();
    assert!(report.summary.completed, "{:#?}", report.summary);
    assert!(
        report.summary.final_error_norm < 1e-3,
        "{:#?}",
        report.summary
    );
}

#[test]
fn bad_values_of_the_own_model_name_their_field() {
    let bad = WHEEL.replace("track: 0.33", "track: -0.33");
    let e = parse(&pair(WHEEL, &bad, "PaperPair()")).unwrap_err();
    assert_eq!(
        e.to_string(),
        "pair.ron: invalid robots[1].model.track = -0.33: must be finite and > 0"
    );
    let e = parse(&pair(WHEEL, WHEEL, "PaperPair()").replace("u_max: 0.75", "u_max: -1.0"))
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("invalid robots[0].limits.u_max = -1"),
        "{e}"
    );
    // θ features need the dynamic unicycle (7): refused for the user's model, by field
    let kinematic = pair(WHEEL, WHEEL, "PaperPair()")
        .replace("    limits:", "    controller: Kinematic,\n    limits:");
    let e = parse(&kinematic).unwrap_err();
    assert!(
        e.to_string()
            .contains("robots[0].model = wheel-speed unicycle"),
        "{e}"
    );
}

/// The 1-based line and column of the first occurrence of `needle` in `text`.
fn position(text: &str, needle: &str) -> (usize, usize) {
    let at = text.find(needle).unwrap();
    let line = text[..at].matches('\n').count() + 1;
    let col = at - text[..at].rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, col)
}

#[test]
fn syntax_errors_inside_an_own_model_keep_line_and_column() {
    let text = pair(WHEEL, &WHEEL.replace("tau_left", "tau_lft"), "PaperPair()");
    let (line, col) = position(&text, "tau_lft");
    match parse(&text).unwrap_err() {
        LoadError::Syntax {
            file,
            line: l,
            col: c,
            message,
        } => {
            assert_eq!(file, "pair.ron");
            assert_eq!((l, c), (line, col), "{message}");
            assert!(
                message.contains("Unexpected field named `tau_lft` in `WheelSpeed`"),
                "{message}"
            );
        }
        other => panic!("{other}"),
    }
    // a missing field of the user's model
    let text = pair(WHEEL, &WHEEL.replace("a: 0.15", ""), "PaperPair()");
    let e = parse(&text).unwrap_err().to_string();
    assert!(e.contains("missing") && e.contains("`a`"), "{e}");
    assert!(e.starts_with("pair.ron:5:"), "{e}");
}

#[test]
fn unknown_variants_list_the_built_in_and_the_own_ones() {
    let text = pair(WHEEL, "Tracked(width: 0.4)", "PaperPair()");
    let (line, col) = position(&text, "Tracked");
    let e = parse(&text).unwrap_err().to_string();
    assert_eq!(
        e,
        format!(
            "pair.ron:{line}:{col}: Unexpected variant named `Tracked`, expected a built-in one (`Unicycle`, `Omnidirectional` or `KinematicUnicycle`) or one of this program's own (`WheelSpeed`)"
        )
    );
    let text = pair(WHEEL, WHEEL, "Diamond(robots: 4)");
    let (line, col) = position(&text, "Diamond");
    let e = parse(&text).unwrap_err().to_string();
    assert_eq!(
        e,
        format!(
            "pair.ron:{line}:{col}: Unexpected variant named `Diamond`, expected a built-in one (`PaperPair`, `LeaderDistanceAngle`, `Chain` or `CentroidAndSpread`) or one of this program's own (`Triangle`)"
        )
    );
}

#[test]
fn no_own_variant_hides_a_built_in_one() {
    use formation_scenario::plugin::Plugin;
    use formation_scenario::scenario::ModelSpec;
    use formations::FormationSpec;
    assert!(Plugin::<FormationSpec, formation_examples::TriangleSpec>::shadowed().is_empty());
    assert!(Plugin::<ModelSpec, formation_examples::WheelSpec>::shadowed().is_empty());
}

#[test]
fn every_example_scenario_reads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/examples");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "ron") {
            ExampleScenario::read(&p).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 3, "{n} scenarios in {}", dir.display());
}
