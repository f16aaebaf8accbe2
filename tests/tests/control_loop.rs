//! The control-loop API for real robots: it computes what the simulator's
//! control periods compute, enforces its call order, and survives bad periods.

use approx::assert_relative_eq;
use formation_core::control_loop::Phase;
use formation_core::{Command, ControlLoopError, FormationError, Observer, Snapshot, Telemetry};
use formation_scenario::Scenario;
use formation_scenario::control::control_loop;

/// One period: time, measured states, commands sent, saturation flags.
type Period = (f64, Vec<Telemetry>, Vec<Command>, Vec<bool>);

/// Everything the simulator sends, period by period.
#[derive(Default)]
struct Tape {
    rows: Vec<Period>,
}

impl Observer for Tape {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), formation_core::ObserverError> {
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

/// Replays a scenario's simulated run through its control loop: every period's
/// commands agree to 1e-12. Returns the number of periods compared.
fn replay(name: &str) -> usize {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    let sc = Scenario::load(&path).unwrap();
    let (mut sim, x0) = sc.build().unwrap();
    let mut tape = Tape::default();
    sim.run(&x0, &mut tape).unwrap();
    let mut control = control_loop(&sc).unwrap();
    for (t, tel, cmds, sat) in &tape.rows {
        let out = control.update(*t, tel).unwrap();
        for (i, (a, b)) in out.iter().zip(cmds).enumerate() {
            assert!(
                (a.u_ref - b.u_ref).abs() <= 1e-12 && (a.w_ref - b.w_ref).abs() <= 1e-12,
                "{name}, t = {t}, robot {}: loop {a:?}, simulator {b:?}",
                i + 1
            );
        }
        assert_eq!(control.saturated(), &sat[..], "{name}, t = {t}");
    }
    tape.rows.len()
}

/// `controller: Kinematic` drives real robots with the kinematic baseline, as it does in
/// simulation (the control loop used to build the dynamic controller whatever the
/// scenario said); the dynamic twin of the same scenario replays too, and the two
/// controllers' commands differ, so the comparison can tell them apart.
#[test]
fn replays_the_kinematic_and_the_dynamic_controller() {
    assert_eq!(replay("fast-kinematic.ron"), replay("fast-dynamic.ron"));
    let load = |name: &str| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(name);
        control_loop(&Scenario::load(&path).unwrap()).unwrap()
    };
    let (mut kin, mut dynamic) = (load("fast-kinematic.ron"), load("fast-dynamic.ron"));
    let measured = [at_rest(0.0, -0.3), at_rest(-1.0, 1.5)];
    let a = kin.update(0.0, &measured).unwrap()[0];
    let b = dynamic.update(0.0, &measured).unwrap()[0];
    assert!(
        (a.u_ref - b.u_ref).abs() + (a.w_ref - b.w_ref).abs() > 1e-6,
        "kinematic {a:?} vs dynamic {b:?}"
    );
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
    // robots are numbered from 1 in messages: index 1 is "robot 2"
    assert!(e.contains("robot 2") && e.contains("no measurement"), "{e}");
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
    let text = formation_scenario::scenario::PAPER_SCENARIO.replace(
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

/// The paper's scenario with the Pioneer's rate limits (`du_max`, `dw_max`), so that the
/// previous command matters for the next one.
fn rate_limited_paper() -> Scenario {
    let text = formation_scenario::scenario::PAPER_SCENARIO.replace(
        "limits: Some((u_max: 0.75, w_max: 1.745))",
        "limits: Some((u_max: 0.75, w_max: 1.745, du_max: Some(0.3), dw_max: Some(1.745)))",
    );
    assert_ne!(text, formation_scenario::scenario::PAPER_SCENARIO);
    Scenario::from_ron(&text, "rate-limited").unwrap()
}

fn bits(commands: &[Command]) -> Vec<[u64; 3]> {
    commands
        .iter()
        .map(|c| [c.u_ref.to_bits(), c.w_ref.to_bits(), c.v_ref.to_bits()])
        .collect()
}

/// What a caller sees of a loop between periods: commands (bit for bit), flags, time.
type Observed = (Vec<[u64; 3]>, Vec<bool>, u64);

fn observable(c: &formation_scenario::control::ScenarioLoop) -> Observed {
    (
        bits(c.commands()),
        c.saturated().to_vec(),
        c.time().to_bits(),
    )
}

/// z¹, z¹_d and the unsaturated commands of the last accepted period, bit for bit.
fn formation_state(
    c: &formation_scenario::control::ScenarioLoop,
) -> (Vec<u64>, Vec<u64>, Vec<[u64; 3]>) {
    let b = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    (b(c.z1()), b(c.z1_desired()), bits(c.unsaturated()))
}

/// Period k of a made-up session: the robots move, and their velocities jump from one
/// period to the next, so the rate limits clip.
fn moving(k: usize) -> [Telemetry; 2] {
    let s = k as f64;
    let sign = if k.is_multiple_of(2) { 1.0 } else { -1.0 };
    [
        Telemetry {
            x: 0.02 * s,
            y: -0.3 + 0.01 * s,
            psi: 0.05 * s,
            u: 0.1 + 0.3 * sign,
            w: 0.8 * sign,
            v: 0.0,
        },
        Telemetry {
            x: -1.0 + 0.03 * s,
            y: 1.5 - 0.02 * s,
            psi: -0.04 * s,
            u: 0.3 - 0.2 * sign,
            w: -0.6 * sign,
            v: 0.0,
        },
    ]
}

/// A period whose command is not finite (an extreme but finite measured ω) is rejected
/// with an error naming the robot, and the loop is left exactly as it was: the next valid
/// periods give, bit for bit, what a loop that never saw the bad one gives, rate limits
/// included (before, the NaN command was kept as the previous one and the next period
/// panicked in `CommandLimits::apply`).
#[test]
fn a_non_finite_command_is_rejected_and_changes_no_state() {
    let sc = rate_limited_paper();
    let mut c = control_loop(&sc).unwrap();
    let mut reference = control_loop(&sc).unwrap();
    let mut t = 0.0;
    let mut rejected = 0;
    let mut clipped = 0;
    for k in 0..12 {
        let good = moving(k);
        if k % 3 == 1 {
            let mut bad = good;
            bad[k % 2].w = 1e160;
            let before = observable(&c);
            let state = formation_state(&c);
            match c.update(t, &bad) {
                Err(e @ ControlLoopError::NonFiniteCommand { index, t: at, .. }) => {
                    assert_eq!(index, k % 2, "{e}");
                    assert_eq!(at, t);
                    let msg = e.to_string();
                    assert!(msg.contains(&format!("robot {}", k % 2 + 1)), "{msg}");
                    assert!(!msg.contains("robot 0"), "{msg}");
                }
                other => panic!("k = {k}: expected NonFiniteCommand, got {other:?}"),
            }
            assert_eq!(observable(&c), before, "k = {k}");
            assert_eq!(formation_state(&c), state, "k = {k}");
            assert_eq!(c.phase(), Phase::Idle);
            rejected += 1;
        }
        let got = bits(c.update(t, &good).unwrap());
        let want = bits(reference.update(t, &good).unwrap());
        assert_eq!(got, want, "k = {k}");
        assert_eq!(c.saturated(), reference.saturated(), "k = {k}");
        assert_eq!(formation_state(&c), formation_state(&reference), "k = {k}");
        clipped += c.saturated().iter().filter(|s| **s).count();
        t += 0.1;
    }
    assert_eq!(rejected, 4);
    assert!(clipped > 0, "the limits were exercised");
}

/// A rejected period does not advance time: after a period at t = 0.5 fails (the robots
/// coincide), t = 0.3 is still later than the last accepted period (t = 0) and is
/// accepted, with the rate limits measured from t = 0, exactly as a loop that never saw
/// the failed period.
#[test]
fn a_failed_period_does_not_advance_time() {
    let sc = rate_limited_paper();
    let (r1, r2) = (at_rest(0.0, -0.3), at_rest(-1.0, 1.5));
    let mut c = control_loop(&sc).unwrap();
    c.update(0.0, &[r1, r2]).unwrap();
    let before = observable(&c);
    assert!(matches!(
        c.update(0.5, &[r1, r1]),
        Err(ControlLoopError::Formation { .. })
    ));
    assert_eq!(observable(&c), before);
    // a period begun and aborted does not advance time either
    c.begin(0.4).unwrap();
    c.measure(0, &r1).unwrap();
    c.abort();
    assert_eq!(observable(&c), before);
    let moved = moving(3);
    let got = bits(c.update(0.3, &moved).unwrap());
    let mut reference = control_loop(&sc).unwrap();
    reference.update(0.0, &[r1, r2]).unwrap();
    let want = bits(reference.update(0.3, &moved).unwrap());
    assert_eq!(got, want);
    assert_eq!(c.saturated(), reference.saturated());
    assert_eq!(c.time(), 0.3);
}

/// `reset` forgets the previous commands and times: after one period at t = 1e308
/// every later time is "not increasing"; after a reset the loop is as freshly built.
#[test]
fn reset_recovers_from_a_huge_time() {
    let sc = rate_limited_paper();
    let mut c = control_loop(&sc).unwrap();
    let fresh = observable(&c);
    c.update(0.0, &moving(0)).unwrap();
    // accepted: the desired trajectory is still finite there
    c.update(1e308, &moving(1)).unwrap();
    assert_eq!(c.time(), 1e308);
    assert!(matches!(
        c.update(2.0, &moving(2)),
        Err(ControlLoopError::TimeNotIncreasing { .. })
    ));
    c.reset();
    // a reset also drops a period being measured
    c.begin(0.5).unwrap();
    c.measure(0, &moving(0)[0]).unwrap();
    c.reset();
    assert_eq!(c.phase(), Phase::Idle);
    assert_eq!(observable(&c), fresh);
    let mut reference = control_loop(&sc).unwrap();
    assert_eq!(formation_state(&c), formation_state(&reference));
    for k in 0..5 {
        let t = 0.1 * k as f64;
        let got = bits(c.update(t, &moving(k)).unwrap());
        assert_eq!(
            got,
            bits(reference.update(t, &moving(k)).unwrap()),
            "k = {k}"
        );
        assert_eq!(c.saturated(), reference.saturated());
    }
}

/// Messages number robots from 1 ("robot 1"), as the paper does; the fields stay
/// 0-based positions.
#[test]
fn loop_errors_number_robots_from_one() {
    let cases = [
        (ControlLoopError::AlreadyMeasured { index: 0 }, "robot 1"),
        (
            ControlLoopError::NonFinite {
                index: 0,
                field: "w",
                value: f64::NAN,
            },
            "robot 1",
        ),
        (
            ControlLoopError::Missing {
                index: 1,
                missing: 1,
                robots: 2,
            },
            "robot 2",
        ),
        (
            ControlLoopError::NonFiniteCommand {
                index: 0,
                t: 0.1,
                field: "u_ref",
                value: f64::INFINITY,
            },
            "robot 1",
        ),
    ];
    for (e, want) in cases {
        let msg = e.to_string();
        assert!(msg.contains(want), "{msg:?} lacks {want:?}");
        assert!(!msg.contains("robot 0"), "{msg:?}");
    }
    let msg = ControlLoopError::RobotIndex {
        index: 2,
        robots: 2,
    }
    .to_string();
    assert!(
        !msg.contains("robot 2 ") && msg.contains("index 2"),
        "{msg:?}"
    );
}

/// `CommandLimits::apply` is total: NaN commands, a NaN previous command, a NaN or
/// negative period and invalid limits never panic (they used to reach `f64::clamp` with
/// min > max or NaN); a NaN never becomes a finite command.
#[test]
fn command_limits_apply_never_panics() {
    use formation_core::CommandLimits;
    let limits = CommandLimits {
        u_max: 0.75,
        w_max: 1.745,
        v_max: f64::INFINITY,
        du_max: Some(0.3),
        dw_max: Some(1.745),
    };
    let ok = Command::new(0.1, 0.2);
    let nan = Command::new(f64::NAN, f64::NAN);
    let (out, active) = limits.apply(nan, Some(ok), 0.1);
    assert!(out.u_ref.is_nan() && out.w_ref.is_nan() && active);
    let (out, active) = limits.apply(ok, Some(nan), 0.1);
    assert!(out.u_ref.is_nan() && out.w_ref.is_nan() && active);
    for period in [f64::NAN, -1.0] {
        let (out, _) = limits.apply(ok, Some(ok), period);
        assert!(out.u_ref.is_nan() && out.w_ref.is_nan(), "{period}");
    }
    // infinite commands clamp to the finite limits, as any other value
    let (out, active) = limits.apply(Command::new(f64::INFINITY, f64::NEG_INFINITY), None, 0.1);
    assert_eq!((out.u_ref, out.w_ref, active), (0.75, -1.745, true));
    // limits that `validate` rejects: NaN or negative bounds give NaN, never a panic
    for bad in [f64::NAN, -1.0] {
        let l = CommandLimits {
            u_max: bad,
            du_max: Some(bad),
            ..limits
        };
        assert!(l.validate("").is_err());
        let (out, _) = l.apply(ok, Some(ok), 0.1);
        assert!(out.u_ref.is_nan(), "{bad}");
        assert_eq!(out.w_ref, 0.2);
    }
    // finite inputs with valid limits: the clamps as before
    let (out, active) = limits.apply(Command::new(2.0, 0.2), Some(ok), 0.1);
    assert_eq!((out.u_ref, out.w_ref, active), (0.1 + 0.3 * 0.1, 0.2, true));
}

/// Any f64 at all (NaN, ±∞, subnormal, huge) from a few hand-picked classes.
fn any_f64() -> impl proptest::strategy::Strategy<Value = f64> {
    use proptest::prelude::*;
    prop_oneof![
        -2.0..2.0f64,
        proptest::num::f64::ANY,
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(-0.0),
        Just(5e-324),
        Just(1e308),
        Just(-1e160),
    ]
}

/// Mostly valid positive limits and periods, sometimes anything.
fn mostly_positive() -> impl proptest::strategy::Strategy<Value = f64> {
    use proptest::prelude::*;
    prop_oneof![3 => 0.01..3.0f64, 1 => any_f64()]
}

proptest::proptest! {
    #![proptest_config(proptest::test_runner::Config::with_cases(4000))]

    /// `CommandLimits::apply` is total and honest: it never panics, whatever the inputs;
    /// a NaN command component never comes out finite; and with finite inputs, a
    /// non-negative period and valid finite limits, the result is finite, within rate ×
    /// period of the previous command, and within the speed limits when the previous
    /// command was (as every command the loop sent is).
    #[test]
    fn command_limits_apply_is_total(
        u in any_f64(), w in any_f64(), v in any_f64(),
        pu in any_f64(), pw in any_f64(),
        u_max in mostly_positive(), w_max in mostly_positive(),
        du in mostly_positive(), dw in mostly_positive(),
        period in mostly_positive(), first in proptest::bool::ANY,
    ) {
        use formation_core::CommandLimits;
        let limits = CommandLimits { u_max, w_max, v_max: f64::INFINITY, du_max: Some(du), dw_max: Some(dw) };
        let cmd = Command { u_ref: u, w_ref: w, v_ref: v };
        let previous = (!first).then_some(Command::new(pu, pw));
        let (out, active) = limits.apply(cmd, previous, period);
        proptest::prop_assert!(!(u.is_nan() && out.u_ref.is_finite()));
        proptest::prop_assert!(!(w.is_nan() && out.w_ref.is_finite()));
        proptest::prop_assert!(!(v.is_nan() && out.v_ref.is_finite()));
        if out.u_ref.is_nan() || out.w_ref.is_nan() {
            proptest::prop_assert!(active);
        }
        let finite = [u, w, v, pu, pw, period, u_max, w_max, du, dw].iter().all(|x| x.is_finite());
        if finite && period >= 0.0 && limits.validate("").is_ok() {
            proptest::prop_assert!(out.u_ref.is_finite() && out.w_ref.is_finite(), "{out:?}");
            let inside = previous.is_none_or(|p| p.u_ref.abs() <= u_max && p.w_ref.abs() <= w_max);
            if inside {
                proptest::prop_assert!(out.u_ref.abs() <= u_max && out.w_ref.abs() <= w_max, "{out:?}");
            }
            if let Some(p) = previous {
                for (x, p, rate) in [(out.u_ref, p.u_ref, du), (out.w_ref, p.w_ref, dw)] {
                    let s = rate * period;
                    let slack = 4.0 * f64::EPSILON * (p.abs() + s);
                    proptest::prop_assert!((x - p).abs() <= s + slack, "{x} {p} {s}");
                }
            }
        }
    }
}
