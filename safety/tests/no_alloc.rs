//! The filter allocates nothing of its own per period after its first one while its set of
//! rows is unchanged (solving or not), with limits, rate windows, obstacles and the
//! sampled-data margin; a counting global allocator (per thread) proves it.
//!
//! Clarabel 0.11's `solve()` itself makes one small allocation per call: `info.reset`
//! resets its "solve" timer, which drops the nested timer map of "IP iteration", and the
//! next iteration re-creates it (the map is freed again by the next solve, so the heap
//! does not grow). [`clarabel_alone_allocates_once_per_solve`] pins that down, so a period
//! that solves is allowed exactly that one allocation and no other.

mod common;

use common::alloc::{Counting, allocations};
use formation_core::nalgebra::Vector2;
use formation_core::safety::{Body, FilterStatus, SafetyRobot};
use formation_core::{Command, CommandLimits, Obstacle, SafetyFilter, SafetyInput};
use formation_safety::{CbfConfig, CbfFilter};
use robots::Unicycle;
use robots::presets::preset;

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Ten unicycles in two rows, all pairs within range, squeezed together by the nominal.
fn fleet(k: usize, models: &[Unicycle], states: &mut [[f64; 5]], robots: &mut [SafetyRobot]) {
    let body = Body {
        radius: 0.2,
        offset: 0.15,
    };
    for (i, x) in states.iter_mut().enumerate() {
        let wobble = 1e-3 * ((k * 7 + i) as f64).sin();
        *x = [
            (i % 5) as f64 * 0.9 + wobble,
            (i / 5) as f64 * 0.9,
            0.3 * i as f64,
            0.2,
            0.1,
        ];
        robots[i] = SafetyRobot::from_model(&models[i], x, body, Some(Command::new(0.2, 0.1)));
    }
}

/// Pioneer-like command limits with rate windows.
fn rate_limited() -> CommandLimits {
    CommandLimits {
        u_max: 0.75,
        w_max: 1.745,
        v_max: f64::INFINITY,
        du_max: Some(3.0),
        dw_max: Some(17.0),
    }
}

/// What one `DefaultSolver::solve()` allocates after the first (its timer map).
const CLARABEL_PER_SOLVE: usize = 1;

#[test]
fn clarabel_alone_allocates_once_per_solve() {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT};
    // min ½|x|² − x₁ − x₂ s.t. x₁ + x₂ ≤ 1
    let p = CscMatrix::new(2, 2, vec![0, 1, 2], vec![0, 1], vec![1.0, 1.0]);
    let a = CscMatrix::new(1, 2, vec![0, 1, 2], vec![0, 0], vec![1.0, 1.0]);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(
        &p,
        &[-1.0, -1.0],
        &a,
        &[1.0],
        &[NonnegativeConeT(1)],
        settings,
    )
    .unwrap();
    solver.solve();
    let mut b = vec![1.0];
    for k in 0..10 {
        b[0] = 1.0 + 0.01 * k as f64;
        solver.update_b(&b).unwrap();
        let before = allocations();
        solver.solve();
        assert_eq!(allocations() - before, CLARABEL_PER_SOLVE);
        assert!((solver.solution.x[0] - 0.5 - 0.005 * k as f64).abs() < 1e-6);
    }
}

#[test]
fn a_period_allocates_nothing_after_the_first() {
    let theta = preset("pioneer3dx-camera").unwrap().theta;
    let limits = rate_limited();
    let models: Vec<Unicycle> = (0..10)
        .map(|_| Unicycle::new(theta, 0.15, limits).unwrap())
        .collect();
    let mut states = [[0.0; 5]; 10];
    let mut robots = [SafetyRobot::from_model(
        &models[0],
        &[0.0; 5],
        Body {
            radius: 0.2,
            offset: 0.15,
        },
        None,
    ); 10];
    let obstacles = [
        Obstacle::segment([-1.0, -1.0], [5.0, -1.0]),
        Obstacle::circle([2.0, 2.3], 0.3),
    ];
    let mut nominal = [0.0; 20];
    let mut u = [0.0; 20];
    let config = CbfConfig {
        sensing_range: 6.0,
        accel_max: 2.0,
        hold_margin: true,
        ..CbfConfig::default()
    };
    let mut filter = CbfFilter::new(config).unwrap();
    let mut solved = 0;
    let mut during = 0;
    for k in 0..60 {
        fleet(k, &models, &mut states, &mut robots);
        // toward the fleet's centre (2, 0.45), hard
        for (i, r) in robots.iter().enumerate() {
            let a = 1.5 * (Vector2::new(1.8, 0.45) - r.h);
            nominal[2 * i] = a.x;
            nominal[2 * i + 1] = a.y;
        }
        let input = SafetyInput {
            robots: &robots,
            obstacles: &obstacles,
            nominal: &nominal,
            period: 0.1,
        };
        let before = allocations();
        let report = filter.filter(&input, &mut u).unwrap();
        let made = allocations() - before;
        if k >= 1 {
            during += made;
            assert!(!report.rebuilt, "period {k} rebuilt");
            assert_eq!(made, CLARABEL_PER_SOLVE, "period {k}: {made} allocations");
        }
        assert_eq!(report.pairs, 45);
        solved += usize::from(report.status == FilterStatus::Solved);
    }
    assert_eq!(solved, 60, "every period must need the QP");
    assert_eq!(
        during,
        59 * CLARABEL_PER_SOLVE,
        "allocations after the first period"
    );
    assert_eq!(filter.rebuilds(), 1);

    // the pass-through path: robots spread out, nominal harmless
    let mut far = robots;
    for (i, r) in far.iter_mut().enumerate() {
        r.h = Vector2::new(10.0 * i as f64, 0.0);
        r.h_dot = Vector2::zeros();
    }
    let zero = [0.0; 20];
    let input = SafetyInput {
        robots: &far,
        obstacles: &obstacles,
        nominal: &zero,
        period: 0.1,
    };
    filter.reset();
    filter.filter(&input, &mut u).unwrap();
    let before = allocations();
    for _ in 0..20 {
        let report = filter.filter(&input, &mut u).unwrap();
        assert_eq!(report.status, FilterStatus::Inactive);
    }
    assert_eq!(allocations() - before, 0);

    // a pair the pattern lacks: the counter sees the rebuild
    fleet(0, &models, &mut states, &mut robots);
    let input = SafetyInput {
        robots: &robots,
        obstacles: &[],
        nominal: &nominal,
        period: 0.1,
    };
    let mut fresh = CbfFilter::new(config).unwrap();
    let before = allocations();
    fresh.filter(&input, &mut u).unwrap();
    assert!(allocations() > before);
}

