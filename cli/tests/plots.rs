//! Pictures of a run: every image is written as valid SVG and PNG of the
//! stated size, and what is plotted matches the CSV, checked three ways: the ranges the
//! plotter reports, the pixels of the lines in the SVG mapped back to data units, and
//! an independent reading of the CSV.

mod common;

use common::outputs::{Csv, check_image, polylines, range, wrap};
use common::{assert_ok, bin, root, tmp};
use formation_plot::{
    COMMANDS_SIZE, ERRORS_SIZE, Figure, PanelInfo, RunData, TRAJECTORY_SIZE, plot_dir,
};
use std::path::Path;

const NAMES: [&str; 3] = ["trajectory", "errors", "commands"];

fn run_paper(dir: &Path, extra: &[&str]) -> std::process::Output {
    let out = bin()
        .arg("run")
        .arg(root().join("scenarios/paper.ron"))
        .arg("--out")
        .arg(dir)
        .args(extra)
        .output()
        .unwrap();
    assert_ok(&out);
    out
}

fn check_images(dir: &Path) {
    for (name, size) in NAMES
        .iter()
        .zip([TRAJECTORY_SIZE, ERRORS_SIZE, COMMANDS_SIZE])
    {
        check_image(dir, name, size);
    }
}

fn panel<'a>(fig: &'a Figure, title_part: &str) -> &'a PanelInfo {
    fig.panels
        .iter()
        .find(|p| p.title.contains(title_part))
        .unwrap_or_else(|| panic!("no panel {title_part:?} in {:?}", fig.svg))
}

fn close(a: (f64, f64), b: (f64, f64), tol: f64, what: &str) {
    assert!(
        (a.0 - b.0).abs() <= tol && (a.1 - b.1).abs() <= tol,
        "{what}: plotted {a:?}, expected {b:?} (tolerance {tol})"
    );
}

/// A series label with its expected x and y data ranges.
type Expected<'a> = (&'a str, (f64, f64), (f64, f64));

