//! Closed loops with the filter: the sampled double integrator `ḧ = υ` (υ held for T)
//! driven head-on, an antipodal swap and a wall, with and without the filter; and two
//! Pioneers with their dynamics (7), whose command (not υ) is held.

mod common;

use common::{antipodal, b_of, hold_step, point, psi_fd, step};
use formation_core::integrate::{RK4_SCRATCH, rk4_step};
use formation_core::nalgebra::Vector2;
use formation_core::safety::{Body, SafetyRobot, body_clearance, pair_distance};
use formation_core::{Command, Dynamics, Obstacle, SafetyFilter, SafetyInput};
use formation_safety::barrier::{
    distance_bound_without_margin, hold_dip, lower_cubic, min_sensing_range,
};
use formation_safety::{CbfConfig, CbfFilter};
use robots::Unicycle;
use robots::presets::{PIONEER_LIMITS, preset};

const BODY: Body = Body {
    radius: 0.2,
    offset: 0.1,
};
const T: f64 = 0.1;
const A: f64 = 1.0;

fn saturate(v: Vector2<f64>, max: f64) -> Vector2<f64> {
    if v.norm() > max {
        v * (max / v.norm())
    } else {
        v
    }
}

/// The "formation law" of these tests: toward `goal` at up to 0.5 m/s, by at most 0.8 m/s².
fn nominal(robots: &[SafetyRobot], goals: &[Vector2<f64>], out: &mut [f64]) {
    for (i, r) in robots.iter().enumerate() {
        let v_ref = saturate(0.6 * (goals[i] - r.h), 0.5);
        let a = saturate(1.5 * (v_ref - r.h_dot), 0.8);
        out[2 * i] = a.x;
        out[2 * i + 1] = a.y;
    }
}

#[derive(Debug, Default)]
struct Outcome {
    /// Smallest `dist − D` between output points over all times (sub-sampled holds) [m].
    min_gap: f64,
    /// Smallest `dist − D` to an obstacle [m].
    min_obstacle_gap: f64,
    /// Largest dip of ψ below zero within a hold, from the exact motion (for the bound
    /// without the margin) [m²/s²].
    worst_dip: f64,
    /// Largest [`hold_dip`] (the a-priori bound from the state and the chosen υ).
    max_dip_bound: f64,
    max_slack: f64,
    start_violations: usize,
    active_periods: usize,
    /// Largest distance to the goal at the end [m].
    final_error: f64,
    /// Largest speed seen [m/s].
    max_speed: f64,
}

fn double_integrator(
    mut robots: Vec<SafetyRobot>,
    goals: &[Vector2<f64>],
    obstacles: &[Obstacle],
    mut filter: Option<&mut CbfFilter>,
    steps: usize,
) -> Outcome {
    let n = robots.len();
    let (mut nom, mut u) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
    let mut out = Outcome {
        min_gap: f64::INFINITY,
        min_obstacle_gap: f64::INFINITY,
        ..Outcome::default()
    };
    for _ in 0..steps {
        nominal(&robots, goals, &mut nom);
        match filter.as_deref_mut() {
            Some(f) => {
                let report = step(f, &robots, obstacles, &nom, T, &mut u);
                out.max_slack = out.max_slack.max(report.slack);
                out.start_violations += report.start_condition_violations;
                out.active_periods += usize::from(report.active);
                let g = *f.gains();
                for i in 0..n {
                    for j in i + 1..n {
                        let (ri, rj) = (&robots[i], &robots[j]);
                        if (ri.h - rj.h).norm() > f.config().sensing_range {
                            continue;
                        }
                        let d = pair_distance(&ri.body, &rj.body);
                        let ai = Vector2::new(u[2 * i], u[2 * i + 1]);
                        let aj = Vector2::new(u[2 * j], u[2 * j + 1]);
                        // ψ over the hold by finite differences of the exact motion
                        for s in 0..=40 {
                            let t0 = T * s as f64 / 40.0;
                            let psi = psi_fd(g.k1, g.k0, |t| b_of(t0 + t, ri, ai, rj, aj, d));
                            out.worst_dip = out.worst_dip.max(-psi);
                        }
                        // the library's a-priori dip bounds it
                        let b = (ri.h - rj.h).norm_squared() - d * d;
                        let c = lower_cubic(&g, ri.h - rj.h, ri.h_dot - rj.h_dot, ai - aj, b);
                        out.max_dip_bound = out.max_dip_bound.max(hold_dip(c, T));
                    }
                }
            }
            None => u.copy_from_slice(&nom),
        }
        // the continuous motion during the hold
        for s in 0..=20 {
            let t = T * s as f64 / 20.0;
            let p = |k: usize| {
                let a = Vector2::new(u[2 * k], u[2 * k + 1]);
                robots[k].h + robots[k].h_dot * t + 0.5 * a * t * t
            };
            for i in 0..n {
                for j in i + 1..n {
                    let d = pair_distance(&robots[i].body, &robots[j].body);
                    out.min_gap = out.min_gap.min((p(i) - p(j)).norm() - d);
                }
                for o in obstacles {
                    let gap = o.nearest(p(i)).distance - o.required_distance(&robots[i].body);
                    out.min_obstacle_gap = out.min_obstacle_gap.min(gap);
                }
            }
        }
        hold_step(&mut robots, &u, T);
        for r in &robots {
            out.max_speed = out.max_speed.max(r.h_dot.norm());
        }
    }
    out.final_error = robots
        .iter()
        .zip(goals)
        .map(|(r, g)| (r.h - g).norm())
        .fold(0.0, f64::max);
    out
}

