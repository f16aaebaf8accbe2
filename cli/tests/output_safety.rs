//! Outputs are never lost or stale, summaries are honest, and stdout failures end a
//! command with exit status 1: failed writes (a file-size limit standing in for a full
//! disk) keep the previous outputs, SIGINT/SIGTERM leave a consistent partial result,
//! Monte Carlo streams its rows, a run that stops early is not "within the bounds", and a
//! closed or full stdout is exit 1 without a panic.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// `formation ARGS` with every file it writes limited to `blocks` × 512 bytes (SIGXFSZ
/// ignored, so an over-long write fails with EFBIG as a full disk fails with ENOSPC).
fn limited(blocks: u64, args: &[&str]) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -f {blocks}; trap '' XFSZ; exec \"$0\" \"$@\""
        ))
        .arg(env!("CARGO_BIN_EXE_formation"))
        .args(args)
        .output()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The paper's scenario with `edits` (`from`, `to`) applied, written to `dir/name`.
fn paper_with(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(scenario("paper.ron")).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{from} not in paper.ron");
        text = text.replace(from, to);
    }
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// File names in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// A good run of the paper's scenario into `out`, without pictures.
fn paper_run(out: &std::path::Path) {
    assert_ok(
        &bin()
            .args([
                "--no-plots",
                "run",
                s(&scenario("paper.ron")),
                "--out",
                s(out),
            ])
            .output()
            .unwrap(),
    );
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_failed_write_keeps_the_previous_outputs() {
    let dir = tmp("failed-write");
    let out = dir.join("o");
    paper_run(&out);
    let csv = std::fs::read(out.join("trajectory.csv")).unwrap();
    let summary = std::fs::read(out.join("summary.json")).unwrap();
    assert!(csv.len() > 40 * 512, "the CSV must not fit under the limit");
    // Another run into the same folder, whose CSV cannot be written whole.
    let other = paper_with(&dir, "longer.ron", &[("duration: 30.0", "duration: 40.0")]);
    let r = limited(40, &["--no-plots", "run", s(&other), "--out", s(&out)]);
    assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
    assert!(stderr(&r).contains("trajectory.csv"), "{}", stderr(&r));
    assert!(!stderr(&r).contains("panicked"), "{}", stderr(&r));
    assert_eq!(std::fs::read(out.join("trajectory.csv")).unwrap(), csv);
    assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), summary);
    assert_eq!(
        names(&out),
        ["summary.json", "trajectory.csv"],
        "no temporary file left"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_failed_picture_write_is_exit_1_and_keeps_the_previous_pictures() {
    let dir = tmp("failed-picture");
    let out = dir.join("o");
    let short = paper_with(
        &dir,
        "short.ron",
        &[
            ("duration: 30.0", "duration: 2.0"),
            ("settle_time: 17.5", "settle_time: 1.0"),
        ],
    );
    assert_ok(
        &bin()
            .args(["run", s(&short), "--out", s(&out)])
            .output()
            .unwrap(),
    );
    let pictures: Vec<(String, Vec<u8>)> = names(&out)
        .into_iter()
        .filter(|n| n.ends_with(".svg") || n.ends_with(".png"))
        .map(|n| {
            let b = std::fs::read(out.join(&n)).unwrap();
            (n, b)
        })
        .collect();
    assert_eq!(pictures.len(), 6);
    let smallest = pictures.iter().map(|p| p.1.len()).min().unwrap() as u64;
    let tables = ["trajectory.csv", "summary.json"]
        .map(|f| std::fs::metadata(out.join(f)).unwrap().len())
        .into_iter()
        .max()
        .unwrap();
    let blocks = tables / 512 + 1;
    assert!(
        blocks * 512 < smallest,
        "tables {tables} B, smallest picture {smallest} B"
    );
    // `formation plot`: every picture fails; the old ones stay as they were.
    let r = limited(blocks, &["plot", s(&out)]);
    assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
    assert!(
        stderr(&r).contains(".svg") || stderr(&r).contains(".png"),
        "{}",
        stderr(&r)
    );
    for (n, b) in &pictures {
        assert_eq!(&std::fs::read(out.join(n)).unwrap(), b, "{n} changed");
    }
    // `formation run`: the tables fit, the pictures do not: exit 1, not 0 with a warning,
    // and no truncated picture (the run's new tables replace the old pictures' run).
    let r = limited(blocks, &["run", s(&short), "--out", s(&out)]);
    assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
    assert!(stderr(&r).contains("error: cannot draw"), "{}", stderr(&r));
    for n in names(&out) {
        assert!(!n.starts_with('.'), "temporary file {n} left");
        if n.ends_with(".png") {
            let b = std::fs::read(out.join(&n)).unwrap();
            assert!(b.len() as u64 >= smallest / 2, "{n}: {} bytes", b.len());
        }
    }
    std::fs::remove_dir_all(dir).ok();
}

/// Spawns `formation ARGS` (stdout and stderr piped), with SIGINT and SIGTERM at their
/// default disposition whatever this test inherited (a background job of a
/// non-interactive shell starts with SIGINT ignored, which `formation` respects).
fn spawn(args: &[&str]) -> Child {
    spawn_ignoring_hup(args, false)
}

/// As [`spawn`], with SIGHUP ignored when `ignore_hup` (as `nohup` starts a command).
fn spawn_ignoring_hup(args: &[&str], ignore_hup: bool) -> Child {
    use std::os::unix::process::CommandExt as _;
    let mut cmd = bin();
    cmd.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    // SAFETY: only async-signal-safe calls (signal) between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            libc::signal(libc::SIGINT, libc::SIG_DFL);
            libc::signal(libc::SIGTERM, libc::SIG_DFL);
            let hup = if ignore_hup {
                libc::SIG_IGN
            } else {
                libc::SIG_DFL
            };
            libc::signal(libc::SIGHUP, hup);
            Ok(())
        });
    }
    cmd.spawn().unwrap()
}