/// Maps the longest polyline of each series (by colour, inside the panel) back to data
/// units and compares its extent with the expected data range.
fn check_pixels(fig: &Figure, panel: &PanelInfo, expected: &[Expected<'_>]) {
    let lines = polylines(&fig.svg);
    let (px0, py0) = (panel.pixel_min.0 as f64, panel.pixel_min.1 as f64);
    let (px1, py1) = (panel.pixel_max.0 as f64, panel.pixel_max.1 as f64);
    let to_x =
        |p: f64| panel.x_range.0 + (p - px0) / (px1 - px0) * (panel.x_range.1 - panel.x_range.0);
    let to_y =
        |p: f64| panel.y_range.0 + (p - py0) / (py1 - py0) * (panel.y_range.1 - panel.y_range.0);
    let inside = |&(x, y): &(f64, f64)| {
        x >= px0.min(px1) - 1.0
            && x <= px0.max(px1) + 1.0
            && y >= py0.min(py1) - 1.0
            && y <= py0.max(py1) + 1.0
    };
    // one pixel and a half, in data units
    let tol_x = 1.5 * (panel.x_range.1 - panel.x_range.0) / (px1 - px0).abs();
    let tol_y = 1.5 * (panel.y_range.1 - panel.y_range.0) / (py1 - py0).abs();
    for (label, ex, ey) in expected {
        let s = panel
            .series
            .iter()
            .find(|s| s.label == *label)
            .unwrap_or_else(|| panic!("no series {label:?} in panel {:?}", panel.title));
        let line = lines
            .iter()
            .filter(|(c, pts)| *c == s.color && pts.iter().all(inside))
            .max_by_key(|(_, pts)| pts.len())
            .unwrap_or_else(|| panic!("no polyline of colour {} for {label:?}", s.color));
        let xs: Vec<f64> = line.1.iter().map(|p| to_x(p.0)).collect();
        let ys: Vec<f64> = line.1.iter().map(|p| to_y(p.1)).collect();
        close(range(&xs), *ex, tol_x, &format!("{label} x pixels"));
        close(range(&ys), *ey, tol_y, &format!("{label} y pixels"));
        // and the plotter's own report
        close(s.x, *ex, 1e-12, &format!("{label} x"));
        close(s.y, *ey, 1e-12, &format!("{label} y"));
    }
}

#[test]
fn paper_run_draws_what_the_csv_holds() {
    let dir = tmp("paper");
    let out = run_paper(&dir, &[]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("trajectory.svg/.png"), "{stdout}");
    check_images(&dir);
    // redraw through the library to get what was plotted
    let figs = plot_dir(&dir).unwrap();
    check_images(&dir);
    let csv = Csv::read(&dir.join("trajectory.csv"));
    let t = csv.col("t");

    // Fig. 4: each robot's path of h, equal aspect
    let traj = &figs[0];
    let p = &traj.panels[0];
    let mut expected = Vec::new();
    let labels: Vec<String> = (1..=2).map(|i| format!("robot {i} path of h")).collect();
    for i in 1..=2 {
        expected.push((
            labels[i - 1].as_str(),
            range(&csv.col(&format!("x{i}"))),
            range(&csv.col(&format!("y{i}"))),
        ));
    }
    check_pixels(traj, p, &expected);
    let ppm_x = (p.pixel_max.0 - p.pixel_min.0) as f64 / (p.x_range.1 - p.x_range.0);
    let ppm_y = (p.pixel_min.1 - p.pixel_max.1) as f64 / (p.y_range.1 - p.y_range.0);
    assert!(
        (ppm_x / ppm_y - 1.0).abs() < 0.01,
        "aspect {ppm_x} vs {ppm_y} px/m"
    );
    let svg = std::fs::read_to_string(&traj.svg).unwrap();
    for text in [
        "x [m]",
        "y [m]",
        "robot 1 desired",
        "formation link",
        "30 s",
    ] {
        assert!(svg.contains(text), "trajectory.svg lacks {text:?}");
    }

    // Fig. 5: errors (angles wrapped), full run and after the settle time
    let errs = &figs[1];
    let names = ["d12", "x1", "y1", "theta_c"];
    let e: Vec<Vec<f64>> = (1..=4)
        .map(|k| {
            let (z, zd) = (csv.col(&format!("z{k}")), csv.col(&format!("z{k}_des")));
            z.iter()
                .zip(&zd)
                .map(|(z, d)| if k == 4 { wrap(d - z) } else { d - z })
                .collect()
        })
        .collect();
    let settle = 17.5;
    let after = t.iter().position(|&v| v >= settle - 1e-9).unwrap();
    for (group, ks) in [
        ("distance and position errors [m]", 0..3),
        ("angle errors [rad]", 3..4),
    ] {
        let full = panel(errs, group);
        let exp: Vec<_> = ks
            .clone()
            .map(|k| (names[k], range(&t), range(&e[k])))
            .collect();
        check_pixels(errs, full, &exp);
        let zoom_title = group.replace(" [", " after the settle time [");
        let zoom = panel(errs, &zoom_title);
        assert!((zoom.x_range.0 - settle).abs() < 1e-9);
        let exp: Vec<_> = ks
            .map(|k| (names[k], range(&t[after..]), range(&e[k][after..])))
            .collect();
        check_pixels(errs, zoom, &exp);
    }
    let bound_m = panel(errs, "after the settle time [m]");
    assert!(bound_m.y_range.1 >= 0.05 && bound_m.y_range.0 <= -0.05);
    let svg = std::fs::read_to_string(&errs.svg).unwrap();
    for text in [
        "bound ±0.05 m",
        "bound ±0.03 rad",
        "settle time 17.5 s",
        "t [s]",
        "z_des − z [rad]",
    ] {
        assert!(svg.contains(text), "errors.svg lacks {text:?}");
    }

    // commands: u_ref, w_ref per robot, held over each period, with the limits
    let cmds = &figs[2];
    for (name, title, lim) in [
        ("u_ref", "u_ref [m/s]", 0.75),
        ("w_ref", "w_ref [rad/s]", 1.745),
    ] {
        let p = panel(cmds, title);
        let lab: Vec<String> = (1..=2).map(|i| format!("robot {i} {name}")).collect();
        let exp: Vec<_> = (1..=2)
            .map(|i| {
                (
                    lab[i - 1].as_str(),
                    range(&t),
                    range(&csv.col(&format!("{name}{i}"))),
                )
            })
            .collect();
        check_pixels(cmds, p, &exp);
        assert!(
            p.y_range.0 < -lim && p.y_range.1 > lim,
            "limits ±{lim} off the axis"
        );
    }
    let u2 = csv.col("u_ref2");
    assert!(
        u2.iter().any(|u| (u - 0.75).abs() < 1e-12),
        "the paper run saturates"
    );
    let svg = std::fs::read_to_string(&cmds.svg).unwrap();
    for text in ["limit ±0.75 m/s", "limit ±1.745 rad/s", "robot 2 saturated"] {
        assert!(svg.contains(text), "commands.svg lacks {text:?}");
    }
    assert!(svg.contains("<rect"), "saturated intervals are shaded");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn no_plots_skips_the_images() {
    let dir = tmp("noplots");
    run_paper(&dir, &["--no-plots"]);
    assert!(dir.join("trajectory.csv").exists());
    for name in NAMES {
        for ext in ["svg", "png"] {
            assert!(
                !dir.join(format!("{name}.{ext}")).exists(),
                "{name}.{ext} written"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plot_redraws_from_a_csv_with_extra_columns() {
    let src = tmp("extra-src");
    run_paper(&src, &["--no-plots"]);
    let before = plot_dir(&src).unwrap();
    let dir = tmp("extra");
    // another engineer's trailing columns: saturation flags and something unknown
    let text = std::fs::read_to_string(src.join("trajectory.csv")).unwrap();
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        if i == 0 {
            out.push_str(&format!("{line},sat1,sat2,note\n"));
        } else {
            let s2 = if (10..20).contains(&i) { 1 } else { 0 };
            out.push_str(&format!("{line},0,{s2},7.5\n"));
        }
    }
    std::fs::write(dir.join("trajectory.csv"), out).unwrap();
    std::fs::copy(src.join("summary.json"), dir.join("summary.json")).unwrap();
    let st = bin().arg("plot").arg(&dir).output().unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    check_images(&dir);
    let after = plot_dir(&dir).unwrap();
    for (a, b) in before.iter().zip(&after) {
        assert_eq!(a.panels, b.panels, "extra columns changed {:?}", b.svg);
    }
    let data = RunData::read(&dir.join("trajectory.csv")).unwrap();
    let flags = data.robots[1].saturated.as_ref().expect("sat2 read");
    assert_eq!(flags.iter().filter(|f| **f).count(), 10);
    assert!(flags[9] && !flags[19] && !flags[8]);

    // without summary.json the plots still come (states named z1.., one error axis)
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    let figs = plot_dir(&dir).unwrap();
    assert_eq!(figs[1].panels.len(), 1);
    assert!(figs[1].panels[0].series.iter().any(|s| s.label == "z4"));
    let _ = std::fs::remove_dir_all(&src);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plot_reports_bad_input_with_file_and_line() {
    let dir = tmp("bad");
    std::fs::write(
        dir.join("trajectory.csv"),
        "t,x1,y1,psi1,u1,w1,u_ref1,w_ref1\n0,0,0,0,0,0,0,0\n0.1,abc,0,0,0,0,0,0\n",
    )
    .unwrap();
    let out = bin().arg("plot").arg(&dir).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("trajectory.csv:3") && err.contains("`x1`") && err.contains("abc"),
        "{err}"
    );

    std::fs::write(dir.join("trajectory.csv"), "t,x1,y1\n0,0,0\n").unwrap();
    let out = bin().arg("plot").arg(&dir).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("missing column `psi1`"), "{err}");

    let out = bin().arg("plot").arg(dir.join("nowhere")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}
