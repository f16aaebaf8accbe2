//! Hostile and careless input to `formation excite`, `identify` and `bench`: resource
//! limits, logs that cannot be used, pure noise, broken pipes. Every case must end with a
//! clear error (exit 2 for bad input, 1 for output failures), never a panic, an abort, a
//! hang or a non-finite number in a written file.

mod common;
use common::*;
use std::io::Read;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Runs `cmd` with a wall-clock deadline: a hang fails the test instead of stalling CI.
fn run_within(mut cmd: Command, seconds: u64) -> Output {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > Duration::from_secs(seconds) {
            child.kill().unwrap();
            let out = child.wait_with_output().unwrap();
            panic!(
                "{cmd:?} still running after {seconds} s; stderr: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The binary under a virtual-memory limit (MiB), so that an unbounded allocation
/// fails fast instead of swallowing the machine.
fn limited(mib: u64, args: &[&str], dir: &Path) -> Command {
    let mut c = Command::new("sh");
    c.current_dir(dir)
        .arg("-c")
        .arg(format!("ulimit -v {} && exec \"$0\" \"$@\"", mib * 1024));
    c.arg(env!("CARGO_BIN_EXE_formation")).args(args);
    c
}

#[track_caller]
fn assert_bad_input(out: &Output, needles: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "expected {n:?} in: {err}");
    }
}

fn excite_args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["excite", "--robot", "pioneer3dx-camera", "--out", "log.csv"];
    v.extend_from_slice(extra);
    v
}

#[test]
fn excite_noise_that_overflows_the_samples_is_refused() {
    let d = tmp("noise");
    for noise in ["1e308,0", "0,1e200", "inf,0", "-0.1,0", "NaN,0"] {
        let flag = format!("--noise={noise}");
        let out = run_within(
            {
                let mut c = bin();
                c.current_dir(&d)
                    .args(excite_args(&["--duration", "60", &flag]));
                c
            },
            60,
        );
        assert_bad_input(&out, &["--noise"]);
        assert!(!d.join("log.csv").exists(), "{noise}: a log was written");
    }
}

#[test]
fn excite_duration_and_period_have_limits() {
    let d = tmp("duration");
    for extra in [
        ["--duration", "1e9", "--period", "0.1"],
        ["--duration", "10", "--period", "1e-300"],
        ["--duration", "1e300", "--period", "0.1"],
        ["--duration", "60", "--period", "NaN"],
        ["--duration", "60", "--period=-0.1", "--seed=0"],
        ["--duration", "60", "--period", "1e300"],
        ["--duration", "inf", "--period", "0.1"],
    ] {
        let out = run_within(limited(2048, &excite_args(&extra), &d), 60);
        assert_bad_input(&out, &[]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("duration") || err.contains("period"),
            "{extra:?}: {err}"
        );
        assert!(!d.join("log.csv").exists(), "{extra:?}: a log was written");
    }
    // the limit is named in the message
    let out = run_within(limited(2048, &excite_args(&["--duration", "1e9"]), &d), 60);
    assert_bad_input(&out, &["--duration", "1000000000", "samples", "limit"]);
}

/// A pure-noise log (no relation between commands and velocities), from a small LCG.
fn noise_log(seed: u64, rows: usize) -> String {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut g = || {
        // sum of 4 uniforms: roughly Gaussian, mean 0
        (0..4)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .sum::<f64>()
    };
    let mut text = String::from("t,u_ref,w_ref,u,w\n");
    for k in 0..rows {
        text.push_str(&format!(
            "{:.1},{},{},{},{}\n",
            k as f64 * 0.1,
            g(),
            g(),
            g(),
            g()
        ));
    }
    text
}

fn all_finite(v: &serde_json::Value) -> bool {
    match v {
        serde_json::Value::Null => false,
        serde_json::Value::Number(n) => n.as_f64().is_some_and(f64::is_finite),
        serde_json::Value::Array(a) => a.iter().all(all_finite),
        serde_json::Value::Object(o) => o.values().all(all_finite),
        _ => true,
    }
}

