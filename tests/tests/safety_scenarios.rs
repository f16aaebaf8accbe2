//! The scenarios that need the safety filter, each run with the filter off and on: off,
//! bodies collide (or overlap a wall or an obstacle); on, the minimum body distance and
//! obstacle clearance stay above zero, no slack, no deadlock, and the formation still
//! reaches its bounds. Plus: the filter is invisible when off or inactive (bit-identical
//! commands), geometry errors before the run, and deadlock detection and its resolution
//! by the right-hand bias on an exactly symmetric head-on pair.

use formation_core::safety::{Body, DeadlockConfig, SLACK_REPORTED};
use formation_core::{
    CentralizedController, Component, ComponentKind, FormationError, FormationMap, Gains,
    NoObserver, Observer, ObserverError, PerComponent, Profile, Real, RobotModel, SafetyStage,
    SimConfig, Simulator, Snapshot,
};
use formation_safety::{CbfConfig, CbfFilter};
use formation_scenario::safety::FilterSpec;
use formation_scenario::{Scenario, run_scenario};
use std::path::PathBuf;

fn scenario(name: &str) -> Scenario {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn with_filter(mut sc: Scenario, filter: FilterSpec) -> Scenario {
    sc.safety.as_mut().expect("a safety scenario").filter = filter;
    sc
}

/// The body-to-body clearance of every pair and to every obstacle, recomputed here from
/// the true telemetry with the body disc about the axle (not the library's helpers).
struct Clearance {
    radius: Vec<f64>,
    offset: Vec<f64>,
    walls: Vec<([f64; 2], [f64; 2])>,
    circles: Vec<([f64; 2], f64)>,
    min_pair: f64,
    min_obstacle: f64,
}

fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

impl Observer for Clearance {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), ObserverError> {
        let c: Vec<[f64; 2]> = s
            .telemetry
            .iter()
            .enumerate()
            .map(|(i, t)| {
                [
                    t.x - self.offset[i] * t.psi.cos(),
                    t.y - self.offset[i] * t.psi.sin(),
                ]
            })
            .collect();
        for i in 0..c.len() {
            for j in i + 1..c.len() {
                let d = (c[i][0] - c[j][0]).hypot(c[i][1] - c[j][1]);
                self.min_pair = self.min_pair.min(d - self.radius[i] - self.radius[j]);
            }
            for &(a, b) in &self.walls {
                self.min_obstacle = self
                    .min_obstacle
                    .min(segment_distance(c[i], a, b) - self.radius[i]);
            }
            for &(o, r) in &self.circles {
                let d = (c[i][0] - o[0]).hypot(c[i][1] - o[1]);
                self.min_obstacle = self.min_obstacle.min(d - r - self.radius[i]);
            }
        }
        Ok(())
    }
}

/// Runs `sc` with an independent [`Clearance`] observer: (min pair, min obstacle).
fn clearances(sc: &Scenario) -> (f64, f64) {
    use formation_scenario::safety::ObstacleSpec;
    let (mut sim, x0) = sc.build().unwrap();
    let n = sc.robots.len();
    let bodies: Vec<Body> = (0..n).map(|i| sc.body(i).unwrap()).collect();
    let spec = sc.safety.as_ref().unwrap();
    let mut walls = Vec::new();
    let mut circles = Vec::new();
    for o in &spec.obstacles {
        match o {
            ObstacleSpec::Wall { start, end } => walls.push((*start, *end)),
            ObstacleSpec::Circle { center, radius, .. } => circles.push((*center, *radius)),
            ObstacleSpec::Polygon { .. } => unreachable!("not in these scenarios"),
        }
    }
    let mut obs = Clearance {
        radius: bodies.iter().map(|b| b.radius).collect(),
        offset: bodies.iter().map(|b| b.offset).collect(),
        walls,
        circles,
        min_pair: f64::INFINITY,
        min_obstacle: f64::INFINITY,
    };
    sim.run(&x0, &mut obs).unwrap();
    (obs.min_pair, obs.min_obstacle)
}

