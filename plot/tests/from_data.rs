//! Pictures from data alone: a run of a formation the plot crate has never heard of
//! (a four-robot kite written here) is redrawn by `plot_dir` with its desired paths and
//! its own links; runs written before the desired-point columns are still drawn.

use formation_core::{
    Component, ComponentKind, FormationError, FormationMap, ParameterError, Real,
};
use formation_plot::{Figure, PanelInfo, RunData, plot_dir};
use formation_scenario::run::{csv_header, desired_header, run_scenario, saturation_header};
use formation_scenario::scenario::{FormationSource, Scenario};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A user's formation of four robots: the centroid `c` and robots 2–4's offsets from
/// robot 1, `z¹ = [cx, cy, dx2, dy2, dx3, dy3, dx4, dy4]` (m). Inverse:
/// `h¹ = c − (Σ_j o_j)/4`, `h^j = h¹ + o_j`. Drawn as a closed ring `1–2–3–4–1`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Kite;

impl FormationMap for Kite {
    fn robot_count(&self) -> usize {
        4
    }
    fn components(&self) -> Vec<Component> {
        ["cx", "cy", "dx2", "dy2", "dx3", "dy3", "dx4", "dy4"]
            .into_iter()
            .map(|n| Component::new(n, ComponentKind::Position))
            .collect()
    }
    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
        FormationError::check_len("ξ", 8, xi.len())?;
        FormationError::check_len("z¹", 8, z.len())?;
        let q = T::cst(0.25);
        z[0] = (xi[0] + xi[2] + xi[4] + xi[6]) * q;
        z[1] = (xi[1] + xi[3] + xi[5] + xi[7]) * q;
        for j in 1..4 {
            z[2 * j] = xi[2 * j] - xi[0];
            z[2 * j + 1] = xi[2 * j + 1] - xi[1];
        }
        Ok(())
    }
    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
        FormationError::check_len("z¹", 8, z.len())?;
        FormationError::check_len("ξ", 8, xi.len())?;
        let q = T::cst(0.25);
        xi[0] = z[0] - (z[2] + z[4] + z[6]) * q;
        xi[1] = z[1] - (z[3] + z[5] + z[7]) * q;
        for j in 1..4 {
            xi[2 * j] = xi[0] + z[2 * j];
            xi[2 * j + 1] = xi[1] + z[2 * j + 1];
        }
        Ok(())
    }
    fn links(&self) -> Vec<[usize; 2]> {
        vec![[1, 2], [2, 3], [3, 4], [4, 1]]
    }
}

/// `formation: Kite` in a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum KiteSpec {
    Kite,
}

impl FormationSource for KiteSpec {
    type Map = Kite;
    fn validate(&self) -> Result<(), ParameterError> {
        Ok(())
    }
    fn build(&self) -> Kite {
        Kite
    }
}

const KITE_SCENARIO: &str = r#"Scenario(
    name: "kite",
    robots: [
        (model: Unicycle(preset: Some("pioneer3dx-camera"), a: 0.12), initial: (x: 0.1, y: 0.2, psi: 0.0)),
        (model: Unicycle(preset: Some("pioneer3dx-camera"), a: 0.12), initial: (x: 1.2, y: 0.8, psi: 0.5)),
        (model: Unicycle(preset: Some("pioneer3dx-camera"), a: 0.12), initial: (x: 2.1, y: 0.3, psi: 0.0)),
        (model: Unicycle(preset: Some("pioneer3dx-camera"), a: 0.12), initial: (x: 0.9, y: -1.2, psi: -0.5)),
    ],
    formation: Kite,
    desired: PerComponent([
        ConstantRate(value: 1.0, rate: 0.05),
        Sinusoid(offset: 0.0, amplitude: 0.3, omega: 0.4),
        ConstantRate(value: 1.0), ConstantRate(value: 1.0),
        ConstantRate(value: 2.0), ConstantRate(value: 0.0),
        SmoothStep(from: 1.0, to: 1.4, start: 5.0, duration: 5.0), ConstantRate(value: -1.0),
    ]),
    k1: Diagonal([0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25]),
    k2: Diagonal([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]),
    control_period: 0.1,
    dt: 0.01,
    duration: 20.0,
    settle_time: 15.0,
    limits: Some((u_max: 0.75, w_max: 1.745)),
)"#;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-plot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `trajectory.csv` read as plain text: the header and the rows of numbers.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

fn trajectory_panel(figs: &[Figure]) -> &PanelInfo {
    let p = &figs[0].panels[0];
    assert!(p.title.starts_with("Paths of the robots"), "{}", p.title);
    p
}

fn range(v: impl IntoIterator<Item = f64>) -> (f64, f64) {
    v.into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        })
}

