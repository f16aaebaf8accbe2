//! One period of the barrier-certificate filter: the QP's optimality conditions, the
//! barrier inequality recomputed from the motion, the limit rows against the unicycle's own
//! (14), the slack, the untouched nominal, rebuilding, and the errors.

mod common;

use approx::assert_relative_eq;
use common::{b_of, check_kkt, point, psi_fd, step};
use formation_core::nalgebra::Vector2;
use formation_core::safety::{
    AffineCommandMap, Body, Constraint, FilterStatus, GeometryError, SafetyRobot, SolverFailure,
    pair_distance,
};
use formation_core::{
    Command, CommandLimits, Obstacle, OutputLinearization, SafetyError, SafetyFilter, SafetyInput,
};
use formation_safety::barrier::pair_row;
use formation_safety::{CbfConfig, CbfFilter, RowKind};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use robots::Unicycle;
use robots::presets::preset;

const BODY: Body = Body {
    radius: 0.2,
    offset: 0.1,
};

/// `n` point robots in a 3 m box, at least `D` apart, driven at one another.
fn crowd(rng: &mut StdRng, n: usize) -> (Vec<formation_core::SafetyRobot>, Vec<f64>) {
    let d = pair_distance(&BODY, &BODY);
    let mut robots: Vec<formation_core::SafetyRobot> = Vec::new();
    while robots.len() < n {
        let h = [rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5)];
        if robots
            .iter()
            .all(|r| (r.h - Vector2::from(h)).norm() > d + 0.05)
        {
            let toward = -Vector2::from(h) * rng.random_range(0.1..0.4);
            robots.push(point(h, [toward.x, toward.y], BODY));
        }
    }
    // nominal: accelerate toward the centre
    let nominal = robots
        .iter()
        .flat_map(|r| {
            let a = -r.h * rng.random_range(0.5..2.0);
            [a.x, a.y]
        })
        .collect();
    (robots, nominal)
}

#[test]
fn kkt_conditions_hold_at_the_returned_solution() {
    let mut rng = StdRng::seed_from_u64(11);
    let walls = [
        Obstacle::segment([-2.2, -2.0], [-2.2, 2.0]),
        Obstacle::circle([1.9, 1.9], 0.2),
    ];
    let mut solved = 0;
    for trial in 0..40 {
        let n = rng.random_range(2..9);
        let (mut robots, nominal) = crowd(&mut rng, n);
        if trial % 2 == 0 {
            // some robots with limits and a rate window, some with an acceleration bound
            for r in robots.iter_mut().step_by(2) {
                r.limits = CommandLimits {
                    u_max: 0.8,
                    w_max: 0.9,
                    v_max: f64::INFINITY,
                    du_max: Some(2.0),
                    dw_max: None,
                };
                r.previous = Some(Command::new(0.1, -0.1));
            }
        }
        let config = CbfConfig {
            accel_max: if trial % 3 == 0 { 3.0 } else { f64::INFINITY },
            hold_margin: trial % 3 == 0,
            ..CbfConfig::default()
        };
        let mut filter = CbfFilter::new(config).unwrap();
        let mut u = vec![0.0; 2 * n];
        let report = step(&mut filter, &robots, &walls, &nominal, 0.1, &mut u);
        let Some(qp) = filter.last_qp() else {
            assert_eq!(report.status, FilterStatus::Inactive);
            continue;
        };
        solved += 1;
        assert!(report.active);

        check_kkt(&qp, 10.0 * filter.config().tolerance);
        // the returned υ is the QP's x, and σ its last entry
        assert_eq!(&qp.x[..2 * n], &u[..]);
        assert_relative_eq!(qp.x[2 * n].max(0.0), report.slack);
    }
    assert!(solved >= 30, "only {solved} of 40 trials needed the QP");
}

