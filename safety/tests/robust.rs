//! The robust margin and the delay compensation of the filter, checked against the
//! motion, not the filter's algebra:
//! - each solved period meets the QP's KKT conditions, and the barrier inequality
//!   `ψ ≥ 0` (recomputed by finite differences of the motion) holds for the *worst* model
//!   error `|δ_i| ≤ ε₀ + ε_v|ḣ_i|` on `ḧ = υ + δ`, which it does not without the margin;
//! - a closed loop whose plant adds that worst error keeps its distance with the margin
//!   and collides without it;
//! - with a measurement delay of d periods, the compensated filter returns what a filter
//!   fed the current state returns (the prediction is exact for `ḧ = υ`), keeps the
//!   distance, and the uncompensated one does not.

mod common;

use common::{antipodal, b_of, check_kkt, hold_step, point, psi_fd, step};
use formation_core::nalgebra::Vector2;
use formation_core::safety::{Body, SafetyRobot, pair_distance};
use formation_safety::{CbfConfig, CbfFilter};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const BODY: Body = Body {
    radius: 0.2,
    offset: 0.1,
};
const T: f64 = 0.1;
const EPS0: f64 = 0.1;
const EPS_V: f64 = 0.5;

fn robust() -> CbfConfig {
    CbfConfig {
        robust_margin: EPS0,
        robust_speed_gain: EPS_V,
        ..CbfConfig::default()
    }
}

/// `n` point robots at least `D` apart in a 3 m box, moving and pulled toward the centre.
fn crowd(rng: &mut StdRng, n: usize) -> (Vec<SafetyRobot>, Vec<f64>) {
    let d = pair_distance(&BODY, &BODY);
    let mut robots: Vec<SafetyRobot> = Vec::new();
    while robots.len() < n {
        let h = Vector2::new(rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5));
        if robots.iter().all(|r| (r.h - h).norm() > d + 0.1) {
            let v = -h * rng.random_range(0.1..0.4);
            robots.push(point([h.x, h.y], [v.x, v.y], BODY));
        }
    }
    let nominal = robots
        .iter()
        .flat_map(|r| {
            let a = -r.h * rng.random_range(0.5..2.0);
            [a.x, a.y]
        })
        .collect();
    (robots, nominal)
}

/// `ψ` of the pair `(i, j)` by finite differences of the motion with accelerations `a`.
fn psi_of(
    config: &CbfConfig,
    robots: &[SafetyRobot],
    i: usize,
    j: usize,
    ai: Vector2<f64>,
    aj: Vector2<f64>,
) -> f64 {
    let g = config.gains();
    let d = pair_distance(&robots[i].body, &robots[j].body);
    psi_fd(g.k1, g.k0, |t| b_of(t, &robots[i], ai, &robots[j], aj, d))
}

/// The worst model error of robot i against j: `ε_i` toward j.
fn worst(robots: &[SafetyRobot], i: usize, j: usize) -> Vector2<f64> {
    let toward = (robots[j].h - robots[i].h).normalize();
    (EPS0 + EPS_V * robots[i].h_dot.norm()) * toward
}

#[test]
fn robust_rows_keep_psi_nonnegative_for_the_worst_bounded_model_error() {
    let mut rng = StdRng::seed_from_u64(13);
    let (mut checked, mut plain_violated) = (0, 0);
    for _ in 0..40 {
        let n = rng.random_range(2..7);
        let (robots, nominal) = crowd(&mut rng, n);
        let mut u = vec![0.0; 2 * n];
        let mut filter = CbfFilter::new(robust()).unwrap();
        let report = step(&mut filter, &robots, &[], &nominal, T, &mut u);
        assert!(report.slack < 1e-8, "slack {}", report.slack);
        if let Some(qp) = filter.last_qp() {
            check_kkt(&qp, 1e-5);
        }
        let mut plain_u = vec![0.0; 2 * n];
        let mut plain = CbfFilter::new(CbfConfig::default()).unwrap();
        step(&mut plain, &robots, &[], &nominal, T, &mut plain_u);
        let acc = |u: &[f64], k: usize| Vector2::new(u[2 * k], u[2 * k + 1]);
        for i in 0..n {
            for j in i + 1..n {
                if (robots[i].h - robots[j].h).norm() > robust().sensing_range {
                    continue;
                }
                let (di, dj) = (worst(&robots, i, j), worst(&robots, j, i));
                // every error within the bound: the worst one and a few others
                for s in 0..8 {
                    let th = std::f64::consts::TAU * s as f64 / 8.0;
                    let rot = |v: Vector2<f64>| {
                        Vector2::new(
                            v.x * th.cos() - v.y * th.sin(),
                            v.x * th.sin() + v.y * th.cos(),
                        )
                    };
                    let psi = psi_of(
                        &robust(),
                        &robots,
                        i,
                        j,
                        acc(&u, i) + rot(di),
                        acc(&u, j) + rot(dj),
                    );
                    assert!(psi >= -1e-5, "ψ = {psi} < 0 for robots {i}, {j}, error {s}");
                }
                let psi_plain = psi_of(
                    &robust(),
                    &robots,
                    i,
                    j,
                    acc(&plain_u, i) + di,
                    acc(&plain_u, j) + dj,
                );
                plain_violated += usize::from(psi_plain < -1e-3);
                checked += 1;
            }
        }
    }
    assert!(checked > 50, "{checked} pairs");
    // without the margin the worst error breaks the barrier of the pairs it binds
    assert!(plain_violated > 5, "{plain_violated} of {checked}");
}

