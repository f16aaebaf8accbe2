//! `formation control FILE`, the binary, fed the measured robot states of a simulated run
//! of FILE, answers every period with that run's commands (to 1e-12), saturation flags
//! and formation state: for the kinematic baseline (`controller: Kinematic`), the
//! dynamic controller, a mixed fleet (a unicycle and an omnidirectional robot, whose
//! lateral velocity goes both ways) and the paper's experiment under uncertainty (the
//! noisy, delayed measurements of a mismatched plant).
//!
//! The run's exact f64 states and commands come from the library, in process (an
//! [`Observer`]); the requests carry them in JSON at full precision (`serde_json` writes
//! the shortest representation that reads back to the same f64).

mod common;

use common::scenario;
use formation_core::{Command, Observer, ObserverError, Snapshot, Telemetry};
use formation_scenario::Scenario;
use serde_json::{Value, json};
use std::path::Path;

/// One control period of a simulated run, as its control loop saw it.
struct Period {
    t: f64,
    measured: Vec<Telemetry>,
    commands: Vec<Command>,
    saturated: Vec<bool>,
    z: Vec<f64>,
    z_des: Vec<f64>,
}

/// Records every period of a run, exactly.
#[derive(Default)]
struct Tape(Vec<Period>);

impl Observer for Tape {
    fn observe(&mut self, s: &Snapshot<'_>) -> Result<(), ObserverError> {
        self.0.push(Period {
            t: s.t,
            measured: s.measured.to_vec(),
            commands: s.commands.to_vec(),
            saturated: s.saturated.to_vec(),
            z: s.z1.to_vec(),
            z_des: s.z1_desired.to_vec(),
        });
        Ok(())
    }
}

/// The simulated run of the scenario file `path`, period by period.
fn simulate(path: &Path) -> Tape {
    let sc = Scenario::load(path).unwrap();
    let (mut sim, x0) = sc.build().unwrap();
    let mut tape = Tape::default();
    sim.run(&x0, &mut tape).unwrap();
    tape
}

/// The request of one period: its time and every robot's measured state.
fn request(p: &Period) -> String {
    let robots: Vec<Value> = p
        .measured
        .iter()
        .map(|m| json!({"x": m.x, "y": m.y, "psi": m.psi, "u": m.u, "w": m.w, "v": m.v}))
        .collect();
    json!({"t": p.t, "robots": robots}).to_string()
}

/// `formation control path` fed one request per period of `tape`: the replies after the
/// ready line, one per request.
fn control(path: &Path, tape: &Tape) -> Vec<Value> {
    let input: String = tape.0.iter().map(|p| request(p) + "\n").collect();
    let session = common::control_session(input.as_bytes(), path);
    session.written.unwrap();
    assert_eq!(session.code, Some(0), "{}", session.stderr);
    let mut replies = session.replies;
    assert_eq!(replies.remove(0)["ready"], true);
    assert_eq!(replies.len(), tape.0.len(), "one reply per request");
    replies
}

/// The largest difference between the binary's replies and the run's commands, after
/// checking every reply is a command reply with the run's saturation flags and formation
/// state (z, z_des to 1e-12); `v_ref` is present exactly for the lateral robots.
fn max_command_difference(replies: &[Value], tape: &Tape, lateral: &[bool]) -> f64 {
    let mut worst = 0.0f64;
    for (reply, p) in replies.iter().zip(&tape.0) {
        assert!(reply.get("error").is_none(), "t = {}: {reply}", p.t);
        // `formation control` reads numbers with serde_json's default parser, which may
        // round a 17-digit decimal to a neighbouring f64 (1.4000000000000001 to 1.4)
        let t = reply["t"].as_f64().unwrap();
        assert!(
            (t - p.t).abs() <= 1e-12 * p.t.abs().max(1.0),
            "{t} vs {}",
            p.t
        );
        let commands = reply["commands"].as_array().unwrap();
        assert_eq!(commands.len(), p.commands.len());
        for ((got, want), &lat) in commands.iter().zip(&p.commands).zip(lateral) {
            let field = |name: &str| got[name].as_f64().unwrap();
            worst = worst
                .max((field("u_ref") - want.u_ref).abs())
                .max((field("w_ref") - want.w_ref).abs());
            if lat {
                worst = worst.max((field("v_ref") - want.v_ref).abs());
            } else {
                assert!(got.get("v_ref").is_none(), "{got}");
            }
        }
        let flags: Vec<bool> = reply["saturated"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b.as_bool().unwrap())
            .collect();
        assert_eq!(flags, p.saturated, "t = {}", p.t);
        for (key, want) in [("z", &p.z), ("z_des", &p.z_des)] {
            let got = reply[key].as_array().unwrap();
            assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(want) {
                assert!(
                    (g.as_f64().unwrap() - w).abs() <= 1e-12,
                    "t = {}: {key}",
                    p.t
                );
            }
        }
    }
    worst
}