#[test]
fn barrier_inequality_holds_on_every_solved_period() {
    let mut rng = StdRng::seed_from_u64(5);
    let config = CbfConfig::default();
    let g = config.gains();
    let mut checked = 0;
    for _ in 0..40 {
        let n = rng.random_range(2..8);
        let (robots, nominal) = crowd(&mut rng, n);
        let mut filter = CbfFilter::new(config).unwrap();
        let mut u = vec![0.0; 2 * n];
        let report = step(&mut filter, &robots, &[], &nominal, 0.1, &mut u);
        // point robots without limits can always spread out: the barriers are feasible
        assert!(
            report.slack < 1e-8,
            "slack {} on a feasible problem",
            report.slack
        );
        let acc = |k: usize| Vector2::new(u[2 * k], u[2 * k + 1]);
        let mut nominal_violates = false;
        for i in 0..n {
            for j in i + 1..n {
                if (robots[i].h - robots[j].h).norm() > config.sensing_range {
                    continue;
                }
                let d = pair_distance(&robots[i].body, &robots[j].body);
                let psi = psi_fd(g.k1, g.k0, |t| {
                    b_of(t, &robots[i], acc(i), &robots[j], acc(j), d)
                });
                assert!(psi >= -1e-5, "ψ = {psi} < 0 for robots {i}, {j}");
                let an = |k: usize| Vector2::new(nominal[2 * k], nominal[2 * k + 1]);
                let psi_nom = psi_fd(g.k1, g.k0, |t| {
                    b_of(t, &robots[i], an(i), &robots[j], an(j), d)
                });
                nominal_violates |= psi_nom < -1e-3;
                checked += 1;
            }
        }
        assert_eq!(
            nominal_violates, report.active,
            "the filter acts exactly when needed"
        );
    }
    assert!(checked > 100);
}

#[test]
fn slack_is_zero_when_feasible_and_positive_when_the_barrier_cannot_be_met() {
    let d = pair_distance(&BODY, &BODY);
    // closing at 2 m/s, 1 m apart, with at most 0.2 m/s² of braking each: cannot hold
    let robots = [
        point([0.0, 0.0], [1.0, 0.0], BODY),
        point([1.0, 0.0], [-1.0, 0.0], BODY),
    ];
    let nominal = [0.0; 4];
    let config = CbfConfig {
        accel_max: 0.2,
        ..CbfConfig::default()
    };
    let g = config.gains();
    let mut filter = CbfFilter::new(config).unwrap();
    let mut u = [0.0; 4];
    let report = step(&mut filter, &robots, &[], &nominal, 0.1, &mut u);
    assert!(report.slack > 0.1, "slack {}", report.slack);
    assert_eq!(
        report.binding,
        Some(Constraint::Pair {
            first: 0,
            second: 1
        })
    );
    // it brakes as hard as it may: the acceleration bounds are active
    assert_relative_eq!(u[0], -0.2, epsilon = 1e-6);
    assert_relative_eq!(u[2], 0.2, epsilon = 1e-6);
    // and the relaxed barrier holds with equality: ψ = −2|dp|σ
    let row = pair_row(
        &g,
        None,
        robots[0].h,
        robots[0].h_dot,
        robots[1].h,
        robots[1].h_dot,
        d,
    )
    .unwrap();
    let alpha = Vector2::new(u[0] - u[2], u[1] - u[3]);
    assert_relative_eq!(
        row.psi(&g, alpha),
        -2.0 * row.distance * report.slack,
        epsilon = 1e-5
    );
    check_kkt(&filter.last_qp().unwrap(), 10.0 * filter.config().tolerance);

    // the same pair closing slowly: the barrier is active, but met without slack
    let slow = [
        point([0.0, 0.0], [0.3, 0.0], BODY),
        point([1.0, 0.0], [-0.3, 0.0], BODY),
    ];
    let mut filter = CbfFilter::new(CbfConfig::default()).unwrap();
    let report = step(&mut filter, &slow, &[], &nominal, 0.1, &mut u);
    assert!(report.active);
    assert!(
        report.slack < 1e-8,
        "slack {} on a feasible problem",
        report.slack
    );
    assert!(u[0] < -1e-3 && u[2] > 1e-3);
}

