//! The safety filter through the command line: `formation run` writes the `safety` keys
//! of `summary.json` and refuses bad geometry with exit status 2 naming both robots;
//! `formation control` replies with the filter's part (changed, minimum distance) and
//! takes moving obstacles in a request.

mod common;
use common::{assert_ok, bin, control_session, scenario, tmp};
use std::path::Path;

/// `formation run --no-plots --out dir file`, which must succeed: its stdout.
fn run_ok(dir: &Path, file: &Path) -> String {
    let out = bin()
        .args(["run", "--no-plots", "--out"])
        .arg(dir)
        .arg(file)
        .output()
        .unwrap();
    assert_ok(&out);
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn run_writes_the_safety_keys() {
    let dir = tmp("swap");
    let stdout = run_ok(&dir, &scenario("swap.ron"));
    assert!(
        stdout.contains("min body-to-body distance") && stdout.contains("filter active in"),
        "{stdout}"
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert!(
        !dir.join("replay.gif").exists(),
        "--no-plots writes no replay"
    );
    let safety = &s["safety"];
    assert_eq!(safety["filter"], "cbf");
    assert_eq!(safety["collision"], false);
    assert!(safety["min_body_distance"].as_f64().unwrap() > 0.0);
    assert!(safety["active_periods"].as_u64().unwrap() > 0);
    for key in [
        "min_body_distance_time",
        "min_body_distance_robots",
        "qp_status",
        "max_slack",
        "slack_episodes",
        "deadlocks",
        "correction_integral",
        "filter_time_median",
        "filter_time_p99",
    ] {
        assert!(
            !safety[key].is_null() || key == "min_obstacle_clearance",
            "{key}: {safety}"
        );
    }
    // a scenario without `safety` has no such key
    let dir = tmp("paper");
    run_ok(&dir, &scenario("paper.ron"));
    let s = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(!s.contains("\"safety\""));
}

#[test]
fn bad_geometry_is_exit_2_naming_both_robots() {
    let dir = tmp("geometry");
    let text = std::fs::read_to_string(scenario("paper-obstacle.ron"))
        .unwrap()
        .replace(
            "initial: (x: -1.0, y: 1.5, psi: 0.0)",
            "initial: (x: 0.3, y: -0.3, psi: 0.0)",
        );
    let file = dir.join("overlap.ron");
    std::fs::write(&file, text).unwrap();
    let out = bin()
        .args(["run", "--no-plots"])
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("robots 1 and 2 overlap at t = 0"), "{err}");
    let text = std::fs::read_to_string(scenario("paper-obstacle.ron"))
        .unwrap()
        .replace(
            "filter: Cbf((right_hand_bias: 0.3)),",
            "filter: Cbf(()), radius: Some(-0.2),",
        );
    std::fs::write(&file, text).unwrap();
    let out = bin()
        .args(["run", "--no-plots"])
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("safety.radius") && err.contains("-0.2"),
        "{err}"
    );
}

const A: f64 = 0.12;
const R: f64 = 0.267;

#[test]
fn control_replies_with_the_filter_and_takes_moving_obstacles() {
    let plain = r#"{"t":0.0,"robots":[{"x":0.0,"y":-0.3,"psi":0.0,"u":0.3,"w":0.0},{"x":-1.0,"y":1.5,"psi":0.0,"u":0.0,"w":0.0}]}"#;
    let person = r#"{"t":0.0,"robots":[{"x":0.0,"y":-0.3,"psi":0.0,"u":0.3,"w":0.0},{"x":-1.0,"y":1.5,"psi":0.0,"u":0.0,"w":0.0}],"obstacles":[{"x":0.9,"y":-0.3,"radius":0.1,"vx":-0.5}]}"#;
    let bad = r#"{"t":1.0,"robots":[{"x":0.0,"y":-0.3,"psi":0.0,"u":0.3,"w":0.0},{"x":-1.0,"y":1.5,"psi":0.0,"u":0.0,"w":0.0}],"obstacles":[{"x":0.9,"y":-0.3,"radius":-0.1}]}"#;
    let input = format!("{plain}\n{{\"reset\":true}}\n{person}\n{bad}\n");
    let s = control_session(input.as_bytes(), &scenario("paper-obstacle.ron"));
    assert_eq!(s.code, Some(0), "{}", s.stderr);
    let (a, b, c) = (&s.replies[1], &s.replies[3], &s.replies[4]);
    // the body clearance recomputed here: discs of R about h − a (cos ψ, sin ψ)
    let (c1, c2): ((f64, f64), (f64, f64)) = ((-A, -0.3), (-1.0 - A, 1.5));
    let expected = (c1.0 - c2.0).hypot(c1.1 - c2.1) - 2.0 * R;
    let got = a["safety"]["min_distance"].as_f64().unwrap();
    assert!((got - expected).abs() < 1e-9, "{got} vs {expected}");
    assert_eq!(
        a["safety"]["min_distance_robots"],
        serde_json::json!([1, 2])
    );
    assert!(a["safety"]["min_obstacle_clearance"].is_null(), "{a}"); // the disc at (3, 0.25) is out of range
    // the person walking at robot 1 makes the filter brake it
    assert_eq!(b["safety"]["changed"], true, "{b}");
    let clearance = b["safety"]["min_obstacle_clearance"].as_f64().unwrap();
    let expected = (0.9 - c1.0).abs() - 0.1 - R;
    assert!(
        (clearance - expected).abs() < 1e-9,
        "{clearance} vs {expected}"
    );
    let (u_plain, u_person) = (
        a["commands"][0]["u_ref"].as_f64().unwrap(),
        b["commands"][0]["u_ref"].as_f64().unwrap(),
    );
    assert!(u_person < u_plain, "{u_person} !< {u_plain}");
    // an invalid obstacle is a refused line
    assert!(c["error"].as_str().unwrap().contains("obstacles"), "{c}");
    // a scenario without a filter refuses obstacles, and its replies have no `safety`
    let input = format!("{plain}\n{}\n", person.replace("\"t\":0.0", "\"t\":0.1"));
    let s = control_session(input.as_bytes(), &scenario("paper.ron"));
    assert!(s.replies[1].get("safety").is_none());
    assert!(
        s.replies[2]["error"]
            .as_str()
            .unwrap()
            .contains("need a safety filter"),
        "{}",
        s.replies[2]
    );
}

