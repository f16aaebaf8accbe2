//! `formation montecarlo --shard I/K` (and the schedulers' variables) and `formation
//! montecarlo merge`: the merged `runs.csv` and `summary.json` are byte for byte those of
//! the same study run in one process, for any K and any order of the shard folders; bad
//! input is a clear error, exit status 2, and leaves no output behind.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Every variable a scheduler sets that `formation montecarlo` reads.
const SCHEDULER_VARS: [&str; 6] = [
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_COUNT",
    "SLURM_ARRAY_TASK_STEP",
    "JOB_COMPLETION_INDEX",
    "AWS_BATCH_JOB_ARRAY_INDEX",
];

/// The binary with none of the schedulers' variables inherited.
fn clean() -> Command {
    let mut c = bin();
    for v in SCHEDULER_VARS {
        c.env_remove(v);
    }
    c
}

const RUNS: &str = "23";
const SEED: &str = "5";

fn study_args(file: &Path, out: &Path) -> Vec<String> {
    vec![
        "--no-plots".into(),
        "montecarlo".into(),
        file.display().to_string(),
        "--runs".into(),
        RUNS.into(),
        "--seed".into(),
        SEED.into(),
        "--threads".into(),
        "2".into(),
        "--out".into(),
        out.display().to_string(),
    ]
}

fn run(mut c: Command) -> Output {
    c.output().unwrap()
}

fn one_process(file: &Path, out: &Path) {
    let mut c = clean();
    c.args(study_args(file, out));
    assert_ok(&run(c));
}

fn shard(file: &Path, out: &Path, i: usize, k: usize) -> Output {
    let mut c = clean();
    c.args(study_args(file, out))
        .arg("--shard")
        .arg(format!("{i}/{k}"));
    run(c)
}

fn merge(out: &Path, dirs: &[PathBuf], plots: bool) -> Output {
    let mut c = clean();
    if !plots {
        c.arg("--no-plots");
    }
    c.args(["montecarlo", "merge"]).arg(out).args(dirs);
    run(c)
}

#[track_caller]
fn same_bytes(a: &Path, b: &Path) {
    let (x, y) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(
        x == y,
        "{} and {} differ ({} and {} bytes)",
        a.display(),
        b.display(),
        x.len(),
        y.len()
    );
}

#[track_caller]
fn same_study(one: &Path, merged: &Path) {
    same_bytes(&one.join("runs.csv"), &merged.join("runs.csv"));
    same_bytes(&one.join("summary.json"), &merged.join("summary.json"));
}

#[test]
fn merged_shards_equal_one_process_for_any_k_and_order() {
    let d = tmp("any-k");
    let file = scenario("paper-uncertain.ron");
    let one = d.join("one");
    one_process(&file, &one);
    let rows = std::fs::read_to_string(one.join("runs.csv")).unwrap();
    assert_eq!(rows.lines().count(), 1 + 23);
    for k in [1usize, 2, 5, 30] {
        let mut dirs = Vec::new();
        // shards run in reverse order, each in its own folder
        for i in (0..k).rev() {
            let dir = d.join(format!("k{k}-s{i}"));
            assert_ok(&shard(&file, &dir, i, k));
            dirs.push(dir);
        }
        // folders given in a scrambled order
        dirs.rotate_left(k / 2);
        let merged = d.join(format!("merged-{k}"));
        let out = merge(&merged, &dirs, false);
        assert_ok(&out);
        same_study(&one, &merged);
        assert!(String::from_utf8_lossy(&out.stdout).contains(&format!("Merged {k} shards")));
    }
}