/// Three robots: `z¹ = [x1, y1, x2 − x1, y2 − y1, x3 − x1, y3 − y1]` (a linear map, the
/// generic dual-number path for J̄ r and J̄̇ z²).
#[derive(Clone)]
struct Offsets;
impl formation_core::FormationMap for Offsets {
    fn robot_count(&self) -> usize {
        3
    }
    fn components(&self) -> Vec<formation_core::Component> {
        use formation_core::{Component, ComponentKind};
        ["x1", "y1", "dx2", "dy2", "dx3", "dy3"]
            .iter()
            .map(|n| Component::new(*n, ComponentKind::Position))
            .collect()
    }
    fn forward<T: formation_core::Real>(
        &self,
        xi: &[T],
        z: &mut [T],
    ) -> Result<(), formation_core::FormationError> {
        z[0] = xi[0];
        z[1] = xi[1];
        for k in 1..3 {
            z[2 * k] = xi[2 * k] - xi[0];
            z[2 * k + 1] = xi[2 * k + 1] - xi[1];
        }
        Ok(())
    }
    fn inverse<T: formation_core::Real>(
        &self,
        z: &[T],
        xi: &mut [T],
    ) -> Result<(), formation_core::FormationError> {
        xi[0] = z[0];
        xi[1] = z[1];
        for k in 1..3 {
            xi[2 * k] = z[0] + z[2 * k];
            xi[2 * k + 1] = z[1] + z[2 * k + 1];
        }
        Ok(())
    }
}

