//! Every command of the user's own program, `formation-example` (`src/bin`: one line,
//! `formation_cli::main_with_filter::<TriangleSpec, WheelSpec, SeparationSpec>()`), on
//! every scenario of `scenarios/examples/`: the user's formation with built-in robots, the
//! user's robots in the user's formation, a built-in formation with built-in and user
//! robots, a built-in formation kept safe by the user's filter.

use serde_json::Value;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn program() -> Command {
    Command::new(env!("CARGO_BIN_EXE_formation-example"))
}

fn run(args: &[&str]) -> Output {
    program().args(args).output().unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[track_caller]
fn ok(o: &Output) -> String {
    assert_eq!(
        o.status.code(),
        Some(0),
        "stdout:\n{}\nstderr:\n{}",
        text(&o.stdout),
        text(&o.stderr)
    );
    text(&o.stdout)
}

fn scenarios() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/examples");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    v.sort();
    assert!(v.len() >= 3, "{v:?}");
    v
}

/// A fresh folder for one test's outputs.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-example-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `trajectory.csv` as its header and rows of numbers.
fn trajectory(dir: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

const PICTURES: [&str; 6] = [
    "trajectory.svg",
    "trajectory.png",
    "errors.svg",
    "errors.png",
    "commands.svg",
    "commands.png",
];

/// `run`, then `plot` of its folder: the run converges within the scenario's bounds and
/// writes one CSV row per control period; `plot` redraws the pictures.
fn run_and_plot(file: &Path, out: &Path) -> (Value, Vec<String>, Vec<Vec<f64>>) {
    let stdout = ok(&run(&["run", s(file), "--out", s(out)]));
    assert!(
        stdout.contains("All post-settle errors are within the bounds."),
        "{stdout}"
    );
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["completed"], true, "{summary:#}");
    assert_eq!(summary["within_bounds"], true, "{summary:#}");
    let (header, rows) = trajectory(out);
    assert_eq!(rows.len() as u64, summary["periods"].as_u64().unwrap());
    let last_t = rows.last().unwrap()[0];
    assert!(
        (last_t - summary["final_time"].as_f64().unwrap()).abs() < 1e-9,
        "{last_t}"
    );
    for p in PICTURES {
        assert!(out.join(p).is_file(), "run drew no {p}");
        std::fs::remove_file(out.join(p)).unwrap();
    }
    let stdout = ok(&run(&["plot", s(out)]));
    for p in PICTURES {
        let f = out.join(p);
        assert!(
            f.metadata().is_ok_and(|m| m.len() > 1000),
            "plot drew no {p}: {stdout}"
        );
    }
    (summary, header, rows)
}

