//! Uncertainty in simulation: the ultimate bound (37) holds for bounded disturbances;
//! delay, noise and plant mismatch do what they say; indices and saturation columns.

use formation_core::analysis::Lyapunov;
use formation_core::nalgebra::DMatrix;
use formation_core::{
    ControlMode, FormationMap, NoiseSpec, Observer, Signal, Snapshot, Telemetry, Workspace,
    wrap_to_pi,
};
use formation_scenario::Scenario;
use formation_scenario::scenario::{ControllerKind, PlantSpec, Uncertainty};
use robots::DeltaSpec;

/// Records t, ‖z̃‖, V(z̃), σmin(J̄(z¹)) and the commands each period.
struct Watch {
    lyap: Lyapunov,
    map: formations::AnyFormation,
    ws: Workspace,
    rows: Vec<(f64, f64, f64, f64)>,
    commands: Vec<Vec<(f64, f64)>>,
    states: Vec<Vec<f64>>,
}

impl Observer for Watch {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), formation_core::ObserverError> {
        let m = s.z1.len();
        let comps = self.map.components();
        let e1: Vec<f64> = (0..m)
            .map(|k| {
                let e = s.z1_desired[k] - s.z1[k];
                if comps[k].kind.is_angle() {
                    wrap_to_pi(e)
                } else {
                    e
                }
            })
            .collect();
        let e2: Vec<f64> = (0..m).map(|k| s.z2_desired[k] - s.z2[k]).collect();
        let norm = e1.iter().chain(&e2).map(|v| v * v).sum::<f64>().sqrt();
        let mut jbar = DMatrix::zeros(m, m);
        let mut col = vec![0.0; m];
        let mut out = vec![0.0; m];
        for j in 0..m {
            col.fill(0.0);
            col[j] = 1.0;
            self.map
                .jbar_mul(s.z1, &col, &mut out, &mut self.ws)
                .map_err(formation_core::ObserverError::failed)?;
            for r in 0..m {
                jbar[(r, j)] = out[r];
            }
        }
        let smin = jbar.singular_values().min();
        self.rows.push((s.t, norm, self.lyap.v(&e1, &e2), smin));
        self.commands
            .push(s.commands.iter().map(|c| (c.u_ref, c.w_ref)).collect());
        self.states.push(s.states.to_vec());
        Ok(())
    }
}

fn watch(sc: &Scenario) -> Watch {
    Watch {
        lyap: Lyapunov::new(&sc.k1, &sc.k2, None).unwrap(),
        map: sc.formation_map(),
        ws: Workspace::new(4),
        rows: vec![],
        commands: vec![],
        states: vec![],
    }
}

/// The paper's pair, continuous control (the setting of the theory), no limits, with
/// bounded tool/castor accelerations δu, δω (random and sinusoidal).
fn disturbed(du: Signal, dw: Signal) -> Scenario {
    let mut sc = Scenario::paper();
    sc.control_mode = ControlMode::Continuous;
    sc.saturate = false;
    sc.dt = 0.002;
    sc.control_period = 0.02;
    sc.duration = 40.0;
    sc.uncertainty = Some(Uncertainty {
        seed: 11,
        disturbance: DeltaSpec {
            du,
            dw,
            ..Default::default()
        },
        ..Default::default()
    });
    sc
}