#[test]
fn identify_refuses_pure_noise_or_reports_only_finite_numbers() {
    let d = tmp("purenoise");
    let mut refused = 0;
    for seed in 0..40 {
        let log = d.join(format!("noise{seed}.csv"));
        std::fs::write(&log, noise_log(seed, 400)).unwrap();
        let robot = d.join(format!("robot{seed}.ron"));
        let out = run_within(
            {
                let mut c = bin();
                c.current_dir(&d)
                    .arg("identify")
                    .arg(&log)
                    .args(["--json", "--out"])
                    .arg(&robot);
                c
            },
            60,
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "seed {seed}: {err}");
        match out.status.code() {
            Some(2) => {
                refused += 1;
                assert!(err.starts_with("error: "), "seed {seed}: {err}");
                assert!(
                    !robot.exists(),
                    "seed {seed}: refused but wrote a robot file"
                );
            }
            Some(0) => {
                let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
                assert!(all_finite(&v), "seed {seed}: exit 0 with {v}");
                let ron = std::fs::read_to_string(&robot).unwrap();
                assert!(!ron.contains("NaN") && !ron.contains("inf"), "{ron}");
            }
            other => panic!("seed {seed}: exit {other:?}: {err}"),
        }
    }
    // pure noise has no predictive power: nearly every such log is refused
    assert!(
        refused >= 36,
        "only {refused} of 40 pure-noise logs refused"
    );
}

#[test]
fn identify_reads_endless_and_huge_files_with_a_bound() {
    let d = tmp("devzero");
    let out = run_within(limited(1024, &["identify", "/dev/zero"], &d), 60);
    assert_bad_input(&out, &["/dev/zero", "limit"]);
}

#[test]
fn identify_names_line_and_column_of_bad_bytes_and_values() {
    let d = tmp("lines");
    let mut rows = String::from("t,u_ref,w_ref,u,w\n");
    for k in 0..60 {
        rows.push_str(&format!("{:.1},0.1,0.2,0.05,0.1\n", k as f64 * 0.1));
    }
    let mut bytes = rows.clone().into_bytes();
    // line 4 is "0.2,0.1,0.2,0.05,0.1": make its third field's first byte invalid
    let at = rows.match_indices('\n').nth(2).unwrap().0 + 1 + "0.2,0.1,".len();
    bytes[at] = 0xff;
    std::fs::write(d.join("utf8.csv"), &bytes).unwrap();
    let out = run_within(
        {
            let mut c = bin();
            c.current_dir(&d).args(["identify", "utf8.csv"]);
            c
        },
        60,
    );
    assert_bad_input(&out, &["utf8.csv:4:9", "UTF-8"]);
    // a value no robot reaches, and a time step no log has
    let huge = rows.replacen("\n0.5,0.1,0.2,0.05", "\n0.5,0.1,0.2,1e300", 1);
    std::fs::write(d.join("huge.csv"), huge).unwrap();
    let out = bin()
        .current_dir(&d)
        .args(["identify", "huge.csv"])
        .output()
        .unwrap();
    assert_bad_input(&out, &["huge.csv:7", "`u`", "1e300"]);
    let mut tiny = String::from("t,u_ref,w_ref,u,w\n");
    for k in 0..60 {
        tiny.push_str(&format!("{:e},0.1,0.2,0.05,0.1\n", k as f64 * 1e-12));
    }
    std::fs::write(d.join("tiny.csv"), tiny).unwrap();
    let out = bin()
        .current_dir(&d)
        .args(["identify", "tiny.csv"])
        .output()
        .unwrap();
    assert_bad_input(&out, &["tiny.csv:3", "sampling period", "1e-6"]);
}

/// Runs the command with stdout a pipe whose reading end is already closed.
fn with_closed_stdout(mut cmd: Command) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(writer)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // the command's handle on the pipe is in the child only
    drop(cmd);
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let status = child.wait().unwrap();
    Output {
        status,
        stdout: Vec::new(),
        stderr: err.into_bytes(),
    }
}

/// Writes `d/log.csv`: 60 s of excitation with measurement noise.
fn noisy_log(d: &std::path::Path) {
    let out = bin()
        .current_dir(d)
        .args(excite_args(&["--duration", "60", "--noise", "0.005,0.01"]))
        .output()
        .unwrap();
    assert_ok(&out);
}