/// With pictures, a run also writes `replay.gif`: a looping GIF of `REPLAY_SIZE` pixels,
/// under a megabyte; the trajectory picture lists the obstacles in its legend.
#[test]
fn a_run_with_pictures_writes_a_small_replay() {
    let dir = tmp("replay");
    let out = bin()
        .args(["run", "--out"])
        .arg(&dir)
        .arg(scenario("paper-obstacle.ron"))
        .output()
        .unwrap();
    assert_ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("replay.gif"));
    let gif = std::fs::read(dir.join("replay.gif")).unwrap();
    assert_eq!(&gif[..6], b"GIF89a");
    let (w, h) = (
        u16::from_le_bytes([gif[6], gif[7]]),
        u16::from_le_bytes([gif[8], gif[9]]),
    );
    let (ew, eh) = formation_plot::replay::REPLAY_SIZE;
    assert_eq!((u32::from(w), u32::from(h)), (ew, eh));
    assert!(gif.len() < 1 << 20, "{} bytes", gif.len());
    // the looping extension and more than one frame (image descriptors start with 0x2C
    // after a graphic control extension 0x21 0xF9)
    assert!(gif.windows(11).any(|w| w == b"NETSCAPE2.0"));
    let frames = gif.windows(2).filter(|w| w == &[0x21, 0xF9]).count();
    assert!(frames > 10, "{frames} frames");
    let svg = std::fs::read_to_string(dir.join("trajectory.svg")).unwrap();
    assert!(svg.contains("obstacle"));
}

/// `runs.csv` of a study with `safety` gains the safety columns, which equal each run's
/// own measures: run 0 of a study without draws is `formation run` itself, so its
/// minimum distance is the run's `summary.json`'s; with the filter `Off` the bodies
/// collide and the flag says so. A study without `safety` has none of the columns.
#[test]
fn montecarlo_runs_carry_the_minimum_distance_and_the_collision_flag() {
    let read = |dir: &std::path::Path| -> Vec<std::collections::HashMap<String, String>> {
        // runs.csv has no quoted fields: plain comma-separated numbers and names
        let text = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
        let mut lines = text.lines();
        let h: Vec<&str> = lines.next().unwrap().split(',').collect();
        lines
            .map(|l| {
                h.iter()
                    .zip(l.split(','))
                    .map(|(k, v)| (k.to_string(), v.to_string()))
                    .collect()
            })
            .collect()
    };
    let study = |file: &std::path::Path, name: &str| {
        let dir = tmp(name);
        let out = bin()
            .args(["montecarlo", "--no-plots", "--runs", "2", "--out"])
            .arg(&dir)
            .arg(file)
            .output()
            .unwrap();
        assert_ok(&out);
        dir
    };
    // filter on: no collision, the distance of `formation run`
    let on = read(&study(&scenario("swap.ron"), "mc-swap-on"));
    let run_dir = tmp("mc-swap-run");
    run_ok(&run_dir, &scenario("swap.ron"));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("summary.json")).unwrap())
            .unwrap();
    let want = s["safety"]["min_body_distance"].as_f64().unwrap();
    for r in &on {
        assert_eq!(r["collision"], "false");
        assert_eq!(r["deadlocks"], "0");
        let got: f64 = r["min_body_distance"].parse().unwrap();
        assert_eq!(got, want, "runs.csv against summary.json");
        assert!(got > 0.0);
    }
    // filter off: the bodies collide, and no filter means no deadlock or slack column value
    let text = std::fs::read_to_string(scenario("swap.ron"))
        .unwrap()
        .replace("filter: Cbf((right_hand_bias: 0.3))", "filter: Off");
    let off_file = tmp("mc-swap-off-file").join("swap-off.ron");
    std::fs::create_dir_all(off_file.parent().unwrap()).unwrap();
    std::fs::write(&off_file, text).unwrap();
    let off = read(&study(&off_file, "mc-swap-off"));
    for r in &off {
        assert_eq!(r["collision"], "true");
        assert!(r["min_body_distance"].parse::<f64>().unwrap() < 0.0);
        assert_eq!(r["deadlocks"], "");
        assert_eq!(r["max_slack"], "");
    }
    // no `safety`: no safety columns
    let plain = read(&study(&scenario("paper.ron"), "mc-paper-plain"));
    assert!(!plain[0].contains_key("min_body_distance") && !plain[0].contains_key("collision"));
}
