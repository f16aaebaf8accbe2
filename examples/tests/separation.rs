//! The user's own safety filter (`SeparationFilter`, written `Separation(..)` in a
//! scenario's `safety.filter`): its barrier law, its scenario read beside the built-in
//! filters, the `formation-example` program against the library's builder path, and its
//! errors.

use formation_core::SafetyFilter;
use formation_core::nalgebra::Vector2;
use formation_core::safety::{
    AffineCommandMap, Body, Constraint, FilterStatus, Obstacle, SafetyError, SafetyInput,
    SafetyRobot,
};
use formation_examples::{ExampleScenario, SeparationFilter, SeparationSpec};
use formation_scenario::plugin::Plugin;
use formation_scenario::run::{Recorder, add_filter_stats, geometry_meter, run_scenario};
use formation_scenario::safety::FilterSpec;
use formation_scenario::{Scenario, setup::RunSetup};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scenario_file() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/examples/paper_separation.ron")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "formation-separation-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn program(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_formation-example"))
        .args(args)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A robot at `h` moving at `h_dot` with a Pioneer's body (r = 0.267 m, a = 0.12 m), as
/// the filter sees it (the command map does not enter this filter).
fn robot(h: [f64; 2], h_dot: [f64; 2]) -> SafetyRobot {
    SafetyRobot {
        h: Vector2::from(h),
        h_dot: Vector2::from(h_dot),
        psi: 0.3,
        map: AffineCommandMap {
            m: [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]],
            c: [0.0; 3],
        },
        limits: formation_core::CommandLimits::default(),
        previous: None,
        body: Body::new(0.267, 0.12).unwrap(),
    }
}

fn filter(
    f: &mut SeparationFilter,
    robots: &[SafetyRobot],
    obstacles: &[Obstacle],
    nominal: &[f64],
) -> (Vec<f64>, formation_core::safety::SafetyReport) {
    let mut upsilon = vec![f64::NAN; nominal.len()];
    let input = SafetyInput {
        robots,
        obstacles,
        nominal,
        period: 0.1,
    };
    let report = f.filter(&input, &mut upsilon).unwrap();
    (upsilon, report)
}

#[test]
fn the_filter_meets_each_barrier_with_the_least_change_and_leaves_free_robots_alone() {
    let mut f = SeparationFilter::new(1.5, 0.5).unwrap();
    let d = 2.0 * (0.267 + 0.12); // D_12
    // closing head-on, gap 0.2 m, closing at 0.4 m/s, nominal accelerations toward each other
    let robots = [
        robot([0.0, 0.0], [0.2, 0.0]),
        robot([d + 0.2, 0.0], [-0.2, 0.0]),
    ];
    let nominal = [0.1, 0.05, -0.1, 0.02];
    let (u, report) = filter(&mut f, &robots, &[], &nominal);
    let (b, b_dot) = (0.2, -0.4);
    // n points from robot 2 to robot 1: −x
    let relative = -(u[0] - u[2]);
    let required = -2.0 * 1.5 * b_dot - 1.5 * 1.5 * b;
    assert!(
        (relative - required).abs() < 1e-12,
        "{relative} vs {required}"
    );
    assert!((f.required_acceleration(b, b_dot) - required).abs() < 1e-15);
    // only along n, split evenly: the y components and the sum are unchanged
    assert_eq!((u[1], u[3]), (nominal[1], nominal[3]));
    assert!(((u[0] + u[2]) - (nominal[0] + nominal[2])).abs() < 1e-12);
    assert!(report.active);
    assert_eq!(report.status, FilterStatus::Solved);
    assert_eq!(
        report.binding,
        Some(Constraint::Pair {
            first: 0,
            second: 1
        })
    );
    let change = ((u[0] - nominal[0]).powi(2) + (u[2] - nominal[2]).powi(2)).sqrt();
    assert!((report.correction - change).abs() < 1e-12);
    assert!((report.min_barrier_gap - 0.2).abs() < 1e-12);
    assert_eq!(report.slack, 0.0);

    // separating fast enough: unchanged, inactive
    let apart = [
        robot([0.0, 0.0], [-0.3, 0.0]),
        robot([d + 0.2, 0.0], [0.3, 0.0]),
    ];
    let (u, report) = filter(&mut f, &apart, &[], &nominal);
    assert_eq!(u, nominal);
    assert!(!report.active);
    assert_eq!(report.status, FilterStatus::Inactive);
    assert_eq!(report.correction, 0.0);

    // beyond the range: not looked at, even closing
    let far = [
        robot([0.0, 0.0], [0.5, 0.0]),
        robot([d + 0.6, 0.0], [-0.5, 0.0]),
    ];
    let (u, report) = filter(&mut f, &far, &[], &nominal);
    assert_eq!(u, nominal);
    assert_eq!(report.pairs, 0);
    assert_eq!(report.min_pair_clearance, f64::INFINITY);
}

