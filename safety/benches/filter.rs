//! Criterion bench of one safety-filter step (rows, grid, in-place update, Clarabel solve)
//! for 10 unicycles (all 45 pairs in range, Pioneer-like limits with rate windows) and 50
//! unicycles on a grid (the pairs within the sensing range), with every step needing the
//! QP (the nominal squeezes the team together). Seeded, deterministic inputs.

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use formation_core::safety::{FilterStatus, SafetyRobot};
use formation_core::{Obstacle, SafetyFilter, SafetyInput};
use formation_safety::{CbfConfig, CbfFilter};
use std::hint::black_box;
use std::time::Duration;

#[path = "team.rs"]
mod team;
use team::team;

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
