//! The job files of docs/cluster/, run as far as this machine allows: the Slurm batch
//! script once per array task in separate processes with the `SLURM_*` variables Slurm
//! would set, then its merge script; the Kubernetes Indexed Job's container command once
//! per index with `JOB_COMPLETION_INDEX`, then the merge Job's. Either way the merged
//! `runs.csv`, `summary.json` and `sweep.csv` must be byte for byte those of the study
//! run in one process.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};

/// Runs per grid point in these tests (the job files ask for 1000).
const RUNS: &str = "2";

fn cluster(path: &str) -> PathBuf {
    root().join("docs/cluster").join(path)
}

fn clean(mut c: Command) -> Command {
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_STEP",
        "SLURM_CPUS_PER_TASK",
        "JOB_COMPLETION_INDEX",
        "AWS_BATCH_JOB_ARRAY_INDEX",
    ] {
        c.env_remove(v);
    }
    c
}

/// The one-process study of `scenarios/paper-sweep.ron` with `RUNS` runs and seed 0.
fn one_process(out: &Path) {
    let o = clean(bin())
        .current_dir(root())
        .args(["--no-plots", "montecarlo", "scenarios/paper-sweep.ron"])
        .args(["--runs", RUNS, "--seed", "0", "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert_ok(&o);
}

#[track_caller]
fn same_study(one: &Path, merged: &Path) {
    for f in ["runs.csv", "summary.json", "sweep.csv"] {
        let (a, b) = (
            std::fs::read(one.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
        );
        assert!(
            a == b,
            "{f} of the merge differs from the one-process study's"
        );
    }
    for f in ["sweep.svg", "errors_histogram.svg", "paths.svg"] {
        assert!(merged.join(f).exists(), "the merge drew no {f}");
    }
}

fn wait_all(children: Vec<(String, Child)>) {
    for (what, c) in children {
        let o = c.wait_with_output().unwrap();
        assert!(
            o.status.success(),
            "{what}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

/// `(min, max)` of the script's `#SBATCH --array=MIN-MAX`.
fn slurm_array(script: &str) -> (usize, usize) {
    let line = script
        .lines()
        .find_map(|l| l.strip_prefix("#SBATCH --array="))
        .expect("the script has an #SBATCH --array line");
    let (a, b) = line.trim().split_once('-').unwrap();
    (a.parse().unwrap(), b.parse().unwrap())
}

#[test]
fn the_slurm_array_script_run_per_task_merges_to_the_one_process_study() {
    let d = tmp("slurm");
    let one = d.join("one");
    one_process(&one);
    let script = cluster("slurm/paper-sweep.sbatch");
    let (min, max) = slurm_array(&std::fs::read_to_string(&script).unwrap());
    assert!(max > min, "an array of one task tests nothing");
    let out = d.join("study");
    let env = |c: &mut Command| {
        c.current_dir(root())
            .env("FORMATION", exe())
            .env("RUNS", RUNS)
            .env("OUT", &out);
    };
    // every task as Slurm starts it: its own process, the array's variables set
    let tasks: Vec<(String, Child)> = (min..=max)
        .map(|id| {
            let mut c = clean(Command::new("bash"));
            c.arg(&script);
            env(&mut c);
            c.env("SLURM_ARRAY_TASK_ID", id.to_string())
                .env("SLURM_ARRAY_TASK_MIN", min.to_string())
                .env("SLURM_ARRAY_TASK_COUNT", (max - min + 1).to_string())
                .env("SLURM_CPUS_PER_TASK", "1")
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped());
            (format!("task {id}"), c.spawn().unwrap())
        })
        .collect();
    wait_all(tasks);
    let shards = std::fs::read_dir(out.join("shards"))
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name();
            let n = n.to_string_lossy();
            n.ends_with(".json") && !n.ends_with(".paths.json")
        })
        .count();
    assert_eq!(shards, max - min + 1);
    let mut merge = clean(Command::new("bash"));
    merge.arg(cluster("slurm/paper-sweep-merge.sbatch"));
    env(&mut merge);
    let o = merge.output().unwrap();
    assert_ok(&o);
    same_study(&one, &out);
    // a task run again (a retry) rewrites the same bytes, and the merge still agrees
    let again = std::fs::read(out.join("shards/shard-0003-of-0008.csv")).unwrap();
    let mut c = clean(Command::new("bash"));
    c.arg(&script);
    env(&mut c);
    c.env("SLURM_ARRAY_TASK_ID", (min + 3).to_string())
        .env("SLURM_ARRAY_TASK_MIN", min.to_string())
        .env("SLURM_ARRAY_TASK_COUNT", (max - min + 1).to_string());
    assert_ok(&c.output().unwrap());
    assert_eq!(
        again,
        std::fs::read(out.join("shards/shard-0003-of-0008.csv")).unwrap()
    );
}

/// The value of the first `key: value` line of a manifest.
fn field<'a>(yaml: &'a str, key: &str) -> &'a str {
    yaml.lines()
        .find_map(|l| l.trim().strip_prefix(&format!("{key}:")))
        .unwrap_or_else(|| panic!("no {key}: in the manifest"))
        .trim()
}

/// The container's `command:` (a YAML flow sequence of quoted strings, which is JSON),
/// with the image's paths mapped to this machine's: the binary, the scenarios and the
/// shared volume; `--runs` lowered to `RUNS`.
fn command(yaml: &str, data: &Path) -> Vec<String> {
    let cmd: Vec<String> = serde_json::from_str(field(yaml, "command")).unwrap();
    let scenarios = root().join("scenarios");
    let mut out: Vec<String> = cmd
        .iter()
        .map(|a| {
            a.replace("/opt/formation/scenarios", &scenarios.display().to_string())
                .replace("/data", &data.display().to_string())
        })
        .collect();
    assert_eq!(out[0], "formation");
    out[0] = exe().to_string();
    if let Some(k) = out.iter().position(|a| a == "--runs") {
        out[k + 1] = RUNS.into();
    }
    out
}

#[test]
fn the_kubernetes_indexed_job_run_per_index_merges_to_the_one_process_study() {
    let d = tmp("k8s");
    let one = d.join("one");
    one_process(&one);
    let shards = std::fs::read_to_string(cluster("kubernetes/paper-sweep-shards.yaml")).unwrap();
    assert_eq!(field(&shards, "completionMode"), "Indexed");
    let k: usize = field(&shards, "completions").parse().unwrap();
    let data = d.join("data");
    let cmd = command(&shards, &data);
    let at = cmd.iter().position(|a| a == "--shards").unwrap();
    assert_eq!(
        cmd[at + 1],
        k.to_string(),
        "--shards must equal completions"
    );
    assert_eq!(
        cmd[cmd.iter().position(|a| a == "--seed").unwrap() + 1],
        "0"
    );
    let pods: Vec<(String, Child)> = (0..k)
        .map(|i| {
            let mut c = clean(Command::new(&cmd[0]));
            c.args(&cmd[1..])
                .env("JOB_COMPLETION_INDEX", i.to_string())
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped());
            (format!("pod {i}"), c.spawn().unwrap())
        })
        .collect();
    wait_all(pods);
    let merge = std::fs::read_to_string(cluster("kubernetes/paper-sweep-merge.yaml")).unwrap();
    let mcmd = command(&merge, &data);
    let o = clean(Command::new(&mcmd[0]))
        .args(&mcmd[1..])
        .output()
        .unwrap();
    assert_ok(&o);
    same_study(&one, &data.join("paper-sweep"));
    // the merge with one pod's files missing is refused, and writes nothing
    let missing = d.join("missing");
    std::fs::create_dir_all(&missing).unwrap();
    for e in std::fs::read_dir(data.join("paper-sweep/shards")).unwrap() {
        let e = e.unwrap();
        if !e.file_name().to_string_lossy().starts_with("shard-0005-") {
            std::fs::copy(e.path(), missing.join(e.file_name())).unwrap();
        }
    }
    let refused = d.join("refused");
    let o = clean(bin())
        .args(["montecarlo", "merge"])
        .arg(&refused)
        .arg(&missing)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("shard 5/8"));
    assert!(!refused.exists());
}
