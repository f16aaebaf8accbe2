//! The control-loop API for real robots (issue 6): it computes what the simulator's
//! control periods compute, enforces its call order, and survives bad periods.

use approx::assert_relative_eq;
use formation_cli::Scenario;
use formation_cli::control::control_loop;
use formation_core::control_loop::Phase;
use formation_core::{Command, ControlLoopError, FormationError, Observer, Snapshot, Telemetry};

/// One period: time, measured states, commands sent, saturation flags.
type Period = (f64, Vec<Telemetry>, Vec<Command>, Vec<bool>);

/// Everything the simulator sends, period by period.
#[derive(Default)]
struct Tape {
    rows: Vec<Period>,
}

impl Observer for Tape {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), String> {
        self.rows.push((
            s.t,
            s.telemetry.to_vec(),
            s.commands.to_vec(),
            s.saturated.to_vec(),
        ));
        Ok(())
    }
}

fn at_rest(x: f64, y: f64) -> Telemetry {
    Telemetry {
        x,
        y,
        psi: 0.0,
        u: 0.0,
        w: 0.0,
        v: 0.0,
    }
}

#[test]
fn replays_the_simulators_commands() {
    let sc = Scenario::paper();
    let (mut sim, x0) = sc.build().unwrap();
    let mut tape = Tape::default();
    sim.run(&x0, &mut tape).unwrap();
    assert_eq!(tape.rows.len(), 301);
    let mut control = control_loop(&sc).unwrap();
    let mut saturated = 0;
    for (t, tel, cmds, sat) in &tape.rows {
        let out = control.update(*t, tel).unwrap();
        for (a, b) in out.iter().zip(cmds) {
            assert_relative_eq!(a.u_ref, b.u_ref, epsilon = 1e-12);
            assert_relative_eq!(a.w_ref, b.w_ref, epsilon = 1e-12);
        }
        assert_eq!(control.saturated(), &sat[..], "t = {t}");
        saturated += sat.iter().filter(|s| **s).count();
    }
    assert!(
        saturated > 0,
        "the paper run saturates, so limits were compared"
    );
    // the last period's errors are the simulator's final errors, and small
    assert!(control.error(0).abs() < 1e-3 && control.error(3).abs() < 1e-2);
}

/// The mixed fleet (the paper's Pioneer and an omnidirectional robot): the control loop
/// gets the omnidirectional robot's lateral velocity `v` from its telemetry, so its
/// commands, `v_ref` included, are the simulator's (with `v` dropped they are not).
#[test]
fn replays_a_mixed_fleet_with_lateral_velocity() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/mixed.ron");
    let sc = Scenario::load(&path).unwrap();
    let (mut sim, x0) = sc.build().unwrap();
    let mut tape = Tape::default();
    sim.run(&x0, &mut tape).unwrap();
    let lateral = tape
        .rows
        .iter()
        .flat_map(|(_, tel, _, _)| tel.iter().map(|t| t.v.abs()))
        .fold(0.0f64, f64::max);
    assert!(
        lateral > 1e-3,
        "the omnidirectional robot moves sideways: {lateral}"
    );
    let mut control = control_loop(&sc).unwrap();
    for (t, tel, cmds, _) in &tape.rows {
        let out = control.update(*t, tel).unwrap();
        for (a, b) in out.iter().zip(cmds) {
            assert_relative_eq!(a.u_ref, b.u_ref, epsilon = 1e-12);
            assert_relative_eq!(a.w_ref, b.w_ref, epsilon = 1e-12);
            assert_relative_eq!(a.v_ref, b.v_ref, epsilon = 1e-12);
        }
    }
    // and dropping v changes the omnidirectional robot's command
    let (t, tel, cmds, _) = tape
        .rows
        .iter()
        .find(|(_, tel, _, _)| tel.iter().any(|x| x.v.abs() > 1e-3))
        .unwrap();
    let blind: Vec<Telemetry> = tel.iter().map(|x| Telemetry { v: 0.0, ..*x }).collect();
    let mut control = control_loop(&sc).unwrap();
    let out = control.update(*t, &blind).unwrap();
    let diff = out
        .iter()
        .zip(cmds)
        .map(|(a, b)| (a.u_ref - b.u_ref).abs() + (a.v_ref - b.v_ref).abs())
        .fold(0.0f64, f64::max);
    assert!(diff > 1e-6, "{diff}");
}

