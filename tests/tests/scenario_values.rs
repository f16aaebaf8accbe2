//! Scenario values that used to panic, hang, size a huge resource or change the run
//! silently: each is now an error at load time naming the file, the field and the value.

use formation_scenario::Scenario;
use formation_scenario::scenario::{PAPER_SCENARIO, ScenarioError};

fn load(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_ron(text, "test.ron")
}

/// The message of an invalid-value error; fails the test on success or another error.
#[track_caller]
fn invalid(text: &str) -> String {
    match load(text) {
        Err(e @ ScenarioError::Invalid { .. }) => {
            let m = e.to_string();
            assert!(m.starts_with("test.ron: invalid "), "{m}");
            m
        }
        other => panic!("expected an invalid-value error, got {other:?}"),
    }
}

fn paper_with(from: &str, to: &str) -> String {
    assert!(PAPER_SCENARIO.contains(from), "{from}");
    PAPER_SCENARIO.replacen(from, to, 1)
}

const K1: &str = "k1: Diagonal([0.36, 0.25, 0.25, 0.25])";

#[test]
fn full_gain_with_a_short_row_is_an_error_not_a_panic() {
    // row 3 empty: the symmetry check read k1[3][0] while checking row 0
    let e = invalid(&paper_with(
        K1,
        "k1: Full([[0.36, 0, 0, 0], [0, 0.25, 0, 0], [0, 0, 0.25, 0], []])",
    ));
    assert!(e.contains("k1[3]") && e.contains("0 entries"), "{e}");
    let e = invalid(&paper_with(
        K1,
        "k1: Full([[0.36, 0, 0, 0], [0, 0.25, 0], [0, 0, 0.25, 0], [0, 0, 0, 0.25]])",
    ));
    assert!(e.contains("k1[1]") && e.contains("3 entries"), "{e}");
    // a long row and a non-square matrix
    let e = invalid(&paper_with(
        K1,
        "k1: Full([[0.36, 0, 0, 0, 9], [0, 0.25, 0, 0], [0, 0, 0.25, 0], [0, 0, 0, 0.25]])",
    ));
    assert!(e.contains("k1[0]") && e.contains("5 entries"), "{e}");
    let e = invalid(&paper_with(
        K1,
        "k1: Full([[0.36, 0, 0, 0], [0, 0.25, 0, 0], [0, 0, 0.25, 0]])",
    ));
    assert!(e.contains("k1") && e.contains("3 entries"), "{e}");
    // a valid full gain still loads
    load(&paper_with(
        K1,
        "k1: Full([[0.36, 0, 0, 0], [0, 0.25, 0, 0], [0, 0, 0.25, 0], [0, 0, 0, 0.25]])",
    ))
    .unwrap();
}

fn uncertain(delay: &str) -> String {
    paper_with(
        "    bounds: Some(",
        &format!("    uncertainty: Some((delay: {delay})),\n    bounds: Some("),
    )
}

#[test]
fn huge_delay_is_an_error_naming_the_limit() {
    // usize::MAX wrapped the ring buffer to zero slots (division by zero); 1e12 periods
    // asked for 80 TB
    for d in ["18446744073709551615", "1000000000000", "100001"] {
        let e = invalid(&uncertain(d));
        assert!(
            e.contains("uncertainty.delay")
                && e.contains(d)
                && e.contains(&format!(
                    "at most {}",
                    formation_core::simulation::MAX_DELAY_PERIODS
                )),
            "{e}"
        );
    }
    // a delay within the limit runs
    let sc = load(&uncertain("3")).unwrap();
    let (mut sim, x0) = sc.build().unwrap();
    sim.run(&x0, &mut formation_core::NoObserver).unwrap();
}

#[test]
fn control_period_longer_than_the_duration_is_an_error() {
    // 1e26: the step count rounded to 0, the guard passed and the run never ended
    for t in ["1e26", "31.0", "100.0"] {
        let e = invalid(&paper_with(
            "control_period: 0.1,",
            &format!("control_period: {t},"),
        ));
        assert!(
            e.contains("control_period") && e.contains("duration") && e.contains("30"),
            "{e}"
        );
    }
    // dt = T = duration: one period of one step is fine
    let one = paper_with("control_period: 0.1,", "control_period: 30.0,")
        .replace("dt: 0.001,", "dt: 30.0,")
        .replace("settle_time: 17.5,", "settle_time: 0.0,");
    let sc = load(&one).unwrap();
    assert_eq!(sc.sim_config().periods(), 1);
}

#[test]
fn duration_not_a_multiple_of_the_period_is_an_error() {
    // was rounded silently to 30.0 s
    let e = invalid(&paper_with("duration: 30.0,", "duration: 30.05,"));
    assert!(
        e.contains("duration")
            && e.contains("30.05")
            && e.contains("control_period")
            && e.contains("0.1"),
        "{e}"
    );
    // a floating-point ratio that is whole within the relative tolerance still loads
    load(&paper_with("duration: 30.0,", "duration: 30.000000000001,")).unwrap();
    // and T still has to be a multiple of dt
    let e = invalid(&paper_with("dt: 0.001,", "dt: 0.0015,"));
    assert!(e.contains("control_period") && e.contains("dt"), "{e}");
}