#[test]
fn broken_pipe_on_stdout_ends_quietly_with_status_one() {
    let d = tmp("pipe");
    noisy_log(&d);
    let cases: [&[&str]; 4] = [
        &["identify", "log.csv", "--json"],
        &["identify", "log.csv"],
        &[
            "excite",
            "--robot",
            "pioneer3dx-camera",
            "--out",
            "b.csv",
            "--duration",
            "60",
        ],
        &["bench", "--robots", "4", "--steps", "10"],
    ];
    for args in cases {
        // another test's process being spawned at the same moment can briefly hold the
        // pipe open (between its fork and exec): try a few times
        let mut code = None;
        for _ in 0..5 {
            let mut c = bin();
            c.current_dir(&d).args(args);
            let out = with_closed_stdout(c);
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!err.contains("panicked"), "{args:?}: {err}");
            code = out.status.code();
            if code == Some(1) {
                assert!(!err.contains("error"), "{args:?}: not quiet: {err}");
                break;
            }
        }
        assert_eq!(code, Some(1), "{args:?}");
    }
}

#[test]
fn bench_resources_have_limits() {
    let d = tmp("bench");
    for (args, needles) in [
        (
            ["--robots", "1000000000", "--steps", "1", "--threads", "1"],
            ["--robots", "1000000000", "limit"],
        ),
        (
            [
                "--robots",
                "4",
                "--steps",
                "18446744073709551615",
                "--threads",
                "1",
            ],
            ["--steps", "18446744073709551615", "limit"],
        ),
        (
            ["--robots", "100000", "--steps", "1000000", "--threads", "1"],
            ["--robots", "--steps", "limit"],
        ),
        (
            ["--robots", "4", "--steps", "10", "--threads", "100000"],
            ["--threads", "100000", "limit"],
        ),
    ] {
        let mut full = vec!["bench"];
        full.extend_from_slice(&args);
        let out = run_within(limited(4096, &full, &d), 60);
        assert_bad_input(&out, &needles);
    }
}

#[test]
fn failed_writes_exit_one_naming_the_file_and_keep_the_previous_file() {
    let d = tmp("writes");
    noisy_log(&d);
    for args in [
        vec!["identify", "log.csv", "--out", "missing/robot.ron"],
        vec![
            "excite",
            "--robot",
            "pioneer3dx-camera",
            "--duration",
            "60",
            "--out",
            "missing/b.csv",
        ],
    ] {
        let out = bin().current_dir(&d).args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.starts_with("error: cannot write missing/"),
            "{args:?}: {err}"
        );
    }
    // a refused identification leaves the robot file that was there
    std::fs::write(d.join("robot.ron"), "previous").unwrap();
    let noise = (0..40).map(|seed| noise_log(seed, 400)).find(|text| {
        std::fs::write(d.join("noise.csv"), text).unwrap();
        let out = bin()
            .current_dir(&d)
            .args(["identify", "noise.csv", "--out", "robot.ron"])
            .output()
            .unwrap();
        out.status.code() == Some(2)
    });
    assert!(noise.is_some());
    assert_eq!(
        std::fs::read_to_string(d.join("robot.ron")).unwrap(),
        "previous"
    );
    // and no temporary file is left behind
    let hidden: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "{hidden:?}");
}

#[test]
fn identify_of_a_long_log_with_a_slow_filter_ends_in_bounded_time() {
    // 200,001 samples and λT = 1e-4: the Newey–West lag alone was 30,000 (hours of work)
    let d = tmp("long");
    let out = run_within(
        {
            let mut c = bin();
            c.current_dir(&d).args(excite_args(&[
                "--duration",
                "20000",
                "--noise",
                "0.005,0.01",
            ]));
            c
        },
        120,
    );
    assert_ok(&out);
    let out = run_within(
        {
            let mut c = bin();
            c.current_dir(&d)
                .args(["identify", "log.csv", "--json", "--lambda", "0.001"]);
            c
        },
        120,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    if out.status.success() {
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(all_finite(&v), "{v}");
    } else {
        assert_eq!(out.status.code(), Some(2), "{err}");
    }
}