#[test]
fn an_obstacle_barrier_moves_only_its_robot_and_counts_the_obstacles_velocity() {
    let mut f = SeparationFilter::new(1.0, 0.5).unwrap();
    // a wall along y = 0; the robot 0.1 m beyond the 0.387 m it must keep, driving at it
    let wall = Obstacle::segment([-5.0, 0.0], [5.0, 0.0]);
    let y = 0.267 + 0.12 + 0.1;
    let robots = [robot([0.0, y], [0.0, -0.3]), robot([3.0, 3.0], [0.0, 0.0])];
    let nominal = [0.2, -0.1, 0.0, 0.0];
    let (u, report) = filter(&mut f, &robots, &[wall], &nominal);
    // n = +y: ÿ ≥ −2k ḃ − k² b = 0.6 − 0.1 = 0.5
    assert!((u[1] - 0.5).abs() < 1e-12, "{u:?}");
    assert_eq!((u[0], u[2], u[3]), (0.2, 0.0, 0.0));
    assert_eq!(report.obstacle_pairs, 1);
    assert_eq!(
        report.closest_obstacle,
        Some(Constraint::Obstacle {
            robot: 0,
            obstacle: 0
        })
    );
    // a disc moving with the robot: ḃ = 0, so only ÿ ≥ −k² b = −0.1 is asked, which
    // υ_nom (ÿ = −0.05) meets
    let nominal = [0.2, -0.05, 0.0, 0.0];
    let disc = Obstacle::Circle {
        center: [0.0, -0.1],
        radius: 0.1,
        velocity: [0.0, -0.3],
    };
    let (u, report) = filter(&mut f, &robots, &[disc], &nominal);
    assert_eq!(u, nominal);
    assert!(!report.active);
}

