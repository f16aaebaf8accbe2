//! Output that fits large teams (issue 12, point 4): `record: Every(k)` thins
//! `trajectory.csv` without changing `summary.json`, every float written reads back to
//! the same `f64`, and a run's memory does not grow with its duration (the trajectory is
//! streamed, never held).

use formation_scenario::scenario::Record;
use formation_scenario::{Scenario, run_scenario};
use std::path::PathBuf;
mod common;
use common::alloc::{Counting, peak_bytes_during};

#[global_allocator]
static GLOBAL: Counting = Counting;

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-out12-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Runs `sc` into a fresh folder; returns the CSV's lines and summary.json's text.
fn run(sc: &Scenario, name: &str) -> (Vec<String>, String) {
    let d = out_dir(name);
    run_scenario(sc, Some(&d)).unwrap();
    let csv = std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
    let summary = std::fs::read_to_string(d.join("summary.json")).unwrap();
    let _ = std::fs::remove_dir_all(&d);
    (csv.lines().map(str::to_string).collect(), summary)
}

#[test]
fn record_every_k_thins_the_csv_and_keeps_the_summary() {
    let full_sc = Scenario::paper();
    let (full, full_summary) = run(&full_sc, "full");
    let periods = full.len() - 1; // rows after the header
    assert!(periods > 100, "{periods} rows");
    for k in [10u64, 7] {
        let mut sc = Scenario::paper();
        sc.record = Record::Every(k);
        let (thin, summary) = run(&sc, &format!("every{k}"));
        assert_eq!(
            summary, full_summary,
            "the summary does not depend on record"
        );
        let mut expected: Vec<String> = vec![full[0].clone()];
        expected.extend(
            (0..periods)
                .filter(|i| (*i as u64).is_multiple_of(k) || *i == periods - 1)
                .map(|i| full[i + 1].clone()),
        );
        assert_eq!(
            thin, expected,
            "Every({k}): rows 0, k, 2k, ... and the last"
        );
        // The rows are at t = 0, k·T, 2k·T, ..., final.
        let t: Vec<f64> = thin[1..]
            .iter()
            .map(|l| l.split(',').next().unwrap().parse().unwrap())
            .collect();
        let period = full_sc.control_period;
        for (j, t) in t[..t.len() - 1].iter().enumerate() {
            assert!(
                (t - j as f64 * k as f64 * period).abs() < 1e-9,
                "row {j}: t = {t}"
            );
        }
        assert!((t[t.len() - 1] - full_sc.duration).abs() < 1e-9);
    }
}

#[test]
fn record_every_zero_is_refused_naming_the_field() {
    let text = include_str!("../../scenarios/paper.ron");
    let end = text.rfind(')').unwrap();
    let bad = format!("{}    record: Every(0),\n{}", &text[..end], &text[end..]);
    let e = Scenario::from_ron(&bad, "paper.ron")
        .unwrap_err()
        .to_string();
    assert!(e.contains("record") && e.contains("Every(0)"), "{e}");
    let good = format!("{}    record: Every(3),\n{}", &text[..end], &text[end..]);
    let sc = Scenario::from_ron(&good, "paper.ron").unwrap();
    assert_eq!(sc.record, Record::Every(3));
    assert_eq!(Scenario::paper().record, Record::Every(1));
}

#[test]
fn every_field_of_the_paper_run_reads_back_and_is_short() {
    let (csv, summary) = run(&Scenario::paper(), "fields");
    let columns = csv[0].split(',').count();
    for line in &csv[1..] {
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), columns);
        for f in fields {
            let v: f64 = f.parse().unwrap_or_else(|_| panic!("{f} is a number"));
            // Written in the shorter of Rust's shortest plain and exponent forms.
            let shortest = format!("{v}").len().min(format!("{v:e}").len());
            assert!(v.is_nan() || f.len() <= shortest, "{f}");
        }
    }
    let json: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert_eq!(json["scenario"], "paper");
    assert!(json["control_energy"].as_f64().unwrap() > 0.0);
}

#[test]
fn memory_does_not_grow_with_duration() {
    let peak = |duration: f64, name: &str| {
        let mut sc = Scenario::paper();
        sc.duration = duration;
        let d = out_dir(name);
        let (r, peak) = peak_bytes_during(|| run_scenario(&sc, Some(&d)));
        let rows = std::fs::read_to_string(d.join("trajectory.csv"))
            .unwrap()
            .lines()
            .count();
        let _ = std::fs::remove_dir_all(&d);
        r.unwrap();
        (peak, rows)
    };
    let (short, short_rows) = peak(30.0, "mem30");
    let (long, long_rows) = peak(300.0, "mem300");
    assert!(
        long_rows > 9 * short_rows,
        "{long_rows} vs {short_rows} rows"
    );
    // The 10× longer run (10× the CSV bytes) holds no more heap than the short one.
    assert!(
        long <= short + 4096,
        "peak heap {long} B for 300 s vs {short} B for 30 s"
    );
}