/// Off: some contact; on: none, no slack, no deadlock, within bounds, and the summary's
/// distances agree with the independent recomputation.
fn off_and_on(name: &str, pair_contact_expected: bool, obstacle_contact_expected: bool) {
    let on = scenario(name);
    let off = with_filter(on.clone(), FilterSpec::Off);

    let r = run_scenario(&off, None).unwrap_or_else(|e| panic!("{name} off: {e}"));
    let s = r.summary.safety.as_ref().expect("safety summary");
    assert_eq!(s.filter, "off");
    assert!(s.filter_stats.is_none());
    let (pair_off, obstacle_off) = clearances(&off);
    if pair_contact_expected {
        assert!(s.collision && pair_off < 0.0, "{name} off: {s:#?}");
    }
    if obstacle_contact_expected {
        assert!(
            s.obstacle_contact && obstacle_off < 0.0,
            "{name} off: {s:#?}"
        );
    }
    assert!((s.min_body_distance.unwrap() - pair_off).abs() < 1e-9);

    let r = run_scenario(&on, None).unwrap_or_else(|e| panic!("{name} on: {e}"));
    let sum = &r.summary;
    assert!(sum.completed, "{name}: {:?}", sum.error);
    assert_eq!(
        sum.within_bounds,
        Some(true),
        "{name}: the formation did not complete"
    );
    let s = sum.safety.as_ref().unwrap();
    let f = s.filter_stats.as_ref().expect("the filter ran");
    assert_eq!(s.filter, "cbf");
    assert!(!s.collision && !s.obstacle_contact, "{name}: {s:#?}");
    let (pair_on, obstacle_on) = clearances(&on);
    assert!(pair_on > 0.0, "{name}: min body distance {pair_on}");
    assert!((s.min_body_distance.unwrap() - pair_on).abs() < 1e-9);
    if let Some(c) = s.min_obstacle_clearance {
        assert!(
            c > 0.0 && (c - obstacle_on).abs() < 1e-9,
            "{name}: {c} vs {obstacle_on}"
        );
    }
    assert!(f.active_periods > 0, "{name}: the filter never acted");
    assert_eq!(f.filter_periods, sum.periods);
    assert!(
        f.max_slack <= SLACK_REPORTED && f.slack_episodes.is_empty(),
        "{name}: {f:#?}"
    );
    assert!(f.deadlocks.is_empty(), "{name}: {:?}", f.deadlocks);
    assert_eq!(
        f.qp_status.inactive + f.qp_status.solved + f.qp_status.almost_solved,
        f.filter_periods
    );
    assert!(f.correction_integral > 0.0);
    let (median, p99) = (f.filter_time_median.unwrap(), f.filter_time_p99.unwrap());
    assert!(median > 0.0 && median <= p99);
}

#[test]
fn swap_of_8_collides_without_the_filter_and_completes_with_it() {
    off_and_on("swap.ron", true, false);
}

#[test]
fn swap_of_20() {
    off_and_on("swap-20.ron", true, false);
}

#[test]
fn swap_of_50() {
    off_and_on("swap-50.ron", true, false);
}

#[test]
fn paper_experiment_with_an_obstacle() {
    off_and_on("paper-obstacle.ron", false, true);
}

#[test]
fn chain_through_a_corridor_of_walls() {
    off_and_on("chain-walls.ron", false, true);
}

/// Commands of every period, bit for bit.
struct Commands(Vec<u64>);
impl Observer for Commands {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), ObserverError> {
        for c in s.commands {
            self.0.extend([c.u_ref.to_bits(), c.w_ref.to_bits()]);
        }
        Ok(())
    }
}

fn commands(sc: &Scenario) -> Vec<u64> {
    let (mut sim, x0) = sc.build().unwrap();
    let mut obs = Commands(Vec::new());
    sim.run(&x0, &mut obs).unwrap();
    obs.0
}

/// `filter: Off` changes nothing; nor does the filter where it never acts (the paper's
/// robots never come near each other with small bodies, and without saturation no
/// command limit binds): bit-identical commands.
#[test]
fn the_filter_is_invisible_when_off_or_inactive() {
    let mut paper = Scenario::paper();
    paper.saturate = false;
    let reference = commands(&paper);
    let mut off = paper.clone();
    off.safety = Some(formation_scenario::safety::SafetySpec {
        filter: FilterSpec::Off,
        obstacles: vec![],
        radius: None,
        radii: None,
        deadlock: DeadlockConfig::default(),
    });
    assert_eq!(commands(&off), reference);
    let mut on = off.clone();
    let spec = on.safety.as_mut().unwrap();
    spec.filter = FilterSpec::Cbf(CbfConfig::default());
    spec.radius = Some(0.05);
    let (mut sim, x0) = on.build().unwrap();
    let mut obs = Commands(Vec::new());
    sim.run(&x0, &mut obs).unwrap();
    let m = sim.control_loop().safety().unwrap().monitor();
    assert_eq!(m.active_periods, 0, "the filter acted");
    assert_eq!(obs.0, reference);
    // the same stage where it acts (the head-on swap below) changes the commands: the
    // swap tests check active_periods > 0 with their bodies kept apart
}

