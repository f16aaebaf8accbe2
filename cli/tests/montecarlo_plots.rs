//! Pictures of a Monte Carlo study: `errors_histogram` and `paths` are valid
//! SVG and PNG of the stated size, the histogram counts match an independent reading of
//! `runs.csv`, the recorded paths are the runs' own trajectories decimated, recording
//! them changes no result, and `--no-plots` skips the pictures.

mod common;

use common::outputs::{Csv, check_image, range};
use common::{assert_ok, bin, root, tmp};
use formation_plot::montecarlo::{HISTOGRAM_SIZE, PATHS_SIZE, plot_montecarlo};
use formation_scenario::Scenario;
use formation_scenario::montecarlo::{
    NoProgress, PATH_POINTS, randomized, run_all, run_all_paths, summarize,
};
use formation_scenario::run::run_scenario;

fn base() -> Scenario {
    let mut sc = Scenario::load(&root().join("scenarios/paper-uncertain.ron")).unwrap();
    sc.duration = 8.0;
    sc.settle_time = 4.0;
    sc
}

/// `runs.csv` read as text: header and string cells.
fn runs_csv(path: &std::path::Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

#[test]
fn cli_writes_both_pictures_and_no_plots_skips_them() {
    let dir = tmp("mc-plots");
    let out = bin()
        .arg("montecarlo")
        .arg(root().join("scenarios/paper-uncertain.ron"))
        .args(["--runs", "12", "--seed", "5", "--threads", "2", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_ok(&out);
    for (name, size) in [("errors_histogram", HISTOGRAM_SIZE), ("paths", PATHS_SIZE)] {
        check_image(&dir, name, size);
    }
    let svg = std::fs::read_to_string(dir.join("errors_histogram.svg")).unwrap();
    assert!(svg.contains("ultimate bound (37)"), "bound not marked");

    let quiet = tmp("mc-noplots");
    let out = bin()
        .arg("--no-plots")
        .arg("montecarlo")
        .arg(root().join("scenarios/paper-uncertain.ron"))
        .args(["--runs", "3", "--out"])
        .arg(&quiet)
        .output()
        .unwrap();
    assert_ok(&out);
    assert!(quiet.join("runs.csv").exists());
    for f in [
        "errors_histogram.svg",
        "errors_histogram.png",
        "paths.svg",
        "paths.png",
    ] {
        assert!(!quiet.join(f).exists(), "{f} written despite --no-plots");
    }
}

#[test]
fn histogram_counts_match_runs_csv() {
    let sc = base();
    let (res, bound) = run_all_paths(&sc, 25, Some(2), 11, &NoProgress, true).unwrap();
    let summary = summarize(&sc, 11, &res, bound);
    let dir = tmp("mc-hist");
    formation_scenario::montecarlo::write_outputs(&dir, &res, &summary).unwrap();
    let figs = plot_montecarlo(&dir, &sc, &res, &summary).unwrap();
    let (header, rows) = runs_csv(&dir.join("runs.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let done: Vec<&Vec<String>> = rows
        .iter()
        .filter(|r| r[col("completed")] == "true")
        .collect();
    assert!(!done.is_empty());
    // The norm plus one histogram per formation component.
    let m = res[0].summary.states.len();
    assert_eq!(figs.histograms.len(), 1 + m);
    assert_eq!(figs.histograms[0].column, "max_error_norm_after_settle");
    for h in &figs.histograms {
        let v: Vec<f64> = done
            .iter()
            .map(|r| r[col(&h.column)].parse().unwrap())
            .collect();
        let (lo, hi) = range(&v);
        let (e0, e1) = (h.edges[0], h.edges[h.edges.len() - 1]);
        assert_eq!(h.counts.iter().sum::<usize>(), done.len(), "{}", h.column);
        assert!(
            e0 <= lo && hi <= e1,
            "{}: data {lo}..{hi} outside bins {e0}..{e1}",
            h.column
        );
        assert_eq!(h.edges.len(), h.counts.len() + 1);
        // Independent count: value in [edge_b, edge_b+1), the last bin closed.
        let nb = h.counts.len();
        for b in 0..nb {
            let n = v
                .iter()
                .filter(|&&x| x >= h.edges[b] && (x < h.edges[b + 1] || (b == nb - 1 && x <= e1)))
                .count();
            assert_eq!(n, h.counts[b], "{} bin {b}", h.column);
        }
        // The panel's range covers the data and, on the norm panel, the bound if shown.
        let p = figs
            .histogram
            .panels
            .iter()
            .find(|p| p.title == h.panel)
            .unwrap();
        assert!(p.x_range.0 <= e0 && p.x_range.1 >= e1);
        let top = *h.counts.iter().max().unwrap() as f64;
        assert!(p.y_range.1 >= top);
    }
    // Lengths and angles are on separate panels.
    let panel_of = |k: usize| {
        &figs
            .histograms
            .iter()
            .find(|h| h.column == format!("z{k}_max_abs_error_after_settle"))
            .unwrap()
            .panel
    };
    for (k, s) in res[0].summary.states.iter().enumerate() {
        let p = panel_of(k + 1);
        assert!(
            p.contains(&format!("[{}]", s.unit)),
            "{} [{}] on {p}",
            s.name,
            s.unit
        );
    }
    assert_eq!(figs.runs_drawn, 25);
    let paths = &figs.paths.panels[0];
    let total: usize = res
        .iter()
        .map(|r| r.path.as_ref().unwrap().h[0].len())
        .sum();
    assert_eq!(paths.series[0].points, total);
    // Equal aspect: as many pixels per metre along x as along y.
    let sx = (paths.pixel_max.0 - paths.pixel_min.0) as f64 / (paths.x_range.1 - paths.x_range.0);
    let sy = (paths.pixel_min.1 - paths.pixel_max.1) as f64 / (paths.y_range.1 - paths.y_range.0);
    assert!((sx / sy - 1.0).abs() < 0.02, "aspect {sx} vs {sy} px/m");
}

#[test]
fn recorded_paths_are_the_runs_trajectories_decimated_and_change_nothing() {
    let mut sc = base();
    sc.control_period = 0.01; // 801 periods: more than PATH_POINTS, so decimated
    let (plain, b0) = run_all(&sc, 6, Some(1), 3, &NoProgress).unwrap();
    let (with, b1) = run_all_paths(&sc, 6, Some(2), 3, &NoProgress, true).unwrap();
    assert_eq!(b0, b1);
    for (a, b) in plain.iter().zip(&with) {
        assert!(a.path.is_none());
        assert_eq!(
            a.summary, b.summary,
            "run {}: recording changed the result",
            a.run
        );
    }
    for r in [0usize, 4] {
        let dir = tmp(&format!("mc-path-{r}"));
        let _ = run_scenario(&randomized(&sc, 3, r).unwrap(), Some(&dir));
        let csv = Csv::read(&dir.join("trajectory.csv"));
        let t = csv.col("t");
        let p = with[r].path.as_ref().unwrap();
        assert!(p.t.len() <= PATH_POINTS && p.t.len() >= 2);
        assert_eq!(p.t[0], t[0]);
        assert_eq!(*p.t.last().unwrap(), *t.last().unwrap(), "last sample kept");
        let stride = t.iter().position(|&v| v == p.t[1]).unwrap();
        assert!(
            t.len() > PATH_POINTS && stride > 1,
            "decimation not exercised"
        );
        for (j, &tj) in p.t.iter().enumerate() {
            let row = if j + 1 == p.t.len() {
                t.len() - 1
            } else {
                j * stride
            };
            assert_eq!(tj, t[row]);
            for i in 0..p.h.len() {
                let (x, y) = (
                    csv.col(&format!("x{}", i + 1)),
                    csv.col(&format!("y{}", i + 1)),
                );
                assert_eq!(p.h[i][j], (x[row], y[row]), "run {r} robot {i} sample {j}");
            }
            for k in 0..p.z1_desired[j].len() {
                assert_eq!(p.z1_desired[j][k], csv.col(&format!("z{}_des", k + 1))[row]);
            }
        }
    }
}
