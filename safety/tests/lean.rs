//! [`CbfConfig::prune_redundant`]: the rows it leaves out are met by every admissible `υ`,
//! so the pruned QP has the same solution as the full one, with fewer rows; the returned
//! `υ` meets every row of the full QP (recomputed here from the full filter's snapshot)
//! and the pruned QP's KKT conditions hold.

mod common;

use common::check_kkt;
use formation_core::nalgebra::Vector2;
use formation_core::safety::{Body, SafetyRobot};
use formation_core::{Command, CommandLimits, SafetyFilter, SafetyInput};
use formation_safety::{CbfConfig, CbfFilter, RowKind};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use robots::Unicycle;
use robots::presets::preset;

/// `n` Pioneers with rate-limited commands scattered over a `side` m square, moving, the
/// nominal pulling them to the centre.
fn team(rng: &mut StdRng, n: usize, side: f64) -> (Vec<SafetyRobot>, Vec<f64>) {
    let theta = preset("pioneer3dx-camera").unwrap().theta;
    let limits = CommandLimits {
        u_max: 0.75,
        w_max: 1.745,
        v_max: f64::INFINITY,
        du_max: Some(3.0),
        dw_max: Some(17.45),
    };
    let model = Unicycle::new(theta, 0.15, limits).unwrap();
    let body = Body::new(0.25, 0.15).unwrap();
    let mut robots: Vec<SafetyRobot> = Vec::new();
    while robots.len() < n {
        let h = Vector2::new(rng.random_range(0.0..side), rng.random_range(0.0..side));
        if robots.iter().all(|r| (r.h - h).norm() > 0.85) {
            let x = [
                h.x,
                h.y,
                rng.random_range(-3.0..3.0),
                rng.random_range(0.0..0.5),
                rng.random_range(-0.3..0.3),
            ];
            let prev = Command::new(rng.random_range(0.0..0.6), rng.random_range(-0.5..0.5));
            robots.push(SafetyRobot::from_model(&model, &x, body, Some(prev)));
        }
    }
    let c = Vector2::new(side / 2.0, side / 2.0);
    let nominal = robots
        .iter()
        .flat_map(|r| {
            let a = (c - r.h) * rng.random_range(0.5..1.5);
            [a.x, a.y]
        })
        .collect();
    (robots, nominal)
}

#[test]
fn pruned_rows_change_nothing_but_the_size() {
    let mut rng = StdRng::seed_from_u64(21);
    let (mut compared, mut pruned_rows) = (0, 0);
    for case in 0..30 {
        let n = rng.random_range(4..14);
        let (robots, mut nominal) = team(&mut rng, n, 4.0);
        if case % 4 == 3 {
            // a nominal beyond the limits violates pruned rows too: the right-hand bias
            // must see them as the full QP does
            nominal.iter_mut().for_each(|v| *v *= 6.0);
        }
        let base = CbfConfig {
            right_hand_bias: if case % 2 == 1 { 0.4 } else { 0.0 },
            sensing_range: 5.0,
            hold_margin: case % 2 == 1,
            accel_max: if case % 2 == 1 { 3.0 } else { f64::INFINITY },
            prune_redundant: false,
            ..CbfConfig::default()
        };
        let input = SafetyInput {
            robots: &robots,
            obstacles: &[],
            nominal: &nominal,
            period: 0.1,
        };
        let mut full = CbfFilter::new(base).unwrap();
        let mut lean = CbfFilter::new(CbfConfig {
            prune_redundant: true,
            ..base
        })
        .unwrap();
        let (mut u_full, mut u_lean) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
        let r_full = full.filter(&input, &mut u_full).unwrap();
        let r_lean = lean.filter(&input, &mut u_lean).unwrap();
        assert_eq!(r_full.active, r_lean.active, "case {case}");
        assert_eq!(r_full.pairs, r_lean.pairs);
        let (Some(qf), Some(ql)) = (full.last_qp(), lean.last_qp()) else {
            continue;
        };
        check_kkt(&ql, 1e-5);
        // the pruned rows stay in the pattern as vacuous `0·x ≤ 1` rows
        let live = |q: &formation_safety::QpSnapshot| q.live.iter().filter(|&&l| l).count();
        assert_eq!(ql.b.len(), qf.b.len(), "the same pattern");
        assert!(live(&ql) <= live(&qf));
        pruned_rows += live(&qf) - live(&ql);
        // the lean υ meets every barrier row of the full QP (σ = 0)
        for (r, kind) in qf.kinds.iter().enumerate() {
            if !matches!(kind, RowKind::Barrier { .. }) {
                continue;
            }
            let mut ax = 0.0;
            for j in 0..2 * n {
                for k in qf.colptr[j]..qf.colptr[j + 1] {
                    if qf.rowval[k] == r {
                        ax += qf.nzval[k] * u_lean[j];
                    }
                }
            }
            assert!(
                ax <= qf.b[r] + 1e-5 * (1.0 + qf.b[r].abs()),
                "case {case}: row {r} ({kind:?}) violated: {ax} > {}",
                qf.b[r]
            );
        }
        // the same minimizer (a strictly convex QP), to the solver's tolerance: the same
        // cost, and υ close (the cost is quadratic about its minimizer, so an error e in υ
        // shows as e² in the cost: υ is compared more loosely)
        let cost = |u: &[f64]| -> f64 {
            u.iter()
                .zip(&nominal)
                .map(|(a, b)| 0.5 * (a - b) * (a - b))
                .sum()
        };
        let (cf, cl) = (cost(&u_full), cost(&u_lean));
        assert!(
            (cf - cl).abs() <= 1e-5 * (1.0 + cf),
            "case {case}: cost {cf} vs {cl} (slack {} vs {})",
            r_full.slack,
            r_lean.slack
        );
        for (a, b) in u_full.iter().zip(&u_lean) {
            assert!((a - b).abs() < 1e-3, "case {case}: {a} vs {b}");
        }
        compared += 1;
    }
    assert!(compared > 10, "{compared} solved cases");
    assert!(pruned_rows > 50, "only {pruned_rows} rows pruned");
}
