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