/// A study with `safety` (its `runs.csv` safety columns and its summary's `safety`
/// counts): the filter on, and off (bodies collide), merge to the one process's bytes.
#[test]
fn a_safety_studys_shards_merge_to_the_one_process_bytes() {
    let d = tmp("safety");
    let on = scenario("swap-uncertain.ron");
    let text = std::fs::read_to_string(&on).unwrap();
    let off = d.join("swap-off.ron");
    std::fs::write(
        &off,
        text.replacen("filter: Cbf((right_hand_bias: 0.3))", "filter: Off", 1),
    )
    .unwrap();
    for (file, name) in [(on, "on"), (off, "off")] {
        let one = d.join(format!("{name}-one"));
        one_process(&file, &one);
        let summary = std::fs::read_to_string(one.join("summary.json")).unwrap();
        assert!(summary.contains("\"runs_with_contact\""), "{summary}");
        for k in [2usize, 5] {
            let dirs: Vec<PathBuf> = (0..k)
                .rev()
                .map(|i| {
                    let dir = d.join(format!("{name}-k{k}-s{i}"));
                    assert_ok(&shard(&file, &dir, i, k));
                    dir
                })
                .collect();
            let merged = d.join(format!("{name}-merged-{k}"));
            assert_ok(&merge(&merged, &dirs, false));
            same_study(&one, &merged);
        }
    }
}

#[test]
fn shards_sharing_a_folder_merge_and_draw_the_same_pictures() {
    let d = tmp("shared");
    let file = scenario("paper-uncertain.ron");
    let one = d.join("one");
    let mut c = clean();
    c.args(study_args(&file, &one).into_iter().skip(1)); // with pictures
    assert_ok(&run(c));
    let shards = d.join("shards");
    for i in 0..3 {
        assert_ok(&shard(&file, &shards, i, 3));
    }
    let merged = d.join("merged");
    assert_ok(&merge(&merged, std::slice::from_ref(&shards), true));
    same_study(&one, &merged);
    // the pictures are drawn from the same statistics and paths
    for f in ["errors_histogram.svg", "paths.svg"] {
        same_bytes(&one.join(f), &merged.join(f));
    }
}

#[test]
fn a_shard_run_twice_gives_identical_files_and_only_its_share() {
    let d = tmp("twice");
    let file = scenario("paper-uncertain.ron");
    let (a, b) = (d.join("a"), d.join("b"));
    assert_ok(&shard(&file, &a, 1, 4));
    assert_ok(&shard(&file, &b, 1, 4));
    let mut names: Vec<String> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    // runs 5..11 are among the first 200, whose paths are kept for paths.svg
    assert_eq!(
        names,
        [
            "shard-0001-of-0004.csv",
            "shard-0001-of-0004.json",
            "shard-0001-of-0004.paths.json"
        ]
    );
    for n in &names {
        same_bytes(&a.join(n), &b.join(n));
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("shard-0001-of-0004.json")).unwrap())
            .unwrap();
    // ⌊23/4⌋ = 5, ⌊46/4⌋ = 11
    assert_eq!(
        (m["first"].as_u64(), m["end"].as_u64()),
        (Some(5), Some(11))
    );
    assert_eq!(m["seed"], 5);
    assert_eq!(m["shard"], 1);
    assert_eq!(m["shards"], 4);
    assert!(m["scenario_hash"].as_str().unwrap().starts_with("fnv1a64:"));
    let rows = std::fs::read_to_string(a.join("shard-0001-of-0004.csv")).unwrap();
    let runs: Vec<&str> = rows
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(runs, ["5", "6", "7", "8", "9", "10"]);
    // no temporary file is left
    assert!(std::fs::read_dir(&a).unwrap().count() == 3);
}

/// The variables of Slurm task `id` of an array `min..min+count`.
fn slurm(c: &mut Command, id: usize, min: usize, count: usize) {
    c.env("SLURM_ARRAY_TASK_ID", id.to_string())
        .env("SLURM_ARRAY_TASK_MIN", min.to_string())
        .env("SLURM_ARRAY_TASK_COUNT", count.to_string());
}

