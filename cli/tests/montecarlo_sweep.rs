//! `formation montecarlo` on a scenario with `sweep`: each grid point is the plain study
//! of its own scenario, `sweep.csv` and the summary's `sweep` are the statistics of the
//! rows of `runs.csv`, shards of a sweep merge byte for byte, and a bad sweep is an
//! error naming the field, exit status 2, with no output.

mod common;
use common::outputs::check_image;
use common::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn clean() -> Command {
    let mut c = bin();
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_STEP",
        "JOB_COMPLETION_INDEX",
        "AWS_BATCH_JOB_ARRAY_INDEX",
    ] {
        c.env_remove(v);
    }
    c
}

fn study(file: &Path, runs: usize, out: &Path, extra: &[&str]) -> Output {
    clean()
        .arg("--no-plots")
        .arg("montecarlo")
        .arg(file)
        .args(["--runs", &runs.to_string(), "--seed", "3", "--threads", "2"])
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// A CSV as a header and rows of fields.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let split = |l: &str| l.split(',').map(String::from).collect::<Vec<_>>();
    let header = split(lines.next().unwrap());
    (header, lines.map(split).collect())
}

fn col(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

#[test]
fn a_grid_point_is_the_plain_study_of_its_own_scenario() {
    let d = tmp("point");
    let sweep = d.join("sweep");
    assert_ok(&study(&scenario("paper-sweep.ron"), 4, &sweep, &[]));
    // grid point 7 = gain_scale 2 (index 2) × control_period 0.1 (index 1): 2·3 + 1
    let text = std::fs::read_to_string(scenario("paper-sweep.ron")).unwrap();
    let cut = text.find("    sweep: Some((").unwrap();
    let plain = text[..cut].to_string() + ")\n";
    let plain = plain
        .replace(
            "k1: Diagonal([0.36, 0.25, 0.25, 0.25])",
            "k1: Diagonal([0.72, 0.5, 0.5, 0.5])",
        )
        .replace(
            "k2: Diagonal([1.2, 1.0, 1.0, 1.0])",
            "k2: Diagonal([2.4, 2.0, 2.0, 2.0])",
        );
    assert!(plain.contains("0.72") && plain.contains("control_period: 0.1,"));
    let file = d.join("point7.ron");
    std::fs::write(&file, plain).unwrap();
    let one = d.join("one");
    assert_ok(&study(&file, 4, &one, &[]));
    let (h, rows) = read_csv(&sweep.join("runs.csv"));
    let (h1, rows1) = read_csv(&one.join("runs.csv"));
    assert_eq!(h.last().unwrap(), "point");
    assert_eq!(h[..h.len() - 1], h1[..]);
    assert_eq!(rows.len(), 9 * 4);
    let p = col(&h, "point");
    let mine: Vec<Vec<String>> = rows
        .iter()
        .filter(|r| r[p] == "7")
        .map(|r| r[..r.len() - 1].to_vec())
        .collect();
    assert_eq!(mine, rows1, "point 7's rows differ from its own study's");
    // the same draws at every point (common random numbers): the seeds repeat
    let s = col(&h, "seed");
    assert_eq!(rows[0][s], rows[4][s]);
    assert_eq!(rows[1][s], rows1[1][s]);
    let sum: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sweep.join("summary.json")).unwrap())
            .unwrap();
    let sum1: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("summary.json")).unwrap()).unwrap();
    let pt = &sum["sweep"]["points"][7];
    assert_eq!(pt["values"]["gain_scale"], 2.0);
    assert_eq!(pt["values"]["control_period"], 0.1);
    assert_eq!(pt["ultimate_bound"], sum1["ultimate_bound"]);
    assert_eq!(
        pt["max_error_norm_after_settle"],
        sum1["max_error_norm_after_settle"]
    );
    assert_eq!(pt["fraction_inside_bound"], sum1["fraction_inside_bound"]);
    assert!(sum1.get("sweep").is_none());
    assert_eq!(sum["runs"], 36);
    assert_eq!(sum["sweep"]["runs_per_point"], 4);
    assert_eq!(
        sum["sweep"]["parameters"],
        serde_json::json!(["gain_scale", "control_period"])
    );
}