/// Six point robots swapping through the centre of a circle; the plant is
/// `ḧ_i = υ_i + δ_i` with `δ_i` the worst error allowed by the bound, toward the nearest
/// other robot, held with `υ`. Returns the smallest `dist − D` over the run (sampled
/// within each hold) and the largest final distance to the goal.
fn disturbed_swap(config: CbfConfig, disturbed: bool) -> (f64, f64) {
    let n = 6;
    let (mut robots, goals) = antipodal(n, 2.5, BODY);
    let mut filter = CbfFilter::new(config).unwrap();
    let (mut nom, mut u, mut plant) = (vec![0.0; 2 * n], vec![0.0; 2 * n], vec![0.0; 2 * n]);
    let d = pair_distance(&BODY, &BODY);
    let mut min_gap = f64::INFINITY;
    for _ in 0..800 {
        for (i, r) in robots.iter().enumerate() {
            let v_ref = 0.6 * (goals[i] - r.h);
            let v_ref = v_ref * (0.5 / v_ref.norm().max(0.5));
            let a = 1.5 * (v_ref - r.h_dot);
            let a = a * (0.8 / a.norm().max(0.8));
            nom[2 * i] = a.x;
            nom[2 * i + 1] = a.y;
        }
        let report = step(&mut filter, &robots, &[], &nom, T, &mut u);
        assert!(report.slack < 1e-6, "slack {}", report.slack);
        plant.copy_from_slice(&u);
        if disturbed {
            for i in 0..n {
                let j = (0..n)
                    .filter(|&j| j != i)
                    .min_by(|&a, &b| {
                        let da = (robots[a].h - robots[i].h).norm();
                        let db = (robots[b].h - robots[i].h).norm();
                        da.total_cmp(&db)
                    })
                    .unwrap();
                let e = worst(&robots, i, j);
                plant[2 * i] += e.x;
                plant[2 * i + 1] += e.y;
            }
        }
        for s in 0..=10 {
            let t = T * s as f64 / 10.0;
            let p = |k: usize| {
                let a = Vector2::new(plant[2 * k], plant[2 * k + 1]);
                robots[k].h + robots[k].h_dot * t + 0.5 * a * t * t
            };
            for i in 0..n {
                for j in i + 1..n {
                    min_gap = min_gap.min((p(i) - p(j)).norm() - d);
                }
            }
        }
        hold_step(&mut robots, &plant, T);
    }
    let error = robots
        .iter()
        .zip(&goals)
        .map(|(r, g)| (r.h - g).norm())
        .fold(0.0, f64::max);
    (min_gap, error)
}

#[test]
fn the_margin_keeps_a_disturbed_swap_apart_and_its_absence_does_not() {
    // with the sampled-data margin, so that the only error left is the model's
    let base = CbfConfig {
        sensing_range: 2.5,
        right_hand_bias: 0.3,
        accel_max: 1.0,
        hold_margin: true,
        ..CbfConfig::default()
    };
    // the nominal model is exact: no contact
    let (exact, _) = disturbed_swap(base, false);
    assert!(exact >= -1e-6, "exact model: gap {exact}");
    // the worst bounded error pushes every robot toward its neighbour
    let (plain, _) = disturbed_swap(base, true);
    assert!(plain < -0.01, "without the margin: gap {plain}");
    let (safe, error) = disturbed_swap(
        CbfConfig {
            robust_margin: EPS0,
            robust_speed_gain: EPS_V,
            ..base
        },
        true,
    );
    eprintln!("disturbed swap: gap without margin {plain} m, with {safe} m, final error {error} m");
    assert!(safe >= -1e-6, "with the margin: gap {safe}");
}