#[test]
fn nominal_passes_unchanged_when_no_constraint_is_active() {
    let mut filter = CbfFilter::new(CbfConfig::default()).unwrap();
    let nominal = [0.3, -0.2, -0.1, 0.4];
    let mut u = [0.0; 4];
    let cases = [
        // out of range
        [
            point([0.0, 0.0], [1.0, 0.0], BODY),
            point([5.0, 0.0], [-1.0, 0.0], BODY),
        ],
        // in range, close, separating fast
        [
            point([0.0, 0.0], [-0.5, 0.0], BODY),
            point([0.7, 0.0], [0.5, 0.0], BODY),
        ],
        // in range, approaching slowly from far enough
        [
            point([0.0, 0.0], [0.05, 0.0], BODY),
            point([1.8, 0.0], [-0.05, 0.0], BODY),
        ],
    ];
    for (k, robots) in cases.iter().enumerate() {
        filter.reset();
        let report = step(&mut filter, robots, &[], &nominal, 0.1, &mut u);
        assert_eq!(report.status, FilterStatus::Inactive, "case {k}");
        assert!(!report.active && report.slack == 0.0 && report.correction == 0.0);
        assert_eq!(u, nominal, "case {k}: the nominal must pass bit for bit");
        assert!(filter.last_qp().is_none());
        assert_eq!(report.pairs, usize::from(k > 0));
    }
    // the same nominal, now closing fast at short range: filtered
    let close = [
        point([0.0, 0.0], [0.5, 0.0], BODY),
        point([0.8, 0.0], [-0.5, 0.0], BODY),
    ];
    filter.reset();
    let report = step(&mut filter, &close, &[], &nominal, 0.1, &mut u);
    assert_eq!(report.status, FilterStatus::Solved);
    assert!(report.active && report.correction > 0.1);
}

fn pioneer(a: f64, limits: CommandLimits) -> Unicycle {
    let p = preset("pioneer3dx-camera").unwrap();
    Unicycle::new(p.theta, a, limits).unwrap()
}

#[test]
fn affine_map_is_eq_14_exactly() {
    let mut rng = StdRng::seed_from_u64(3);
    let theta = preset("pioneer3dx-camera").unwrap().theta.0;
    for _ in 0..500 {
        let a = rng.random_range(0.05..0.4) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let robot = pioneer(a, CommandLimits::unbounded());
        let x = [
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
            rng.random_range(-7.0..7.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-2.0..2.0),
        ];
        let map = AffineCommandMap::from_model(&robot, &x);
        // M = diag(θ₁, θ₂) M(ψ)⁻¹ of (14), in closed form
        let (s, c) = x[2].sin_cos();
        let expected = [
            [theta[0] * c, theta[0] * s],
            [-theta[1] * s / a, theta[1] * c / a],
        ];
        for r in 0..2 {
            for k in 0..2 {
                assert_relative_eq!(map.m[r][k], expected[r][k], epsilon = 1e-12);
            }
        }
        assert_eq!(map.m[2], [0.0, 0.0]);
        for _ in 0..4 {
            let v = Vector2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
            let exact = robot.linearizing_input(&x, v);
            let affine = map.apply(v);
            let scale = 1.0 + exact.u_ref.abs() + exact.w_ref.abs();
            assert!(AffineCommandMap::defect(&robot, &x, v) <= 1e-13 * scale);
            assert_relative_eq!(affine.u_ref, exact.u_ref, epsilon = 1e-13 * scale);
            assert_relative_eq!(affine.w_ref, exact.w_ref, epsilon = 1e-13 * scale);
        }
    }
}

/// The command window `[lo, hi]` the actuator allows on channel `ch`.
fn window(l: &CommandLimits, prev: Option<Command>, period: f64, ch: usize) -> (f64, f64) {
    let (max, rate, p) = match ch {
        0 => (l.u_max, l.du_max, prev.map(|c| c.u_ref)),
        _ => (l.w_max, l.dw_max, prev.map(|c| c.w_ref)),
    };
    match (rate, p) {
        (Some(r), Some(p)) => ((-max).max(p - r * period), max.min(p + r * period)),
        _ => (-max, max),
    }
}

