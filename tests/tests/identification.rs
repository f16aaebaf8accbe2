//! Identification of θ from velocity logs: recovery of the published θ from
//! `excite` data, honesty of the uncertainty report, the CLI's contract and bad logs.

use formation_cli::identify::{ExciteArgs, IdentifyArgs, run_excite, run_identify};
use formation_core::{Command, OutputLinearization};
use formation_scenario::Scenario;
use robots::identification::PARAMETER_NAMES;
use robots::{
    Excitation, IdentifyError, IdentifyOptions, RobotFile, VelocityLog, identify, preset, presets,
    simulate_log,
};
use std::path::PathBuf;
use std::process::ExitCode;

const PAPER: &str = "pioneer3dx-camera";

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("formation-id-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn excite(
    name: &str,
    duration: f64,
    noise: [f64; 2],
    seed: u64,
) -> (robots::Unicycle, VelocityLog) {
    let r = preset(name).unwrap().robot(0.12).unwrap();
    let e = Excitation::for_limits(r.limits());
    let log = simulate_log(&r, &e, 0.1, duration, noise, seed).unwrap();
    (r, log)
}

fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

#[test]
fn paper_theta_recovered_within_half_a_percent_without_noise() {
    let (r, log) = excite(PAPER, 120.0, [0.0, 0.0], 1);
    let id = identify(&log, &IdentifyOptions::default()).unwrap();
    let truth = r.theta().0;
    for (i, (est, tru)) in id.theta.iter().zip(truth).enumerate() {
        assert!(
            rel(*est, tru) < 0.005,
            "θ{}: {est} vs {tru} ({:.3}%)",
            i + 1,
            100.0 * rel(*est, tru)
        );
    }
    // the held-out velocities are reproduced to the integrator's accuracy
    assert!(
        id.validation_rms[0] < 1e-6 && id.validation_rms[1] < 1e-6,
        "{:?}",
        id.validation_rms
    );
    assert!(id.residual_rms[0] < 1e-8 && id.residual_rms[1] < 1e-8);
    assert!(id.condition_number > 1.0 && id.condition_number < 100.0);
    assert!(
        id.poorly_identified.is_empty(),
        "{:?}",
        id.poorly_identified
    );
}

#[test]
fn every_preset_recovered_without_noise() {
    // including robots much faster than the 0.1 s sampling (Khepera III: θ₄/θ₁ ≈ 44/s,
    // wheelchair: θ₆/θ₂ ≈ 52/s), where only the model-consistent filter discretization works
    for p in presets() {
        let (r, log) = excite(p.name, 120.0, [0.0, 0.0], 1);
        let id = identify(&log, &IdentifyOptions::default()).unwrap();
        for i in 0..6 {
            // far inside the required 0.5 %: the discretization is exact at its fixed point
            assert!(
                rel(id.theta[i], r.theta().0[i]) < 1e-6,
                "{}: θ{} = {} vs {}",
                p.name,
                i + 1,
                id.theta[i],
                r.theta().0[i]
            );
        }
    }
}

#[test]
fn paper_theta_with_noise_within_three_percent_or_flagged() {
    let (su, sw) = (0.005, 0.01);
    for seed in 1..=3 {
        let (r, log) = excite(PAPER, 200.0, [su, sw], seed);
        let id = identify(&log, &IdentifyOptions::default()).unwrap();
        let truth = r.theta().0;
        for i in [0, 1, 3, 5] {
            assert!(
                rel(id.theta[i], truth[i]) < 0.03,
                "seed {seed}: θ{} = {} vs {} ({:.2}%)",
                i + 1,
                id.theta[i],
                truth[i],
                100.0 * rel(id.theta[i], truth[i])
            );
        }
        for i in [2, 4] {
            let flagged = id.poorly_identified.iter().any(|n| n == PARAMETER_NAMES[i]);
            let within = (id.theta[i] - truth[i]).abs() <= id.std_err[i];
            assert!(
                flagged || within,
                "seed {seed}: θ{} = {} ± {} vs {}, not flagged",
                i + 1,
                id.theta[i],
                id.std_err[i],
                truth[i]
            );
        }
        // held-out velocities: the error is the measurement noise plus little model error
        assert!(
            id.validation_rms[0] < 1.3 * su && id.validation_rms[1] < 1.3 * sw,
            "seed {seed}: {:?}",
            id.validation_rms
        );
        assert!(
            id.validation_rms[0] > 0.7 * su,
            "noise must show in the validation"
        );
        for s in id.std_err {
            assert!(s.is_finite() && s > 0.0);
        }
    }
}

