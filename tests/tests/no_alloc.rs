//! The controller step allocates nothing after warm-up, for every built-in formation,
//! and neither does the simulation loop nor the benchmark's fast path: a counting global
//! allocator (per thread, so parallel tests do not disturb each other) proves it.

use formation_bench::{FastChain, Soa, Workload, bench_robot, initial_layout};
use formation_core::{
    CentralizedController, DesiredTrajectory, FormationMap, Gains, NoObserver, Path,
    PathTrajectory, PerComponent, Profile, SimConfig, Simulator,
};
use formations::{AnyFormation, CentroidAndSpread, Chain, LeaderDistanceAngle, PaperPair};
mod common;
use common::alloc::{Counting, allocations};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// A formation of `n` robots roughly in place (a line with small offsets), at rest.
fn states(n: usize) -> Vec<f64> {
    (0..n)
        .flat_map(|i| {
            let t = i as f64;
            [1.1 * t, 0.2 * (0.7 * t).sin(), 0.3, 0.05, 0.01]
        })
        .collect()
}

fn desired(map: &AnyFormation, path: bool) -> Box<dyn DesiredTrajectory> {
    let m = map.dim();
    let mut z = vec![0.0; m];
    let xi: Vec<f64> = states(map.robot_count())
        .chunks(5)
        .flat_map(|s| [s[0] + 0.05, s[1] - 0.03])
        .collect();
    map.forward(&xi, &mut z).unwrap();
    let prof = |v: f64| Profile::ConstantRate {
        value: v,
        rate: 0.0,
    };
    if path {
        Box::new(
            PathTrajectory::new(
                Path::Circle {
                    center: [z[0], z[1] + 3.0],
                    radius: 3.0,
                    omega: 0.05,
                    phase: -std::f64::consts::FRAC_PI_2,
                },
                0,
                z[2..].iter().map(|&v| prof(v)).collect(),
            )
            .unwrap(),
        )
    } else {
        Box::new(PerComponent(z.iter().map(|&v| prof(v)).collect()))
    }
}

fn controller(
    map: AnyFormation,
    path: bool,
) -> CentralizedController<robots::Unicycle, AnyFormation> {
    let n = map.robot_count();
    let m = map.dim();
    let robot = robots::preset("pioneer3dx-camera")
        .unwrap()
        .robot(0.12)
        .unwrap();
    let d = desired(&map, path);
    CentralizedController::new(
        vec![robot; n],
        map,
        Gains::Diagonal(vec![0.3; m]),
        Gains::Diagonal(vec![1.1; m]),
        d,
    )
    .unwrap()
}

fn formations() -> Vec<AnyFormation> {
    vec![
        AnyFormation::PaperPair(PaperPair { zeta: 0.0 }),
        AnyFormation::Chain(Chain::new(64, 0.0).unwrap()),
        AnyFormation::LeaderDistanceAngle(LeaderDistanceAngle::new(64, 0.0).unwrap()),
        AnyFormation::CentroidAndSpread(CentroidAndSpread::new(64, 0.0).unwrap()),
    ]
}

#[test]
fn controller_step_does_not_allocate() {
    for map in formations() {
        for path in [false, true] {
            let name = format!("{map:?}").chars().take(40).collect::<String>();
            let mut c = controller(map.clone(), path);
            let x = states(map.robot_count());
            c.step(0.0, &x).unwrap(); // warm-up: the workspace sizes itself
            let before = allocations();
            let mut acc = 0.0;
            for k in 1..200 {
                let cmds = c.step(0.01 * k as f64, &x).unwrap();
                acc += cmds[0].u_ref;
            }
            let n = allocations() - before;
            assert!(acc.is_finite());
            assert_eq!(n, 0, "{name} (path: {path}): {n} allocations in 199 steps");
        }
    }
}

#[test]
fn simulation_loop_allocates_independently_of_its_length() {
    // A run's allocations are set-up only: the same for 10 and for 400 control periods.
    let map = AnyFormation::Chain(Chain::new(16, 0.0).unwrap());
    let count = |duration: f64| {
        let c = controller(map.clone(), true);
        let mut sim = Simulator::new(
            c,
            SimConfig {
                control_period: 0.05,
                dt: 0.01,
                duration,
                mode: formation_core::ControlMode::Sampled,
                saturate: true,
            },
        )
        .unwrap();
        let x = states(16);
        let before = allocations();
        sim.run(&x, &mut NoObserver).unwrap();
        allocations() - before
    };
    let (short, long) = (count(0.5), count(20.0));
    assert_eq!(
        short, long,
        "10 periods: {short} allocations, 400 periods: {long}"
    );
}

