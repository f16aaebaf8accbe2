//! The `formation excite` and `formation identify` commands as a user runs them: the
//! `--json` contract, the written robot file, exit statuses.

mod common;
use common::*;

#[test]
fn excite_then_identify_json() {
    let d = tmp("json");
    let out = bin()
        .current_dir(&d)
        .args([
            "excite",
            "--robot",
            "pioneer3dx-camera",
            "--duration",
            "150",
        ])
        .args(["--out", "log.csv", "--noise", "0.005,0.01", "--seed", "5"])
        .output()
        .unwrap();
    assert_ok(&out);
    let log = std::fs::read_to_string(d.join("log.csv")).unwrap();
    assert!(log.starts_with("t,u_ref,w_ref,u,w"));
    let out = bin()
        .current_dir(&d)
        .args(["identify", "log.csv", "--json", "--out", "robot.ron"])
        .output()
        .unwrap();
    assert_ok(&out);
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        stdout.trim().lines().count(),
        1,
        "one JSON object: {stdout}"
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let theta = v["theta"].as_array().unwrap();
    assert_eq!(theta.len(), 6);
    assert_eq!(v["std_err"].as_array().unwrap().len(), 6);
    assert!(v["poorly_identified"].is_array());
    for k in ["residual_rms", "validation_rms"] {
        assert!(
            v[k].as_array()
                .unwrap()
                .iter()
                .all(|x| x.as_f64().unwrap() > 0.0),
            "{k}"
        );
    }
    assert!(v["condition_number"].as_f64().unwrap() >= 1.0);
    let th1 = theta[0].as_f64().unwrap();
    assert!((th1 / 0.26038 - 1.0).abs() < 0.03, "θ1 = {th1}");
    let ron = std::fs::read_to_string(d.join("robot.ron")).unwrap();
    assert!(
        ron.contains("RobotFile(") && ron.contains("theta:"),
        "{ron}"
    );
    // the written file drives excite too
    let out = bin()
        .current_dir(&d)
        .args([
            "excite",
            "--robot",
            "robot.ron",
            "--duration",
            "20",
            "--out",
            "b.csv",
        ])
        .output()
        .unwrap();
    assert_ok(&out);
}

#[test]
fn bad_input_exits_with_status_two() {
    let d = tmp("bad");
    std::fs::write(
        d.join("short.csv"),
        "t,u_ref,w_ref,u,w\n0,0,0,0,0\n0.1,0,0,0,0\n",
    )
    .unwrap();
    std::fs::write(d.join("cols.csv"), "t,u_ref,u,w\n0,0,0,0\n").unwrap();
    for args in [
        vec!["identify", "short.csv"],
        vec!["identify", "cols.csv"],
        vec!["identify", "missing.csv"],
        vec![
            "excite",
            "--robot",
            "no-such-robot",
            "--duration",
            "10",
            "--out",
            "x.csv",
        ],
        vec![
            "excite",
            "--robot",
            "pioneer2",
            "--duration",
            "10",
            "--out",
            "x.csv",
            "--noise",
            "0.1",
        ],
    ] {
        let out = bin().current_dir(&d).args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.starts_with("error: "), "{args:?}: {err}");
    }
    let out = bin()
        .current_dir(&d)
        .args(["identify", "short.csv"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("short.csv:3:"));
    let out = bin()
        .current_dir(&d)
        .args(["identify", "cols.csv"])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("cols.csv:1: missing column `w_ref`"));
}
