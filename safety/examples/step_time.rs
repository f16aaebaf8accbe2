//! The time of one filter step per step, as the criterion bench `filter` shapes it (10
//! Pioneers, all 45 pairs in range; or 50 on a grid with a wall), measured step by step so
//! that a loaded machine's preemptions show in the tail, not the median:
//! `cargo run --release -p formation-safety --example step_time -- N STEPS [TOLERANCE]`
//! with `N` 10 or 50; `ALL_ROWS=1` clears `prune_redundant` (every row). Prints the interior-point
//! iterations, the QP's live rows and the median and minimum step time. Under
//! `perf stat -e task-clock` the CPU time per step is the task clock over STEPS.
use formation_core::{Obstacle, SafetyFilter, SafetyInput};
use formation_safety::{CbfConfig, CbfFilter};
use std::hint::black_box;
#[path = "../benches/team.rs"]
mod team;
use team::team;

/// Runs the steps and prints the figures.
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |k: usize| args.get(k).and_then(|s| s.parse::<f64>().ok());
    let (Some(n), Some(steps)) = (arg(1), arg(2)) else {
        eprintln!("usage: step_time N STEPS [TOLERANCE]   (N = 10 or 50, STEPS ≥ 1)");
        std::process::exit(2);
    };
    let (n, steps) = (n as usize, steps as usize);
    if !(n == 10 || n == 50) || steps == 0 {
        eprintln!("step_time: N must be 10 or 50 and STEPS ≥ 1 (got {n}, {steps})");
        std::process::exit(2);
    }
    let tol = arg(3).unwrap_or(1e-6);
    let (robots, nominal, range, walls) = if n == 10 {
        let (r, nm) = team(10, 5, 0.9);
        (r, nm, 5.0, vec![])
    } else {
        let (r, nm) = team(50, 10, 1.2);
        (
            r,
            nm,
            2.5,
            vec![Obstacle::segment([-1.0, -1.0], [11.8, -1.0])],
        )
    };
    let config = CbfConfig {
        sensing_range: range,
        tolerance: tol,
        prune_redundant: std::env::var("ALL_ROWS").is_err(),
        ..CbfConfig::default()
    };
    let mut f = match CbfFilter::new(config) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("step_time: {e}");
            std::process::exit(2);
        }
    };
    let mut u = vec![0.0; 2 * n];
    let input = SafetyInput {
        robots: &robots,
        obstacles: &walls,
        nominal: &nominal,
        period: 0.1,
    };
    let r = f.filter(&input, &mut u).unwrap();
    let mut times = Vec::with_capacity(steps);
    for _ in 0..steps {
        let t = std::time::Instant::now();
        black_box(f.filter(black_box(&input), &mut u).unwrap());
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "n {n} iters {} rows {} median {:.1} us min {:.1} us u0 {:.9} {:.9}",
        r.iterations,
        f.last_qp()
            .map_or(0, |q| q.live.iter().filter(|&&l| l).count()),
        times[steps / 2],
        times[0],
        u[0],
        u[1]
    );
}
