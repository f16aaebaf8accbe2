//! `formation analyze` and `formation montecarlo` as a user runs them.

mod common;
use common::*;

#[test]
fn analyze_json_has_the_contract_keys() {
    let out = bin()
        .args(["analyze", "--json", "--pibar", "0.01"])
        .arg(scenario("paper.ron"))
        .output()
        .unwrap();
    assert_ok(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "hurwitz",
        "p_eigenvalues",
        "ball_radius",
        "ultimate_bound",
        "a_min",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["hurwitz"], true);
    assert!(v["ultimate_bound"].as_f64().unwrap() > v["ball_radius"].as_f64().unwrap());
    let text = bin()
        .arg("analyze")
        .arg(scenario("paper.ron"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(
        text.contains("Hurwitz = yes") && text.contains("(16)"),
        "{text}"
    );
}

#[test]
fn bad_input_exits_with_2() {
    for args in [
        vec!["analyze".to_string(), "/nonexistent/x.ron".into()],
        vec![
            "analyze".into(),
            scenario("paper.ron").display().to_string(),
            "--pibar".into(),
            "-1".into(),
        ],
        vec![
            "montecarlo".into(),
            scenario("paper.ron").display().to_string(),
            "--runs".into(),
            "0".into(),
        ],
    ] {
        let out = bin().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("error"));
    }
}

#[test]
fn montecarlo_writes_one_row_per_run_and_is_quiet_off_a_terminal() {
    let dir = tmp("mc");
    let run = |threads: &str, sub: &str| {
        let out = bin()
            .arg("montecarlo")
            .arg(scenario("paper-uncertain.ron"))
            .args(["--runs", "6", "--seed", "7", "--threads", threads, "--out"])
            .arg(dir.join(sub))
            .output()
            .unwrap();
        assert_ok(&out);
        // no progress bar when stderr is not a terminal
        assert!(
            out.stderr.is_empty(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    let printed = run("1", "a");
    assert!(
        printed.contains("median") && printed.contains("p95"),
        "{printed}"
    );
    run("2", "b");
    let a = std::fs::read_to_string(dir.join("a/runs.csv")).unwrap();
    let b = std::fs::read_to_string(dir.join("b/runs.csv")).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.lines().count(), 7);
    for (i, line) in a.lines().skip(1).enumerate() {
        assert!(line.starts_with(&format!("{i},")), "{line}");
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("a/summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["runs"], 6);
    for k in ["median", "p95", "max"] {
        assert!(s["max_error_norm_after_settle"][k].is_number());
    }
    assert!(s["fraction_inside_bound"].is_number());
    std::fs::remove_dir_all(&dir).ok();
}