/// The whole period of a [`ControlLoop`](formation_core::ControlLoop) with the
/// [`SafetyStage`](formation_core::SafetyStage): measurement, the formation law (31), the
/// filter with the robust margin and delay compensation, (14) and the limits. Three
/// Pioneers (with the plant integrated here, allocation-free) swap so that the filter
/// must act. After the first period (and the first solve, which builds the QP) a period
/// allocates nothing, except Clarabel's one
/// timer allocation in a period that solves the QP; no other. (A period in which a pair
/// enters the sensing range rebuilds the QP and allocates; the range here holds them all.)
#[test]
fn a_control_loop_period_with_the_filter_allocates_nothing_of_its_own() {
    use formation_core::integrate::{RK4_SCRATCH, rk4_step};
    use formation_core::safety::DeadlockConfig;
    use formation_core::{
        CentralizedController, ControlLoop, Dynamics, Gains, LoopConfig, PerComponent, Profile,
        SafetyStage, Telemetry, TelemetryMap,
    };
    let p = preset("pioneer3dx-camera").unwrap();
    let a = 0.12;
    let model = p.robot(a).unwrap();
    let c = |value: f64| Profile::ConstantRate { value, rate: 0.0 };
    // robot 2 to the far side of robot 1, robot 3 across both
    let desired = PerComponent(vec![c(0.0), c(0.0), c(-2.0), c(0.0), c(1.0), c(-1.2)]);
    let controller = CentralizedController::new(
        vec![model.clone(); 3],
        Offsets,
        Gains::Diagonal(vec![0.25; 6]),
        Gains::Diagonal(vec![1.5; 6]),
        Box::new(desired),
    )
    .unwrap();
    let filter = CbfFilter::new(CbfConfig {
        right_hand_bias: 0.3,
        robust_margin: 0.05,
        robust_speed_gain: 0.3,
        delay_periods: 1,
        // every pair and the obstacle stay in range: the QP's pattern is never rebuilt
        sensing_range: 6.0,
        ..CbfConfig::default()
    })
    .unwrap();
    let body = Body::new(0.267, a).unwrap();
    let stage = SafetyStage::new(
        Box::new(filter),
        vec![body; 3],
        vec![Obstacle::circle([0.8, 2.5], 0.2)],
        DeadlockConfig::default(),
    )
    .unwrap();
    let period = 0.1;
    let mut control = ControlLoop::new(
        controller,
        LoopConfig {
            control_period: period,
            saturate: true,
        },
    )
    .unwrap()
    .with_safety(stage)
    .unwrap();
    let mut x = [
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [2.0, 0.05, std::f64::consts::PI, 0.0, 0.0],
        [1.0, 1.2, -1.5, 0.0, 0.0],
    ];
    let mut tel = [Telemetry::default(); 3];
    let mut scratch = [0.0; 5 * RK4_SCRATCH];
    let (mut solved, mut passed) = (0, 0);
    for k in 0..150 {
        for (i, s) in x.iter().enumerate() {
            tel[i] = model.telemetry(s);
        }
        let before = allocations();
        let commands = control.update(k as f64 * period, &tel).unwrap();
        let mut sent = [Command::default(); 3];
        sent.copy_from_slice(commands);
        let made = allocations() - before;
        let report = *control.safety().unwrap().report();
        if report.rebuilt {
            // the QP's first solve builds it (allocates); never again
            assert_eq!(solved, 0, "period {k} rebuilt the QP");
        } else if k >= 1 {
            let allowed = if report.active { CLARABEL_PER_SOLVE } else { 0 };
            assert_eq!(
                made, allowed,
                "period {k} (active {}): {made} allocations",
                report.active
            );
        }
        solved += usize::from(report.active);
        passed += usize::from(!report.active);
        for (i, s) in x.iter_mut().enumerate() {
            for _ in 0..10 {
                rk4_step(
                    |_, st, out| model.derivative(st, sent[i], &[0.0; 5], out),
                    0.0,
                    period / 10.0,
                    s,
                    &mut scratch,
                );
            }
        }
    }
    assert!(
        solved > 10 && passed > 10,
        "solved {solved}, passed {passed}"
    );
    let monitor = control.safety().unwrap().monitor();
    assert!(monitor.min_pair_clearance > 0.0, "{monitor:?}");
}

/// Rows pruned when the QP's pattern was built (robots far apart: every admissible `υ`
/// meets their barriers) come back as the robots close in, and are written in place: no
/// rebuild and no allocation of the filter's own, even when the pattern was built with
/// most of its barrier rows pruned (the row buffers are sized to the pattern then).
#[test]
fn pruned_rows_come_back_in_place() {
    let theta = preset("pioneer3dx-camera").unwrap().theta;
    let limits = rate_limited();
    let model = Unicycle::new(theta, 0.15, limits).unwrap();
    let body = Body {
        radius: 0.2,
        offset: 0.15,
    };
    let mut filter = CbfFilter::new(CbfConfig {
        sensing_range: 40.0,
        hold_margin: true,
        accel_max: 2.0,
        ..CbfConfig::default()
    })
    .unwrap();
    assert!(filter.config().prune_redundant);
    let mut robots = [SafetyRobot::from_model(&model, &[0.0; 5], body, None); 10];
    let mut nominal = [0.0; 20];
    let mut u = [0.0; 20];
    let mut live_rows = Vec::new();
    for k in 0..40 {
        // two rows of five, 4 m apart at first, 0.9 m at the end, driving inward
        let spacing = 4.0 - 3.1 * (k as f64 / 39.0);
        for (i, r) in robots.iter_mut().enumerate() {
            let x = [
                (i % 5) as f64 * spacing,
                (i / 5) as f64 * spacing,
                0.3 * i as f64,
                0.2,
                0.1,
            ];
            *r = SafetyRobot::from_model(&model, &x, body, Some(Command::new(0.2, 0.1)));
        }
        let centre = Vector2::new(2.0 * spacing, 0.5 * spacing);
        for (i, r) in robots.iter().enumerate() {
            // beyond the rate windows: every period solves the QP
            let a = 3.0 * (centre - r.h).normalize();
            nominal[2 * i] = a.x;
            nominal[2 * i + 1] = a.y;
        }
        let input = SafetyInput {
            robots: &robots,
            obstacles: &[],
            nominal: &nominal,
            period: 0.1,
        };
        let before = allocations();
        let report = filter.filter(&input, &mut u).unwrap();
        let made = allocations() - before;
        assert!(report.active, "period {k}: the QP is solved");
        if k == 0 {
            assert!(report.rebuilt);
        } else {
            assert!(!report.rebuilt, "period {k} rebuilt the QP");
            assert_eq!(made, CLARABEL_PER_SOLVE, "period {k}: {made} allocations");
        }
        let qp = filter.last_qp().unwrap();
        live_rows.push(qp.live.iter().filter(|&&l| l).count());
    }
    // the rows did come back: more live rows at the end than when the pattern was built
    assert!(
        live_rows[39] > live_rows[0] + 20,
        "live rows {} -> {}",
        live_rows[0],
        live_rows[39]
    );
}