/// A log of the model under constant commands, from rest, integrated independently
/// (RK4, 100 steps per period) on the velocity equations of (7).
fn constant_log(th: [f64; 6], u_ref: f64, w_ref: f64, samples: usize) -> VelocityLog {
    let f = |u: f64, w: f64| {
        (
            (th[2] * w * w - th[3] * u + u_ref) / th[0],
            (-th[4] * u * w - th[5] * w + w_ref) / th[1],
        )
    };
    let (mut u, mut w) = (0.0, 0.0);
    let h = 0.001;
    let mut log = VelocityLog::default();
    for k in 0..samples {
        log.t.push(k as f64 * 0.1);
        log.u_ref.push(u_ref);
        log.w_ref.push(w_ref);
        log.u.push(u);
        log.w.push(w);
        for _ in 0..100 {
            let a = f(u, w);
            let b = f(u + 0.5 * h * a.0, w + 0.5 * h * a.1);
            let c = f(u + 0.5 * h * b.0, w + 0.5 * h * b.1);
            let d = f(u + h * c.0, w + h * c.1);
            u += h / 6.0 * (a.0 + 2.0 * (b.0 + c.0) + d.0);
            w += h / 6.0 * (a.1 + 2.0 * (b.1 + c.1) + d.1);
        }
    }
    log
}

#[test]
fn constant_commands_flag_what_they_cannot_determine() {
    let th = preset(PAPER).unwrap().theta.0;
    let log = constant_log(th, 0.3, 0.5, 600);
    let id = identify(&log, &IdentifyOptions::default()).unwrap();
    // a step from rest determines the time constants and gains, but ω² and uω are then
    // nearly proportional to u and ω: θ₃ and θ₅ are not determined
    assert!(
        id.poorly_identified.contains(&"th3".to_string()),
        "{:?}",
        id.poorly_identified
    );
    assert!(
        id.poorly_identified.contains(&"th5".to_string()),
        "{:?}",
        id.poorly_identified
    );
    assert!(id.condition_number > 100.0, "{}", id.condition_number);
}

#[test]
fn a_singular_regressor_is_an_error() {
    let th = preset(PAPER).unwrap().theta.0;
    // no turning at all: ω ≡ 0, so the regressor column of θ₃ (ω²) is zero
    let log = constant_log(th, 0.3, 0.0, 600);
    match identify(&log, &IdentifyOptions::default()) {
        Err(e @ IdentifyError::Singular { channel: "u", .. }) => {
            assert!(e.to_string().contains("θ3"), "{e}")
        }
        other => panic!("expected a singular regressor, got {other:?}"),
    }
    // already at steady state from the first sample: no transient, no u̇ information
    let mut log = constant_log(th, 0.3, 0.5, 2000);
    let skip = 1000;
    for v in [
        &mut log.t,
        &mut log.u_ref,
        &mut log.w_ref,
        &mut log.u,
        &mut log.w,
    ] {
        v.drain(..skip);
    }
    assert!(matches!(
        identify(&log, &IdentifyOptions::default()),
        Err(IdentifyError::Singular { .. })
    ));
}

#[test]
fn json_report_has_the_contract_keys() {
    let (_, log) = excite(PAPER, 60.0, [0.005, 0.01], 4);
    let id = identify(&log, &IdentifyOptions::default()).unwrap();
    let v = serde_json::to_value(&id).unwrap();
    for k in ["theta", "std_err"] {
        assert_eq!(v[k].as_array().unwrap().len(), 6, "{k}");
    }
    assert!(v["poorly_identified"].is_array());
    for n in v["poorly_identified"].as_array().unwrap() {
        assert!(PARAMETER_NAMES.contains(&n.as_str().unwrap()));
    }
    assert!(v["condition_number"].is_f64());
    assert_eq!(v["residual_rms"].as_array().unwrap().len(), 2);
    assert_eq!(v["validation_rms"].as_array().unwrap().len(), 2);
}

