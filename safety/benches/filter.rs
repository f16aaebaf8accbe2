//! Criterion bench of one safety-filter step (rows, grid, in-place update, Clarabel solve)
//! for 10 unicycles (all 45 pairs in range, Pioneer-like limits with rate windows) and 50
//! unicycles on a grid (the pairs within the sensing range), with every step needing the
//! QP (the nominal squeezes the team together). Seeded, deterministic inputs.

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use formation_core::nalgebra::Vector2;
use formation_core::safety::{Body, FilterStatus, SafetyRobot};
use formation_core::{Command, CommandLimits, Obstacle, SafetyFilter, SafetyInput};
use formation_safety::{CbfConfig, CbfFilter};
use robots::Unicycle;
use robots::presets::preset;
use std::hint::black_box;
use std::time::Duration;

/// `n` Pioneers on a grid of `cols` columns, `spacing` apart, moving inward, with the
/// nominal pulling them to the centre.
fn team(n: usize, cols: usize, spacing: f64) -> (Vec<SafetyRobot>, Vec<f64>) {
    let theta = preset("pioneer3dx-camera").unwrap().theta;
    let limits = CommandLimits {
        u_max: 0.75,
        w_max: 1.745,
        v_max: f64::INFINITY,
        du_max: Some(3.0),
        dw_max: Some(17.45),
    };
    let a = 0.15;
    let model = Unicycle::new(theta, a, limits).unwrap();
    let body = Body::new(0.25, a).unwrap();
    let rows = n.div_ceil(cols);
    let centre = Vector2::new((cols - 1) as f64, (rows - 1) as f64) * (spacing / 2.0);
    let mut robots = Vec::new();
    let mut nominal = Vec::new();
    for i in 0..n {
        let h = Vector2::new((i % cols) as f64, (i / cols) as f64) * spacing;
        let inward = centre - h;
        let psi = inward.y.atan2(inward.x) + 0.1 * (i as f64).sin();
        let x = [h.x, h.y, psi, 0.25, 0.05 * (i as f64).cos()];
        robots.push(SafetyRobot::from_model(
            &model,
            &x,
            body,
            Some(Command::new(0.25, 0.0)),
        ));
        let acc = 0.8 * inward;
        nominal.extend([acc.x, acc.y]);
    }
    (robots, nominal)
}

fn bench_case(
    c: &mut Criterion,
    name: &str,
    robots: &[SafetyRobot],
    nominal: &[f64],
    obstacles: &[Obstacle],
    configs: &[(&str, CbfConfig)],
) {
    let n = robots.len();
    let mut g = c.benchmark_group(name);
    g.sample_size(60)
        .measurement_time(Duration::from_secs(8))
        .warm_up_time(Duration::from_secs(2));
    for (label, config) in configs {
        let mut filter = CbfFilter::new(*config).unwrap();
        let mut u = vec![0.0; 2 * n];
        let input = SafetyInput {
            robots,
            obstacles,
            nominal,
            period: 0.1,
        };
        let report = filter.filter(&input, &mut u).unwrap();
        assert_eq!(report.status, FilterStatus::Solved);
        let (rows, live) = filter.last_qp().map_or((0, 0), |qp| {
            (qp.b.len(), qp.live.iter().filter(|&&l| l).count())
        });
        eprintln!(
            "{name} / {label}: {} pairs in range, {live} live rows of {rows}, {} iterations, slack {:.2e}",
            report.pairs, report.iterations, report.slack
        );
        g.bench_with_input(BenchmarkId::new(*label, n), &n, |b, _| {
            b.iter(|| filter.filter(black_box(&input), &mut u).unwrap())
        });
    }
    // the first period of a fresh filter: pattern and solver built, then solved
    let config = configs[0].1;
    g.bench_with_input(BenchmarkId::new("build + solve", n), &n, |b, _| {
        b.iter_batched(
            || (CbfFilter::new(config).unwrap(), vec![0.0; 2 * n]),
            |(mut filter, mut u)| {
                let input = SafetyInput {
                    robots,
                    obstacles,
                    nominal,
                    period: 0.1,
                };
                filter.filter(black_box(&input), &mut u).unwrap()
            },
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

fn filter_step(c: &mut Criterion) {
    let plain = CbfConfig {
        sensing_range: 5.0,
        ..CbfConfig::default()
    };
    let held = CbfConfig {
        accel_max: 1.0,
        hold_margin: true,
        ..plain
    };
    // 10 robots, 2 rows of 5 at 0.9 m: every one of the 45 pairs within 5 m
    let (robots, nominal) = team(10, 5, 0.9);
    bench_case(
        c,
        "filter step 10",
        &robots,
        &nominal,
        &[],
        &[
            ("default (pruned)", plain),
            (
                "tolerance 1e-7",
                CbfConfig {
                    tolerance: 1e-7,
                    ..plain
                },
            ),
            ("hold margin", held),
            (
                "every row",
                CbfConfig {
                    prune_redundant: false,
                    ..plain
                },
            ),
        ],
    );

    // 50 robots, 10 × 5 at 1.2 m, sensing range 2.5 m
    let (robots, nominal) = team(50, 10, 1.2);
    let range = |c: CbfConfig| CbfConfig {
        sensing_range: 2.5,
        ..c
    };
    let walls = [Obstacle::segment([-1.0, -1.0], [11.8, -1.0])];
    bench_case(
        c,
        "filter step 50",
        &robots,
        &nominal,
        &walls,
        &[
            ("default (pruned)", range(plain)),
            ("hold margin", range(held)),
            (
                "every row",
                range(CbfConfig {
                    prune_redundant: false,
                    ..plain
                }),
            ),
        ],
    );
}

criterion_group!(benches, filter_step);
criterion_main!(benches);
