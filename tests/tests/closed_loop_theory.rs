//! Theory check (32): with the exact model, no disturbance, no saturation and the
//! controller evaluated continuously, each formation-error coordinate obeys
//! z̃'' + k2 z̃' + k1 z̃ = 0, whose closed-form solution is the oracle.

use formation_core::{
    CentralizedController, CommandLimits, ControlMode, Gains, Observer, PerComponent, Profile,
    SimConfig, Simulator, Snapshot, wrap_to_pi,
};
use formations::PaperPair;
use robots::{Unicycle, preset};
use std::f64::consts::PI;

/// Solution of z'' + k2 z' + k1 z = 0 with z(0) = e0, z'(0) = v0.
fn closed_form(k1: f64, k2: f64, e0: f64, v0: f64, t: f64) -> f64 {
    let disc = k2 * k2 - 4.0 * k1;
    let alpha = -0.5 * k2;
    if disc.abs() < 1e-12 {
        (alpha * t).exp() * (e0 + (v0 - alpha * e0) * t)
    } else if disc < 0.0 {
        let w = 0.5 * (-disc).sqrt();
        (alpha * t).exp() * (e0 * (w * t).cos() + (v0 - alpha * e0) / w * (w * t).sin())
    } else {
        let s = disc.sqrt();
        let (r1, r2) = (alpha + 0.5 * s, alpha - 0.5 * s);
        let a = (v0 - r2 * e0) / (r1 - r2);
        a * (r1 * t).exp() + (e0 - a) * (r2 * t).exp()
    }
}

struct Errors {
    angle: [bool; 4],
    rows: Vec<(f64, [f64; 4], [f64; 4])>,
}

impl Observer for Errors {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), formation_core::ObserverError> {
        let mut e = [0.0; 4];
        let mut v = [0.0; 4];
        for k in 0..4 {
            e[k] = s.z1_desired[k] - s.z1[k];
            if self.angle[k] {
                e[k] = wrap_to_pi(e[k]);
            }
            v[k] = s.z2_desired[k] - s.z2[k];
        }
        self.rows.push((s.t, e, v));
        Ok(())
    }
}

/// Runs the paper's map with two exact Pioneers from a start off the formation and
/// returns the errors observed once per 0.1 s.
fn simulate(k1: [f64; 4], k2: [f64; 4], y1: Profile, mode: ControlMode, duration: f64) -> Errors {
    let p = preset("pioneer3dx-camera").unwrap();
    let robot = || Unicycle::new(p.theta, 0.12, CommandLimits::unbounded()).unwrap();
    let desired = PerComponent(vec![
        Profile::ConstantRate {
            value: 1.2,
            rate: 0.0,
        },
        Profile::ConstantRate {
            value: 0.5,
            rate: 0.05,
        },
        y1,
        Profile::ConstantRate {
            value: PI,
            rate: 0.0,
        },
    ]);
    let ctrl = CentralizedController::new(
        vec![robot(), robot()],
        PaperPair { zeta: 0.0 },
        Gains::Diagonal(k1.to_vec()),
        Gains::Diagonal(k2.to_vec()),
        Box::new(desired),
    )
    .unwrap();
    let cfg = SimConfig {
        control_period: 0.1,
        dt: 0.001,
        duration,
        mode,
        saturate: false,
    };
    let mut sim = Simulator::new(ctrl, cfg).unwrap();
    // at rest, both robots off their formation places (robot 2 behind and to the side)
    let x0 = [0.1, -0.4, 0.3, 0.0, 0.0, 0.9, 0.6, -0.5, 0.0, 0.0];
    let mut obs = Errors {
        angle: [false, false, false, true],
        rows: Vec::new(),
    };
    sim.run(&x0, &mut obs).unwrap();
    obs
}

/// Largest deviation of the observed errors from the closed form.
fn deviation(obs: &Errors, k1: [f64; 4], k2: [f64; 4]) -> f64 {
    let (_, e0, v0) = obs.rows[0];
    obs.rows
        .iter()
        .flat_map(|(t, e, _)| {
            (0..4).map(move |k| (e[k] - closed_form(k1[k], k2[k], e0[k], v0[k], *t)).abs())
        })
        .fold(0.0f64, f64::max)
}

fn check(k1: [f64; 4], k2: [f64; 4], label: &str) {
    let y1 = Profile::Sinusoid {
        offset: 0.0,
        amplitude: 0.2,
        omega: 0.3,
        phase: 0.0,
    };
    let obs = simulate(k1, k2, y1, ControlMode::Continuous, 30.0);
    let (_, e0, _) = obs.rows[0];
    assert!(
        e0.iter().all(|e| e.abs() > 0.05),
        "{label}: start off the formation: {e0:?}"
    );
    assert_eq!(obs.rows.len(), 301);
    let worst = deviation(&obs, k1, k2);
    assert!(
        worst < 1e-6,
        "{label}: the error deviates from the closed form by {worst:e}"
    );
    eprintln!("{label}: largest deviation from the closed form over 30 s: {worst:.2e}");
}