/// Waits until `ready()` (at most `limit`), failing the test otherwise.
fn wait_for(limit: Duration, what: &str, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(child.id().to_string())
        .status()
        .unwrap();
    assert!(ok.success());
}

/// A hidden temporary file of `name` in `dir` (the output being written).
fn temp_of(dir: &Path, name: &str) -> Option<PathBuf> {
    std::fs::read_dir(dir).ok()?.find_map(|e| {
        let n = e.ok()?.file_name().to_string_lossy().into_owned();
        n.starts_with(&format!(".{name}.tmp-")).then(|| dir.join(n))
    })
}

#[test]
fn sigint_during_a_run_leaves_a_consistent_partial_result() {
    let dir = tmp("sigint-run");
    let out = dir.join("o");
    // A good previous run, then a long one interrupted.
    paper_run(&out);
    let long = paper_with(&dir, "long.ron", &[("duration: 30.0", "duration: 9000.0")]);
    // Started as `nohup` starts it: SIGHUP stays ignored, SIGINT stops it.
    let mut child = spawn_ignoring_hup(&["--no-plots", "run", s(&long), "--out", s(&out)], true);
    wait_for(Duration::from_secs(60), "the run to start", || {
        temp_of(&out, "trajectory.csv").is_some()
    });
    signal(&child, "HUP");
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        child.try_wait().unwrap().is_none(),
        "an ignored SIGHUP stopped the run"
    );
    signal(&child, "INT");
    let r = child.wait_with_output().unwrap();
    assert_eq!(r.status.code(), Some(130), "{}", stderr(&r));
    assert!(stderr(&r).contains("interrupted"), "{}", stderr(&r));
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["completed"], false, "{summary}");
    assert!(
        summary["error"].as_str().unwrap().contains("interrupted"),
        "{summary}"
    );
    assert_eq!(summary["within_bounds"], false, "{summary}");
    // The summary describes the CSV beside it: its rows and its last time.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len() as u64, summary["periods"].as_u64().unwrap());
    assert!(rows.len() > 1 && rows.len() < 90_001, "{} rows", rows.len());
    let last_t: f64 = rows
        .last()
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((last_t - summary["final_time"].as_f64().unwrap()).abs() < 1e-9);
    assert_eq!(
        names(&out),
        ["summary.json", "trajectory.csv"],
        "no temporary file left"
    );
    std::fs::remove_dir_all(dir).ok();
}

/// `runs.csv`'s data rows.
fn rows(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(str::to_string)
        .collect()
}

