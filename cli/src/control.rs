//! `formation control FILE`: the control loop for real robots over standard input and
//! output, one JSON object per line, so that a robot stack in any language can use the
//! controller without linking Rust.
//!
//! # Protocol
//! On start the command writes one line describing the loop:
//!
//! ```text
//! {"ready":true,"scenario":"paper","robots":2,"control_period":0.1,"states":["d12","x1","y1","theta_c"],"units":["m","m","m","rad"]}
//! ```
//!
//! Then, for every line it reads, one line back. A request carries the time `t` \[s\]
//! (strictly increasing) and every robot's measured state, in the formation's order:
//! `x, y` of the output point `h` \[m\], heading `psi` \[rad\], forward velocity `u` [m/s],
//! angular velocity `w` [rad/s], and for omnidirectional robots the lateral velocity `v`
//! [m/s] (optional, default 0; unicycles ignore it):
//!
//! ```text
//! {"t":0.0,"robots":[{"x":0.0,"y":-0.3,"psi":0.0,"u":0.0,"w":0.0},{"x":-1.0,"y":1.5,"psi":0.0,"u":0.0,"w":0.0}]}
//! ```
//!
//! The reply gives each robot's commands `(u_ref [m/s], w_ref [rad/s])` (and `v_ref`
//! [m/s] for an omnidirectional robot) after the
//! scenario's limits, whether a limit clipped them, and the formation state `z` with its
//! desired value `z_des` (units as in the ready line):
//!
//! ```text
//! {"t":0.0,"commands":[{"u_ref":0.1,"w_ref":-0.2},{"u_ref":0.75,"w_ref":1.745}],"saturated":[false,true],"z":[...],"z_des":[...]}
//! ```
//!
//! A line that cannot be used gets `{"line":N,"t":T,"error":"..."}` instead (`t` is null
//! when the line had no readable time) and the loop goes on; no command is produced for
//! it, so the robots keep their previous commands. Blank lines are ignored. End of input
//! ends the command with exit status 0.

use crate::scenario::Scenario;
use formation_core::{
    ControlLoop, ControlLoopError, LoopConfig, ParameterError, RobotModel, Telemetry,
};
use formations::AnyFormation;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::io::{BufRead, Write};
use std::path::Path;
use std::process::ExitCode;

/// The control loop of a scenario: its robots, formation, gains and desired trajectory.
pub type ScenarioLoop = ControlLoop<Box<dyn RobotModel>, AnyFormation>;

/// Builds the [`ControlLoop`] of `scenario` (its initial states are not used: a real
/// loop measures them). The control period and the limits are the scenario's.
///
/// # Errors
/// An invalid robot, gain or period (naming the scenario field).
pub fn control_loop(scenario: &Scenario) -> Result<ScenarioLoop, ParameterError> {
    let robots = (0..scenario.robots.len())
        .map(|i| scenario.robot(i))
        .collect::<Result<Vec<_>, _>>()?;
    let controller = formation_core::CentralizedController::new(
        robots,
        scenario.formation_map(),
        scenario.k1.clone(),
        scenario.k2.clone(),
        scenario.desired_trajectory(),
    )?;
    ControlLoop::new(
        controller,
        LoopConfig {
            control_period: scenario.control_period,
            saturate: scenario.saturate,
        },
    )
}

/// One robot's measured state in a request.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotState {
    x: f64,
    y: f64,
    psi: f64,
    u: f64,
    w: f64,
    #[serde(default)]
    v: f64,
}

/// The first line written.
#[derive(Serialize)]
struct Ready<'a> {
    ready: bool,
    scenario: &'a str,
    robots: usize,
    control_period: f64,
    states: Vec<&'a str>,
    units: Vec<&'a str>,
}

#[derive(Serialize)]
struct CommandOut {
    u_ref: f64,
    w_ref: f64,
    /// Only for robots with a lateral velocity (omnidirectional).
    #[serde(skip_serializing_if = "Option::is_none")]
    v_ref: Option<f64>,
}

#[derive(Serialize)]
struct Reply<'a> {
    t: f64,
    commands: &'a [CommandOut],
    saturated: &'a [bool],
    z: &'a [f64],
    z_des: &'a [f64],
}

#[derive(Serialize)]
struct ErrorReply<'a> {
    line: usize,
    t: Option<f64>,
    error: &'a str,
}

/// Counts of one session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Session {
    /// Lines that got commands.
    pub commands: usize,
    /// Lines that got an error.
    pub errors: usize,
}

/// Why a line was not used: the message and the time, if it was readable.
struct LineError {
    t: Option<f64>,
    message: String,
}

fn line_error(t: Option<f64>, message: impl Into<String>) -> LineError {
    LineError {
        t,
        message: message.into(),
    }
}

