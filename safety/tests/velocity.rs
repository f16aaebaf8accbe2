//! The velocity-level barrier certificate: optimality (KKT) of every solve, the barrier
//! inequality on every pair (not only those in range), the two-robot closed form, the
//! pass-through, the sampled-data bound, honest slack, in-place re-solves against fresh
//! solves, closed-loop swaps, the unicycle map, and the fixture the Python tests compare
//! with.

use formation_safety::velocity::{
    BarrierCertificate, BarrierShape, SpeedLimit, UnicycleBarrierCertificate, VelocityConfig,
    VelocityError, VelocityQp, si_to_uni_dynamics, uni_to_si_dynamics, uni_to_si_states,
};
use rand::{Rng, SeedableRng, rngs::StdRng};
use std::f64::consts::{PI, TAU};

/// `n` points spread over a square of side `side`, none closer than `min` (rejection).
fn scatter(rng: &mut StdRng, n: usize, side: f64, min: f64) -> Vec<[f64; 2]> {
    let mut pts: Vec<[f64; 2]> = Vec::new();
    while pts.len() < n {
        let p = [rng.random_range(0.0..side), rng.random_range(0.0..side)];
        if pts.iter().all(|q| (p[0] - q[0]).hypot(p[1] - q[1]) >= min) {
            pts.push(p);
        }
    }
    pts
}

/// Nominal velocities toward the square's centre with noise, some above the limit.
fn inward(rng: &mut StdRng, pts: &[[f64; 2]], centre: f64) -> Vec<[f64; 2]> {
    pts.iter()
        .map(|p| {
            [
                (centre - p[0]) * 0.6 + rng.random_range(-0.1..0.1),
                (centre - p[1]) * 0.6 + rng.random_range(-0.1..0.1),
            ]
        })
        .collect()
}

/// Checks the KKT conditions of the last QP: `Px + q + Aᵀz = 0`, `s = b − Ax ≥ 0`,
/// `z ≥ 0`, `zᵢsᵢ = 0`, to the tolerance's scale.
fn check_kkt(qp: &VelocityQp, what: &str) {
    let vars = qp.x.len();
    let m = qp.b.len();
    let mut grad: Vec<f64> = (0..vars)
        .map(|c| qp.p_diag[c] * qp.x[c] + qp.q[c])
        .collect();
    let mut ax = vec![0.0; m];
    for c in 0..vars {
        for k in qp.colptr[c]..qp.colptr[c + 1] {
            let r = qp.rowval[k];
            grad[c] += qp.nzval[k] * qp.z[r];
            ax[r] += qp.nzval[k] * qp.x[c];
        }
    }
    let scale = 1.0 + qp.q.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let stat = grad.iter().fold(0.0f64, |a, g| a.max(g.abs()));
    assert!(stat < 1e-6 * scale, "{what}: stationarity residual {stat}");
    // Clarabel stops at a duality gap Σ zᵢsᵢ ≤ tol·(1 + |cost|) (tol = 1e-8 here)
    let cost: f64 = (0..vars)
        .map(|c| 0.5 * qp.p_diag[c] * qp.x[c] * qp.x[c] + qp.q[c] * qp.x[c])
        .sum();
    let mut gap = 0.0;
    for r in 0..m {
        let s = qp.b[r] - ax[r];
        assert!(s > -1e-7, "{what}: row {r} violated by {}", -s);
        assert!((s - qp.s[r]).abs() < 1e-6, "{what}: slack of row {r}");
        assert!(qp.z[r] > -1e-9, "{what}: multiplier {r} = {}", qp.z[r]);
        gap += qp.z[r] * s.max(0.0);
    }
    assert!(
        gap < 1e-7 * (1.0 + cost.abs()),
        "{what}: complementarity Σ zᵢsᵢ = {gap} at cost {cost}"
    );
}

/// `max over all pairs of −2dpᵀ(v_i − v_j) − γα(h)` [m²/s] (≤ 0 when every barrier holds).
fn worst_barrier(config: &VelocityConfig, x: &[[f64; 2]], v: &[[f64; 2]]) -> f64 {
    let d2 = config.safety_radius.powi(2);
    let mut worst = f64::NEG_INFINITY;
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let dp = [x[i][0] - x[j][0], x[i][1] - x[j][1]];
            let dv = [v[i][0] - v[j][0], v[i][1] - v[j][1]];
            let h = dp[0] * dp[0] + dp[1] * dp[1] - d2;
            let lhs = -2.0 * (dp[0] * dv[0] + dp[1] * dv[1]);
            worst = worst.max(lhs - config.barrier_gain * config.shape.alpha(h));
        }
    }
    worst
}

