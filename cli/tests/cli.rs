//! The `formation` binary: default run, `run FILE --out DIR`, exit statuses, help.

mod common;
use common::*;

#[test]
fn default_run_writes_the_paper_results() {
    let dir = tmp("default");
    let out = bin().current_dir(&dir).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("out/paper/trajectory.csv"), "{stdout}");
    assert!(
        stdout.contains("0.05 m") && stdout.contains("0.03 rad"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(dir.join("out/paper/trajectory.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    // the contract columns, then the per-robot saturation flags and desired points
    assert_eq!(
        header,
        "t,x1,y1,psi1,u1,w1,u_ref1,w_ref1,x2,y2,psi2,u2,w2,u_ref2,w_ref2,z1,z1_des,z2,z2_des,z3,z3_des,z4,z4_des,sat1,sat2,x1_des,y1_des,x2_des,y2_des"
    );
    // one row per control period over 30 s, plus the header
    assert_eq!(csv.lines().count(), 302);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/paper/summary.json")).unwrap())
            .unwrap();
    let states = summary["states"].as_array().unwrap();
    assert_eq!(states.len(), 4);
    for s in states {
        assert!(s["final_error"].is_number() && s["max_abs_error_after_settle"].is_number());
    }
    // The CSV's last row agrees with summary.json's final errors.
    let last: Vec<f64> = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let z1 = last[15];
    let z1_des = last[16];
    let fe = states[0]["final_error"].as_f64().unwrap();
    assert!((z1_des - z1 - fe).abs() < 1e-12);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn run_file_with_out_dir() {
    let dir = tmp("run");
    let out = bin()
        .arg("run")
        .arg(scenario("paper.ron"))
        .arg("--out")
        .arg(dir.join("o"))
        .output()
        .unwrap();
    assert_ok(&out);
    assert!(dir.join("o/trajectory.csv").exists() && dir.join("o/summary.json").exists());
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_input_exits_with_status_2_and_a_clear_message() {
    let dir = tmp("bad");
    let paper = std::fs::read_to_string(scenario("paper.ron")).unwrap();
    let cases = [
        (
            "syntax.ron",
            paper.replace("duration: 30.0,", "duration: 30.0 oops,"),
            "syntax.ron:",
        ),
        (
            "value.ron",
            paper.replace("dt: 0.001,", "dt: -0.001,"),
            "dt = -0.001",
        ),
        (
            "gain.ron",
            paper.replace("k1: Diagonal([0.36,", "k1: Diagonal([0.0,"),
            "k1[0] = 0",
        ),
    ];
    for (name, text, needle) in cases {
        let f = dir.join(name);
        std::fs::write(&f, text).unwrap();
        let out = bin()
            .arg("run")
            .arg(&f)
            .arg("--out")
            .arg(dir.join("o"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let out = bin()
        .args(["run", "/nonexistent/scenario.ron"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/scenario.ron"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn help_is_complete() {
    let out = bin().arg("--help").output().unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    for sub in ["run", "paper", "robots"] {
        assert!(s.contains(sub), "--help lacks {sub}: {s}");
    }
    let out = bin().args(["run", "--help"]).output().unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.contains("--out") && s.contains("<FILE>"), "{s}");
}

#[test]
fn robots_lists_the_presets() {
    let out = bin().arg("robots").output().unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        s.contains("pioneer3dx-camera") && s.contains("0.26038") && s.contains("khepera3"),
        "{s}"
    );
}

/// `formation run FILE`'s stdout after a successful run of `text`, saved as `name`.
fn run_printout(dir: &std::path::Path, name: &str, text: &str) -> String {
    let file = dir.join(name);
    std::fs::write(&file, text).unwrap();
    let out = bin()
        .arg("--no-plots")
        .arg("run")
        .arg(&file)
        .arg("--out")
        .arg(dir.join(format!("{name}.out")))
        .output()
        .unwrap();
    assert_ok(&out);
    String::from_utf8(out.stdout).unwrap()
}

/// The printout speaks of its own scenario: the paper's claim for the paper's scenario
/// (embedded, or its file read from anywhere), the scenario's own bounds for any other
/// (a changed copy of the paper's included), nothing for a scenario without bounds.
#[test]
fn run_prints_the_bounds_of_its_own_scenario() {
    let dir = tmp("claim");
    const CLAIM: &str = "Paper's claim (Section V, real robots)";
    let paper = std::fs::read_to_string(scenario("paper.ron")).unwrap();
    let out = run_printout(&dir, "paper.ron", &paper);
    assert!(out.contains(CLAIM), "{out}");
    assert!(!out.contains("Bounds of scenario"), "{out}");
    let embedded = bin()
        .args(["--no-plots", "paper", "--out"])
        .arg(dir.join("embedded"))
        .output()
        .unwrap();
    assert_ok(&embedded);
    assert!(String::from_utf8_lossy(&embedded.stdout).contains(CLAIM));

    let later = paper.replace("settle_time: 17.5,", "settle_time: 20.0,");
    assert_ne!(later, paper);
    let out = run_printout(&dir, "later.ron", &later);
    assert!(
        !out.contains("Paper") && !out.contains("Section V"),
        "{out}"
    );
    assert!(
        out.contains(
            "Bounds of scenario \"paper\": distance errors < 0.05 m and angle errors < 0.03 rad after 20 s."
        ),
        "{out}"
    );

    let fast = std::fs::read_to_string(scenario("fast-kinematic.ron")).unwrap();
    let out = run_printout(
        &dir,
        "fast.ron",
        &fast.replace("0.05, angle: 0.03", "0.2, angle: 0.1"),
    );
    assert!(
        !out.contains("Paper") && !out.contains("Section V"),
        "{out}"
    );
    assert!(
        out.contains(
            "Bounds of scenario \"fast-kinematic\": distance errors < 0.2 m and angle errors < 0.1 rad after 10 s."
        ),
        "{out}"
    );

    let unbounded = fast.replace("bounds: Some((length: 0.05, angle: 0.03)),", "");
    assert_ne!(unbounded, fast);
    let out = run_printout(&dir, "unbounded.ron", &unbounded);
    assert!(
        !out.contains("Paper") && !out.contains("Section V") && !out.contains("Bounds"),
        "{out}"
    );
    assert!(out.contains("trajectory.csv"), "{out}");
    std::fs::remove_dir_all(dir).ok();
}
