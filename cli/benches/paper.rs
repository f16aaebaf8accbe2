//! Criterion benches: the paper scenario (30 s simulated, dt = 1 ms, T = 0.1 s) and one
//! controller step (eq. 31 + eq. 14 for both robots).

use criterion::{Criterion, criterion_group, criterion_main};
use formation_core::{
    CentralizedController, CommandLimits, Gains, NoObserver, PerComponent, Profile,
};
use formation_scenario::Scenario;
use formations::PaperPair;
use robots::{Unicycle, preset};
use std::hint::black_box;

fn paper_scenario(c: &mut Criterion) {
    let sc = Scenario::paper();
    assert_eq!(sc.dt, 0.001);
    assert_eq!(sc.duration, 30.0);
    c.bench_function("paper scenario: 30 s simulated, dt = 1 ms", |b| {
        let (mut sim, x0) = sc.build().unwrap();
        b.iter(|| sim.run(black_box(&x0), &mut NoObserver).unwrap())
    });
}

fn controller_step(c: &mut Criterion) {
    let p = preset("pioneer3dx-camera").unwrap();
    let robot = || Unicycle::new(p.theta, 0.12, CommandLimits::speeds(0.75, 1.745)).unwrap();
    let desired = PerComponent(vec![
        Profile::ConstantRate {
            value: 1.2,
            rate: 0.0,
        },
        Profile::ConstantRate {
            value: 0.5,
            rate: 0.05,
        },
        Profile::ConstantRate {
            value: 0.0,
            rate: 0.0,
        },
        Profile::ConstantRate {
            value: std::f64::consts::PI,
            rate: 0.0,
        },
    ]);
    let mut ctrl = CentralizedController::new(
        vec![robot(), robot()],
        PaperPair::default(),
        Gains::Diagonal(vec![0.36, 0.25, 0.25, 0.25]),
        Gains::Diagonal(vec![1.2, 1.0, 1.0, 1.0]),
        Box::new(desired),
    )
    .unwrap();
    let x = [0.0, -0.3, 0.2, 0.1, 0.05, -1.0, 1.5, -0.4, 0.2, -0.1];
    c.bench_function("controller step (paper map, 2 robots)", |b| {
        b.iter(|| ctrl.step(black_box(3.0), black_box(&x)).unwrap()[1])
    });
}

criterion_group!(benches, paper_scenario, controller_step);
criterion_main!(benches);