fn with_margin() -> CbfConfig {
    CbfConfig {
        sensing_range: 2.5,
        accel_max: A,
        hold_margin: true,
        ..CbfConfig::default()
    }
}

fn head_on() -> (Vec<SafetyRobot>, Vec<Vector2<f64>>) {
    let robots = vec![
        point([-2.5, 0.0], [0.0, 0.0], BODY),
        point([2.5, 0.04], [0.0, 0.0], BODY),
    ];
    let goals = vec![Vector2::new(2.5, 0.04), Vector2::new(-2.5, 0.0)];
    (robots, goals)
}

#[test]
fn head_on_pair_keeps_its_distance_with_the_filter_and_collides_without() {
    let (robots, goals) = head_on();
    let d = pair_distance(&BODY, &BODY);

    let free = double_integrator(robots.clone(), &goals, &[], None, 600);
    assert!(
        free.min_gap < -d + 0.1,
        "without the filter they pass within {} m",
        free.min_gap + d
    );

    // with the sampled-data margin: b ≥ 0 at all times, not only at the samples
    let mut filter = CbfFilter::new(with_margin()).unwrap();
    let safe = double_integrator(robots.clone(), &goals, &[], Some(&mut filter), 600);
    eprintln!("with margin: {safe:?}");
    assert!(safe.min_gap >= -1e-6, "min gap {}", safe.min_gap);
    assert!(safe.max_slack < 1e-7 && safe.start_violations == 0);
    assert!(safe.active_periods > 10);
    // and the swap completes: they slide past each other
    assert!(safe.final_error < 0.05, "final error {}", safe.final_error);
    // the range was enough for the start condition at the speeds reached
    assert!(min_sensing_range(d, 2.0 * safe.max_speed, 2.0, T) <= 2.5);

    // without the margin: never closer than the stated bound √(D² − ε̄/k₀), ε̄ the largest
    // dip of ψ in a hold (bounded a priori by hold_dip)
    let mut filter = CbfFilter::new(CbfConfig {
        hold_margin: false,
        ..with_margin()
    })
    .unwrap();
    let plain = double_integrator(robots, &goals, &[], Some(&mut filter), 600);
    eprintln!("without margin: {plain:?}");
    assert!(plain.max_dip_bound + 1e-6 >= plain.worst_dip);
    let bound = distance_bound_without_margin(filter.gains(), d, plain.max_dip_bound);
    eprintln!("stated bound without the margin: {bound} m (D = {d} m)");
    assert!(
        plain.min_gap + d >= bound - 1e-9,
        "distance {} below the bound {bound}",
        plain.min_gap + d
    );
    // (a guarantee on the output points; only the margin guarantees dist ≥ D itself)
    assert!(bound > 0.4, "the bound {bound} says little");
    assert!(plain.final_error < 0.05);
}

#[test]
fn antipodal_swap_of_six_keeps_every_pair_apart() {
    let n = 6;
    let (robots, goals) = antipodal(n, 2.5, BODY);
    let free = double_integrator(robots.clone(), &goals, &[], None, 800);
    assert!(
        free.min_gap < -0.3,
        "without the filter: min gap {}",
        free.min_gap
    );
    let mut filter = CbfFilter::new(with_margin()).unwrap();
    let safe = double_integrator(robots, &goals, &[], Some(&mut filter), 800);
    eprintln!("swap of six: {safe:?}");
    assert!(safe.min_gap >= -1e-6, "min gap {}", safe.min_gap);
    assert!(safe.max_slack < 1e-7 && safe.start_violations == 0);
}