/// Median, nearest-rank 95th percentile and max, computed here from scratch.
fn stats(mut v: Vec<f64>) -> Option<(f64, f64, f64)> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let med = if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    };
    let rank = ((0.95 * n as f64).ceil() as usize).clamp(1, n);
    Some((med, v[rank - 1], v[n - 1]))
}

#[test]
fn sweep_csv_holds_the_statistics_of_each_points_rows() {
    let d = tmp("table");
    let out = d.join("out");
    assert_ok(&study(&scenario("paper-sweep.ron"), 5, &out, &[]));
    let (h, rows) = read_csv(&out.join("runs.csv"));
    let (sh, srows) = read_csv(&out.join("sweep.csv"));
    assert_eq!(srows.len(), 9);
    let sum: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let num = |r: &[String], name: &str| r[col(&sh, name)].parse::<f64>().unwrap();
    for (g, sr) in srows.iter().enumerate() {
        let mine: Vec<&Vec<String>> = rows
            .iter()
            .filter(|r| r[col(&h, "point")] == g.to_string())
            .collect();
        assert_eq!(mine.len(), 5);
        let completed: Vec<&&Vec<String>> = mine
            .iter()
            .filter(|r| r[col(&h, "completed")] == "true")
            .collect();
        let after: Vec<f64> = completed
            .iter()
            .map(|r| r[col(&h, "max_error_norm_after_settle")].parse().unwrap())
            .collect();
        let (med, p95, max) = stats(after).unwrap();
        assert_eq!(num(sr, "median_max_error_norm_after_settle"), med);
        assert_eq!(num(sr, "p95_max_error_norm_after_settle"), p95);
        assert_eq!(num(sr, "max_max_error_norm_after_settle"), max);
        let frac =
            |c: &str, v: &str| mine.iter().filter(|r| r[col(&h, c)] == v).count() as f64 / 5.0;
        assert_eq!(
            num(sr, "fraction_inside_bound"),
            frac("inside_bound", "true")
        );
        assert_eq!(num(sr, "fraction_left_domain"), frac("left_domain", "true"));
        let sat = mine
            .iter()
            .filter(|r| r[col(&h, "saturated_commands")] != "0")
            .count() as f64
            / 5.0;
        assert_eq!(num(sr, "fraction_saturated"), sat);
        // the same numbers in summary.json
        let p = &sum["sweep"]["points"][g];
        assert_eq!(
            p["max_error_norm_after_settle"]["median"].as_f64(),
            Some(med)
        );
        assert_eq!(p["fraction_saturated"].as_f64(), Some(sat));
        // grid order: gain_scale slow, control_period fast
        let gs = [0.5, 1.0, 2.0][g / 3];
        let t = [0.05, 0.1, 0.2][g % 3];
        assert_eq!((num(sr, "gain_scale"), num(sr, "control_period")), (gs, t));
    }
}

