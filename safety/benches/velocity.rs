//! Criterion bench of one call of the velocity-level barrier certificate (the
//! Robotarium's `si_barrier_cert(dxi, x)`) for 8, 20 and 50 single integrators, at the
//! state of an antipodal swap (0.25 m between neighbours on the circle, at least 0.8 m
//! radius; defaults D = 0.17 m, γ = 100, h³, 0.2 m/s, octagon) where the QP has the most
//! pairs in range: the solver updated in place (the steady state of a loop whose pairs do
//! not change) and built afresh (a period whose pairs changed). Seeded, deterministic.

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use formation_safety::velocity::{BarrierCertificate, VelocityConfig};
use std::f64::consts::TAU;
use std::hint::black_box;
use std::time::Duration;

/// The swap's state (points, nominal) at the period with the most pairs in range.
fn busiest_state(n: usize) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let radius = (0.25 * n as f64 / TAU).max(0.8);
    let mut x: Vec<[f64; 2]> = (0..n)
        .map(|i| {
            let a = TAU * i as f64 / n as f64;
            [radius * a.cos(), radius * a.sin()]
        })
        .collect();
    let goal: Vec<[f64; 2]> = x.iter().map(|p| [-p[0], -p[1]]).collect();
    let nominal = |x: &[[f64; 2]]| -> Vec<[f64; 2]> {
        x.iter()
            .zip(&goal)
            .map(|(p, g)| [g[0] - p[0], g[1] - p[1]])
            .collect()
    };
    let mut cert = BarrierCertificate::new(VelocityConfig::default()).unwrap();
    let mut out = vec![[0.0; 2]; n];
    let mut best = (0, x.clone());
    for _ in 0..(30.0 / 0.033) as usize {
        let dxi = nominal(&x);
        let r = cert.filter(&dxi, &x, &mut out).unwrap();
        if r.pairs > best.0 {
            best = (r.pairs, x.clone());
        }
        for (p, v) in x.iter_mut().zip(&out) {
            p[0] += 0.033 * v[0];
            p[1] += 0.033 * v[1];
        }
    }
    let x = best.1;
    let dxi = nominal(&x);
    (x, dxi)
}

fn certificate_call(c: &mut Criterion) {
    let mut g = c.benchmark_group("velocity certificate");
    g.sample_size(60)
        .measurement_time(Duration::from_secs(5))
        .warm_up_time(Duration::from_secs(1));
    for n in [8, 20, 50] {
        let (x, dxi) = busiest_state(n);
        let mut cert = BarrierCertificate::new(VelocityConfig::default()).unwrap();
        let mut out = vec![[0.0; 2]; n];
        let r = cert.filter(&dxi, &x, &mut out).unwrap();
        assert!(r.active);
        eprintln!(
            "{n} robots: {} pairs in range (of {}), {} iterations, slack {:.1e}",
            r.pairs,
            n * (n - 1) / 2,
            r.iterations,
            r.slack
        );
        g.bench_with_input(BenchmarkId::new("in place", n), &n, |b, _| {
            b.iter(|| {
                cert.filter(black_box(&dxi), black_box(&x), &mut out)
                    .unwrap()
            })
        });
        g.bench_with_input(BenchmarkId::new("build + solve", n), &n, |b, _| {
            b.iter_batched(
                || {
                    (
                        BarrierCertificate::new(VelocityConfig::default()).unwrap(),
                        vec![[0.0; 2]; n],
                    )
                },
                |(mut cert, mut out)| cert.filter(black_box(&dxi), &x, &mut out).unwrap(),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, certificate_call);
criterion_main!(benches);