#[test]
fn sigterm_during_montecarlo_keeps_the_runs_done_streamed_in_order() {
    let dir = tmp("sigterm-mc");
    let out = dir.join("o");
    let sc = paper_with(
        &dir,
        "mc.ron",
        &[
            ("duration: 30.0", "duration: 4.0"),
            ("settle_time: 17.5", "settle_time: 2.0"),
        ],
    );
    let child = spawn(&[
        "--no-plots",
        "montecarlo",
        s(&sc),
        "--runs",
        "1000000",
        "--threads",
        "2",
        "--seed",
        "5",
        "--out",
        s(&out),
    ]);
    // Rows reach the disk while the study goes on (streamed, not held to the end).
    wait_for(Duration::from_secs(120), "rows on disk", || {
        temp_of(&out, "runs.csv")
            .and_then(|p| std::fs::metadata(p).ok())
            .is_some_and(|m| m.len() > 0)
    });
    signal(&child, "TERM");
    let r = child.wait_with_output().unwrap();
    assert_eq!(r.status.code(), Some(130), "{}", stderr(&r));
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["interrupted"], true, "{summary}");
    assert_eq!(summary["runs_requested"], 1_000_000);
    let done = rows(&out.join("runs.csv"));
    let n = summary["runs"].as_u64().unwrap() as usize;
    assert!(n >= 1 && n == done.len(), "{n} runs, {} rows", done.len());
    for (i, row) in done.iter().enumerate() {
        assert!(row.starts_with(&format!("{i},")), "row {i}: {row}");
    }
    assert_eq!(
        names(&out),
        ["runs.csv", "summary.json"],
        "no temporary file left"
    );
    // The rows kept are exactly those of an uninterrupted study of n runs.
    let full = dir.join("full");
    assert_ok(
        &bin()
            .args([
                "--no-plots",
                "montecarlo",
                s(&sc),
                "--runs",
                &n.to_string(),
                "--threads",
                "1",
                "--seed",
                "5",
                "--out",
                s(&full),
            ])
            .output()
            .unwrap(),
    );
    assert_eq!(rows(&full.join("runs.csv")), done);
    assert_eq!(json(&full.join("summary.json"))["interrupted"], false);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_run_that_stops_before_the_settle_time_is_not_within_the_bounds() {
    let dir = tmp("honest");
    let out = dir.join("o");
    // Both robots start at the same place: the formation is undefined at t = 0.
    let sc = paper_with(
        &dir,
        "coincident.ron",
        &[(
            "initial: (x: -1.0, y: 1.5, psi: 0.0)",
            "initial: (x: 0.0, y: -0.3, psi: 0.0)",
        )],
    );
    let r = bin()
        .args(["--no-plots", "run", s(&sc), "--out", s(&out)])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(!stdout.contains("within the bounds."), "{stdout}");
    assert!(
        stdout.contains("Not within the bounds: the run stopped at t = 0 s"),
        "{stdout}"
    );
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["completed"], false);
    assert_eq!(summary["within_bounds"], false, "{summary}");
    assert!(
        summary["within_bounds_reason"]
            .as_str()
            .unwrap()
            .contains("settle time")
    );
    for st in summary["states"].as_array().unwrap() {
        assert_ne!(st["within_bound"], true, "{st}");
    }
    std::fs::remove_dir_all(dir).ok();
}

/// Runs `formation ARGS` with stdout a pipe nobody reads (its reader closed first).
fn closed_stdout(args: &[&str]) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    bin()
        .args(args)
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