#[test]
fn simulation_with_noise_delay_rate_limits_or_continuous_control_allocates_independently_of_its_length()
 {
    // The control stage is the control loop in every mode: measured telemetry through
    // noise and a delay buffer, rate limits, or evaluation at every integrator stage.
    let map = AnyFormation::Chain(Chain::new(8, 0.0).unwrap());
    let limits = formation_core::CommandLimits {
        du_max: Some(0.1),
        dw_max: Some(0.2),
        ..formation_core::CommandLimits::speeds(0.05, 0.2)
    };
    let robot = robots::Unicycle::new(
        *robots::preset("pioneer3dx-camera")
            .unwrap()
            .robot(0.12)
            .unwrap()
            .theta(),
        0.12,
        limits,
    )
    .unwrap();
    for mode in [
        formation_core::ControlMode::Sampled,
        formation_core::ControlMode::Continuous,
    ] {
        let count = |duration: f64| {
            let c = CentralizedController::new(
                vec![robot.clone(); 8],
                map.clone(),
                Gains::Diagonal(vec![0.3; map.dim()]),
                Gains::Diagonal(vec![1.1; map.dim()]),
                desired(&map, true),
            )
            .unwrap();
            let mut sim = Simulator::new(
                c,
                SimConfig {
                    control_period: 0.05,
                    dt: 0.01,
                    duration,
                    mode,
                    saturate: true,
                },
            )
            .unwrap();
            if mode == formation_core::ControlMode::Sampled {
                let noise = formation_core::NoiseSpec {
                    position: 0.005,
                    heading: 0.01,
                    ..Default::default()
                };
                sim = sim
                    .with_noise(Box::new(
                        formation_core::UniformNoise::new(noise, 3).unwrap(),
                    ))
                    .with_delay(2)
                    .unwrap();
            }
            let x = states(8);
            let before = allocations();
            let outcome = sim.run(&x, &mut NoObserver).unwrap();
            (allocations() - before, outcome.saturated)
        };
        let ((short, _), (long, saturated)) = (count(0.5), count(20.0));
        assert!(saturated > 0, "{mode:?}: the limits act");
        assert_eq!(
            short, long,
            "{mode:?}: 10 periods: {short} allocations, 400 periods: {long}"
        );
    }
}

#[test]
fn bench_fast_path_does_not_allocate() {
    let work = Workload::default();
    let n = 1000;
    let init = initial_layout(n, &work);
    let s0 = Soa::from_stacked(&init);
    let mut fast = FastChain::new(
        Chain::new(n, 0.0).unwrap(),
        bench_robot(&work),
        work,
        &init,
        1,
    )
    .unwrap();
    fast.step(0.0);
    let before = allocations();
    fast.run(&s0, 50);
    assert_eq!(allocations() - before, 0);
}

#[test]
fn the_counter_counts() {
    let before = allocations();
    let v: Vec<u8> = Vec::with_capacity(16);
    assert!(v.capacity() >= 16);
    assert_eq!(allocations() - before, 1);
}

/// A scenario's own simulator (`AnyRobot` fleets, `AnyFormation`), as `formation run`
/// builds it: a fleet of unicycles (the unicycle's kernels) and a mixed fleet (the loops,
/// each boxed robot's own RK4 step) allocate the same for 10 periods as for 200.
#[test]
fn scenario_simulators_allocate_independently_of_their_length() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    for file in ["paper.ron", "mixed.ron"] {
        let sc = formation_scenario::Scenario::load(&dir.join(file)).unwrap();
        let count = |periods: f64| {
            let mut sc = sc.clone();
            sc.duration = periods * sc.control_period;
            sc.settle_time = 0.0;
            let (mut sim, x0) = sc.build().unwrap();
            let before = allocations();
            sim.run(&x0, &mut NoObserver).unwrap();
            allocations() - before
        };
        let (short, long) = (count(10.0), count(200.0));
        assert_eq!(
            short, long,
            "{file}: 10 periods: {short} allocations, 200 periods: {long}"
        );
    }
}