#[test]
fn limit_rows_give_commands_within_the_limits_through_the_unicycles_own_eq_14() {
    let mut rng = StdRng::seed_from_u64(17);
    let limits = CommandLimits {
        u_max: 0.5,
        w_max: 0.8,
        v_max: f64::INFINITY,
        du_max: Some(1.0),
        dw_max: Some(4.0),
    };
    let period = 0.1;
    let mut binding = 0;
    for _ in 0..200 {
        let n = rng.random_range(1..4);
        let mut models = Vec::new();
        let mut states = Vec::new();
        let mut robots: Vec<SafetyRobot> = Vec::new();
        while robots.len() < n {
            let model = pioneer(rng.random_range(0.1..0.3), limits);
            let x = [
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-3.2..3.2),
                rng.random_range(-0.4..0.4),
                rng.random_range(-0.6..0.6),
            ];
            let body = Body::new(0.2, model.a()).unwrap();
            // the previous command: what (14) gave at rest acceleration, within the limits
            let prev = limits
                .apply(model.linearizing_input(&x, Vector2::zeros()), None, period)
                .0;
            let r = SafetyRobot::from_model(&model, &x, body, Some(prev));
            if robots
                .iter()
                .all(|o| (o.h - r.h).norm() > pair_distance(&o.body, &body))
            {
                robots.push(r);
                models.push(model);
                states.push(x);
            }
        }
        let nominal: Vec<f64> = (0..2 * n).map(|_| rng.random_range(-4.0..4.0)).collect();
        let mut filter = CbfFilter::new(CbfConfig::default()).unwrap();
        let mut u = vec![0.0; 2 * n];
        let input = SafetyInput {
            robots: &robots,
            obstacles: &[],
            nominal: &nominal,
            period,
        };
        let Ok(report) = filter.filter(&input, &mut u) else {
            panic!("the limits alone are always feasible for a unicycle");
        };
        assert_eq!(report.unenforceable_limits, 0);
        for i in 0..n {
            let v = Vector2::new(u[2 * i], u[2 * i + 1]);
            // the command the unicycle's own (14) gives for the filtered υ
            let cmd = models[i].linearizing_input(&states[i], v);
            for (ch, value) in [(0, cmd.u_ref), (1, cmd.w_ref)] {
                let (lo, hi) = window(&limits, robots[i].previous, period, ch);
                assert!(
                    value >= lo - 1e-6 && value <= hi + 1e-6,
                    "channel {ch}: {value} outside [{lo}, {hi}]"
                );
                if (value - hi).abs() < 1e-6 || (value - lo).abs() < 1e-6 {
                    binding += 1;
                }
            }
            // and the actuator passes it unchanged
            let (sent, _) = limits.apply(cmd, robots[i].previous, period);
            assert_relative_eq!(sent.u_ref, cmd.u_ref, epsilon = 1e-6);
            assert_relative_eq!(sent.w_ref, cmd.w_ref, epsilon = 1e-6);
        }
        if let Some(qp) = filter.last_qp() {
            check_kkt(&qp, 10.0 * filter.config().tolerance);
            // each live limit row, evaluated at x, is (command − bound)/|M_r| by (14)
            for (row, kind) in qp.kinds.iter().enumerate() {
                let RowKind::Limit {
                    robot,
                    channel,
                    upper,
                } = *kind
                else {
                    continue;
                };
                let mut ax = 0.0;
                for j in 0..qp.x.len() {
                    for k in qp.colptr[j]..qp.colptr[j + 1] {
                        if qp.rowval[k] == row {
                            ax += qp.nzval[k] * qp.x[j];
                        }
                    }
                }
                let v = Vector2::new(qp.x[2 * robot], qp.x[2 * robot + 1]);
                let cmd = models[robot].linearizing_input(&states[robot], v);
                let value = [cmd.u_ref, cmd.w_ref][channel];
                let (lo, hi) = window(&limits, robots[robot].previous, period, channel);
                let norm = Vector2::from(robots[robot].map.m[channel]).norm();
                let expected = if upper {
                    (value - hi) / norm
                } else {
                    (lo - value) / norm
                };
                assert_relative_eq!(ax - qp.b[row], expected, epsilon = 1e-9);
            }
        }
    }
    assert!(
        binding > 50,
        "only {binding} binding limits: the test would not see a wrong map"
    );
}

