//! The Python example client (standard library only) simulates two robots with model
//! (7) and closes the loop through `formation control`; the formation converges.
//! Convergence is judged here from the robots' final positions, not from the
//! client's own report.

mod common;

use common::outputs::wrap;
use common::{exe, root};
use std::process::Command;

#[test]
fn python_client_converges() {
    let out = Command::new("python3")
        .arg(root().join("examples/python/formation_client.py"))
        .arg("--formation")
        .arg(exe())
        .arg("--scenario")
        .arg(root().join("scenarios/paper.ron"))
        .arg("--json")
        .output()
        .expect("python3 is installed");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "client failed:\n{stdout}\n{stderr}");
    assert!(stdout.contains("converged"), "{stdout}");
    let last = stdout.lines().last().unwrap();
    let v: serde_json::Value = serde_json::from_str(last).unwrap();
    assert_eq!(v["error_lines"], 0);
    let t = v["t"].as_f64().unwrap();
    assert!((t - 30.0).abs() < 1e-9);
    let h = |i: usize, k: &str| v["robots"][i][k].as_f64().unwrap();
    // the paper's formation (39)-(40) at t: d12 = 1.2, h1 = (0.5 + 0.05 t, 0), θc = π
    let (dx, dy) = (h(0, "x") - h(1, "x"), h(0, "y") - h(1, "y"));
    let d12 = dx.hypot(dy);
    let theta_c = dy.atan2(dx);
    assert!((d12 - 1.2).abs() < 0.01, "d12 = {d12}");
    assert!(
        (h(0, "x") - (0.5 + 0.05 * t)).abs() < 0.01,
        "x1 = {}",
        h(0, "x")
    );
    assert!(h(0, "y").abs() < 0.01, "y1 = {}", h(0, "y"));
    assert!(
        wrap(std::f64::consts::PI - theta_c).abs() < 0.01,
        "θc = {theta_c}"
    );
    // moving with the formation: both robots at the desired speed 0.05 m/s
    for i in 0..2 {
        assert!(
            (h(i, "u") - 0.05).abs() < 0.005,
            "u{} = {}",
            i + 1,
            h(i, "u")
        );
    }
    // and the client's own judgement against the paper's bounds
    assert_eq!(v["converged"], true);
    let worst = v["max_abs_error_after_settle"].as_array().unwrap();
    assert!(worst[0].as_f64().unwrap() < 0.05 && worst[3].as_f64().unwrap() < 0.03);
}