/// A user's formation through `run_scenario`, then `plot_dir`: the CSV's desired points
/// are φ₁⁻¹(z¹_d) recomputed here from the `z{k}_des` columns (1e-9), the trajectory
/// panel draws one desired path per robot over exactly those points, and the links are
/// the map's own ring, 4–1 included (a chain would miss it).
#[test]
fn a_users_formation_is_drawn_with_its_desired_paths_and_links() {
    let sc: Scenario<KiteSpec> = Scenario::parse(KITE_SCENARIO, "kite.ron", None).unwrap();
    let dir = tmp("kite");
    let report = run_scenario(&sc, Some(&dir)).unwrap();
    assert!(report.summary.completed);

    let (header, rows) = read_csv(&dir.join("trajectory.csv"));
    let mut want = csv_header(4, 8);
    want.extend(saturation_header(4));
    want.extend(desired_header(4));
    assert_eq!(header, want);
    assert_eq!(rows.len(), report.summary.periods);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let zd = |k: usize, r: &[f64]| r[col(&format!("z{k}_des"))];
    for r in &rows {
        // h¹ = c − (o2 + o3 + o4)/4, h^j = h¹ + o_j, from the CSV's own z¹_d
        let x1 = zd(1, r) - (zd(3, r) + zd(5, r) + zd(7, r)) / 4.0;
        let y1 = zd(2, r) - (zd(4, r) + zd(6, r) + zd(8, r)) / 4.0;
        let mut expect = vec![(x1, y1)];
        for j in 2..=4 {
            expect.push((x1 + zd(2 * j - 1, r), y1 + zd(2 * j, r)));
        }
        for (i, (x, y)) in expect.into_iter().enumerate() {
            let (cx, cy) = (
                col(&format!("x{}_des", i + 1)),
                col(&format!("y{}_des", i + 1)),
            );
            assert!(
                (r[cx] - x).abs() < 1e-9 && (r[cy] - y).abs() < 1e-9,
                "t = {}: robot {} desired ({}, {}) vs ({x}, {y})",
                r[0],
                i + 1,
                r[cx],
                r[cy]
            );
        }
    }
    // the formation converged: robot 3's point ends near its desired point
    let last = rows.last().unwrap();
    let gap = (last[col("x3")] - last[col("x3_des")]).hypot(last[col("y3")] - last[col("y3_des")]);
    assert!(gap < 0.05, "robot 3 is {gap} m from its desired point");

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        summary["setup"]["links"],
        serde_json::json!([[1, 2], [2, 3], [3, 4], [4, 1]])
    );
    assert!(
        summary["setup"]["formation"].is_null(),
        "not a built-in formation"
    );

    let figs = plot_dir(&dir).unwrap();
    let p = trajectory_panel(&figs);
    assert_eq!(p.links, vec![[1, 2], [2, 3], [3, 4], [4, 1]]);
    for i in 1..=4 {
        let s = p
            .series
            .iter()
            .find(|s| s.label == format!("robot {i} desired, φ₁⁻¹(z¹_d)"))
            .unwrap_or_else(|| panic!("no desired path of robot {i}: {:?}", p.series));
        let (xs, ys) = (col(&format!("x{i}_des")), col(&format!("y{i}_des")));
        assert_eq!(s.points, rows.len());
        assert_eq!(s.x, range(rows.iter().map(|r| r[xs])));
        assert_eq!(s.y, range(rows.iter().map(|r| r[ys])));
    }
    assert_eq!(p.series.len(), 8, "4 paths of h and 4 desired paths");
    let svg = std::fs::read_to_string(&figs[0].svg).unwrap();
    assert!(svg.contains("robot 4 desired") && svg.contains("formation link"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Outputs of earlier versions: a CSV without `x{i}_des, y{i}_des` and a summary whose
/// `setup.formation` is a built-in description (or one this version does not know) are
/// drawn with what they hold: the robots' paths and the recorded links, no desired path.
#[test]
fn earlier_outputs_are_drawn_with_what_they_hold() {
    let dir = tmp("old");
    run_scenario(&Scenario::paper(), Some(&dir)).unwrap();
    let fresh = plot_dir(&dir).unwrap();
    let p = trajectory_panel(&fresh);
    assert_eq!(p.links, vec![[1, 2]]);
    assert!(p.series.iter().any(|s| s.label.contains("desired")));

    // drop the trailing desired-point columns, as an earlier version wrote the CSV
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let keep = csv_header(2, 4).len() + 2;
    let old: String = text
        .lines()
        .map(|l| l.split(',').take(keep).collect::<Vec<_>>().join(",") + "\n")
        .collect();
    std::fs::write(dir.join("trajectory.csv"), old).unwrap();
    let data = RunData::read(&dir.join("trajectory.csv")).unwrap();
    assert!(data.robots.iter().all(|r| r.desired.is_none()));
    for formation in [
        r#"{"PaperPair": {"zeta": 0.0}}"#,
        r#"{"Diamond": {"side": 1.2}}"#,
    ] {
        let mut summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        summary["setup"]["formation"] = serde_json::from_str(formation).unwrap();
        std::fs::write(dir.join("summary.json"), summary.to_string()).unwrap();
        let figs = plot_dir(&dir).unwrap();
        let p = trajectory_panel(&figs);
        assert_eq!(p.links, vec![[1, 2]], "{formation}");
        let labels: Vec<&str> = p.series.iter().map(|s| s.label.as_str()).collect();
        assert_eq!(
            labels,
            ["robot 1 path of h", "robot 2 path of h"],
            "{formation}"
        );
        // the robots' paths are the same as with the desired columns
        assert_eq!(p.series[..], trajectory_panel(&fresh).series[..2]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