#[test]
fn shards_of_a_sweep_merge_byte_for_byte() {
    let d = tmp("sweep-shards");
    let file = scenario("paper-sweep.ron");
    let one = d.join("one");
    assert_ok(&study(&file, 3, &one, &[]));
    // 27 runs over 4 shards: the shares cut grid points in the middle
    let dirs: Vec<PathBuf> = (0..4).map(|i| d.join(format!("s{i}"))).collect();
    for (i, dir) in dirs.iter().enumerate().rev() {
        assert_ok(&study(&file, 3, dir, &["--shard", &format!("{i}/4")]));
    }
    let merged = d.join("merged");
    let out = clean()
        .args(["montecarlo", "merge"])
        .arg(&merged)
        .args(dirs.iter().rev())
        .output()
        .unwrap();
    assert_ok(&out);
    for f in ["runs.csv", "summary.json", "sweep.csv"] {
        assert_eq!(
            std::fs::read(one.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
            "{f}"
        );
    }
    check_image(&merged, "sweep", formation_plot::sweep::SWEEP_SIZE);
    check_image(
        &merged,
        "errors_histogram",
        formation_plot::montecarlo::HISTOGRAM_SIZE,
    );
}

fn with_sweep(base: &str, sweep: &str) -> String {
    let text = std::fs::read_to_string(scenario(base)).unwrap();
    let end = text.rfind(')').unwrap();
    format!("{}    sweep: Some(({sweep})),\n)\n", &text[..end])
}

#[test]
fn one_and_three_parameter_sweeps_draw_their_picture() {
    let d = tmp("pictures");
    for (name, sweep, params) in [
        ("one", "a: [0.1, 0.2, 0.3]", 1),
        (
            "three",
            "gain_scale: [1, 2], a: [0.15, 0.3], theta_mismatch: [0.0, 0.2]",
            3,
        ),
    ] {
        let file = d.join(format!("{name}.ron"));
        std::fs::write(&file, with_sweep("paper-uncertain.ron", sweep)).unwrap();
        let out = d.join(name);
        let o = clean()
            .arg("montecarlo")
            .arg(&file)
            .args(["--runs", "2", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert_ok(&o);
        check_image(&out, "sweep", formation_plot::sweep::SWEEP_SIZE);
        let sum: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(sum["sweep"]["parameters"].as_array().unwrap().len(), params);
        // different parameters, different results
        let meds: Vec<f64> = sum["sweep"]["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["max_error_norm_after_settle"]["median"].as_f64().unwrap())
            .collect();
        assert!(meds.windows(2).any(|w| w[0] != w[1]), "{meds:?}");
    }
}

#[test]
fn bad_sweeps_exit_2_name_the_field_and_write_nothing() {
    let d = tmp("bad-sweep");
    let cases: HashMap<&str, (&str, &str, Vec<&str>)> = HashMap::from([
        (
            "empty",
            (
                "paper-uncertain.ron",
                "gain_scale: []",
                vec!["sweep.gain_scale", "empty"],
            ),
        ),
        (
            "unknown",
            ("paper-uncertain.ron", "gains: [1.0]", vec!["gains"]),
        ),
        (
            "negative",
            (
                "paper-uncertain.ron",
                "a: [0.1], gain_scale: [1, -2]",
                vec!["sweep.gain_scale[1]", "-2"],
            ),
        ),
        (
            "period",
            (
                "paper-uncertain.ron",
                "control_period: [0.1, 0.0333]",
                vec!["sweep point 1", "control_period = 0.0333"],
            ),
        ),
        (
            "no-disturbance",
            (
                "paper.ron",
                "disturbance_scale: [1, 2]",
                vec!["disturbance_scale", "uncertainty.disturbance"],
            ),
        ),
        (
            "nothing",
            (
                "paper-uncertain.ron",
                "",
                vec!["sweep", "names no parameter"],
            ),
        ),
        (
            "mismatch",
            (
                "paper-uncertain.ron",
                "theta_mismatch: [-1.5]",
                vec!["sweep.theta_mismatch[0]"],
            ),
        ),
    ]);
    for (name, (base, sweep, named)) in cases {
        let file = d.join(format!("{name}.ron"));
        std::fs::write(&file, with_sweep(base, sweep)).unwrap();
        let out = d.join(name);
        for extra in [&[][..], &["--shard", "0/2"][..]] {
            let o = study(&file, 2, &out, extra);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{name}: {err}");
            for n in &named {
                assert!(err.contains(n), "{name}: {n:?} not in {err}");
            }
            assert!(!out.exists(), "{name}: {} was left", out.display());
        }
    }
}
