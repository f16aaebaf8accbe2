//! Criterion benches of the hot paths of every built-in formation: φ₁ (`forward`),
//! `J̄ r` (`jbar_mul`), `J̄̇z²` (`jbar_dot_z2`), hand-written and derived, and the whole
//! controller step (31)+(14) for n unicycles. Seeded, deterministic inputs.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use formation_core::{
    CentralizedController, FormationMap, Gains, PerComponent, Profile, Workspace, derived,
};
use formations::{CentroidAndSpread, Chain, LeaderDistanceAngle, PaperPair};
use std::hint::black_box;

/// Points in place for a formation of n robots: a wavy line, 1.1 m apart.
fn points(n: usize) -> Vec<f64> {
    (0..n)
        .flat_map(|i| [1.1 * i as f64, 0.3 * (0.7 * i as f64).sin()])
        .collect()
}

fn bench_map<F: FormationMap + Clone + 'static>(c: &mut Criterion, name: &str, map: F) {
    let n = map.robot_count();
    let m = map.dim();
    let xi = points(n);
    let xid: Vec<f64> = (0..m).map(|k| 0.1 * ((k as f64) * 0.37).cos()).collect();
    let mut ws = Workspace::new(m);
    let (mut z1, mut z2, mut out) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    map.state(&xi, &xid, &mut z1, &mut z2, &mut ws).unwrap();
    let r: Vec<f64> = (0..m).map(|k| 0.2 * ((k as f64) * 0.11).sin()).collect();
    let mut g = c.benchmark_group(name);
    g.bench_with_input(BenchmarkId::new("phi1", n), &n, |b, _| {
        b.iter(|| map.forward(black_box(&xi), &mut out).unwrap())
    });
    g.bench_with_input(BenchmarkId::new("state z1 z2", n), &n, |b, _| {
        b.iter(|| {
            map.state(black_box(&xi), &xid, &mut z1, &mut z2, &mut ws)
                .unwrap()
        })
    });
    g.bench_with_input(BenchmarkId::new("jbar r", n), &n, |b, _| {
        b.iter(|| map.jbar_mul(black_box(&z1), &r, &mut out, &mut ws).unwrap())
    });
    g.bench_with_input(BenchmarkId::new("jbar r (derived)", n), &n, |b, _| {
        b.iter(|| derived::jbar_mul(&map, black_box(&z1), &r, &mut out, &mut ws).unwrap())
    });
    g.bench_with_input(BenchmarkId::new("jbar_dot z2", n), &n, |b, _| {
        b.iter(|| {
            map.jbar_dot_z2(black_box(&z1), &z2, &mut out, &mut ws)
                .unwrap()
        })
    });
    g.bench_with_input(BenchmarkId::new("jbar_dot z2 (derived)", n), &n, |b, _| {
        b.iter(|| derived::jbar_dot_z2(&map, black_box(&z1), &z2, &mut out, &mut ws).unwrap())
    });
    // the controller step: z¹, z², errors, (31), then (14) for every robot
    let robot = robots::preset("pioneer3dx-camera")
        .unwrap()
        .robot(0.12)
        .unwrap();
    let profiles = z1
        .iter()
        .map(|&v| Profile::ConstantRate {
            value: v + 0.01,
            rate: 0.0,
        })
        .collect();
    let mut ctrl = CentralizedController::new(
        vec![robot; n],
        map.clone(),
        Gains::Diagonal(vec![0.3; m]),
        Gains::Diagonal(vec![1.1; m]),
        Box::new(PerComponent(profiles)),
    )
    .unwrap();
    let states: Vec<f64> = (0..n)
        .flat_map(|i| [xi[2 * i], xi[2 * i + 1], 0.4, 0.05, 0.02])
        .collect();
    g.bench_with_input(BenchmarkId::new("controller step", n), &n, |b, _| {
        b.iter(|| {
            ctrl.step(0.5, black_box(&states)).unwrap();
        })
    });
    g.finish();
}

fn all(c: &mut Criterion) {
    bench_map(c, "paper_pair", PaperPair { zeta: 0.0 });
    for n in [10, 100, 1000] {
        bench_map(c, "chain", Chain::new(n, 0.0).unwrap());
        bench_map(
            c,
            "leader_distance_angle",
            LeaderDistanceAngle::new(n, 0.0).unwrap(),
        );
        bench_map(
            c,
            "centroid_and_spread",
            CentroidAndSpread::new(n, 0.0).unwrap(),
        );
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(std::time::Duration::from_millis(300))
        .measurement_time(std::time::Duration::from_millis(800));
    targets = all
}
criterion_main!(benches);
