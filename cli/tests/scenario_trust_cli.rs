//! The binary on untrusted or extreme scenario values: robot files outside the
//! scenario's folder (and `--allow-outside-files`), a desired trajectory that overflows,
//! a control period longer than the run: exit status 2 with a clear message, quickly.

mod common;
use common::*;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const ROBOT: &str =
    "RobotFile(name: \"mine\", theta: (0.26038, 0.25095, -0.00049969, 0.99646, 0.002629, 1.0768))";

/// The paper scenario shortened to 1 s, with `from` replaced by `to`, in `dir/scn/`.
fn write_scenario(dir: &Path, from: &str, to: &str) -> std::path::PathBuf {
    let paper = std::fs::read_to_string(scenario("paper.ron")).unwrap();
    assert!(paper.contains(from), "{from}");
    let text = paper
        .replacen(from, to, 1)
        .replace("duration: 30.0,", "duration: 1.0,")
        .replace("settle_time: 17.5,", "settle_time: 0.5,");
    std::fs::create_dir_all(dir.join("scn")).unwrap();
    let p = dir.join("scn/scenario.ron");
    std::fs::write(&p, text).unwrap();
    p
}

/// `formation run --no-plots --out d/out sc`: its output and its stderr.
fn run(d: &Path, sc: &Path) -> (Output, String) {
    let out = bin()
        .args(["run", "--no-plots", "--out"])
        .arg(d.join("out"))
        .arg(sc)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out, err)
}

/// Runs `cmd`, killing it after `limit` (a hang fails the test instead of stalling it).
fn output_within(mut cmd: Command, limit: Duration) -> Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            child.kill().unwrap();
            panic!("the command did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

const MODEL: &str = "model: Unicycle(preset: Some(\"pioneer3dx-camera\"), a: 0.12)";

#[test]
fn robot_file_outside_the_folder_needs_the_flag() {
    let d = tmp("outside");
    std::fs::write(d.join("r.ron"), ROBOT).unwrap();
    let sc = write_scenario(
        &d,
        MODEL,
        "model: Unicycle(file: Some(\"../r.ron\"), a: 0.12)",
    );
    let (out, err) = run(&d, &sc);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("robots[0].model.file")
            && err.contains("outside the scenario's folder")
            && err.contains("--allow-outside-files"),
        "{err}"
    );
    assert!(!d.join("out/summary.json").exists());
    let out = bin()
        .args(["run", "--no-plots", "--allow-outside-files", "--out"])
        .arg(d.join("out"))
        .arg(&sc)
        .output()
        .unwrap();
    assert_ok(&out);
    // the flag is global: it applies to analyze as well
    let out = bin()
        .arg("analyze")
        .arg(&sc)
        .arg("--allow-outside-files")
        .output()
        .unwrap();
    assert_ok(&out);
    let help = bin().arg("--help").output().unwrap();
    assert!(String::from_utf8_lossy(&help.stdout).contains("--allow-outside-files"));
}

#[test]
fn outside_file_that_is_not_a_robot_file_is_not_echoed() {
    let d = tmp("echo");
    std::fs::write(d.join("shadow"), "root:$6$secrethash:19000:0:99999:7:::\n").unwrap();
    let sc = write_scenario(
        &d,
        MODEL,
        "model: Unicycle(file: Some(\"../shadow\"), a: 0.12)",
    );
    for allow in [false, true] {
        let mut cmd = bin();
        cmd.args(["run", "--no-plots", "--out"])
            .arg(d.join("out"))
            .arg(&sc);
        if allow {
            cmd.arg("--allow-outside-files");
        }
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(
            !err.contains("root") && !err.contains("secrethash"),
            "{err}"
        );
    }
}

#[test]
fn overflowing_desired_trajectory_exits_two_before_running() {
    let d = tmp("desired");
    let sc = write_scenario(
        &d,
        "ConstantRate(value: 0.0, rate: 0.0),",
        "Sinusoid(offset: 0.0, amplitude: 1e300, omega: 1e10),",
    );
    let (out, err) = run(&d, &sc);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("desired") && err.contains("inf"), "{err}");
    assert!(!d.join("out/summary.json").exists(), "no run, no summary");
}

#[test]
fn huge_control_period_is_an_error_not_a_hang() {
    let d = tmp("period");
    let sc = write_scenario(&d, "control_period: 0.1,", "control_period: 1e26,");
    let mut cmd = bin();
    cmd.args(["run", "--no-plots", "--out"])
        .arg(d.join("out"))
        .arg(&sc);
    let out = output_within(cmd, Duration::from_secs(60));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("control_period") && err.contains("1e26"),
        "{err}"
    );
}

/// A continuous-mode run with rate limits whose state the controller cannot handle (a
/// measured ω of 1e160) used to panic in `CommandLimits::apply` (`min > max, or either
/// was NaN`); now it stops as a run that left its domain: exit 2, the trajectory so far
/// and a summary saying it did not complete.
#[test]
fn diverging_continuous_run_with_rate_limits_stops_cleanly() {
    let d = tmp("continuous");
    let sc = write_scenario(
        &d,
        "initial: (x: 0.0, y: -0.3, psi: 0.0),",
        "initial: (x: 0.0, y: -0.3, psi: 0.0, w: 1e160),",
    );
    let text = std::fs::read_to_string(&sc).unwrap();
    let text = text
        .replace("control_mode: Sampled,", "control_mode: Continuous,")
        .replace(
            "limits: Some((u_max: 0.75, w_max: 1.745)),",
            "limits: Some((u_max: 0.75, w_max: 1.745, du_max: Some(0.3), dw_max: Some(1.745))),",
        );
    assert!(text.contains("Continuous") && text.contains("du_max"));
    std::fs::write(&sc, text).unwrap();
    let (out, err) = run(&d, &sc);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["completed"], false);
    assert_eq!(summary["within_bounds"], false);
}