#[test]
fn paper_gains_follow_the_closed_form() {
    check(
        [0.36, 0.25, 0.25, 0.25],
        [1.2, 1.0, 1.0, 1.0],
        "paper (critically damped)",
    );
}

#[test]
fn under_damped_gains_follow_the_closed_form() {
    check([1.0, 0.8, 1.5, 0.9], [0.4, 0.5, 0.3, 0.6], "under-damped");
}

#[test]
fn over_damped_gains_follow_the_closed_form() {
    check([0.2, 0.3, 0.1, 0.2], [1.5, 2.0, 1.2, 1.8], "over-damped");
}

/// Sampled control (T = 0.1 s, ZOH) is not the continuous law: the deviation from the
/// closed form is visible, which shows the check above can fail.
#[test]
fn sampled_control_deviates_from_the_continuous_closed_form() {
    let (k1, k2) = ([0.36, 0.25, 0.25, 0.25], [1.2, 1.0, 1.0, 1.0]);
    let y1 = Profile::ConstantRate {
        value: 0.0,
        rate: 0.0,
    };
    let obs = simulate(k1, k2, y1, ControlMode::Sampled, 10.0);
    let worst = deviation(&obs, k1, k2);
    assert!(
        worst > 1e-4,
        "sampled control should deviate visibly, got {worst:e}"
    );
}

/// The feedback of (31) with diagonal gains is one pass over the components; it must be
/// the same numbers, bit for bit, as the general path with the same gains as full
/// matrices, and both must be the law itself, recomputed here.
#[test]
fn diagonal_gains_give_the_bits_of_the_same_gains_as_full_matrices() {
    use formation_core::{DesiredTrajectory, FormationController, FormationMap};
    let (k1, k2) = ([0.7, 1.3, 0.4, 2.0], [1.1, 0.9, 1.7, 0.5]);
    let full = |d: &[f64; 4]| {
        Gains::Full(
            (0..4)
                .map(|i| (0..4).map(|j| if i == j { d[i] } else { 0.0 }).collect())
                .collect(),
        )
    };
    let diagonal = |d: &[f64; 4]| Gains::Diagonal(d.to_vec());
    let map = PaperPair { zeta: 0.0 };
    let mut diag = FormationController::new(map, diagonal(&k1), diagonal(&k2)).unwrap();
    let mut dense = FormationController::new(map, full(&k1), full(&k2)).unwrap();
    let desired = PerComponent(vec![
        Profile::Sinusoid {
            offset: 0.5,
            amplitude: 0.3,
            omega: 0.8,
            phase: 0.1,
        },
        Profile::ConstantRate {
            value: -0.2,
            rate: 0.05,
        },
        Profile::ConstantRate {
            value: 1.2,
            rate: 0.0,
        },
        // a desired bearing more than π from one of the actual ones: the wrap matters
        Profile::ConstantRate {
            value: 3.0,
            rate: 0.01,
        },
    ]);
    // bearings θ = ψ + π on [0, 2π): 0.24, 6.2 (its error −3.2 wraps to 3.08), 0.04
    for (t, psi) in [(0.0, -2.9), (0.7, 3.06), (3.1, -3.1)] {
        let xi = [
            0.3,
            -0.1,
            0.3 + 1.1 * f64::cos(psi),
            -0.1 + 1.1 * f64::sin(psi),
        ];
        let xi_dot = [0.2, -0.05, -0.1, 0.3];
        diag.set_desired(&desired, t);
        dense.set_desired(&desired, t);
        let a = diag.compute(&xi, &xi_dot).unwrap().to_vec();
        let b = dense.compute(&xi, &xi_dot).unwrap().to_vec();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b), "t = {t}");
        // the law: μ = J̄ r + J̄̇ z² with r = ż²_d + K2 (z²_d − z²) + K1 wrap(z¹_d − z¹)
        let (z1, z2) = (diag.z1().to_vec(), diag.z2().to_vec());
        let (mut z1d, mut z2d, mut z2dd) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        desired.sample(t, &mut z1d, &mut z2d, &mut z2dd);
        let r: Vec<f64> = (0..4)
            .map(|k| {
                let e = z1d[k] - z1[k];
                let e = if k == 3 { wrap_to_pi(e) } else { e };
                z2dd[k] + k2[k] * (z2d[k] - z2[k]) + k1[k] * e
            })
            .collect();
        let mut mu = [0.0; 4];
        let mut ws = formation_core::Workspace::new(4);
        map.acceleration(&z1, &z2, &r, &mut mu, &mut ws).unwrap();
        for k in 0..4 {
            assert!(
                (mu[k] - a[k]).abs() <= 1e-12 * (1.0 + mu[k].abs()),
                "t = {t}, μ[{k}]"
            );
        }
    }
}