fn min_distance(x: &[[f64; 2]]) -> f64 {
    let mut m = f64::INFINITY;
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            m = m.min((x[i][0] - x[j][0]).hypot(x[i][1] - x[j][1]));
        }
    }
    m
}

#[test]
fn every_solve_meets_the_kkt_conditions_and_every_pair_its_barrier() {
    let mut rng = StdRng::seed_from_u64(11);
    let mut solved = 0;
    for trial in 0..60 {
        let n = [2, 5, 8, 20, 50][trial % 5];
        let config = VelocityConfig {
            shape: if trial % 3 == 0 {
                BarrierShape::Linear
            } else {
                BarrierShape::Cubic
            },
            speed_limit: if trial % 4 == 1 {
                SpeedLimit::Box
            } else {
                SpeedLimit::Polygon {
                    sides: [8, 3, 16][trial % 3],
                }
            },
            right_hand_bias: if trial % 5 == 3 { 0.05 } else { 0.0 },
            ..VelocityConfig::default()
        };
        let side = 0.25 * (n as f64).sqrt() + 0.2;
        let x = scatter(&mut rng, n, side, 0.175);
        let dxi = inward(&mut rng, &x, side / 2.0);
        let mut cert = BarrierCertificate::new(config).unwrap();
        let mut v = vec![[0.0; 2]; n];
        let report = cert.filter(&dxi, &x, &mut v).unwrap();
        assert_eq!(report.relaxed, 0, "trial {trial}: feasible start, no slack");
        assert_eq!(report.slack, 0.0);
        if report.active {
            solved += 1;
            check_kkt(&cert.last_qp().unwrap(), &format!("trial {trial}"));
        }
        // every pair, in range or not, by brute force
        let worst = worst_barrier(&config, &x, &v);
        assert!(worst < 1e-7, "trial {trial}: barrier violated by {worst}");
        for (i, vi) in v.iter().enumerate() {
            let speed = vi[0].hypot(vi[1]);
            assert!(
                speed <= config.max_speed() + 1e-7,
                "trial {trial}: robot {i} at {speed} m/s"
            );
            assert!(vi.iter().all(|c| c.is_finite()));
        }
    }
    assert!(solved > 40, "only {solved} trials needed the QP");
}

#[test]
fn leaving_out_the_pairs_beyond_the_exact_range_changes_nothing() {
    let mut rng = StdRng::seed_from_u64(5);
    for trial in 0..20 {
        let n = 30;
        let x = scatter(&mut rng, n, 1.6, 0.175);
        let dxi = inward(&mut rng, &x, 0.8);
        let base = VelocityConfig {
            tolerance: 1e-10,
            shape: if trial % 2 == 0 {
                BarrierShape::Cubic
            } else {
                BarrierShape::Linear
            },
            ..VelocityConfig::default()
        };
        let mut near = BarrierCertificate::new(base).unwrap();
        let mut all = BarrierCertificate::new(VelocityConfig {
            sensing_range: Some(100.0),
            ..base
        })
        .unwrap();
        let (mut a, mut b) = (vec![[0.0; 2]; n], vec![[0.0; 2]; n]);
        let ra = near.filter(&dxi, &x, &mut a).unwrap();
        let rb = all.filter(&dxi, &x, &mut b).unwrap();
        assert_eq!(rb.pairs, n * (n - 1) / 2);
        assert!(ra.pairs < rb.pairs / 4, "{} of {}", ra.pairs, rb.pairs);
        for i in 0..n {
            for c in 0..2 {
                assert!(
                    (a[i][c] - b[i][c]).abs() < 1e-6,
                    "trial {trial} robot {i}: {} vs {}",
                    a[i][c],
                    b[i][c]
                );
            }
        }
    }
}