#[test]
fn every_scenario_file_still_loads() {
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios"));
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "ron") {
            Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 8, "{n} scenarios");
}

#[test]
fn long_duration_is_an_error_naming_the_limit() {
    // 1e7 s at T = 0.1 s: 1e8 rows (about 100 GB of trajectory.csv)
    let e = invalid(&paper_with("duration: 30.0,", "duration: 10000000.0,"));
    assert!(
        e.contains("duration")
            && e.contains("10000000")
            && e.contains("control periods")
            && e.contains(&formation_core::simulation::MAX_PERIODS.to_string()),
        "{e}"
    );
    // integration steps: 1e5 periods of 1e5 steps each
    let e = invalid(
        &paper_with("duration: 30.0,", "duration: 10000.0,").replace("dt: 0.001,", "dt: 0.000001,"),
    );
    assert!(
        e.contains("duration")
            && e.contains("integration steps")
            && e.contains(&formation_core::simulation::MAX_STEPS.to_string()),
        "{e}"
    );
}

#[test]
fn desired_trajectory_that_overflows_is_an_error() {
    // z1_d is finite (1e300 sin(1e10 t)) but its derivative overflows to inf: the run
    // used to complete with saturated commands
    let e = invalid(&paper_with(
        "ConstantRate(value: 0.0, rate: 0.0),",
        "Sinusoid(offset: 0.0, amplitude: 1e300, omega: 1e10),",
    ));
    assert!(
        e.contains("desired") && e.contains("t = 0.000 s") && e.contains("y1") && e.contains("inf"),
        "{e}"
    );
    // overflow late in the run names the first control period where it happens
    let e = invalid(&paper_with(
        "ConstantRate(value: 0.5, rate: 0.05),",
        "ConstantRate(value: 0.5, rate: 1e307),",
    ));
    assert!(
        e.contains("desired")
            && e.contains("x1")
            && e.contains("inf")
            && e.contains("t = 18.000 s"),
        "{e}"
    );
}

#[test]
fn non_finite_lateral_velocity_is_an_error() {
    let e = invalid(&paper_with(
        "initial: (x: 0.0, y: -0.3, psi: 0.0)",
        "initial: (x: 0.0, y: -0.3, psi: 0.0, v: NaN)",
    ));
    assert!(
        e.contains("robots[0].initial.v") && e.contains("NaN"),
        "{e}"
    );
}

#[test]
fn extreme_monte_carlo_ranges_are_errors() {
    let mc = |body: &str| {
        paper_with(
            "    bounds: Some(",
            &format!("    montecarlo: Some(({body})),\n    bounds: Some("),
        )
    };
    for (body, field) in [
        ("initial_position: -1.0", "montecarlo.initial_position"),
        ("initial_heading: NaN", "montecarlo.initial_heading"),
        ("theta_relative: 1.0", "montecarlo.theta_relative"),
        ("disturbance_scale: inf", "montecarlo.disturbance_scale"),
    ] {
        let e = invalid(&mc(body));
        assert!(e.contains(field), "{body}: {e}");
    }
    load(&mc("initial_position: 0.1, theta_relative: 0.2")).unwrap();
}

#[test]
fn huge_formation_robot_count_is_an_error_not_an_allocation() {
    // the map of 2^64 - 1 robots was built before the robot list was compared
    let text = include_str!("../../scenarios/chain5_circle.ron")
        .replace("Chain(robots: 5,", "Chain(robots: 18446744073709551615,");
    let e = invalid(&text);
    assert!(
        e.contains("robots") && e.contains("5 robots") && e.contains("18446744073709551615"),
        "{e}"
    );
}

#[test]
fn empty_robot_list_is_an_error() {
    let start = PAPER_SCENARIO.find("    robots: [").unwrap();
    let end = PAPER_SCENARIO.find("    formation:").unwrap();
    let text = format!(
        "{}    robots: [],\n{}",
        &PAPER_SCENARIO[..start],
        &PAPER_SCENARIO[end..]
    );
    let e = invalid(&text);
    assert!(
        e.contains("robots") && e.contains("0 robots") && e.contains("2 robots"),
        "{e}"
    );
}

#[test]
fn monte_carlo_scale_that_overflows_the_disturbance_is_an_error() {
    // (1 + 1) · 1e308 is inf: the randomized copies would run on an infinite force
    let text = paper_with(
        "    bounds: Some(",
        "    uncertainty: Some((disturbance: (du: Constant(1e308)))),\n    montecarlo: Some((disturbance_scale: 1.0)),\n    bounds: Some(",
    );
    let e = invalid(&text);
    assert!(
        e.contains("montecarlo.disturbance_scale") && e.contains("uncertainty.disturbance.du"),
        "{e}"
    );
    // a scale that keeps it finite loads
    load(&text.replace("disturbance_scale: 1.0", "disturbance_scale: 0.5")).unwrap();
}
