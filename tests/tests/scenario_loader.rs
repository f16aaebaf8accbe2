//! Scenario loading: malformed text gives file and line:column, bad values name the field
//! and the value, and no input makes the loader panic.

use formation_scenario::scenario::{PAPER_SCENARIO, ScenarioError};
use formation_scenario::{Scenario, run_scenario};
use proptest::prelude::*;

fn load(text: &str) -> Result<Scenario, ScenarioError> {
    Scenario::from_ron(text, "test.ron")
}

fn invalid(text: &str) -> String {
    match load(text) {
        Err(e @ ScenarioError::Invalid { .. }) => e.to_string(),
        other => panic!("expected an invalid-value error, got {other:?}"),
    }
}

#[test]
fn embedded_paper_scenario_is_valid() {
    let sc = load(PAPER_SCENARIO).unwrap();
    assert_eq!(sc.robots.len(), 2);
}

#[test]
fn syntax_error_has_file_line_and_column() {
    let text = PAPER_SCENARIO.replace("dt: 0.001,", "dt: 0.001,,");
    let line = text.lines().position(|l| l.contains("0.001,,")).unwrap() + 1;
    match load(&text) {
        Err(ScenarioError::Syntax {
            file, line: l, col, ..
        }) => {
            assert_eq!(file, "test.ron");
            assert_eq!(l, line);
            assert!(col > 1);
        }
        other => panic!("{other:?}"),
    }
    let e = load("Scenario(name: 3)").unwrap_err().to_string();
    assert!(e.starts_with("test.ron:1:"), "{e}");
}

#[test]
fn bad_values_name_field_and_value() {
    let th = "Unicycle(preset: Some(\"pioneer3dx-camera\"), a: 0.12)";
    let cases: Vec<(String, &str, &str)> = vec![
        (
            PAPER_SCENARIO.replacen(
                th,
                "Unicycle(theta: Some([-0.2, 0.25, 0.0, 1.0, 0.0, 1.0]), a: 0.12)",
                1,
            ),
            "θ1",
            "-0.2",
        ),
        (
            PAPER_SCENARIO.replacen(
                th,
                "Unicycle(theta: Some([0.2, 0.0, 0.0, 1.0, 0.0, 1.0]), a: 0.12)",
                1,
            ),
            "θ2",
            "0",
        ),
        (
            PAPER_SCENARIO.replacen(
                th,
                "Unicycle(preset: Some(\"pioneer3dx-camera\"), a: 0.0)",
                1,
            ),
            "robots[0].model.a",
            "0",
        ),
        (
            PAPER_SCENARIO.replace("k1: Diagonal([0.36,", "k1: Diagonal([-0.36,"),
            "k1[0]",
            "-0.36",
        ),
        (
            PAPER_SCENARIO.replace(
                "k2: Diagonal([1.2, 1.0, 1.0, 1.0])",
                "k2: Diagonal([1.2, 1.0, 0.0, 1.0])",
            ),
            "k2[2]",
            "0",
        ),
        (
            PAPER_SCENARIO.replace("control_period: 0.1,", "control_period: -0.1,"),
            "control_period",
            "-0.1",
        ),
        (PAPER_SCENARIO.replace("dt: 0.001,", "dt: 0.0,"), "dt", "0"),
        (
            PAPER_SCENARIO.replace("dt: 0.001,", "dt: 0.03,"),
            "control_period",
            "0.1",
        ),
        (
            PAPER_SCENARIO.replace("dt: 0.001,", "dt: NaN,"),
            "dt",
            "NaN",
        ),
        (
            PAPER_SCENARIO.replace("initial: (x: 0.0, y: -0.3", "initial: (x: NaN, y: -0.3"),
            "robots[0].initial.x",
            "NaN",
        ),
        (
            PAPER_SCENARIO.replace(
                "preset: Some(\"pioneer3dx-camera\")",
                "preset: Some(\"nope\")",
            ),
            "preset",
            "nope",
        ),
        (
            PAPER_SCENARIO.replace("settle_time: 17.5,", "settle_time: 99.0,"),
            "settle_time",
            "99",
        ),
        (
            PAPER_SCENARIO.replace("u_max: 0.75", "u_max: -1.0"),
            "u_max",
            "-1",
        ),
    ];
    for (text, field, value) in cases {
        let e = invalid(&text);
        assert!(e.starts_with("test.ron: "), "{e}");
        assert!(e.contains(field), "message should name {field}: {e}");
        assert!(e.contains(value), "message should show {value}: {e}");
    }
    // robot count not matching the formation
    let one_robot = {
        let start = PAPER_SCENARIO.find("        (\n            model").unwrap();
        let second = PAPER_SCENARIO[start + 10..]
            .find("        (\n            model")
            .unwrap()
            + start
            + 10;
        let end = PAPER_SCENARIO[second..].find("        ),\n").unwrap() + second + 11;
        format!("{}{}", &PAPER_SCENARIO[..second], &PAPER_SCENARIO[end..])
    };
    let e = invalid(&one_robot);
    assert!(
        e.contains("robots") && e.contains("1 robots") && e.contains("2 robots"),
        "{e}"
    );
}