#[test]
fn wall_and_its_end_keep_their_distance() {
    // the path to the goal runs into a wall and past its end point
    let wall = Obstacle::segment([1.5, -1.5], [1.5, 0.3]);
    let robots = vec![point([0.0, 0.5], [0.3, -0.2], BODY)];
    let goals = vec![Vector2::new(3.0, 0.0)];
    let free = double_integrator(robots.clone(), &goals, &[wall], None, 400);
    assert!(
        free.min_obstacle_gap < -0.25,
        "without the filter: gap {}",
        free.min_obstacle_gap
    );
    let mut filter = CbfFilter::new(with_margin()).unwrap();
    let safe = double_integrator(robots, &goals, &[wall], Some(&mut filter), 400);
    eprintln!("wall: {safe:?}");
    assert!(
        safe.min_obstacle_gap >= -1e-6,
        "gap {}",
        safe.min_obstacle_gap
    );
    assert!(safe.max_slack < 1e-7 && safe.start_violations == 0);
    assert!(safe.active_periods > 5);
    // the goal lies behind the wall: the plain PD pushes into it and the robot waits there
    // (a deadlock the filter does not resolve by itself)
    assert!(safe.final_error > 1.0);
}

/// Two Pioneers (eq. 7, θ of the paper) with the command `(u_ref, ω_ref)` held for T and
/// the Pioneer's limits, driven head-on: the body discs never touch with the filter and do
/// without it.
#[test]
fn two_pioneers_with_their_dynamics_do_not_touch() {
    let p = preset("pioneer3dx-camera").unwrap();
    let a = 0.15;
    let model = Unicycle::new(p.theta, a, PIONEER_LIMITS).unwrap();
    let body = Body::new(0.25, a).unwrap();
    let goals = [Vector2::new(3.0, 0.06), Vector2::new(-3.0, 0.0)];
    let run = |mut filter: Option<&mut CbfFilter>| -> (f64, f64) {
        let mut x = [
            [-3.0, 0.0, 0.0, 0.0, 0.0],
            [3.0, 0.06, std::f64::consts::PI, 0.0, 0.0],
        ];
        let mut prev: [Option<Command>; 2] = [None, None];
        let (mut nom, mut u) = ([0.0; 4], [0.0; 4]);
        let mut scratch = [0.0; 5 * RK4_SCRATCH];
        let (mut min_clearance, mut final_error) = (f64::INFINITY, 0.0);
        for _ in 0..500 {
            let robots = [
                SafetyRobot::from_model(&model, &x[0], body, prev[0]),
                SafetyRobot::from_model(&model, &x[1], body, prev[1]),
            ];
            nominal(&robots, &goals, &mut nom);
            match filter.as_deref_mut() {
                Some(f) => {
                    let input = SafetyInput {
                        robots: &robots,
                        obstacles: &[],
                        nominal: &nom,
                        period: T,
                    };
                    f.filter(&input, &mut u).unwrap();
                }
                None => u = nom,
            }
            for i in 0..2 {
                let cmd = robots[i].map.apply(Vector2::new(u[2 * i], u[2 * i + 1]));
                let (sent, _) = PIONEER_LIMITS.apply(cmd, prev[i], T);
                prev[i] = Some(sent);
                for _ in 0..10 {
                    rk4_step(
                        |_, s, out| model.derivative(s, sent, &[0.0; 5], out),
                        0.0,
                        T / 10.0,
                        &mut x[i],
                        &mut scratch,
                    );
                }
            }
            let h = |k: usize| Vector2::new(x[k][0], x[k][1]);
            min_clearance =
                min_clearance.min(body_clearance(h(0), x[0][2], &body, h(1), x[1][2], &body));
            final_error = (h(0) - goals[0]).norm().max((h(1) - goals[1]).norm());
        }
        (min_clearance, final_error)
    };
    let (free, _) = run(None);
    assert!(
        free < 0.0,
        "without the filter the bodies overlap ({free} m)"
    );
    let mut filter = CbfFilter::new(CbfConfig {
        sensing_range: 2.5,
        ..CbfConfig::default()
    })
    .unwrap();
    let (safe, error) = run(Some(&mut filter));
    eprintln!("pioneers: clearance {safe} m, final error {error} m");
    assert!(safe > 0.0, "body clearance {safe} m");
}