fn invalid(sc: &Scenario) -> String {
    sc.validate().unwrap_err().to_string()
}

#[test]
fn bad_geometry_is_an_error_before_the_run() {
    let base = scenario("paper-obstacle.ron");
    // a negative radius names the field and the value
    let mut sc = base.clone();
    sc.safety.as_mut().unwrap().radius = Some(-0.1);
    let e = invalid(&sc);
    assert!(e.contains("safety.radius") && e.contains("-0.1"), "{e}");
    // wrong number of radii
    let mut sc = base.clone();
    sc.safety.as_mut().unwrap().radii = Some(vec![0.2]);
    assert!(invalid(&sc).contains("safety.radii"));
    // two robots overlapping at t = 0: both named
    let mut sc = base.clone();
    sc.robots[1].initial.x = 0.3;
    sc.robots[1].initial.y = -0.3;
    let e = invalid(&sc);
    assert!(
        e.contains("robots 1 and 2 overlap at t = 0") && e.contains("0.300 m apart"),
        "{e}"
    );
    // a robot on the obstacle at t = 0
    let mut sc = base.clone();
    sc.robots[0].initial.x = 3.0;
    sc.robots[0].initial.y = 0.0;
    let e = invalid(&sc);
    assert!(e.contains("robot 1 overlaps obstacle 1 at t = 0"), "{e}");
    // a desired formation whose robots overlap at rest
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/paper-obstacle.ron"
    ))
    .unwrap()
    .replace(
        "ConstantRate(value: 1.2, rate: 0.0)",
        "ConstantRate(value: 0.5, rate: 0.0)",
    );
    let sc = <Scenario>::parse(&text, "paper-obstacle.ron", None).unwrap_err();
    let e = sc.to_string();
    assert!(
        e.contains("robots 1 and 2 overlap in the desired formation")
            && e.contains("0.500 m apart"),
        "{e}"
    );
    // a polygon with two corners
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/paper-obstacle.ron"
    ))
    .unwrap()
    .replace(
        "obstacles: [Circle(center: (3.0, 0.25), radius: 0.2)]",
        "obstacles: [Polygon(points: [(5.0, 5.0), (6.0, 6.0)])]",
    );
    let e = <Scenario>::parse(&text, "x.ron", None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("safety.obstacles[0]") && e.contains("2 points"),
        "{e}"
    );
    // a filter setting
    let mut sc = base.clone();
    sc.safety.as_mut().unwrap().filter = FilterSpec::Cbf(CbfConfig {
        poles: [-1.0, 2.0],
        ..CbfConfig::default()
    });
    assert!(invalid(&sc).contains("safety.filter.poles"));
}

/// Two robots, `z¹ = [x1, y1, x2 − x1, y2 − y1]`: a linear map, so straight-line paths.
#[derive(Clone)]
struct Offset;
impl FormationMap for Offset {
    fn robot_count(&self) -> usize {
        2
    }
    fn components(&self) -> Vec<Component> {
        ["x1", "y1", "dx", "dy"]
            .iter()
            .map(|n| Component::new(*n, ComponentKind::Position))
            .collect()
    }
    fn forward<T: Real>(&self, xi: &[T], z: &mut [T]) -> Result<(), FormationError> {
        z[0] = xi[0];
        z[1] = xi[1];
        z[2] = xi[2] - xi[0];
        z[3] = xi[3] - xi[1];
        Ok(())
    }
    fn inverse<T: Real>(&self, z: &[T], xi: &mut [T]) -> Result<(), FormationError> {
        xi[0] = z[0];
        xi[1] = z[1];
        xi[2] = z[0] + z[2];
        xi[3] = z[1] + z[3];
        Ok(())
    }
}