#[test]
fn leaving_the_domain_stops_with_time_and_robots() {
    // Robots head-on along y = 0 at 0.5 m/s each with (nearly) no control: their points
    // meet at t = 1 s exactly.
    let text = PAPER_SCENARIO
        .replace(
            "initial: (x: 0.0, y: -0.3, psi: 0.0)",
            "initial: (x: 0.0, y: 0.0, psi: 0.0, u: 0.5)",
        )
        .replace(
            "initial: (x: -1.0, y: 1.5, psi: 0.0)",
            "initial: (x: 1.0, y: 0.0, psi: 3.141592653589793, u: 0.5)",
        )
        .replace(
            "k1: Diagonal([0.36, 0.25, 0.25, 0.25])",
            "k1: Diagonal([1e-12, 1e-12, 1e-12, 1e-12])",
        )
        .replace(
            "k2: Diagonal([1.2, 1.0, 1.0, 1.0])",
            "k2: Diagonal([1e-12, 1e-12, 1e-12, 1e-12])",
        )
        .replace("saturate: true", "saturate: false");
    let sc = load(&text).unwrap();
    let dir = std::env::temp_dir().join(format!("formation-domain-{}", std::process::id()));
    let err = run_scenario(&sc, Some(&dir)).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("t = 1.000 s") && msg.contains("robots 1 and 2"),
        "{msg}"
    );
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    // header + rows at t = 0, 0.1, ..., 0.9
    assert_eq!(csv.lines().count(), 11, "{csv}");
    let summary = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(summary.contains("\"completed\": false"));
    std::fs::remove_dir_all(dir).ok();
}

fn mutate(text: &str, ops: &[(usize, u8, u8)]) -> String {
    let mut b = text.as_bytes().to_vec();
    for &(pos, kind, byte) in ops {
        if b.is_empty() {
            break;
        }
        let p = pos % b.len();
        match kind % 3 {
            0 => b[p] = byte,
            1 => {
                b.remove(p);
            }
            _ => b.insert(p, byte),
        }
    }
    String::from_utf8_lossy(&b).into_owned()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]
    #[test]
    fn mutated_scenarios_never_panic(ops in prop::collection::vec((any::<usize>(), any::<u8>(), 32u8..127), 1..8)) {
        let text = mutate(PAPER_SCENARIO, &ops);
        let _ = load(&text);
    }

    #[test]
    fn random_text_never_panics(text in "\\PC{0,200}") {
        let _ = load(&text);
    }

    /// Numbers replaced by arbitrary values: either a clean error or a valid scenario.
    #[test]
    fn arbitrary_numbers_give_errors_not_panics(v in prop_oneof![any::<f64>(), Just(f64::NAN), Just(0.0), Just(-1.0)]) {
        for pat in ["0.12", "0.1,", "1.2", "17.5", "0.75"] {
            let text = PAPER_SCENARIO.replacen(pat, &format!("{v:?}{}", if pat.ends_with(',') { "," } else { "" }), 1);
            if let Ok(sc) = load(&text) {
                prop_assert!(sc.validate().is_ok());
            }
        }
    }
}

#[test]
fn desired_trajectory_outside_the_domain_is_rejected() {
    let text = PAPER_SCENARIO.replace(
        "ConstantRate(value: 1.2, rate: 0.0),",
        "ConstantRate(value: 1.2, rate: -0.1),",
    );
    let e = invalid(&text);
    assert!(
        e.contains("desired") && e.contains("t = 12.000 s") && e.contains("d12"),
        "{e}"
    );
}