#[test]
fn the_exact_range_is_the_root_of_its_equation() {
    for shape in [BarrierShape::Cubic, BarrierShape::Linear] {
        let c = VelocityConfig {
            shape,
            ..VelocityConfig::default()
        };
        let r = c.exact_range();
        let lhs = c.barrier_gain * shape.alpha(r * r - c.safety_radius.powi(2));
        assert!((lhs - 4.0 * r * c.max_speed()).abs() < 1e-9, "{shape:?}");
    }
    // the defaults: the documented 0.42 m
    let r = VelocityConfig::default().exact_range();
    assert!(r > 0.415 && r < 0.425, "{r}");
    let bad = VelocityConfig {
        sensing_range: Some(0.3),
        ..VelocityConfig::default()
    };
    assert!(matches!(
        bad.validate(),
        Err(VelocityError::Config {
            field: "sensing_range",
            ..
        })
    ));
}

#[test]
fn two_robots_head_on_get_the_closed_form_projection() {
    // min |v − v̂|² s.t. aᵀv ≤ b with one row: v = v̂ − max(0, aᵀv̂ − b) a/|a|²
    let mut rng = StdRng::seed_from_u64(3);
    for trial in 0..40 {
        let shape = if trial % 2 == 0 {
            BarrierShape::Cubic
        } else {
            BarrierShape::Linear
        };
        let config = VelocityConfig {
            shape,
            magnitude_limit: 10.0, // speed rows far away
            ..VelocityConfig::default()
        };
        let l = rng.random_range(0.18..0.4);
        let phi = rng.random_range(0.0..TAU);
        let p1 = [0.3, -0.2];
        let p2 = [p1[0] + l * phi.cos(), p1[1] + l * phi.sin()];
        // toward each other, with some sideways part
        let s = rng.random_range(0.05..0.3);
        let side = rng.random_range(-0.05..0.05);
        let (c, sn) = (phi.cos(), phi.sin());
        let v1 = [s * c - side * sn, s * sn + side * c];
        let v2 = [-s * c, -s * sn];
        let x = [p1, p2];
        let dxi = [v1, v2];
        let mut cert = BarrierCertificate::new(config).unwrap();
        let mut out = [[0.0; 2]; 2];
        let report = cert.filter(&dxi, &x, &mut out).unwrap();

        let dp = [p1[0] - p2[0], p1[1] - p2[1]];
        let h = l * l - config.safety_radius.powi(2);
        let b = config.barrier_gain * shape.alpha(h);
        let a = [-2.0 * dp[0], -2.0 * dp[1], 2.0 * dp[0], 2.0 * dp[1]];
        let vh = [v1[0], v1[1], v2[0], v2[1]];
        let av: f64 = (0..4).map(|k| a[k] * vh[k]).sum();
        let aa: f64 = a.iter().map(|v| v * v).sum();
        let lam = ((av - b) / aa).max(0.0);
        let expect: Vec<f64> = (0..4).map(|k| vh[k] - lam * a[k]).collect();
        assert_eq!(report.active, lam > 0.0, "trial {trial}");
        let got = [out[0][0], out[0][1], out[1][0], out[1][1]];
        for k in 0..4 {
            assert!(
                (got[k] - expect[k]).abs() < 1e-7,
                "trial {trial}: component {k}: {} vs {}",
                got[k],
                expect[k]
            );
        }
    }
}

#[test]
fn a_safe_nominal_passes_unchanged() {
    let mut rng = StdRng::seed_from_u64(9);
    for _ in 0..20 {
        let n = 10;
        let x = scatter(&mut rng, n, 4.0, 0.6);
        // slow, within the octagon's inscribed disc
        let dxi: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.random_range(-0.12..0.12), rng.random_range(-0.12..0.12)])
            .collect();
        let config = VelocityConfig::default();
        if worst_barrier(&config, &x, &dxi) > 0.0 {
            continue;
        }
        let mut cert = BarrierCertificate::new(config).unwrap();
        let mut out = vec![[f64::NAN; 2]; n];
        let report = cert.filter(&dxi, &x, &mut out).unwrap();
        assert!(!report.active);
        assert_eq!(out, dxi, "bit for bit");
        assert!(cert.last_qp().is_none());
    }
}

#[test]
fn a_nominal_above_the_limit_is_scaled_as_the_robotarium_does() {
    let x = [[0.0, 0.0], [5.0, 5.0]];
    let dxi = [[3.0, 4.0], [0.0, 0.1]];
    let mut cert = BarrierCertificate::new(VelocityConfig {
        speed_limit: SpeedLimit::Box,
        ..VelocityConfig::default()
    })
    .unwrap();
    let mut out = [[0.0; 2]; 2];
    let report = cert.filter(&dxi, &x, &mut out).unwrap();
    assert_eq!(report.scaled, 1);
    // (3, 4)/5 · 0.2 = (0.12, 0.16): inside the box, passes
    assert!((out[0][0] - 0.12).abs() < 1e-15 && (out[0][1] - 0.16).abs() < 1e-15);
    assert_eq!(out[1], [0.0, 0.1]);
}