#[test]
fn bounded_disturbance_error_enters_and_stays_in_the_ultimate_bound() {
    for (du, dw) in [
        (
            Signal::Random {
                bound: 0.005,
                hold: 0.5,
            },
            Signal::Random {
                bound: 0.012,
                hold: 0.3,
            },
        ),
        (
            Signal::Sinusoid {
                amplitude: 0.005,
                omega: 0.7,
                phase: 0.0,
                offset: 0.0,
            },
            Signal::Constant(0.01),
        ),
    ] {
        let sc = disturbed(du.clone(), dw.clone());
        let (mut sim, x0) = sc.build().unwrap();
        let mut w = watch(&sc);
        sim.run(&x0, &mut w).unwrap();
        // ‖η_i‖ ≤ √(δu² + a² δω²) per robot (no slip), ‖Π‖ ≤ √2 of that for two robots;
        // ‖Π̄‖ = ‖J̄⁻¹Π‖ ≤ ‖Π‖ / σmin(J̄(z¹(t))) with σmin over the run (a posteriori)
        let eta = DeltaSpec {
            du: du.clone(),
            dw: dw.clone(),
            ..Default::default()
        }
        .eta_bound(0.12, f64::INFINITY)
        .unwrap();
        assert!((eta - (du.bound().hypot(0.12 * dw.bound()))).abs() < 1e-15);
        let smin = w.rows.iter().map(|r| r.3).fold(f64::INFINITY, f64::min);
        let pibar = 2f64.sqrt() * eta / smin;
        let b = w.lyap.bound(pibar);
        let (t0, n0, ..) = w.rows[0];
        assert_eq!(t0, 0.0);
        assert!(
            n0 > 3.0 * b.ultimate_bound,
            "starts outside: {n0} vs {}",
            b.ultimate_bound
        );
        // after the transient (e^{-0.5 t} decay of the slowest mode from ‖z̃(0)‖ ≈ 3.7)
        let settle = 25.0;
        let after: Vec<_> = w.rows.iter().filter(|r| r.0 >= settle).collect();
        assert!(after.len() > 100);
        let max_norm = after.iter().map(|r| r.1).fold(0.0, f64::max);
        let max_v = after.iter().map(|r| r.2).fold(0.0, f64::max);
        eprintln!(
            "pibar {pibar:.3e}: ultimate bound {:.3e}, max ‖z̃‖ after {settle} s {max_norm:.3e}",
            b.ultimate_bound
        );
        assert!(
            max_norm <= b.ultimate_bound,
            "‖z̃‖ = {max_norm} > ultimate bound {}",
            b.ultimate_bound
        );
        assert!(max_v <= b.level, "V = {max_v} > level {}", b.level);
        // it enters the bound once and never leaves it again
        let enter = w.rows.iter().position(|r| r.1 <= b.ultimate_bound).unwrap();
        assert!(w.rows[enter].0 < settle, "entered at {}", w.rows[enter].0);
        assert!(w.rows[enter..].iter().all(|r| r.1 <= b.ultimate_bound));
        // the disturbance really acts: the residual error is not numerically zero
        assert!(
            max_norm > 1e-3 * b.ultimate_bound,
            "{max_norm} vs {}",
            b.ultimate_bound
        );
    }
    // and without disturbance the same run converges far below any of these bounds
    let sc = disturbed(Signal::Off, Signal::Off);
    let (mut sim, x0) = sc.build().unwrap();
    let mut w = watch(&sc);
    sim.run(&x0, &mut w).unwrap();
    assert!(w.rows.last().unwrap().1 < 1e-3);
}

#[test]
fn delay_feeds_the_controller_the_state_of_d_periods_ago() {
    let mut sc = Scenario::paper();
    sc.saturate = false;
    sc.duration = 3.0;
    sc.settle_time = 1.0;
    let (mut sim0, x0) = sc.build().unwrap();
    let mut w0 = watch(&sc);
    sim0.run(&x0, &mut w0).unwrap();
    let d = 3;
    sc.uncertainty = Some(Uncertainty {
        delay: d,
        ..Default::default()
    });
    let (mut sim, x0) = sc.build().unwrap();
    let mut w = watch(&sc);
    sim.run(&x0, &mut w).unwrap();
    // an independent controller evaluated on the logged true state of period p − d
    let robots: Vec<_> = (0..2).map(|i| sc.robot(i).unwrap()).collect();
    let mut c = formation_core::CentralizedController::new(
        robots,
        sc.formation_map(),
        sc.k1.clone(),
        sc.k2.clone(),
        sc.desired_trajectory(),
    )
    .unwrap();
    for p in 0..w.states.len() {
        let t = p as f64 * sc.control_period;
        let src = &w.states[p.saturating_sub(d)];
        let cmd = c.step(t, src).unwrap();
        for (c, logged) in cmd.iter().zip(&w.commands[p]) {
            assert!((c.u_ref - logged.0).abs() < 1e-12, "period {p}");
            assert!((c.w_ref - logged.1).abs() < 1e-12, "period {p}");
        }
    }
    // and the delay changes the run
    assert!(w.commands[10] != w0.commands[10]);
}