/// Parses one request into `states`; returns its time.
fn parse_request(text: &str, states: &mut Vec<Telemetry>) -> Result<f64, LineError> {
    let value: Value = serde_json::from_str(text).map_err(|e| {
        // serde_json appends " at line L column C"; within one line the column suffices
        let message = e.to_string();
        let message = message
            .rfind(" at line ")
            .map_or(message.as_str(), |i| &message[..i]);
        line_error(
            None,
            format!("malformed JSON at column {}: {message}", e.column()),
        )
    })?;
    let Value::Object(obj) = value else {
        return Err(line_error(
            None,
            "expected a JSON object {\"t\": ..., \"robots\": [...]}",
        ));
    };
    if let Some(k) = obj.keys().find(|k| *k != "t" && *k != "robots") {
        return Err(line_error(
            obj.get("t").and_then(Value::as_f64),
            format!("unknown field `{k}` (a request has `t` and `robots`)"),
        ));
    }
    let t = match obj.get("t") {
        None => return Err(line_error(None, "missing field `t` (time in seconds)")),
        Some(v) => v
            .as_f64()
            .ok_or_else(|| line_error(None, format!("`t` must be a number, got {v}")))?,
    };
    let robots = match obj.get("robots") {
        None => return Err(line_error(Some(t), "missing field `robots`")),
        Some(Value::Array(a)) => a,
        Some(v) => {
            return Err(line_error(
                Some(t),
                format!("`robots` must be an array of robot states, got {v}"),
            ));
        }
    };
    states.clear();
    for (i, r) in robots.iter().enumerate() {
        let s = RobotState::deserialize(r)
            .map_err(|e| line_error(Some(t), format!("robots[{i}]: {e}")))?;
        states.push(Telemetry {
            x: s.x,
            y: s.y,
            psi: s.psi,
            u: s.u,
            w: s.w,
            v: s.v,
        });
    }
    Ok(t)
}

fn write_json(out: &mut impl Write, value: &impl Serialize) -> std::io::Result<()> {
    serde_json::to_writer(&mut *out, value)?;
    out.write_all(b"\n")?;
    out.flush()
}

/// Runs the protocol (see the [module documentation](self)) on `input` and `output`
/// until end of input.
///
/// # Errors
/// Only I/O errors on `input` or `output` (bad lines are answered, not returned).
pub fn serve(
    control: &mut ScenarioLoop,
    scenario: &str,
    input: impl BufRead,
    mut output: impl Write,
) -> std::io::Result<Session> {
    let components = control.components();
    let ready = Ready {
        ready: true,
        scenario,
        robots: control.robots(),
        control_period: control.config().control_period,
        states: components.iter().map(|c| c.name.as_str()).collect(),
        units: components.iter().map(|c| c.kind.unit()).collect(),
    };
    write_json(&mut output, &ready)?;
    let n = control.robots();
    let mut session = Session::default();
    let mut states = Vec::with_capacity(n);
    let mut commands: Vec<CommandOut> = Vec::with_capacity(n);
    for (index, line) in input.lines().enumerate() {
        let line = line?;
        let number = index + 1;
        if line.trim().is_empty() {
            continue;
        }
        let result = parse_request(&line, &mut states).and_then(|t| {
            control
                .update(t, &states)
                .map_err(|e| line_error(Some(t), describe(&e)))?;
            Ok(t)
        });
        match result {
            Ok(t) => {
                commands.clear();
                let robots = control.controller().fleet().robots();
                commands.extend(
                    control
                        .commands()
                        .iter()
                        .zip(robots)
                        .map(|(c, r)| CommandOut {
                            u_ref: c.u_ref,
                            w_ref: c.w_ref,
                            v_ref: r.lateral().then_some(c.v_ref),
                        }),
                );
                if let Some((i, _)) = commands.iter().enumerate().find(|(_, c)| {
                    !(c.u_ref.is_finite()
                        && c.w_ref.is_finite()
                        && c.v_ref.is_none_or(f64::is_finite))
                }) {
                    session.errors += 1;
                    let message = format!("robot {i}'s command is not finite");
                    write_json(
                        &mut output,
                        &ErrorReply {
                            line: number,
                            t: Some(t),
                            error: &message,
                        },
                    )?;
                    continue;
                }
                session.commands += 1;
                write_json(
                    &mut output,
                    &Reply {
                        t,
                        commands: &commands,
                        saturated: control.saturated(),
                        z: control.z1(),
                        z_des: control.z1_desired(),
                    },
                )?;
            }
            Err(e) => {
                session.errors += 1;
                write_json(
                    &mut output,
                    &ErrorReply {
                        line: number,
                        t: e.t,
                        error: &e.message,
                    },
                )?;
            }
        }
    }
    Ok(session)
}

/// The message of a loop error, in the protocol's terms (robots are array positions).
fn describe(e: &ControlLoopError) -> String {
    match e {
        ControlLoopError::RobotCount { expected, got } => {
            format!("`robots` has {got} entries, the formation has {expected} robots")
        }
        ControlLoopError::NonFinite {
            index,
            field,
            value,
        } => format!("robots[{index}].{field} = {value} is not finite"),
        other => other.to_string(),
    }
}

/// The `formation control FILE` command: loads the scenario, then serves standard input
/// and output. Exit status 2 on a bad scenario, 1 on an I/O failure, 0 at end of input.
pub fn command(file: &Path) -> ExitCode {
    let scenario = match Scenario::load(file) {
        Ok(s) => s,
        Err(e) => return crate::bad_input(e),
    };
    let mut control = match control_loop(&scenario) {
        Ok(c) => c,
        Err(e) => return crate::bad_input(format_args!("{}: {e}", file.display())),
    };
    let stdin = std::io::stdin().lock();
    let stdout = std::io::BufWriter::new(std::io::stdout().lock());
    match serve(&mut control, &scenario.name, stdin, stdout) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