#[test]
fn in_place_re_solves_equal_fresh_solves() {
    let mut rng = StdRng::seed_from_u64(21);
    let n = 12;
    let mut x = scatter(&mut rng, n, 0.9, 0.2);
    // tight tolerances: both solutions within 1e-7 of the exact one
    let config = VelocityConfig {
        tolerance: 1e-10,
        ..VelocityConfig::default()
    };
    let mut kept = BarrierCertificate::new(config).unwrap();
    let mut reused = 0;
    for step in 0..80 {
        let dxi = inward(&mut rng, &x, 0.45);
        let mut a = vec![[0.0; 2]; n];
        let ra = kept.filter(&dxi, &x, &mut a).unwrap();
        let mut fresh = BarrierCertificate::new(config).unwrap();
        let mut b = vec![[0.0; 2]; n];
        fresh.filter(&dxi, &x, &mut b).unwrap();
        if ra.active && !ra.rebuilt {
            reused += 1;
        }
        for i in 0..n {
            for c in 0..2 {
                assert!(
                    (a[i][c] - b[i][c]).abs() < 1e-7,
                    "step {step} robot {i}: {} vs {} (rebuilt {})",
                    a[i][c],
                    b[i][c],
                    ra.rebuilt
                );
            }
        }
        for (p, v) in x.iter_mut().zip(&a) {
            p[0] += 0.033 * v[0];
            p[1] += 0.033 * v[1];
        }
    }
    assert!(
        reused > 10,
        "the solver was updated in place only {reused} times"
    );
}

/// Two robots head-on at full speed under a zero-order hold of period `t`: the smallest
/// `h` over 20 s.
fn head_on_min_h(config: VelocityConfig, t: f64) -> f64 {
    let mut x = [[-0.5, 0.0], [0.5, 0.0]];
    let mut cert = BarrierCertificate::new(config).unwrap();
    let mut out = [[0.0; 2]; 2];
    let mut min_h = f64::INFINITY;
    for _ in 0..(20.0 / t) as usize {
        let dxi = [[1.0, 0.0], [-1.0, 0.0]];
        cert.filter(&dxi, &x, &mut out).unwrap();
        for (p, v) in x.iter_mut().zip(&out) {
            p[0] += t * v[0];
            p[1] += t * v[1];
        }
        let l = (x[0][0] - x[1][0]).hypot(x[0][1] - x[1][1]);
        min_h = min_h.min(l * l - config.safety_radius.powi(2));
    }
    min_h
}

#[test]
fn the_sampled_data_bound_is_real_and_the_cubic_meets_it_at_33_ms() {
    let linear = VelocityConfig {
        shape: BarrierShape::Linear,
        ..VelocityConfig::default()
    };
    assert!((linear.max_safe_period() - 0.01).abs() < 1e-15);
    // γT = 3.3 > 1: the held velocity overshoots the boundary
    assert!(head_on_min_h(linear, 0.033) < -1e-3);
    assert!(head_on_min_h(linear, 0.009) >= -1e-9);
    let cubic = VelocityConfig::default();
    let tbar = cubic.max_safe_period();
    assert!(tbar > 0.43 && tbar < 0.45, "T̄ = {tbar}"); // the documented 0.44 s
    assert!(head_on_min_h(cubic, 0.033) >= -1e-9);
    // T̄ is the infimum of its expression
    let d2 = cubic.safety_radius.powi(2);
    for k in 1..2000 {
        let h = k as f64 * 1e-4;
        let m = (cubic.barrier_gain * h.powi(3)).min(4.0 * cubic.max_speed() * (h + d2).sqrt());
        assert!(h / m >= tbar * (1.0 - 1e-9), "h {h}");
    }
}

