//! The `safety` part of a Monte Carlo study's `summary.json` and printout: the counts of
//! runs with a body contact, an obstacle contact, a deadlock, slack, and of the runs
//! that did not complete, and the spread of each run's smallest clearances, recomputed
//! here from `runs.csv` (the per-run measures) by an independent reading; a study without
//! `safety` has none of it.

mod common;
use common::*;
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// `runs.csv` as one map of column to cell per run (no quoted fields in it).
fn rows(dir: &Path) -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    let mut lines = text.lines();
    let h: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), h.len(), "{l}");
            h.iter()
                .zip(cells)
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

/// Runs the study of `file` and returns its folder and printout.
fn study(file: &Path, name: &str, runs: usize) -> (PathBuf, String) {
    let dir = tmp(name);
    let out = bin()
        .args(["--no-plots", "montecarlo", "--threads", "2", "--seed", "3"])
        .args(["--runs", &runs.to_string(), "--out"])
        .arg(&dir)
        .arg(file)
        .output()
        .unwrap();
    assert_ok(&out);
    (dir, String::from_utf8(out.stdout).unwrap())
}

/// The k-th smallest (1-based) of `sorted`, k = ⌈q n⌉ clamped to 1..=n.
fn nearest_rank(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    let k = ((q * n as f64).ceil() as usize).clamp(1, n);
    sorted[k - 1]
}

/// Checks `summary.json`'s `safety` against the counts and spreads of `runs.csv`;
/// returns the counts (contact, obstacle contact, deadlock, slack, not completed).
fn check_counts(dir: &Path, stdout: &str) -> [usize; 5] {
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let g = &summary["safety"];
    let rows = rows(dir);
    let number = |r: &HashMap<String, String>, c: &str| -> Option<f64> {
        let t = &r[c];
        (!t.is_empty()).then(|| t.parse().unwrap())
    };
    let count = |f: &dyn Fn(&HashMap<String, String>) -> bool| rows.iter().filter(|r| f(r)).count();
    let contact = count(&|r| number(r, "min_body_distance").is_some_and(|d| d < 0.0));
    let obstacle = count(&|r| number(r, "min_obstacle_clearance").is_some_and(|d| d < 0.0));
    let deadlock = count(&|r| number(r, "deadlocks").is_some_and(|d| d > 0.0));
    let slack = count(&|r| number(r, "max_slack").is_some_and(|s| s > 0.0));
    let incomplete = count(&|r| r["completed"] != "true");
    let measured = count(&|r| !r["collision"].is_empty());
    // the collision flag is the contact of the distance
    for r in &rows {
        if let Some(d) = number(r, "min_body_distance") {
            assert_eq!(r["collision"] == "true", d < 0.0, "{r:?}");
        }
    }
    for (key, want) in [
        ("runs_measured", measured),
        ("runs_with_contact", contact),
        ("runs_with_obstacle_contact", obstacle),
        ("runs_with_deadlock", deadlock),
        ("runs_with_slack", slack),
        ("runs_not_completed", incomplete),
    ] {
        assert_eq!(g[key].as_u64(), Some(want as u64), "{key}: {g:#}");
    }
    for (column, key) in [
        ("min_body_distance", "min_body_distance"),
        ("min_obstacle_clearance", "min_obstacle_clearance"),
    ] {
        let mut v: Vec<f64> = rows.iter().filter_map(|r| number(r, column)).collect();
        if v.is_empty() {
            assert!(g[key].is_null(), "{key}: {g:#}");
            continue;
        }
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            (v[n / 2 - 1] + v[n / 2]) / 2.0
        };
        for (stat, want) in [
            ("min", v[0]),
            ("p5", nearest_rank(&v, 0.05)),
            ("median", median),
            ("p95", nearest_rank(&v, 0.95)),
            ("max", v[n - 1]),
        ] {
            assert_eq!(g[key][stat].as_f64(), Some(want), "{key}.{stat}: {g:#}");
        }
    }
    let line = format!(
        "safety ({measured} runs measured): {contact} with a body contact, {obstacle} with an obstacle contact, {deadlock} deadlocked, {slack} used slack; {incomplete} did not complete"
    );
    assert!(stdout.contains(&line), "{line}\n{stdout}");
    assert_eq!(
        summary["completed"].as_u64().unwrap() as usize + incomplete,
        rows.len()
    );
    [contact, obstacle, deadlock, slack, incomplete]
}

/// `text` with `from` replaced by `to` (which must occur), written as `name` in a fresh
/// folder.
fn variant(text: &str, from: &str, to: &str, name: &str) -> PathBuf {
    assert!(text.contains(from), "{from}");
    let dir = tmp(&format!("variant-{name}"));
    let file = dir.join(name);
    std::fs::write(&file, text.replacen(from, to, 1)).unwrap();
    file
}

#[test]
fn the_swaps_counts_are_those_of_its_runs() {
    let swap = std::fs::read_to_string(scenario("swap-uncertain.ron")).unwrap();
    // the filter on: the robots pass each other
    let (dir, stdout) = study(&scenario("swap-uncertain.ron"), "mcs-swap-on", 12);
    let [contact, ..] = check_counts(&dir, &stdout);
    assert_eq!(contact, 0);
    // off: the bodies collide (the counts are not all zero)
    let off = variant(
        &swap,
        "filter: Cbf((right_hand_bias: 0.5, robust_margin: 0.1, robust_speed_gain: 0.5))",
        "filter: Off",
        "swap-off.ron",
    );
    let (dir, stdout) = study(&off, "mcs-swap-off", 12);
    let [contact, _, deadlock, slack, _] = check_counts(&dir, &stdout);
    assert!(contact > 0, "{stdout}");
    assert_eq!((deadlock, slack), (0, 0), "no filter, no deadlock or slack");
}

#[test]
fn an_obstacle_studys_counts_are_those_of_its_runs() {
    let text = std::fs::read_to_string(scenario("paper-obstacle.ron")).unwrap();
    // the paper's pair past the disc, drawn starts, once with the filter and once without
    let drawn = text.replacen("dt: 0.001", "dt: 0.01", 1).replacen(
        "    control_mode: Sampled,",
        "    control_mode: Sampled,\n    montecarlo: Some((initial_position: 0.3, initial_heading: 0.3)),",
        1,
    );
    for (filter, name) in [
        ("filter: Cbf((right_hand_bias: 0.3))", "obstacle-on.ron"),
        ("filter: Off", "obstacle-off.ron"),
    ] {
        let file = variant(&drawn, "filter: Cbf((right_hand_bias: 0.3))", filter, name);
        let (dir, stdout) = study(&file, &format!("mcs-{name}"), 9);
        let [_, obstacle, ..] = check_counts(&dir, &stdout);
        if filter == "filter: Off" {
            assert!(obstacle > 0, "{stdout}");
        } else {
            assert_eq!(obstacle, 0, "{stdout}");
        }
    }
}

#[test]
fn a_study_without_safety_has_no_safety_part() {
    let (dir, stdout) = study(&scenario("paper-uncertain.ron"), "mcs-none", 3);
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(!text.contains("safety"), "{text}");
    // (the folder's name, printed at the end, has the word in it)
    assert!(!stdout.contains("safety ("), "{stdout}");
    assert!(!stdout.contains("clearance"), "{stdout}");
    let last_keys: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("  \""))
        .map(|l| l.trim().split('"').nth(1).unwrap())
        .collect();
    assert_eq!(last_keys.last(), Some(&"interrupted"), "{text}");
}