#[test]
fn obstacles_bend_the_approach() {
    let config = CbfConfig::default();
    let g = config.gains();
    let wall = Obstacle::segment([1.0, -3.0], [1.0, 3.0]);
    let disc = Obstacle::circle([-1.0, 0.0], 0.3);
    let robot = [point([0.0, 0.0], [0.6, 0.2], BODY)];
    let mut filter = CbfFilter::new(config).unwrap();
    let mut u = [0.0; 2];
    let report = step(&mut filter, &robot, &[wall, disc], &[0.5, 0.0], 0.1, &mut u);
    assert!(report.active);
    assert_eq!(report.obstacle_pairs, 2);
    assert_eq!(
        report.binding,
        Some(Constraint::Obstacle {
            robot: 0,
            obstacle: 0
        })
    );
    // ψ of the wall, by finite differences of dist(h(t), wall)²
    let a = Vector2::from([u[0], u[1]]);
    let r = &robot[0];
    let dd = wall.required_distance(&BODY);
    let psi = psi_fd(g.k1, g.k0, |t| {
        let p = r.h + r.h_dot * t + 0.5 * a * t * t;
        wall.nearest(p).distance.powi(2) - dd * dd
    });
    assert!(psi >= -1e-5, "ψ = {psi}");
    // true body clearances: the axle is 0.1 m behind h; the wall 1.1 − 0.2, the disc 0.9 − 0.3 − 0.2
    assert_relative_eq!(report.min_obstacle_clearance, 0.4, epsilon = 1e-12);
    assert_eq!(
        report.closest_obstacle,
        Some(Constraint::Obstacle {
            robot: 0,
            obstacle: 1
        })
    );
}

#[test]
fn the_pattern_is_kept_while_pairs_leave_and_rebuilt_when_one_enters() {
    let mut filter = CbfFilter::new(CbfConfig::default()).unwrap();
    let mut u = [0.0; 6];
    let nominal = [1.0, 0.0, -1.0, 0.0, 0.0, 0.0];
    let mut robots = [
        point([0.0, 0.0], [0.4, 0.0], BODY),
        point([1.0, 0.0], [-0.4, 0.0], BODY),
        point([1.0, 1.5], [0.0, 0.0], BODY),
    ];
    let first = step(&mut filter, &robots, &[], &nominal, 0.1, &mut u);
    assert!(first.rebuilt && first.pairs == 3);
    // the third robot leaves the range: a subset, no rebuild
    robots[2].h = Vector2::new(1.0, 5.0);
    let r = step(&mut filter, &robots, &[], &nominal, 0.1, &mut u);
    assert!(!r.rebuilt && r.pairs == 1 && r.active);
    check_kkt(&filter.last_qp().unwrap(), 10.0 * filter.config().tolerance);
    // and comes back: still in the pattern
    robots[2].h = Vector2::new(1.0, 1.5);
    let r = step(&mut filter, &robots, &[], &nominal, 0.1, &mut u);
    assert!(!r.rebuilt && r.pairs == 3);
    assert_eq!(filter.rebuilds(), 1);
    // an obstacle row the pattern lacks: rebuilt
    let r = step(
        &mut filter,
        &robots,
        &[Obstacle::circle([-1.0, 0.0], 0.2)],
        &nominal,
        0.1,
        &mut u,
    );
    assert!(r.rebuilt && r.obstacle_pairs == 2);
    assert_eq!(filter.rebuilds(), 2);
}