#[test]
fn the_schedulers_variables_pick_the_shard() {
    let d = tmp("env");
    let file = scenario("paper-uncertain.ron");
    let one = d.join("one");
    one_process(&file, &one);
    // Slurm, an array numbered 1..=4
    let slurm_dir = d.join("slurm");
    for id in 1..=4 {
        let mut c = clean();
        c.args(study_args(&file, &slurm_dir));
        slurm(&mut c, id, 1, 4);
        let out = run(c);
        assert_ok(&out);
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(&format!("shard {}/4", id - 1)),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // Kubernetes Indexed Job and AWS Batch array job, with --shards
    for (var, name) in [
        ("JOB_COMPLETION_INDEX", "k8s"),
        ("AWS_BATCH_JOB_ARRAY_INDEX", "aws"),
    ] {
        let dir = d.join(name);
        for i in 0..3 {
            let mut c = clean();
            c.args(study_args(&file, &dir))
                .args(["--shards", "3"])
                .env(var, i.to_string());
            assert_ok(&run(c));
        }
        assert!(dir.join("shard-0002-of-0003.json").exists());
        let merged = d.join(format!("merged-{name}"));
        assert_ok(&merge(&merged, &[dir], false));
        same_study(&one, &merged);
    }
    let merged = d.join("merged-slurm");
    assert_ok(&merge(&merged, &[slurm_dir], false));
    same_study(&one, &merged);
}

#[track_caller]
fn bad(out: &Output, names: &[&str]) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{err}");
    for n in names {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
    err
}

/// Variables set, extra arguments, and what the error must name.
type Case = (
    &'static [(&'static str, &'static str)],
    &'static [&'static str],
    &'static [&'static str],
);

#[test]
fn bad_shards_and_scheduler_variables_exit_2_and_write_nothing() {
    let d = tmp("bad-shard");
    let file = scenario("paper-uncertain.ron");
    let out = d.join("out");
    for (flag, named) in [
        ("3/2", "3/2"),
        ("0/0", "0/0"),
        ("x/2", "x/2"),
        ("1", "\"1\""),
        ("2/2", "2/2"),
    ] {
        let mut c = clean();
        c.args(study_args(&file, &out)).args(["--shard", flag]);
        bad(&run(c), &["--shard", named]);
    }
    let cases: [Case; 6] = [
        (
            &[("JOB_COMPLETION_INDEX", "abc")],
            &["--shards", "2"],
            &["JOB_COMPLETION_INDEX", "abc"],
        ),
        (
            &[("JOB_COMPLETION_INDEX", "2")],
            &[],
            &["JOB_COMPLETION_INDEX", "--shards"],
        ),
        (
            &[("JOB_COMPLETION_INDEX", "2")],
            &["--shards", "2"],
            &["2/2"],
        ),
        (
            &[("AWS_BATCH_JOB_ARRAY_INDEX", "-1")],
            &["--shards", "2"],
            &["AWS_BATCH_JOB_ARRAY_INDEX", "-1"],
        ),
        (
            &[("SLURM_ARRAY_TASK_ID", "3"), ("SLURM_ARRAY_TASK_MIN", "0")],
            &[],
            &["SLURM_ARRAY_TASK_COUNT"],
        ),
        (
            &[],
            &["--shards", "4"],
            &["--shards", "needs a shard index"],
        ),
    ];
    for (vars, args, named) in cases {
        let mut c = clean();
        c.args(study_args(&file, &out)).args(args);
        for (k, v) in vars {
            c.env(k, v);
        }
        bad(&run(c), named);
    }
    let mut c = clean();
    c.args(study_args(&file, &out))
        .args(["--shard", "0/2", "--shards", "2"]);
    bad(&run(c), &["--shards"]);
    assert!(!out.exists(), "a bad option left {}", out.display());
}