#[test]
fn bad_settings_and_inputs_are_errors_naming_them() {
    for (gain, range, field) in [
        (0.0, 0.5, "gain"),
        (-1.0, 0.5, "gain"),
        (f64::NAN, 0.5, "gain"),
        (1.0, f64::INFINITY, "range"),
    ] {
        match SeparationFilter::new(gain, range) {
            Err(SafetyError::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{gain}, {range}: {other:?}"),
        }
    }
    let mut f = SeparationFilter::new(1.0, 0.5).unwrap();
    let robots = [robot([0.0, 0.0], [0.0, 0.0])];
    let mut upsilon = [0.0; 2];
    let short = SafetyInput {
        robots: &robots,
        obstacles: &[],
        nominal: &[0.0],
        period: 0.1,
    };
    assert!(matches!(
        f.filter(&short, &mut upsilon),
        Err(SafetyError::Dimension {
            what: "nominal",
            expected: 2,
            got: 1
        })
    ));
    let nan = SafetyInput {
        nominal: &[f64::NAN, 0.0],
        ..short
    };
    assert!(matches!(
        f.filter(&nan, &mut upsilon),
        Err(SafetyError::Geometry(_))
    ));
}

#[test]
fn the_scenario_names_the_users_filter_beside_the_built_in_ones() {
    let sc = ExampleScenario::read(&scenario_file()).unwrap();
    let spec = sc.safety.as_ref().unwrap();
    assert_eq!(
        spec.filter,
        Plugin::User(SeparationSpec::Separation {
            gain: 1.0,
            range: 0.5
        })
    );
    // a built-in scenario read by the same type: the built-in filter, the same value as
    // the built-in format reads
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/paper-obstacle.ron");
    let mine = ExampleScenario::read(&file).unwrap();
    let builtin = Scenario::load(&file).unwrap();
    let (m, b) = (mine.safety.unwrap(), builtin.safety.unwrap());
    assert_eq!(m.filter, Plugin::Builtin(b.filter.clone()));
    assert!(matches!(m.filter, Plugin::Builtin(FilterSpec::Cbf(_))));
    assert_eq!(m.obstacles, b.obstacles);
    assert_eq!(
        ron::to_string(&m.filter).unwrap(),
        ron::to_string(&b.filter).unwrap()
    );
    // `safety: Some(())` is the built-in default filter
    let text = std::fs::read_to_string(scenario_file()).unwrap();
    let at = text.find("    safety: Some((").unwrap();
    let plain = format!("{}    safety: Some(()),\n)\n", &text[..at]);
    let sc = ExampleScenario::parse(&plain, "plain.ron", None).unwrap();
    assert_eq!(
        sc.safety.unwrap().filter,
        Plugin::Builtin(FilterSpec::default())
    );
}

#[test]
fn the_filter_keeps_the_robot_off_the_obstacle_that_it_hits_without_one() {
    let sc = ExampleScenario::read(&scenario_file()).unwrap();
    let mut off = sc.clone();
    off.safety.as_mut().unwrap().filter = Plugin::Builtin(FilterSpec::Off);
    let on = run_scenario(&sc, None).unwrap().summary;
    let off = run_scenario(&off, None).unwrap().summary;
    let (on, off) = (on.safety.unwrap(), off.safety.unwrap());
    assert_eq!(on.filter, "separation");
    assert_eq!(off.filter, "off");
    assert!(off.min_obstacle_clearance.unwrap() < 0.0, "{off:?}");
    assert!(on.min_obstacle_clearance.unwrap() > 0.05, "{on:?}");
    assert!(on.min_body_distance.unwrap() > 0.0);
    let stats = on.filter_stats.unwrap();
    assert!(stats.active_periods > 0 && stats.correction_integral > 0.0);
    assert!(off.filter_stats.is_none());
}

/// `summary.json` without the filter's wall-clock times (the only values two runs of
/// the same scenario do not share).
fn summary_without_times(text: &str) -> Value {
    let mut v: Value = serde_json::from_str(text).unwrap();
    let safety = v["safety"].as_object_mut().unwrap();
    for key in ["filter_time_median", "filter_time_p99"] {
        assert!(safety.remove(key).unwrap().as_f64().unwrap() >= 0.0);
    }
    v
}

#[test]
fn the_program_runs_the_users_filter_as_the_builder_path_does() {
    let dir = scratch("bytes");
    let cli = dir.join("cli");
    let o = program(&[
        "run",
        scenario_file().to_str().unwrap(),
        "--out",
        cli.to_str().unwrap(),
        "--no-plots",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let stdout = text(&o.stdout);
    assert!(stdout.contains("safety (filter: separation):"), "{stdout}");

    // the builder path: the same scenario with the boxed filter passed by the program
    let sc = ExampleScenario::read(&scenario_file()).unwrap();
    let lib = dir.join("lib");
    std::fs::create_dir_all(&lib).unwrap();
    let (mut sim, x0) = sc
        .build_with_filter(Box::new(SeparationFilter::new(1.0, 0.5).unwrap()))
        .unwrap();
    let map = sim.controller().formation().map().clone();
    let mut rec = Recorder::for_formation(Some(&lib), &map, sc.settle_time)
        .unwrap()
        .with_record(sc.record)
        .with_geometry(geometry_meter(&sc, &sim).unwrap().unwrap());
    sim.run(&x0, &mut rec).unwrap();
    let mut summary = rec.finish(&sc.name, sc.bounds, None).unwrap();
    add_filter_stats(&mut summary, &sim);
    summary.setup = RunSetup::from_scenario(&sc).ok();
    let lib_summary = formation_scenario::run::to_json_pretty(&summary) + "\n";

    let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(
        read(&cli, "trajectory.csv"),
        read(&lib, "trajectory.csv"),
        "trajectory.csv differs"
    );
    let cli_summary = String::from_utf8(read(&cli, "summary.json")).unwrap();
    assert_eq!(
        summary_without_times(&cli_summary),
        summary_without_times(&lib_summary)
    );
    // and the text around the times is the same, byte for byte
    let strip = |t: &str| {
        t.lines()
            .filter(|l| !l.contains("filter_time_"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(strip(&cli_summary), strip(&lib_summary));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_unknown_filter_lists_both_sets_of_names_at_its_place() {
    let dir = scratch("unknown");
    let good = std::fs::read_to_string(scenario_file()).unwrap();
    let bad = good.replacen("filter: Separation(", "filter: Repulse(", 1);
    let at = bad.find("Repulse").unwrap();
    let line = bad[..at].matches('\n').count() + 1;
    let column = at - bad[..at].rfind('\n').unwrap();
    let file = dir.join("bad.ron");
    std::fs::write(&file, &bad).unwrap();
    let o = program(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        dir.join("out").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        text(&o.stderr).trim_end(),
        format!(
            "error: {}:{line}:{column}: Unexpected variant named `Repulse`, expected a built-in one (`Cbf` or `Off`) or one of this program's own (`Separation`)",
            file.display()
        )
    );
    assert!(!dir.join("out").exists());
    // the built-in format alone reports the same place
    let alone = Scenario::from_ron(&bad, "bad.ron").unwrap_err().to_string();
    assert!(
        alone.starts_with(&format!("bad.ron:{line}:{column}: ")),
        "{alone}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_filter_values_are_exit_2_naming_the_field() {
    let dir = scratch("bad");
    let good = std::fs::read_to_string(scenario_file()).unwrap();
    for (from, to, want) in [
        (
            "gain: 1.0",
            "gain: -1.0",
            "safety.filter.gain = -1: must be finite and > 0",
        ),
        (
            "range: 0.5",
            "range: 0.0",
            "safety.filter.range = 0: must be finite and > 0",
        ),
        ("range: 0.5", "range: 0.5, k: 1", "`k`"),
    ] {
        let file = dir.join("bad.ron");
        std::fs::write(&file, good.replacen(from, to, 1)).unwrap();
        for command in [
            &[
                "run",
                file.to_str().unwrap(),
                "--out",
                dir.join("out").to_str().unwrap(),
            ][..],
            &["analyze", file.to_str().unwrap()][..],
        ] {
            let o = program(command);
            assert_eq!(o.status.code(), Some(2), "{to}: {}", text(&o.stdout));
            let stderr = text(&o.stderr);
            assert!(stderr.contains(want), "{to}: {stderr}");
        }
        assert!(!dir.join("out").exists());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