#[test]
fn the_call_order_is_enforced() {
    let sc = Scenario::paper();
    let mut c = control_loop(&sc).unwrap();
    let (r1, r2) = (at_rest(0.0, -0.3), at_rest(-1.0, 1.5));
    assert!(matches!(
        c.measure(0, &r1),
        Err(ControlLoopError::OutOfOrder {
            call: "measure",
            phase: Phase::Idle,
            ..
        })
    ));
    assert!(matches!(
        c.compute(),
        Err(ControlLoopError::OutOfOrder {
            call: "compute",
            ..
        })
    ));
    assert!(matches!(
        c.begin(f64::NAN),
        Err(ControlLoopError::NonFiniteTime { .. })
    ));
    c.begin(0.0).unwrap();
    assert_eq!(c.phase(), Phase::Measuring);
    assert!(matches!(
        c.begin(0.1),
        Err(ControlLoopError::OutOfOrder {
            call: "begin",
            phase: Phase::Measuring,
            ..
        })
    ));
    assert_eq!(
        c.measure(2, &r1),
        Err(ControlLoopError::RobotIndex {
            index: 2,
            robots: 2
        })
    );
    c.measure(0, &r1).unwrap();
    assert_eq!(
        c.measure(0, &r1),
        Err(ControlLoopError::AlreadyMeasured { index: 0 })
    );
    assert_eq!(
        c.compute().unwrap_err(),
        ControlLoopError::Missing {
            index: 1,
            missing: 1,
            robots: 2
        }
    );
    let bad = Telemetry {
        w: f64::INFINITY,
        ..r2
    };
    assert!(matches!(
        c.measure(1, &bad),
        Err(ControlLoopError::NonFinite {
            index: 1,
            field: "w",
            ..
        })
    ));
    // the rejected measurement left robot 1 unmeasured: it can be given again
    c.measure(1, &r2).unwrap();
    let stepwise = c.compute().unwrap().to_vec();
    assert_eq!(c.phase(), Phase::Idle);
    assert!(matches!(
        c.begin(0.0),
        Err(ControlLoopError::TimeNotIncreasing {
            t: 0.0,
            previous: 0.0
        })
    ));
    // update is the same period in one call
    let mut d = control_loop(&sc).unwrap();
    let whole = d.update(0.0, &[r1, r2]).unwrap();
    assert_eq!(whole, &stepwise[..]);
    assert_eq!(
        d.update(0.1, &[r1]).unwrap_err(),
        ControlLoopError::RobotCount {
            expected: 2,
            got: 1
        }
    );
    // a failed update leaves the loop idle, ready for the next period
    assert!(d.update(0.1, &[r1, bad]).is_err());
    assert_eq!(d.phase(), Phase::Idle);
    d.update(0.2, &[r1, r2]).unwrap();
    // abort drops a period
    d.begin(0.3).unwrap();
    d.measure(0, &r1).unwrap();
    d.abort();
    assert_eq!(d.phase(), Phase::Idle);
    d.update(0.4, &[r1, r2]).unwrap();
    // the messages name the problem
    let e = ControlLoopError::Missing {
        index: 1,
        missing: 1,
        robots: 2,
    }
    .to_string();
    assert!(e.contains("robot 1") && e.contains("no measurement"), "{e}");
}

#[test]
fn leaving_the_domain_is_an_error_and_the_loop_goes_on() {
    let sc = Scenario::paper();
    let mut c = control_loop(&sc).unwrap();
    let (r1, r2) = (at_rest(0.0, -0.3), at_rest(-1.0, 1.5));
    c.update(0.0, &[r1, r2]).unwrap();
    let before = c.commands().to_vec();
    match c.update(0.1, &[r1, r1]) {
        Err(ControlLoopError::Formation {
            t,
            source: FormationError::Coincident { i: 1, j: 2, .. },
        }) => {
            assert_relative_eq!(t, 0.1)
        }
        other => panic!("expected a coincidence error, got {other:?}"),
    }
    assert_eq!(
        c.commands(),
        &before[..],
        "no new commands for a failed period"
    );
    let after = c.update(0.2, &[r1, r2]).unwrap().to_vec();
    let mut fresh = control_loop(&sc).unwrap();
    let expect = fresh.update(0.2, &[r1, r2]).unwrap();
    assert_eq!(&after[..], expect);
}

#[test]
fn rate_limits_use_the_elapsed_time() {
    let text = formation_cli::scenario::PAPER_SCENARIO.replace(
        "limits: Some((u_max: 0.75, w_max: 1.745))",
        "limits: Some((u_max: 0.75, w_max: 1.745, du_max: Some(0.3), dw_max: Some(1.745)))",
    );
    let sc = Scenario::from_ron(&text, "rate-limited").unwrap();
    let mut c = control_loop(&sc).unwrap();
    let (r1, r2) = (at_rest(0.0, -0.3), at_rest(-1.0, 1.5));
    // first command: speed limits only
    let first = c.update(0.0, &[r1, r2]).unwrap().to_vec();
    let raw0 = c.unsaturated().to_vec();
    for (f, r) in first.iter().zip(&raw0) {
        assert_relative_eq!(f.u_ref, r.u_ref.clamp(-0.75, 0.75));
    }
    // 0.25 s later, with the robots moved: each change is at most rate × elapsed
    let moved = [
        Telemetry {
            x: 0.3,
            y: 0.1,
            psi: 0.8,
            u: 0.4,
            w: 0.5,
            v: 0.0,
        },
        Telemetry {
            x: -0.2,
            y: 1.0,
            psi: -1.0,
            u: 0.6,
            w: -0.9,
            v: 0.0,
        },
    ];
    let second = c.update(0.25, &moved).unwrap().to_vec();
    let raw = c.unsaturated().to_vec();
    let mut clipped = 0;
    for i in 0..2 {
        let (du, dw) = (0.3 * 0.25, 1.745 * 0.25);
        let u = raw[i]
            .u_ref
            .clamp(-0.75, 0.75)
            .clamp(first[i].u_ref - du, first[i].u_ref + du);
        let w = raw[i]
            .w_ref
            .clamp(-1.745, 1.745)
            .clamp(first[i].w_ref - dw, first[i].w_ref + dw);
        assert_relative_eq!(second[i].u_ref, u, epsilon = 1e-12);
        assert_relative_eq!(second[i].w_ref, w, epsilon = 1e-12);
        clipped += c.saturated()[i] as usize;
    }
    assert!(clipped > 0, "the example must exercise a rate limit");
}