/// Two Pioneers exactly head-on on the x axis swapping places: without the bias the
/// filter brakes both along the line of centres and they stand still facing each other
/// (a deadlock, reported with the time and both robots); with the right-hand bias they
/// pass each other and the swap completes, never closer than their bodies.
#[test]
fn a_symmetric_head_on_pair_deadlocks_and_the_right_hand_bias_resolves_it() {
    let a = 0.12;
    let run = |bias: f64| {
        let pioneer = robots::preset("pioneer3dx-camera").unwrap();
        let robots: Vec<Box<dyn RobotModel>> = (0..2)
            .map(|_| Box::new(pioneer.robot(a).unwrap()) as Box<dyn RobotModel>)
            .collect();
        let c = |value: f64| Profile::ConstantRate { value, rate: 0.0 };
        let desired = PerComponent(vec![c(4.0), c(0.0), c(-4.0), c(0.0)]);
        let controller = CentralizedController::new(
            robots,
            Offset,
            Gains::Diagonal(vec![0.09; 4]),
            Gains::Diagonal(vec![0.6; 4]),
            Box::new(desired),
        )
        .unwrap();
        let config = SimConfig {
            control_period: 0.1,
            dt: 0.01,
            duration: 60.0,
            mode: Default::default(),
            saturate: true,
        };
        let filter = CbfFilter::new(CbfConfig {
            right_hand_bias: bias,
            ..CbfConfig::default()
        })
        .unwrap();
        let body = Body::new(0.267, a).unwrap();
        let stage = SafetyStage::new(
            Box::new(filter),
            vec![body; 2],
            vec![],
            DeadlockConfig::default(),
        )
        .unwrap();
        let mut sim = Simulator::new(controller, config)
            .unwrap()
            .with_safety(stage)
            .unwrap();
        let state = |x: f64, psi: f64| {
            let mut s = vec![0.0; 5];
            s[0] = x;
            s[2] = psi;
            s
        };
        let x0: Vec<f64> = [state(0.0, 0.0), state(4.0, std::f64::consts::PI)].concat();
        sim.run(&x0, &mut NoObserver).unwrap();
        let m = sim.control_loop().safety().unwrap().monitor().clone();
        let z = sim.control_loop().z1().to_vec();
        (m, z)
    };
    let (stuck, z) = run(0.0);
    assert_eq!(stuck.deadlocks.len(), 1, "{stuck:#?}");
    let d = &stuck.deadlocks[0];
    assert_eq!(d.robots, vec![0, 1]);
    assert!(d.detected - d.start >= DeadlockConfig::default().time - 1e-9);
    assert!(d.error > 1.0);
    assert!((z[0] - 4.0).abs() > 1.0, "robot 1 should be stuck: {z:?}");
    assert!(stuck.min_pair_clearance > 0.0);

    let (passed, z) = run(0.3);
    assert!(passed.deadlocks.is_empty(), "{:?}", passed.deadlocks);
    assert!(
        (z[0] - 4.0).abs() < 0.05 && (z[2] + 4.0).abs() < 0.05,
        "{z:?}"
    );
    assert!(passed.min_pair_clearance > 0.0);
}

/// `scenarios/swap-uncertain.ron`'s robust margin is what keeps its seeded Monte Carlo
/// apart: run 833 of `formation montecarlo scenarios/swap-uncertain.ron --seed 0` (±20 %
/// θ, slip, noise, one period of delay) completes without contact, while the same run
/// with the margin removed (`robust_margin`, `robust_speed_gain` = 0; all else equal)
/// brings two bodies into contact.
#[test]
fn the_robust_margin_keeps_a_seeded_uncertain_swap_apart_and_its_mutant_collides() {
    use formation_scenario::montecarlo::randomized;
    let base = scenario("swap-uncertain.ron");
    let run = |sc: &Scenario| {
        let r = run_scenario(sc, None).unwrap_or_else(|e| panic!("{e}"));
        let s = r.summary.safety.clone().expect("safety summary");
        (
            s.min_body_distance.unwrap(),
            s.collision,
            r.summary.within_bounds,
        )
    };
    let FilterSpec::Cbf(config) = base.safety.as_ref().unwrap().filter.clone() else {
        panic!("swap-uncertain.ron uses the CBF filter");
    };
    assert!(config.robust_margin > 0.0 && config.robust_speed_gain > 0.0);
    let (d, collision, within) = run(&randomized(&base, 0, 833).unwrap());
    assert!(!collision && d > 0.1, "with the margin: {d} m");
    assert_eq!(within, Some(true), "the swap did not complete");
    let mutant = with_filter(
        base,
        FilterSpec::Cbf(CbfConfig {
            robust_margin: 0.0,
            robust_speed_gain: 0.0,
            ..config
        }),
    );
    let (d, collision, _) = run(&randomized(&mutant, 0, 833).unwrap());
    assert!(collision && d < 0.0, "without the margin: {d} m");
}