#[test]
fn noise_is_bounded_and_reproducible() {
    let mut sc = Scenario::paper();
    sc.saturate = false;
    sc.duration = 2.0;
    sc.settle_time = 1.0;
    let spec = NoiseSpec {
        position: 0.01,
        heading: 0.02,
        velocity: 0.03,
        angular_velocity: 0.04,
    };
    sc.uncertainty = Some(Uncertainty {
        seed: 5,
        noise: spec,
        ..Default::default()
    });
    let (mut sim, x0) = sc.build().unwrap();
    let mut w = watch(&sc);
    sim.run(&x0, &mut w).unwrap();
    // recompute: controller on (true state + the same UniformNoise) reproduces the commands
    let mut noise = formation_core::UniformNoise::new(spec, 5).unwrap();
    use formation_core::SensorNoise;
    let robots: Vec<_> = (0..2).map(|i| sc.robot(i).unwrap()).collect();
    let mut c = formation_core::CentralizedController::new(
        (0..2).map(|i| sc.robot(i).unwrap()).collect(),
        sc.formation_map(),
        sc.k1.clone(),
        sc.k2.clone(),
        sc.desired_trajectory(),
    )
    .unwrap();
    let mut max_dev = [0.0f64; 5];
    for (p, st) in w.states.iter().enumerate() {
        let mut meas = st.clone();
        for (i, robot) in robots.iter().enumerate() {
            let rg = 5 * i..5 * i + 5;
            let truth: Telemetry = robot.telemetry(&st[rg.clone()]);
            let mut tel = truth;
            noise.corrupt(p, i, &mut tel);
            for (k, (a, b)) in [
                (tel.x, truth.x),
                (tel.y, truth.y),
                (tel.psi, truth.psi),
                (tel.u, truth.u),
                (tel.w, truth.w),
            ]
            .iter()
            .enumerate()
            {
                max_dev[k] = max_dev[k].max((a - b).abs());
            }
            robot.state_from_telemetry(&tel, &mut meas[rg]);
        }
        let cmd = c.step(p as f64 * sc.control_period, &meas).unwrap();
        for (c, logged) in cmd.iter().zip(&w.commands[p]) {
            assert_eq!(c.u_ref.to_bits(), logged.0.to_bits(), "period {p}");
            assert_eq!(c.w_ref.to_bits(), logged.1.to_bits(), "period {p}");
        }
    }
    let bounds = [0.01, 0.01, 0.02, 0.03, 0.04];
    for k in 0..5 {
        assert!(
            max_dev[k] <= bounds[k] && max_dev[k] > 0.5 * bounds[k],
            "{k}: {}",
            max_dev[k]
        );
    }
    // noise with Continuous control is rejected with the field named
    sc.control_mode = ControlMode::Continuous;
    let e = sc.validate().unwrap_err();
    assert!(e.field.contains("uncertainty"), "{e}");
}

#[test]
fn plant_equal_to_model_changes_nothing_and_mismatch_changes_the_run() {
    let mut sc = Scenario::paper();
    sc.duration = 5.0;
    sc.settle_time = 1.0;
    let run = |sc: &Scenario| {
        let (mut sim, x0) = sc.build().unwrap();
        let mut w = watch(sc);
        sim.run(&x0, &mut w).unwrap();
        w.states
    };
    let base = run(&sc);
    sc.uncertainty = Some(Uncertainty {
        plant: Some(PlantSpec::Relative(vec![0.0; 6])),
        ..Default::default()
    });
    assert_eq!(run(&sc), base, "a zero mismatch plant is the model");
    sc.uncertainty = Some(Uncertainty {
        plant: Some(PlantSpec::Relative(vec![0.3, -0.2, 0.0, 0.1, 0.0, 0.1])),
        ..Default::default()
    });
    let mis = run(&sc);
    assert!(mis != base);
    // with the plant's θ given as a preset too
    sc.uncertainty = Some(Uncertainty {
        plant: Some(PlantSpec::Preset("pioneer3dx-no-laser".into())),
        ..Default::default()
    });
    let (sim, _) = sc.build().unwrap();
    assert!(sim.plant().robots()[0].name().contains("plant"));
    sc.uncertainty = Some(Uncertainty {
        plant: Some(PlantSpec::Preset("nope".into())),
        ..Default::default()
    });
    let e = sc.validate().unwrap_err();
    assert!(e.field.contains("uncertainty.plant"), "{e}");
    sc.uncertainty = Some(Uncertainty {
        plant: Some(PlantSpec::Relative(vec![-1.5, 0.0, 0.0, 0.0, 0.0, 0.0])),
        ..Default::default()
    });
    assert!(sc.validate().is_err(), "θ1 would be negative");
    sc.uncertainty = Some(Uncertainty {
        plant: Some(PlantSpec::Relative(vec![0.1; 5])),
        ..Default::default()
    });
    let e = sc.validate().unwrap_err();
    assert!(
        e.field.contains("Relative") && e.reason.contains("six"),
        "{e}"
    );
}