fn try_step(
    filter: &mut CbfFilter,
    robots: &[SafetyRobot],
    nominal: &[f64],
    u: &mut [f64],
) -> Result<formation_core::SafetyReport, SafetyError> {
    let input = SafetyInput {
        robots,
        obstacles: &[],
        nominal,
        period: 0.1,
    };
    filter.filter(&input, u)
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let mut filter = CbfFilter::new(CbfConfig::default()).unwrap();
    let mut u = [0.0; 4];
    // overlapping at the start: both named (1-based)
    let close = [
        point([0.0, 0.0], [0.0, 0.0], BODY),
        point([0.5, 0.0], [0.0, 0.0], BODY),
    ];
    match try_step(&mut filter, &close, &[0.0; 4], &mut u) {
        Err(SafetyError::Geometry(GeometryError::RobotsOverlap {
            first: 1,
            second: 2,
            ..
        })) => {}
        other => panic!("expected an overlap, got {other:?}"),
    }
    let apart = [
        point([0.0, 0.0], [0.0, 0.0], BODY),
        point([1.0, 0.0], [0.0, 0.0], BODY),
    ];
    assert!(matches!(
        try_step(&mut filter, &apart, &[0.0; 3], &mut u),
        Err(SafetyError::Dimension {
            expected: 4,
            got: 3,
            ..
        })
    ));
    assert!(matches!(
        try_step(&mut filter, &apart, &[f64::NAN, 0.0, 0.0, 0.0], &mut u),
        Err(SafetyError::Config { .. })
    ));
    let mut nan = apart;
    nan[1].h_dot.y = f64::INFINITY;
    assert!(matches!(
        try_step(&mut filter, &nan, &[0.0; 4], &mut u),
        Err(SafetyError::Geometry(GeometryError::NonFinite {
            index: 2,
            ..
        }))
    ));
    let mut neg = apart;
    neg[0].body.radius = -0.1;
    assert!(matches!(
        try_step(&mut filter, &neg, &[0.0; 4], &mut u),
        Err(SafetyError::Geometry(GeometryError::NegativeRadius {
            index: 1,
            ..
        }))
    ));
    // a sensing range shorter than D
    let mut short = CbfFilter::new(CbfConfig {
        sensing_range: 0.5,
        ..CbfConfig::default()
    })
    .unwrap();
    assert!(matches!(
        try_step(&mut short, &apart, &[0.0; 4], &mut u),
        Err(SafetyError::Config {
            field: "sensing_range",
            ..
        })
    ));
    assert!(
        CbfFilter::new(CbfConfig {
            poles: [1.0, -1.0],
            ..CbfConfig::default()
        })
        .is_err()
    );
    assert!(
        CbfFilter::new(CbfConfig {
            hold_margin: true,
            ..CbfConfig::default()
        })
        .is_err()
    );
}

#[test]
fn conflicting_hard_limits_are_reported_not_hidden() {
    // a unicycle at u = 0.7 m/s with |u_ref| ≤ 0.3 must brake hard; |υ| ≤ 0.01 forbids it
    let limits = CommandLimits::speeds(0.3, 1.0);
    let model = pioneer(0.15, limits);
    let x = [0.0, 0.0, 0.0, 0.7, 0.0];
    let robots = [SafetyRobot::from_model(
        &model,
        &x,
        Body::new(0.2, 0.15).unwrap(),
        None,
    )];
    let mut filter = CbfFilter::new(CbfConfig {
        accel_max: 0.01,
        ..CbfConfig::default()
    })
    .unwrap();
    let mut u = [7.0, 7.0];
    let input = SafetyInput {
        robots: &robots,
        obstacles: &[],
        nominal: &[0.0, 0.0],
        period: 0.1,
    };
    match filter.filter(&input, &mut u) {
        Err(SafetyError::Solver {
            failure: SolverFailure::PrimalInfeasible,
            ..
        }) => {}
        other => panic!("expected an infeasible QP, got {other:?}"),
    }
    // a command that does not depend on υ (M row 0) beyond its limit is counted, not hidden
    let mut r = robots[0];
    r.map.m[1] = [0.0, 0.0];
    r.map.c[1] = 5.0;
    let mut filter = CbfFilter::new(CbfConfig::default()).unwrap();
    let report = filter
        .filter(
            &SafetyInput {
                robots: &[r],
                obstacles: &[],
                nominal: &[0.0, 0.0],
                period: 0.1,
            },
            &mut u,
        )
        .unwrap();
    assert_eq!(report.unenforceable_limits, 1);
}