#[test]
fn excite_identify_and_load_the_robot_in_a_scenario() {
    let d = tmp("pipeline");
    let log = d.join("log.csv");
    let code = run_excite(&ExciteArgs {
        robot: PAPER.into(),
        duration: 100.0,
        out: log.clone(),
        noise: "0.005,0.01".into(),
        seed: 9,
        period: 0.1,
    });
    assert_eq!(code, ExitCode::SUCCESS);
    let ron = d.join("robot.ron");
    let code = run_identify(&IdentifyArgs {
        log: log.clone(),
        lambda: 1.0,
        holdout: 0.25,
        out: Some(ron.clone()),
        name: Some("my-pioneer".into()),
        json: true,
    });
    assert_eq!(code, ExitCode::SUCCESS);
    let f = RobotFile::load(&ron).unwrap();
    assert_eq!(f.name, "my-pioneer");
    let truth = preset(PAPER).unwrap().theta.0;
    assert!(rel(f.theta[0], truth[0]) < 0.03 && rel(f.theta[5], truth[5]) < 0.03);
    // a scenario next to the file refers to it by a relative path
    let paper = include_str!("../../scenarios/paper.ron").replacen(
        "model: Unicycle(preset: Some(\"pioneer3dx-camera\"), a: 0.12)",
        "model: Unicycle(file: Some(\"robot.ron\"), a: 0.12)",
        1,
    );
    assert!(paper.contains("robot.ron"));
    let sc_path = d.join("scenario.ron");
    std::fs::write(&sc_path, &paper).unwrap();
    let sc = Scenario::load(&sc_path).unwrap();
    let r = sc.robot(0).unwrap();
    assert_eq!(r.name(), "my-pioneer");
    let (mut sim, x0) = sc.build().unwrap();
    sim.run(&x0, &mut formation_core::NoObserver).unwrap();
    // a missing file is a scenario error naming the field
    let bad = paper.replacen("robot.ron", "missing.ron", 1);
    let e = Scenario::from_ron_in(&bad, "s.ron", Some(&d)).unwrap_err();
    assert!(e.to_string().contains("robots[0].model.file"), "{e}");
    // preset and file together are refused
    let both = paper.replacen(
        "Unicycle(file:",
        "Unicycle(preset: Some(\"pioneer2\"), file:",
        1,
    );
    assert!(Scenario::from_ron_in(&both, "s.ron", Some(&d)).is_err());
}

#[test]
fn bad_logs_exit_with_status_two() {
    let d = tmp("bad");
    let (_, log) = excite(PAPER, 10.0, [0.0, 0.0], 1);
    let mut good = Vec::new();
    log.write_csv(&mut good).unwrap();
    let good = String::from_utf8(good).unwrap();
    let lines: Vec<&str> = good.lines().collect();
    let mut cases: Vec<(&str, String, usize)> = Vec::new();
    cases.push(("missing", good.replacen("w_ref", "omega_ref", 1), 1));
    let mut l = lines.clone();
    let broken = l[7].replacen(',', ",x", 1);
    l[7] = &broken;
    cases.push(("nonnumeric", l.join("\n"), 8));
    let mut l = lines.clone();
    let nan = l[9].replacen(',', ",NaN,", 1);
    let nan = {
        // keep the field count: drop the original first command value
        let mut parts: Vec<&str> = nan.split(',').collect();
        parts.remove(2);
        parts.join(",")
    };
    l[9] = &nan;
    cases.push(("nan", l.join("\n"), 10));
    cases.push(("few", lines[..20].join("\n"), 20));
    let mut l = lines.clone();
    l.swap(5, 6);
    cases.push(("order", l.join("\n"), 7));
    let mut l = lines.clone();
    l.remove(30);
    cases.push(("gap", l.join("\n"), 31));
    for (name, text, line) in cases {
        let p = d.join(format!("{name}.csv"));
        std::fs::write(&p, text).unwrap();
        let err = VelocityLog::load(&p).unwrap_err().to_string();
        assert!(
            err.contains(&format!("{name}.csv:{line}:")),
            "{name}: {err}"
        );
        let code = run_identify(&IdentifyArgs {
            log: p,
            lambda: 1.0,
            holdout: 0.25,
            out: None,
            name: None,
            json: false,
        });
        assert_eq!(code, ExitCode::from(2), "{name}");
    }
}

#[test]
fn excite_replays_the_documented_profile_within_limits() {
    let (r, log) = excite(PAPER, 60.0, [0.0, 0.0], 1);
    let e = Excitation::for_limits(r.limits());
    let lim = r.limits();
    for k in 0..log.len() {
        let c = e.command(log.t[k]);
        assert!((c.u_ref - log.u_ref[k]).abs() < 1e-12 && (c.w_ref - log.w_ref[k]).abs() < 1e-12);
        assert!(log.u_ref[k].abs() <= lim.u_max && log.w_ref[k].abs() <= lim.w_max);
        if k > 0 {
            let prev = Command::new(log.u_ref[k - 1], log.w_ref[k - 1]);
            assert!((log.u_ref[k] - prev.u_ref).abs() <= lim.du_max.unwrap() * 0.1 + 1e-12);
            assert!((log.w_ref[k] - prev.w_ref).abs() <= lim.dw_max.unwrap() * 0.1 + 1e-12);
        }
    }
}