#[test]
fn an_overlap_that_cannot_be_undone_at_once_uses_its_own_slack_and_says_so() {
    // robots 0 and 1 overlap (0.05 m apart, D = 0.17); robots 2, 3 are close but outside
    let x = [[0.0, 0.0], [0.05, 0.0], [1.0, 0.0], [1.2, 0.0]];
    let dxi = [[0.0, 0.0], [0.0, 0.0], [0.1, 0.0], [-0.1, 0.0]];
    // the cubic asks an overlapping pair to part at only γh³/(2ℓ) (0.02 m/s here), which
    // the limits allow; the linear barrier asks 26 m/s
    let config = VelocityConfig {
        shape: BarrierShape::Linear,
        ..VelocityConfig::default()
    };
    let mut cert = BarrierCertificate::new(config).unwrap();
    let mut out = [[0.0; 2]; 4];
    let r = cert.filter(&dxi, &x, &mut out).unwrap();
    assert!(r.active && r.inside == 1);
    assert_eq!(r.relaxed, 1);
    assert_eq!(r.worst_pair, Some((0, 1)));
    assert!(r.slack > 0.0 && r.slack.is_finite());
    assert!(out.iter().flatten().all(|v| v.is_finite()));
    // 0 and 1 part as fast as the octagon lets them along x, not stopped
    assert!(out[0][0] < -0.19 && out[1][0] > 0.19, "{out:?}");
    // the other pair's barrier still holds
    let pair23 = [x[2], x[3]];
    let v23 = [out[2], out[3]];
    assert!(worst_barrier(&config, &pair23, &v23) < 1e-7);
    check_kkt(&cert.last_qp().unwrap(), "overlap");

    // coincident points: finite, parted along +x
    let x = [[0.0, 0.0], [0.0, 0.0]];
    let r = cert.filter(&[[0.0; 2]; 2], &x, &mut out[..2]).unwrap();
    assert_eq!(r.worst_pair, Some((0, 1)));
    assert!(out[0][0] > 0.19 && out[1][0] < -0.19);
}