fn full_stdout(args: &[&str]) -> Output {
    bin()
        .args(args)
        .stdout(std::fs::File::create("/dev/full").unwrap())
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

#[test]
fn a_closed_or_full_stdout_is_exit_1_in_every_command() {
    let dir = tmp("stdout");
    let paper = scenario("paper.ron");
    let short = paper_with(
        &dir,
        "short.ron",
        &[
            ("duration: 30.0", "duration: 2.0"),
            ("settle_time: 17.5", "settle_time: 1.0"),
        ],
    );
    let mc = dir.join("mc");
    let run = dir.join("run");
    let log = dir.join("log.csv");
    let excite = [
        "excite",
        "--robot",
        "pioneer3dx-camera",
        "--duration",
        "40",
        "--out",
        s(&log),
    ];
    assert_ok(&bin().args(excite).output().unwrap());
    let cases: Vec<Vec<&str>> = vec![
        vec!["robots"],
        vec!["analyze", s(&paper)],
        vec!["analyze", "--json", s(&paper)],
        vec!["--no-plots", "run", s(&short), "--out", s(&run)],
        vec!["run", s(&short), "--out", s(&run)],
        vec!["plot", s(&run)],
        vec![
            "--no-plots",
            "montecarlo",
            s(&short),
            "--runs",
            "2",
            "--out",
            s(&mc),
        ],
        // Commands printing with `println!`: the backstop turns its panic into exit 1.
        vec!["identify", s(&log)],
        excite.to_vec(),
        vec!["bench", "--robots", "2", "--steps", "10"],
    ];
    for args in &cases {
        let r = closed_stdout(args);
        assert_eq!(r.status.code(), Some(1), "{args:?}: {}", stderr(&r));
        assert_eq!(stderr(&r), "", "{args:?}: a closed pipe ends quietly");
        let r = full_stdout(args);
        assert_eq!(r.status.code(), Some(1), "{args:?}: {}", stderr(&r));
        assert!(
            stderr(&r).contains("cannot write to standard output"),
            "{args:?}: {}",
            stderr(&r)
        );
    }
    // The outputs are written all the same.
    assert!(run.join("summary.json").exists() && mc.join("runs.csv").exists());
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn analyze_options_out_of_range_are_exit_2_naming_the_option() {
    let paper = scenario("paper.ron");
    for (opt, value) in [
        ("--pibar", "-1"),
        ("--pibar", "NaN"),
        ("--pibar", "1e308"),
        ("--pibar", "inf"),
        ("--q", "1e308"),
        ("--q", "NaN"),
        ("--q", "-2"),
        ("--q", "1e-300"),
    ] {
        let r = bin()
            .args(["analyze", s(&paper), opt, value])
            .output()
            .unwrap();
        assert_eq!(r.status.code(), Some(2), "{opt} {value}: {}", stderr(&r));
        assert!(stderr(&r).contains(opt), "{opt} {value}: {}", stderr(&r));
        assert!(!has_long_number(&stderr(&r)), "{}", stderr(&r));
    }
    // A large but accepted value prints in exponent form, not as 100 digits.
    let r = bin()
        .args(["analyze", s(&paper), "--pibar", "1e99"])
        .output()
        .unwrap();
    assert_ok(&r);
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(!has_long_number(&stdout), "{stdout}");
}

/// Whether `text` holds a run of more than 30 digits.
fn has_long_number(text: &str) -> bool {
    let mut run = 0;
    for c in text.chars() {
        run = if c.is_ascii_digit() { run + 1 } else { 0 };
        if run > 30 {
            return true;
        }
    }
    false
}

#[test]
fn montecarlo_limits_runs_and_lowers_threads_with_a_notice() {
    let dir = tmp("mc-limits");
    let paper = scenario("paper.ron");
    let r = bin()
        .args([
            "--no-plots",
            "montecarlo",
            s(&paper),
            "--runs",
            "1000000000",
            "--out",
            s(&dir.join("x")),
        ])
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("--runs") && stderr(&r).contains("1000000"),
        "{}",
        stderr(&r)
    );
    let short = paper_with(
        &dir,
        "short.ron",
        &[
            ("duration: 30.0", "duration: 2.0"),
            ("settle_time: 17.5", "settle_time: 1.0"),
        ],
    );
    let mut tables = Vec::new();
    for threads in ["100000", "1"] {
        let o = dir.join(threads);
        let r = bin()
            .args([
                "--no-plots",
                "montecarlo",
                s(&short),
                "--runs",
                "3",
                "--threads",
                threads,
                "--out",
                s(&o),
            ])
            .output()
            .unwrap();
        assert_ok(&r);
        assert_eq!(
            stderr(&r).contains("notice: --threads 100000 is more than"),
            threads == "100000",
            "{}",
            stderr(&r)
        );
        tables.push(std::fs::read(o.join("runs.csv")).unwrap());
    }
    assert_eq!(tables[0], tables[1]);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn plot_reads_a_bounded_trajectory() {
    let dir = tmp("plot-bounded");
    std::os::unix::fs::symlink("/dev/zero", dir.join("trajectory.csv")).unwrap();
    let mut child = bin()
        .args(["plot", s(&dir)])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("`formation plot` on an endless trajectory.csv did not end");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains("trajectory.csv") && err.contains("limit"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_failed_montecarlo_write_keeps_the_previous_tables() {
    let dir = tmp("failed-mc-write");
    let out = dir.join("o");
    let sc = paper_with(
        &dir,
        "mc.ron",
        &[
            ("duration: 30.0", "duration: 2.0"),
            ("settle_time: 17.5", "settle_time: 1.0"),
        ],
    );
    let study = |runs: &str| {
        vec![
            "--no-plots".to_string(),
            "montecarlo".into(),
            s(&sc).into(),
            "--runs".into(),
            runs.into(),
            "--out".into(),
            s(&out).into(),
        ]
    };
    let args = study("40");
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    assert_ok(&bin().args(&args).output().unwrap());
    let runs = std::fs::read(out.join("runs.csv")).unwrap();
    let summary = std::fs::read(out.join("summary.json")).unwrap();
    let blocks = summary.len() as u64 / 512 + 1;
    assert!(runs.len() as u64 > blocks * 512, "runs.csv must not fit");
    let args = study("41");
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let r = limited(blocks, &args);
    assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
    assert!(stderr(&r).contains("runs.csv"), "{}", stderr(&r));
    assert_eq!(std::fs::read(out.join("runs.csv")).unwrap(), runs);
    assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), summary);
    assert_eq!(
        names(&out),
        ["runs.csv", "summary.json"],
        "no temporary file left"
    );
    std::fs::remove_dir_all(dir).ok();
}