#[test]
fn old_scenarios_load_and_options_default_off() {
    let sc = Scenario::paper();
    assert_eq!(sc.controller, ControllerKind::Dynamic);
    assert!(sc.uncertainty.is_none() && sc.montecarlo.is_none());
    let text = formation_scenario::scenario::PAPER_SCENARIO;
    let end = text.rfind(')').unwrap();
    let bad = format!(
        "{}    uncertainty: Some((noise: (position: -1.0))),\n)",
        &text[..end]
    );
    let e = Scenario::from_ron(&bad, "t.ron").unwrap_err().to_string();
    assert!(
        e.contains("t.ron") && e.contains("uncertainty.noise.position"),
        "{e}"
    );
    let fine = format!(
        "{}    uncertainty: Some((seed: 3, delay: 2, disturbance: (du: Random(bound: 0.1, hold: 0.2)))),\n    controller: Kinematic,\n    montecarlo: Some((initial_position: 0.1)),\n)",
        &text[..end]
    );
    let sc = Scenario::from_ron(&fine, "t.ron").unwrap();
    assert_eq!(sc.uncertainty.unwrap().delay, 2);
}

fn read_csv(path: &std::path::Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

#[test]
fn indices_and_saturation_columns_match_the_trajectory() {
    let dir =
        std::env::temp_dir().join(format!("formation-uncertainty-idx-{}", std::process::id()));
    let sc = Scenario::paper();
    let rep = formation_scenario::run_scenario(&sc, Some(&dir)).unwrap();
    let (header, rows) = read_csv(&dir.join("trajectory.csv"));
    let contract = formation_scenario::run::csv_header(2, 4);
    assert_eq!(&header[..contract.len()], &contract[..], "contract prefix");
    assert_eq!(
        &header[contract.len()..],
        &["sat1", "sat2", "x1_des", "y1_des", "x2_des", "y2_des"]
    );
    let sat: f64 = rows
        .iter()
        .map(|r| r[contract.len()] + r[contract.len() + 1])
        .sum();
    assert_eq!(sat as usize, rep.summary.saturated_commands);
    assert!(sat > 0.0, "the paper's transient saturates");
    // IAE, ITAE, ISE, ITSE of z2 = x1 and z4 = θc recomputed from the CSV (trapezoid)
    for (k, angle) in [(1usize, false), (3, true)] {
        let zc = header
            .iter()
            .position(|h| h == &format!("z{}", k + 1))
            .unwrap();
        let e: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| {
                let d = r[zc + 1] - r[zc];
                (r[0], if angle { wrap_to_pi(d) } else { d })
            })
            .collect();
        let mut acc = [0.0; 4];
        for w in e.windows(2) {
            let ((t0, a), (t1, b)) = (w[0], w[1]);
            let (a, b) = (a.abs(), b.abs());
            let h = t1 - t0;
            acc[0] += h * (a + b) / 2.0;
            acc[1] += h * (t0 * a + t1 * b) / 2.0;
            acc[2] += h * (a * a + b * b) / 2.0;
            acc[3] += h * (t0 * a * a + t1 * b * b) / 2.0;
        }
        let s = &rep.summary.states[k];
        for (got, want) in [
            (s.iae, acc[0]),
            (s.itae, acc[1]),
            (s.ise, acc[2]),
            (s.itse, acc[3]),
        ] {
            assert!(
                (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                "{got} vs {want}"
            );
        }
        assert!(s.iae > 0.0);
    }
    // control energy: Σ over periods of (u_ref² + ω_ref²) T (zero-order hold), last row excluded
    let energy: f64 = rows[..rows.len() - 1]
        .iter()
        .map(|r| (r[6] * r[6] + r[7] * r[7] + r[13] * r[13] + r[14] * r[14]) * sc.control_period)
        .sum();
    assert!(
        (rep.summary.control_energy - energy).abs() < 1e-9 * energy,
        "{energy}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn kinematic_baseline_is_worse_at_speed_under_pioneer_dynamics() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let dy = Scenario::load(&root.join("fast-dynamic.ron")).unwrap();
    let ki = Scenario::load(&root.join("fast-kinematic.ron")).unwrap();
    assert_eq!(ki.controller, ControllerKind::Kinematic);
    // the pair differ only in the controller
    let mut same = ki.clone();
    same.controller = ControllerKind::Dynamic;
    same.name = dy.name.clone();
    same.description = dy.description.clone();
    assert_eq!(same, dy);
    let d = formation_scenario::run_scenario(&dy, None).unwrap().summary;
    let k = formation_scenario::run_scenario(&ki, None).unwrap().summary;
    assert!(
        k.max_error_norm_after_settle > 5.0 * d.max_error_norm_after_settle,
        "kinematic {} vs dynamic {}",
        k.max_error_norm_after_settle,
        d.max_error_norm_after_settle
    );
    assert!(d.within_bounds == Some(true) && k.within_bounds == Some(false));
    // the kinematic controller's model is (14) with θ = [T, T, 0, 1, 0, 1]; the plant
    // is the Pioneer
    let (sim, _) = ki.build().unwrap();
    assert_eq!(sim.controller().fleet().robots()[0].name(), "kinematic");
    assert_eq!(sim.plant().robots()[0].name(), "pioneer3dx-camera");
}

#[test]
fn unicycle_only_options_reject_other_models_clearly() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let base = Scenario::load(&root.join("mixed.ron")).unwrap();
    let mut sc = base.clone();
    sc.uncertainty = Some(Uncertainty {
        disturbance: DeltaSpec {
            du: Signal::Constant(0.01),
            ..Default::default()
        },
        ..Default::default()
    });
    let e = sc.validate().unwrap_err();
    assert!(
        e.field.starts_with("robots[") && e.reason.contains("Unicycle"),
        "{e}"
    );
    let mut sc = base.clone();
    sc.controller = ControllerKind::Kinematic;
    let e = sc.validate().unwrap_err();
    assert!(e.reason.contains("Kinematic"), "{e}");
    // noise and delay work on any model
    let mut sc = base;
    sc.uncertainty = Some(Uncertainty {
        noise: NoiseSpec {
            position: 0.001,
            ..Default::default()
        },
        delay: 1,
        ..Default::default()
    });
    sc.validate().unwrap();
    formation_scenario::run_scenario(&sc, None).unwrap();
}

/// A program that builds the simulator itself (no scenario validation) still gets an
/// error for a desired trajectory that overflows, not a run on saturated commands.
#[test]
fn simulator_stops_on_a_desired_trajectory_that_is_not_finite() {
    use formation_core::{Profile, SimError};
    use formation_scenario::scenario::DesiredSpec;
    let mut sc = Scenario::paper();
    let DesiredSpec::PerComponent(p) = &mut sc.desired else {
        panic!("the paper's desired trajectory is per component")
    };
    // x1 = 0.5 + 1e307 t overflows to inf after t = 17.97 s
    p[1] = Profile::ConstantRate {
        value: 0.5,
        rate: 1e307,
    };
    let (mut sim, x0) = sc.build().unwrap();
    let e = sim.run(&x0, &mut formation_core::NoObserver).unwrap_err();
    match &e {
        SimError::DesiredNotFinite {
            t, component: 2, ..
        } => assert!((*t - 18.0).abs() < 1e-9, "{e}"),
        other => panic!("{other:?}"),
    }
    let msg = e.to_string();
    assert!(msg.contains("t = 18.000 s") && msg.contains("inf"), "{msg}");
}

/// The delay buffer is bounded in the library too.
#[test]
fn simulator_delay_is_bounded() {
    use formation_core::simulation::MAX_DELAY_PERIODS;
    let sc = Scenario::paper();
    let (sim, _) = sc.build().unwrap();
    let e = sim.with_delay(usize::MAX).err().unwrap();
    assert!(
        e.field == "delay" && e.reason.contains(&MAX_DELAY_PERIODS.to_string()),
        "{e}"
    );
    let (sim, x0) = sc.build().unwrap();
    // the longest delay allowed: the controller sees only the first measurement; the run
    // ends (completed or with a clean error), without a panic
    let mut sim = sim.with_delay(MAX_DELAY_PERIODS).unwrap();
    if let Err(e) = sim.run(&x0, &mut formation_core::NoObserver) {
        assert!(!e.to_string().is_empty());
    }
}