#[test]
fn merge_refuses_incomplete_duplicated_or_mixed_shards() {
    let d = tmp("bad-merge");
    let file = scenario("paper-uncertain.ron");
    let s: Vec<PathBuf> = (0..3).map(|i| d.join(format!("s{i}"))).collect();
    for (i, dir) in s.iter().enumerate() {
        assert_ok(&shard(&file, dir, i, 3));
    }
    let out = d.join("out");
    bad(
        &merge(&out, &[s[0].clone(), s[2].clone()], false),
        &["shard 1/3", "missing"],
    );
    bad(
        &merge(
            &out,
            &[s[0].clone(), s[1].clone(), s[2].clone(), s[1].clone()],
            false,
        ),
        &["shard 1/3", "twice"],
    );
    // a shard of another seed
    let other = d.join("other");
    let mut c = clean();
    let mut args = study_args(&file, &other);
    args[6] = "6".into();
    c.args(args).args(["--shard", "1/3"]);
    assert_ok(&run(c));
    bad(
        &merge(&out, &[s[0].clone(), other.clone(), s[2].clone()], false),
        &["different studies", "seed", "shard-0001-of-0003.json"],
    );
    // a shard of another scenario (same name, other text)
    let text = std::fs::read_to_string(&file)
        .unwrap()
        .replace("initial_position: 0.2", "initial_position: 0.1");
    let edited = d.join("edited.ron");
    std::fs::write(&edited, text).unwrap();
    let changed = d.join("changed");
    assert_ok(&shard(&edited, &changed, 2, 3));
    bad(
        &merge(&out, &[s[0].clone(), s[1].clone(), changed], false),
        &["different studies", "scenario_hash"],
    );
    // a row file that is not the one its manifest was written with
    let tampered = d.join("tampered");
    std::fs::create_dir_all(&tampered).unwrap();
    for n in [
        "shard-0001-of-0003.json",
        "shard-0001-of-0003.csv",
        "shard-0001-of-0003.paths.json",
    ] {
        std::fs::copy(s[1].join(n), tampered.join(n)).unwrap();
    }
    let csv = tampered.join("shard-0001-of-0003.csv");
    let t = std::fs::read_to_string(&csv).unwrap();
    std::fs::write(&csv, t.replacen("true", "false", 1)).unwrap();
    bad(
        &merge(&out, &[s[0].clone(), tampered, s[2].clone()], false),
        &["shard-0001-of-0003.csv", "not the one"],
    );
    // a folder without shards, a folder that does not exist
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    bad(&merge(&out, &[empty], false), &["no shard manifest"]);
    bad(&merge(&out, &[d.join("nowhere")], false), &["nowhere"]);
    assert!(!out.exists(), "a refused merge left {}", out.display());
}

#[test]
fn a_preempted_shard_leaves_no_half_file_and_keeps_the_previous_ones() {
    use std::os::unix::process::CommandExt as _;
    use std::time::{Duration, Instant};
    let d = tmp("preempt");
    let file = scenario("paper-uncertain.ron");
    let out = d.join("shards");
    // a finished shard (a short study), then the same shard of a long one, pre-empted
    let mut c = clean();
    c.args(["--no-plots", "montecarlo"])
        .arg(&file)
        .args(["--runs", "4", "--shard", "0/2", "--out"])
        .arg(&out);
    assert_ok(&run(c));
    let names = [
        "shard-0000-of-0002.csv",
        "shard-0000-of-0002.json",
        "shard-0000-of-0002.paths.json",
    ];
    let before: Vec<Vec<u8>> = names
        .iter()
        .map(|n| std::fs::read(out.join(n)).unwrap())
        .collect();
    let mut c = clean();
    c.args(["--no-plots", "montecarlo"])
        .arg(&file)
        .args([
            "--runs",
            "4000",
            "--threads",
            "1",
            "--shard",
            "0/2",
            "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    // SAFETY: only async-signal-safe calls (signal) between fork and exec.
    unsafe {
        c.pre_exec(|| {
            libc::signal(libc::SIGTERM, libc::SIG_DFL);
            Ok(())
        });
    }
    let child = c.spawn().unwrap();
    // wait until it is writing its rows (a temporary file beside the old ones)
    let writing = || {
        std::fs::read_dir(&out).unwrap().any(|e| {
            let n = e.unwrap().file_name();
            n.to_string_lossy()
                .starts_with(".shard-0000-of-0002.csv.tmp-")
        })
    };
    let start = Instant::now();
    while !writing() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the shard never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let r = child.wait_with_output().unwrap();
    assert_eq!(
        r.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(String::from_utf8_lossy(&r.stderr).contains("no shard file was written"));
    let mut left: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, names, "a pre-empted shard left files behind");
    for (n, b) in names.iter().zip(&before) {
        assert!(
            std::fs::read(out.join(n)).unwrap() == *b,
            "{n} was changed by the pre-empted shard"
        );
    }
}