/// A head-on pair seen through a measurement delay of `delay` periods (the filter gets the
/// state of `delay` periods ago, the first state before that). Returns the smallest
/// `dist − D` and the largest difference between the filter's `υ` and that of a filter
/// fed the true current state.
fn delayed_head_on(config: CbfConfig, delay: usize) -> (f64, f64) {
    let mut robots = vec![
        point([-2.5, 0.0], [0.0, 0.0], BODY),
        point([2.5, 0.05], [0.0, 0.0], BODY),
    ];
    let goals = [Vector2::new(2.5, 0.05), Vector2::new(-2.5, 0.0)];
    let mut past: Vec<Vec<SafetyRobot>> = vec![robots.clone(); delay + 1];
    let mut filter = CbfFilter::new(config).unwrap();
    let mut reference = CbfFilter::new(CbfConfig {
        delay_periods: 0,
        ..config
    })
    .unwrap();
    let (mut nom, mut u, mut u_ref) = ([0.0; 4], [0.0; 4], [0.0; 4]);
    let d = pair_distance(&BODY, &BODY);
    let (mut min_gap, mut worst_diff) = (f64::INFINITY, 0.0f64);
    for k in 0..300usize {
        // the nominal uses the true state in both, so that only the filter sees the delay
        for (i, r) in robots.iter().enumerate() {
            let a = 1.2 * (goals[i] - r.h) - 2.0 * r.h_dot;
            let a = a * (1.0 / a.norm().max(1.0));
            nom[2 * i] = a.x;
            nom[2 * i + 1] = a.y;
        }
        let seen = &past[k.saturating_sub(delay) % (delay + 1)];
        step(&mut filter, seen, &[], &nom, T, &mut u);
        step(&mut reference, &robots, &[], &nom, T, &mut u_ref);
        for (a, b) in u.iter().zip(&u_ref) {
            worst_diff = worst_diff.max((a - b).abs());
        }
        for s in 0..=10 {
            let t = T * s as f64 / 10.0;
            let p = |k: usize| {
                let a = Vector2::new(u[2 * k], u[2 * k + 1]);
                robots[k].h + robots[k].h_dot * t + 0.5 * a * t * t
            };
            min_gap = min_gap.min((p(0) - p(1)).norm() - d);
        }
        hold_step(&mut robots, &u, T);
        past[(k + 1) % (delay + 1)] = robots.clone();
    }
    (min_gap, worst_diff)
}

#[test]
fn delay_compensation_predicts_exactly_and_keeps_the_distance() {
    let base = CbfConfig {
        sensing_range: 2.5,
        accel_max: 1.0,
        hold_margin: true,
        ..CbfConfig::default()
    };
    let delay = 3;
    let (late, _) = delayed_head_on(base, delay);
    assert!(late < -0.01, "uncompensated: gap {late}");
    let (gap, diff) = delayed_head_on(
        CbfConfig {
            delay_periods: delay as u32,
            ..base
        },
        delay,
    );
    eprintln!("delay {delay}: gap uncompensated {late} m, compensated {gap} m, |Δυ| ≤ {diff}");
    assert!(
        diff < 1e-4,
        "the prediction is not the current state: |Δυ| = {diff}"
    );
    assert!(gap >= -1e-6, "compensated: gap {gap}");
}

#[test]
fn robust_settings_are_checked() {
    for (c, field) in [
        (
            CbfConfig {
                robust_margin: -0.1,
                ..CbfConfig::default()
            },
            "robust_margin",
        ),
        (
            CbfConfig {
                robust_speed_gain: f64::NAN,
                ..CbfConfig::default()
            },
            "robust_speed_gain",
        ),
        (
            CbfConfig {
                delay_periods: 101,
                ..CbfConfig::default()
            },
            "delay_periods",
        ),
    ] {
        let e = CbfFilter::new(c).unwrap_err().to_string();
        assert!(e.contains(field), "{e}");
    }
    // the defaults change nothing: the tightening is exactly 0
    assert_eq!(CbfConfig::default().robust_bound(3.0), 0.0);
    assert_eq!(robust().robust_bound(2.0), EPS0 + 2.0 * EPS_V);
}