/// The index of the column `name` in `header`.
fn col(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

/// `control`: the run's measured states at its first control periods get the run's own
/// commands back; a bad line gets an error and the loop goes on.
fn control_replays_the_run(file: &Path, header: &[String], rows: &[Vec<f64>]) {
    let n = (1..)
        .take_while(|i| header.contains(&format!("x{i}")))
        .count();
    let periods = 6;
    let mut input = String::new();
    for row in &rows[..periods] {
        let robots: Vec<String> = (1..=n)
            .map(|i| {
                let v = |c: &str| row[col(header, &format!("{c}{i}"))];
                format!(
                    "{{\"x\":{},\"y\":{},\"psi\":{},\"u\":{},\"w\":{}}}",
                    v("x"),
                    v("y"),
                    v("psi"),
                    v("u"),
                    v("w")
                )
            })
            .collect();
        input += &format!("{{\"t\":{},\"robots\":[{}]}}\n", row[0], robots.join(","));
    }
    input += "{\"t\": \"soon\"}\n";
    let mut child = program()
        .args(["control", s(file)])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    let stdout = ok(&o);
    let replies: Vec<Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(replies.len(), 1 + periods + 1, "{stdout}");
    assert_eq!(replies[0]["ready"], true);
    assert_eq!(replies[0]["robots"].as_u64(), Some(n as u64));
    for (k, (reply, row)) in replies[1..=periods].iter().zip(rows).enumerate() {
        let commands = reply["commands"]
            .as_array()
            .unwrap_or_else(|| panic!("{reply}"));
        assert_eq!(commands.len(), n, "{reply}");
        for (i, c) in commands.iter().enumerate() {
            for (key, column) in [("u_ref", "u_ref"), ("w_ref", "w_ref")] {
                let got = c[key].as_f64().unwrap();
                let want = row[col(header, &format!("{column}{}", i + 1))];
                assert!(
                    (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
                    "{}: period {k}, robot {}: {key} = {got}, the run sent {want}",
                    file.display(),
                    i + 1
                );
            }
        }
    }
    let err = &replies[periods + 1];
    assert_eq!(err["line"].as_u64(), Some(periods as u64 + 1), "{err}");
    assert!(err["error"].as_str().unwrap().contains("`t`"), "{err}");
}

#[test]
fn every_command_runs_on_every_example_scenario() {
    for file in scenarios() {
        let name = file.file_stem().unwrap().to_str().unwrap().to_string();
        let dir = scratch(&name);
        let (summary, header, rows) = run_and_plot(&file, &dir.join("run"));
        let robots = summary["setup"]["robots"].as_array().map(Vec::len);

        // analyze: the report and its JSON object, with a robot entry per robot
        let report = ok(&run(&["analyze", s(&file)]));
        assert!(report.contains("A_z (34): Hurwitz = yes"), "{report}");
        let a: Value = serde_json::from_str(&ok(&run(&["analyze", "--json", s(&file)]))).unwrap();
        for key in [
            "hurwitz",
            "p_eigenvalues",
            "ultimate_bound",
            "a_min",
            "robots",
        ] {
            assert!(a.get(key).is_some(), "{name}: no {key} in {a:#}");
        }
        assert_eq!(a["hurwitz"], true);
        let n = a["robots"].as_array().unwrap().len();
        assert_eq!(n, header.iter().filter(|h| h.starts_with("psi")).count());
        if let Some(r) = robots {
            assert_eq!(r, n);
        }
        for r in a["robots"].as_array().unwrap() {
            assert_eq!(r["a_ok"], true, "{name}: {r}");
        }

        // montecarlo: one row per run, a summary over them, its pictures
        let mc = dir.join("montecarlo");
        let stdout = ok(&run(&[
            "montecarlo",
            s(&file),
            "--runs",
            "3",
            "--threads",
            "2",
            "--seed",
            "7",
            "--out",
            s(&mc),
        ]));
        assert!(stdout.contains("3 runs (seed 7), 3 completed"), "{stdout}");
        let csv = std::fs::read_to_string(mc.join("runs.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 4, "{csv}");
        assert!(lines[0].starts_with("run,seed,completed"), "{csv}");
        for (k, l) in lines[1..].iter().enumerate() {
            assert!(
                l.starts_with(&format!("{k},")) && l.contains(",true,"),
                "{l}"
            );
        }
        let m = json(&mc.join("summary.json"));
        assert_eq!(
            (m["runs"].as_u64(), m["completed"].as_u64()),
            (Some(3), Some(3))
        );
        assert!(
            m["max_error_norm_after_settle"]["max"].as_f64().unwrap() < 0.05,
            "{m:#}"
        );
        for p in [
            "errors_histogram.svg",
            "errors_histogram.png",
            "paths.svg",
            "paths.png",
        ] {
            assert!(mc.join(p).is_file(), "{name}: no {p}");
        }

        control_replays_the_run(&file, &header, &rows);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn robots_lists_the_presets_and_the_own_model() {
    let stdout = ok(&run(&["robots"]));
    assert!(stdout.contains("pioneer3dx-camera"), "{stdout}");
    assert!(stdout.contains("KinematicUnicycle(a: ..)"), "{stdout}");
    assert!(
        stdout.contains("WheelSpeed(radius: .., track: .."),
        "{stdout}"
    );
}

#[test]
fn paper_runs_the_built_in_experiment() {
    let dir = scratch("paper");
    let stdout = ok(&run(&["paper", "--out", s(&dir), "--no-plots"]));
    assert!(
        stdout.contains("Paper's claim (Section V, real robots)"),
        "{stdout}"
    );
    assert!(stdout.contains("All post-settle errors are within the bounds."));
    assert_eq!(json(&dir.join("summary.json"))["within_bounds"], true);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_built_in_scenario_runs_unchanged() {
    let dir = scratch("builtin");
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/mixed.ron");
    let stdout = ok(&run(&["run", s(&file), "--out", s(&dir), "--no-plots"]));
    assert!(stdout.contains("Bounds of scenario \"mixed\""), "{stdout}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_unknown_model_is_exit_2_with_both_sets_of_names() {
    let dir = scratch("unknown");
    let good = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/examples/wheel_triangle.ron"),
    )
    .unwrap();
    let bad = good.replacen("(model: WheelSpeed(", "(model: Tracked(", 1);
    let at = bad.find("Tracked").unwrap();
    let line = bad[..at].matches('\n').count() + 1;
    let column = at - bad[..at].rfind('\n').unwrap();
    let file = dir.join("bad.ron");
    std::fs::write(&file, bad).unwrap();
    let o = run(&["run", s(&file), "--out", s(&dir.join("out"))]);
    assert_eq!(o.status.code(), Some(2));
    let stderr = text(&o.stderr);
    assert_eq!(
        stderr.trim_end(),
        format!(
            "error: {}:{line}:{column}: Unexpected variant named `Tracked`, expected a built-in one (`Unicycle`, `Omnidirectional` or `KinematicUnicycle`) or one of this program's own (`WheelSpeed`)",
            file.display()
        )
    );
    assert!(!dir.join("out").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