/// Replays scenario `name` through the binary: every period's commands to 1e-12.
/// Returns the tape and the number of clipped commands compared.
fn replay(name: &str, lateral: &[bool]) -> (Tape, usize) {
    let path = scenario(name);
    let tape = simulate(&path);
    let replies = control(&path, &tape);
    let worst = max_command_difference(&replies, &tape, lateral);
    assert!(worst <= 1e-12, "{name}: commands differ by {worst:e}");
    eprintln!(
        "{name}: {} periods, commands within {worst:e}",
        tape.0.len()
    );
    let clipped = tape
        .0
        .iter()
        .flat_map(|p| &p.saturated)
        .filter(|s| **s)
        .count();
    (tape, clipped)
}

/// The kinematic baseline: the binary computes the kinematic controller's commands (it
/// used to build the dynamic one whatever the scenario said); the dynamic scenario's
/// binary, fed the same states, does not.
#[test]
fn control_replays_a_kinematic_controller_run() {
    let (tape, _) = replay("fast-kinematic.ron", &[false, false]);
    assert_eq!(tape.0.len(), 401);
    let replies = control(&scenario("fast-dynamic.ron"), &tape);
    let worst = max_command_difference_unchecked(&replies, &tape);
    assert!(
        worst > 1e-3,
        "the dynamic controller gives other commands: {worst:e}"
    );
}

/// The dynamic controller (31)+(14): the weaving pair with rate limits, and the paper's
/// run.
#[test]
fn control_replays_a_dynamic_controller_run() {
    let (tape, clipped) = replay("fast-dynamic.ron", &[false, false]);
    assert_eq!(tape.0.len(), 401);
    assert!(clipped > 0, "the limits were compared");
    let (tape, clipped) = replay("paper.ron", &[false, false]);
    assert_eq!(tape.0.len(), 301);
    assert!(clipped > 0, "the limits were compared");
}

/// A mixed fleet: the Pioneer and an omnidirectional robot, whose lateral velocity `v`
/// is sent and whose `v_ref` comes back.
#[test]
fn control_replays_a_mixed_fleet_run() {
    let (tape, _) = replay("mixed.ron", &[false, true]);
    let lateral = tape
        .0
        .iter()
        .map(|p| p.measured[1].v.abs().max(p.commands[1].v_ref.abs()))
        .fold(0.0f64, f64::max);
    assert!(lateral > 1e-3, "the omnidirectional robot moves sideways");
}

/// Under uncertainty the run's control loop measured noisy, delayed states of a plant
/// that is not the controller's model: sent those measurements, the binary answers with
/// the run's commands.
#[test]
fn control_replays_a_run_under_uncertainty() {
    let (tape, clipped) = replay("paper-uncertain.ron", &[false, false]);
    assert_eq!(tape.0.len(), 301);
    assert!(clipped > 0, "the limits were compared");
}

/// The largest command difference, for replies that may not match at all.
fn max_command_difference_unchecked(replies: &[Value], tape: &Tape) -> f64 {
    replies
        .iter()
        .zip(&tape.0)
        .flat_map(|(reply, p)| {
            let commands = reply["commands"].as_array().cloned().unwrap_or_default();
            commands
                .into_iter()
                .zip(p.commands.clone())
                .map(|(g, w)| {
                    (g["u_ref"].as_f64().unwrap() - w.u_ref)
                        .abs()
                        .max((g["w_ref"].as_f64().unwrap() - w.w_ref).abs())
                })
                .collect::<Vec<_>>()
        })
        .fold(0.0f64, f64::max)
}