#[test]
fn bad_input_is_an_error_naming_it() {
    let mut cert = BarrierCertificate::new(VelocityConfig::default()).unwrap();
    let mut out = [[0.0; 2]; 2];
    let e = cert
        .filter(&[[0.0; 2]; 3], &[[0.0; 2], [1.0, 0.0]], &mut out)
        .unwrap_err();
    assert_eq!(
        e,
        VelocityError::Dimension {
            what: "dxi",
            expected: 2,
            got: 3
        }
    );
    let e = cert
        .filter(&[[0.0; 2]; 2], &[[0.0; 2], [f64::NAN, 0.0]], &mut out)
        .unwrap_err();
    assert!(matches!(
        e,
        VelocityError::NotFinite {
            what: "x",
            robot: 1,
            ..
        }
    ));
    assert!(e.to_string().contains("robot 1"));
    for (field, c) in [
        (
            "safety_radius",
            VelocityConfig {
                safety_radius: -0.1,
                ..VelocityConfig::default()
            },
        ),
        (
            "magnitude_limit",
            VelocityConfig {
                magnitude_limit: f64::INFINITY,
                ..VelocityConfig::default()
            },
        ),
        (
            "speed_limit sides",
            VelocityConfig {
                speed_limit: SpeedLimit::Polygon { sides: 2 },
                ..VelocityConfig::default()
            },
        ),
    ] {
        match BarrierCertificate::new(c) {
            Err(VelocityError::Config { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    assert!(matches!(
        UnicycleBarrierCertificate::new(VelocityConfig::default(), 0.0, None),
        Err(VelocityError::Config {
            field: "projection_distance",
            ..
        })
    ));
}

/// Robots on a circle of `radius` each drive to the opposite point with the Robotarium's
/// single-integrator position controller (gain 1, limited to `V` by the certificate),
/// period 33 ms, for at most `seconds`. Returns (min distance over the run, time every
/// robot was within 0.02 m of its goal, or None).
fn swap(n: usize, radius: f64, bias: f64, seconds: f64) -> (f64, Option<f64>) {
    let config = VelocityConfig {
        right_hand_bias: bias,
        ..VelocityConfig::default()
    };
    let t = 0.033;
    let mut x: Vec<[f64; 2]> = (0..n)
        .map(|i| {
            let a = TAU * i as f64 / n as f64;
            [radius * a.cos(), radius * a.sin()]
        })
        .collect();
    let goal: Vec<[f64; 2]> = x.iter().map(|p| [-p[0], -p[1]]).collect();
    let mut cert = BarrierCertificate::new(config).unwrap();
    let mut out = vec![[0.0; 2]; n];
    let mut min_d = min_distance(&x);
    for k in 0..(seconds / t) as usize {
        let dxi: Vec<[f64; 2]> = x
            .iter()
            .zip(&goal)
            .map(|(p, g)| [g[0] - p[0], g[1] - p[1]])
            .collect();
        cert.filter(&dxi, &x, &mut out).unwrap();
        for (p, v) in x.iter_mut().zip(&out) {
            p[0] += t * v[0];
            p[1] += t * v[1];
        }
        min_d = min_d.min(min_distance(&x));
        let done = x
            .iter()
            .zip(&goal)
            .all(|(p, g)| (p[0] - g[0]).hypot(p[1] - g[1]) < 0.02);
        if done {
            return (min_d, Some((k + 1) as f64 * t));
        }
    }
    (min_d, None)
}

#[test]
fn eight_single_integrators_swap_without_contact_and_arrive_with_the_bias() {
    let d = VelocityConfig::default().safety_radius;
    let (min_d, done) = swap(8, 0.8, 0.05, 60.0);
    assert!(min_d >= d - 1e-7, "min distance {min_d}");
    let done = done.expect("every robot reaches its goal");
    assert!(done < 40.0, "{done} s");
    // the least-change certificate (no bias) is just as safe
    let (min_d0, _) = swap(8, 0.8, 0.0, 30.0);
    assert!(min_d0 >= d - 1e-7, "min distance {min_d0}");
}

#[test]
fn the_unicycle_map_is_its_own_inverse() {
    let mut rng = StdRng::seed_from_u64(1);
    let poses: Vec<[f64; 3]> = (0..20)
        .map(|_| {
            [
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-PI..PI),
            ]
        })
        .collect();
    let dxu: Vec<[f64; 2]> = (0..20)
        .map(|_| [rng.random_range(-0.2..0.2), rng.random_range(-3.0..3.0)])
        .collect();
    let d = 0.05;
    let mut dxi = vec![[0.0; 2]; 20];
    let mut back = vec![[0.0; 2]; 20];
    uni_to_si_dynamics(&dxu, &poses, d, &mut dxi);
    si_to_uni_dynamics(&dxi, &poses, d, &mut back);
    for (a, b) in dxu.iter().zip(&back) {
        assert!((a[0] - b[0]).abs() < 1e-14 && (a[1] - b[1]).abs() < 1e-13);
    }
    // ṗ is the derivative of the point along the unicycle's motion (finite difference)
    let mut p0 = vec![[0.0; 2]; 20];
    let mut p1 = vec![[0.0; 2]; 20];
    let eps = 1e-6;
    let moved: Vec<[f64; 3]> = poses
        .iter()
        .zip(&dxu)
        .map(|(p, u)| {
            [
                p[0] + eps * u[0] * p[2].cos(),
                p[1] + eps * u[0] * p[2].sin(),
                p[2] + eps * u[1],
            ]
        })
        .collect();
    uni_to_si_states(&poses, d, &mut p0);
    uni_to_si_states(&moved, d, &mut p1);
    for i in 0..20 {
        for c in 0..2 {
            let fd = (p1[i][c] - p0[i][c]) / eps;
            assert!((fd - dxi[i][c]).abs() < 1e-5, "robot {i}");
        }
    }
}

#[test]
fn unicycles_keep_their_axles_apart_within_their_angular_limit() {
    let n = 8;
    let (r, d, w_max) = (0.12, 0.05, 2.5);
    let mut cert = UnicycleBarrierCertificate::new(
        VelocityConfig {
            safety_radius: r,
            right_hand_bias: 0.05,
            ..VelocityConfig::default()
        },
        d,
        Some(w_max),
    )
    .unwrap();
    assert!((cert.points().config().safety_radius - (r + 2.0 * d)).abs() < 1e-15);
    let mut poses: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let a = TAU * i as f64 / n as f64;
            [0.8 * a.cos(), 0.8 * a.sin(), a + PI]
        })
        .collect();
    let goal: Vec<[f64; 2]> = poses.iter().map(|p| [-p[0], -p[1]]).collect();
    let t = 0.033;
    let mut out = vec![[0.0; 2]; n];
    let mut min_axle = f64::INFINITY;
    let mut solved = 0;
    for _ in 0..(40.0 / t) as usize {
        // the Robotarium's pattern: a single-integrator controller of the point, mapped
        let mut pts = vec![[0.0; 2]; n];
        uni_to_si_states(&poses, d, &mut pts);
        let dxi: Vec<[f64; 2]> = pts
            .iter()
            .zip(&goal)
            .map(|(p, g)| [g[0] - p[0], g[1] - p[1]])
            .collect();
        let mut dxu = vec![[0.0; 2]; n];
        si_to_uni_dynamics(&dxi, &poses, d, &mut dxu);
        let rep = cert.filter(&dxu, &poses, &mut out).unwrap();
        if rep.active {
            solved += 1;
        }
        for u in &out {
            assert!(u[1].abs() <= w_max + 1e-7, "ω = {}", u[1]);
        }
        // exact unicycle motion over the hold, in 10 substeps
        for (p, u) in poses.iter_mut().zip(&out) {
            for _ in 0..10 {
                let h = t / 10.0;
                p[0] += h * u[0] * (p[2] + 0.5 * h * u[1]).cos();
                p[1] += h * u[0] * (p[2] + 0.5 * h * u[1]).sin();
                p[2] += h * u[1];
            }
        }
        let axles: Vec<[f64; 2]> = poses.iter().map(|p| [p[0], p[1]]).collect();
        min_axle = min_axle.min(min_distance(&axles));
    }
    assert!(solved > 50);
    assert!(min_axle >= r - 1e-3, "axles came within {min_axle} m");
}

/// The cases the Python tests compare `formation.barrier_certificate` with: the default
/// certificates on seeded teams, as CSV (case, kind, robot, inputs, outputs with 17
/// digits). `FORMATION_WRITE_FIXTURES=1` rewrites the file; otherwise it must hold these
/// outputs to 1e-9.
#[test]
fn the_python_fixture_holds_the_rust_outputs() {
    let mut rng = StdRng::seed_from_u64(2026);
    let mut lines = vec!["case,kind,robot,x,y,theta,dx,dy,out_x,out_y".to_string()];
    for (case, (n, kind)) in [(8, "si"), (20, "si"), (6, "uni")].into_iter().enumerate() {
        let side = 0.3 * (n as f64).sqrt() + 0.3;
        let x = scatter(&mut rng, n, side, 0.25);
        let mut out = vec![[0.0; 2]; n];
        let (theta, dx): (Vec<f64>, Vec<[f64; 2]>) = if kind == "si" {
            let dxi = inward(&mut rng, &x, side / 2.0);
            let mut cert = BarrierCertificate::new(VelocityConfig::default()).unwrap();
            assert!(cert.filter(&dxi, &x, &mut out).unwrap().active);
            (vec![0.0; n], dxi)
        } else {
            let theta: Vec<f64> = (0..n).map(|_| rng.random_range(-PI..PI)).collect();
            let poses: Vec<[f64; 3]> = (0..n).map(|i| [x[i][0], x[i][1], theta[i]]).collect();
            let dxi = inward(&mut rng, &x, side / 2.0);
            let mut dxu = vec![[0.0; 2]; n];
            si_to_uni_dynamics(&dxi, &poses, 0.05, &mut dxu);
            let mut cert = UnicycleBarrierCertificate::new(
                VelocityConfig {
                    safety_radius: 0.12,
                    ..VelocityConfig::default()
                },
                0.05,
                None,
            )
            .unwrap();
            assert!(cert.filter(&dxu, &poses, &mut out).unwrap().active);
            (theta, dxu)
        };
        for i in 0..n {
            lines.push(format!(
                "{case},{kind},{i},{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
                x[i][0], x[i][1], theta[i], dx[i][0], dx[i][1], out[i][0], out[i][1]
            ));
        }
    }
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../python/tests/data/barrier_cases.csv"
    );
    let text = lines.join("\n") + "\n";
    if std::env::var_os("FORMATION_WRITE_FIXTURES").is_some() {
        std::fs::write(path, &text).unwrap();
        return;
    }
    let stored = std::fs::read_to_string(path).expect("the fixture exists");
    let parse = |t: &str| -> Vec<Vec<String>> {
        t.lines()
            .skip(1)
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect()
    };
    let (want, got) = (parse(&stored), parse(&text));
    assert_eq!(want.len(), got.len());
    for (w, g) in want.iter().zip(&got) {
        assert_eq!(w[..3], g[..3]);
        for k in 3..w.len() {
            let (a, b): (f64, f64) = (w[k].parse().unwrap(), g[k].parse().unwrap());
            assert!((a - b).abs() < 1e-9, "{w:?} vs {g:?}");
        }
    }
}
