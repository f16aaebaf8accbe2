//! Monte Carlo: reproducible bit for bit for a seed, whatever the thread count; runs are
//! really randomized; the summary statistics follow their definitions.

use formation_scenario::Scenario;
use formation_scenario::montecarlo::{
    NoProgress, Stats, randomized, run_all, summarize, write_outputs,
};

fn base() -> Scenario {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut sc = Scenario::load(&root.join("paper-uncertain.ron")).unwrap();
    sc.duration = 8.0;
    sc.settle_time = 4.0;
    sc
}

fn outputs(threads: usize, seed: u64, tag: &str) -> (Vec<u8>, Vec<u8>) {
    let sc = base();
    let (res, bound) = run_all(&sc, 12, Some(threads), seed, &NoProgress).unwrap();
    assert_eq!(
        res.iter().map(|r| r.run).collect::<Vec<_>>(),
        (0..12).collect::<Vec<_>>()
    );
    let summary = summarize(&sc, seed, &res, bound);
    let dir = std::env::temp_dir().join(format!(
        "formation-montecarlo-{tag}-{threads}-{}",
        std::process::id()
    ));
    write_outputs(&dir, &res, &summary).unwrap();
    let out = (
        std::fs::read(dir.join("runs.csv")).unwrap(),
        std::fs::read(dir.join("summary.json")).unwrap(),
    );
    std::fs::remove_dir_all(&dir).ok();
    out
}

#[test]
fn reproducible_bit_for_bit_across_thread_counts() {
    let one = outputs(1, 42, "a");
    let three = outputs(3, 42, "a");
    assert_eq!(one.0, three.0, "runs.csv differs between 1 and 3 threads");
    assert_eq!(one.1, three.1, "summary.json differs");
    let again = outputs(2, 42, "b");
    assert_eq!(one.0, again.0);
    let other = outputs(2, 43, "c");
    assert_ne!(one.0, other.0, "another seed gives other draws");
    let text = String::from_utf8(one.0).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows.len(), 13);
    assert!(rows[0].starts_with("run,seed,completed,left_domain,saturated_commands,"));
    // the runs differ from one another (the draws act)
    let finals: Vec<&str> = rows[1..]
        .iter()
        .map(|r| r.split(',').nth(5).unwrap())
        .collect();
    let mut uniq = finals.clone();
    uniq.sort();
    uniq.dedup();
    assert_eq!(uniq.len(), finals.len(), "{finals:?}");
}

#[test]
fn draws_stay_in_the_stated_ranges() {
    let sc = base();
    let mc = sc.montecarlo.unwrap();
    let nominal: Vec<_> = (0..2).map(|i| sc.unicycle(i).unwrap().theta().0).collect();
    let plant0 = sc.plant_robots().unwrap().unwrap();
    for r in 0..50 {
        let c = randomized(&sc, 9, r).unwrap();
        for (a, b) in c.robots.iter().zip(&sc.robots) {
            assert!((a.initial.x - b.initial.x).abs() <= mc.initial_position);
            assert!((a.initial.y - b.initial.y).abs() <= mc.initial_position);
            assert!((a.initial.psi - b.initial.psi).abs() <= mc.initial_heading);
        }
        let plant = c.plant_robots().unwrap().unwrap();
        for i in 0..2 {
            // the controller keeps the nominal θ; the plant's is within ±20 % of the
            // scenario's own plant
            assert_eq!(c.unicycle(i).unwrap().theta().0, nominal[i]);
            let (p, p0) = (plant[i].theta().0, plant0[i].theta().0);
            for k in 0..6 {
                assert!((p[k] - p0[k]).abs() <= mc.theta_relative * p0[k].abs() + 1e-15);
            }
        }
        assert_eq!(
            c.uncertainty.as_ref().unwrap().seed,
            formation_scenario::montecarlo::run_seed(9, r)
        );
    }
}

#[test]
fn stats_follow_their_definitions() {
    let v: Vec<f64> = (1..=20).map(f64::from).rev().collect();
    let s = Stats::of(&v).unwrap();
    assert_eq!((s.median, s.p95, s.max), (10.5, 19.0, 20.0));
    let s = Stats::of(&[3.0, 1.0, 2.0]).unwrap();
    assert_eq!((s.median, s.p95, s.max), (2.0, 3.0, 3.0));
    assert!(Stats::of(&[]).is_none());
}

#[test]
fn bad_options_are_errors() {
    let sc = base();
    let dir = std::env::temp_dir().join("formation-montecarlo-bad");
    assert!(formation_scenario::montecarlo::montecarlo(&sc, 0, None, 0, &dir).is_err());
    assert!(formation_scenario::montecarlo::montecarlo(&sc, 3, Some(0), 0, &dir).is_err());
}
