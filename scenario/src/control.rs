//! `formation control FILE`: the control loop for real robots over standard input and
//! output, one JSON object per line, so that a robot stack in any language can use the
//! controller without linking Rust.
//!
//! # Protocol
//! On start the command writes one line describing the loop (`max_line_bytes` is
//! [`MAX_LINE_BYTES`]):
//!
//! ```text
//! {"ready":true,"scenario":"paper","robots":2,"control_period":0.1,"states":["d12","x1","y1","theta_c"],"units":["m","m","m","rad"],"max_line_bytes":1048576}
//! ```
//!
//! Then, for every line it reads, one line back. A request carries the time `t` \[s\]
//! (finite, and later than the last request that got commands) and every robot's
//! measured state, in the formation's order:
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
//! desired value `z_des` (units as in the ready line). Every number in it is finite:
//!
//! ```text
//! {"t":0.0,"commands":[{"u_ref":0.1,"w_ref":-0.2},{"u_ref":0.75,"w_ref":1.745}],"saturated":[false,true],"z":[...],"z_des":[...]}
//! ```
//!
//! ## Safety filter
//! With a scenario's `safety` field (and a filter that is not `Off`) the commands are
//! filtered ([`crate::safety`]) and the reply has one more key, `safety`:
//!
//! ```text
//! "safety":{"changed":true,"status":"solved","slack":0.0,"min_distance":0.41,"min_distance_robots":[1,2],"min_obstacle_clearance":null,"deadlocks":0}
//! ```
//!
//! `changed`: whether the filter changed the commands; `min_distance`: the smallest
//! body-to-body clearance \[m\] of the measured states over all pairs (robots 1-based);
//! `min_obstacle_clearance`: among the obstacles in the sensing range (null when none);
//! `slack` [m/s²] > 0 when the barriers could not all be met. A request may carry moving
//! obstacles (people seen by a camera) at their positions now, used for that request
//! only, after the scenario's own:
//! `"obstacles":[{"x":2.0,"y":0.5,"radius":0.3,"vx":-0.5,"vy":0.0}]` (m, m/s; `vx`, `vy`
//! optional). A scenario without a filter refuses a request with obstacles. A filter
//! failure (its QP without a usable solution) refuses the request: no command, never an
//! unfiltered one.
//!
//! ## Errors
//! A line that cannot be used gets `{"line":N,"t":T,"error":"..."}` instead and the loop
//! goes on. `N` is the line's number (from 1, counting every line read, blank ones
//! included); `t` is the request's time, or null when no time was read before the
//! problem. A refused line changes nothing: no command is produced for it (the robots
//! keep their previous commands), and the loop's state (previous commands for the rate
//! limits, the time the next request must exceed) is exactly as before it, so the next
//! request gets the commands it would have got had the refused one never been sent.
//! Refused are:
//! - a line with a byte sequence that is not UTF-8 (the message gives the column of the
//!   first bad byte);
//! - a line longer than [`MAX_LINE_BYTES`] (1 MiB, the line end not counted): it is
//!   skipped up to its newline without being held in memory;
//! - malformed JSON (with the column), anything but an object, an unknown or repeated
//!   field, a missing or mistyped `t` or `robots`, a robot state with a missing,
//!   unknown or mistyped field (named as a path: `robots[0]`, positions from 0);
//! - a `robots` array with another number of entries than the formation has robots
//!   (entries beyond the formation's are not stored);
//! - a time that does not increase; a configuration outside the formation map's
//!   domain (robots are numbered from 1 in that message: "robots 1 and 2 coincide");
//!   a desired trajectory that is not finite at the request's time (it overflowed: "at
//!   t = … s the desired trajectory is not finite: z¹_d component 2 = inf", for z¹_d,
//!   ż¹_d or z̈¹_d); a command that is not finite (the measured state is beyond what the
//!   controller can compute, e.g. `w` = 1e160; the message names the robot as
//!   `robots[i]`).
//!
//! Blank lines (only white space) are ignored and get no reply.
//!
//! ## Reset
//! `{"reset":true}` (and no other field) resets the loop to its state on start: no
//! previous commands (the next command has no rate limit) and no previous time (any
//! finite `t` is accepted next). The reply is `{"line":N,"reset":true}`. Use it when the
//! robot stack restarts its clock, or to recover from a wrong time: after a request at
//! t = 1e308 every later time is refused as "does not increase" until a reset.
//!
//! ## End and exit status
//! End of input ends the command with exit status 0. A failure to read standard input,
//! or to write a reply, ends it with exit status 1: with a message on standard error,
//! except for a closed standard output (broken pipe: the reader went away), which ends
//! it quietly. A scenario that cannot be loaded is exit status 2 before the ready line.

use crate::scenario::{FilterSource, FormationSource, RobotSource, Scenario};
use formation_core::control_loop::MOVING_OBSTACLES_RESERVED;
use formation_core::io::Num;
use formation_core::safety::Obstacle;
use formation_core::{
    ControlLoop, ControlLoopError, FormationMap, LoopConfig, ParameterError, SafetyFilter,
    SafetyStage, Telemetry,
};
use formations::AnyFormation;
use serde::de::{self, DeserializeSeed, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::io::{self, BufRead, Read, Write};

/// The control loop of a scenario: its robots, formation, gains and desired trajectory;
/// `M` is the formation's map (`F::Map` of a `Scenario<F, R, S>`, the built-in
/// [`AnyFormation`] by default).
pub type ScenarioLoop<M = AnyFormation> = ControlLoop<robots::AnyRobot, M>;

/// Builds the [`ControlLoop`] of `scenario` (its initial states are not used: a real
/// loop measures them). The controller is the simulator's
/// ([`Scenario::centralized_controller`]: with `controller: Kinematic`, the kinematic
/// baseline); the control period and the limits are the scenario's.
///
/// # Errors
/// An invalid robot, gain or period (naming the scenario field).
pub fn control_loop<F: FormationSource, R: RobotSource, S: FilterSource>(
    scenario: &Scenario<F, R, S>,
) -> Result<ScenarioLoop<F::Map>, ParameterError> {
    build_loop(scenario, None)
}

/// As [`control_loop`] with `filter` (a program's own [`SafetyFilter`]) in place of the
/// one the scenario's `safety` field names (which must be present: it gives the bodies
/// and obstacles).
///
/// # Errors
/// As [`control_loop`]; no `safety` field.
pub fn control_loop_with_filter<F: FormationSource, R: RobotSource, S: FilterSource>(
    scenario: &Scenario<F, R, S>,
    filter: Box<dyn SafetyFilter>,
) -> Result<ScenarioLoop<F::Map>, ParameterError> {
    if scenario.safety.is_none() {
        return Err(ParameterError::new(
            "safety",
            "None",
            "a filter needs the scenario's `safety` field (bodies, obstacles)",
        ));
    }
    build_loop(scenario, Some(filter))
}

/// The loop of `scenario`, with its safety stage (the scenario's filter or `filter`).
fn build_loop<F: FormationSource, R: RobotSource, S: FilterSource>(
    scenario: &Scenario<F, R, S>,
    filter: Option<Box<dyn SafetyFilter>>,
) -> Result<ScenarioLoop<F::Map>, ParameterError> {
    let control = ControlLoop::new(
        scenario.centralized_controller()?,
        LoopConfig {
            control_period: scenario.control_period,
            saturate: scenario.saturate,
        },
    )?;
    match scenario.safety_stage(filter)? {
        Some(stage) => control.with_safety(stage),
        None => Ok(control),
    }
}

/// The longest request line `formation control` reads \[bytes\], its line end (`\n` or
/// `\r\n`) not counted: 1 MiB. A longer line is answered with an error and skipped up to
/// its newline without being held in memory.
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// The longest piece of a request echoed in an error message (an unknown field's name,
/// a mistyped value) \[bytes\].
const MAX_ECHO_BYTES: usize = 200;

/// One robot's measured state in a request.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a robot state {\"x\", \"y\", \"psi\", \"u\", \"w\"[, \"v\"]}"
)]
struct RobotState {
    x: f64,
    y: f64,
    psi: f64,
    u: f64,
    w: f64,
    #[serde(default)]
    v: f64,
}

impl From<RobotState> for Telemetry {
    fn from(s: RobotState) -> Self {
        Telemetry {
            x: s.x,
            y: s.y,
            psi: s.psi,
            u: s.u,
            w: s.w,
            v: s.v,
        }
    }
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
    max_line_bytes: usize,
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
    /// Only with a safety filter (the scenario's `safety`).
    #[serde(skip_serializing_if = "Option::is_none")]
    safety: Option<SafetyOut>,
}

/// The safety filter's part of a reply.
#[derive(Serialize)]
struct SafetyOut {
    /// Whether the filter changed the commands.
    changed: bool,
    /// `inactive`, `solved` or `almost_solved`.
    status: &'static str,
    /// The slack σ [m/s²] (0: every barrier met).
    slack: f64,
    /// Smallest body-to-body clearance \[m\] over all pairs, measured (null for one robot).
    min_distance: Option<f64>,
    /// The two robots (1-based).
    min_distance_robots: Option<[usize; 2]>,
    /// Smallest body-to-obstacle clearance \[m\] among the robot–obstacle pairs in the
    /// sensing range (null when none).
    min_obstacle_clearance: Option<f64>,
    /// Deadlocks detected since the start or the last reset.
    deadlocks: usize,
}

/// A moving obstacle in a request: a disc at its position now.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObstacleIn {
    x: f64,
    y: f64,
    radius: f64,
    #[serde(default)]
    vx: f64,
    #[serde(default)]
    vy: f64,
}

#[derive(Serialize)]
struct ErrorReply<'a> {
    line: usize,
    t: Option<f64>,
    error: &'a str,
}

#[derive(Serialize)]
struct ResetReply {
    line: usize,
    reset: bool,
}

/// Counts of one session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Session {
    /// Lines that got commands.
    pub commands: usize,
    /// Lines that got an error.
    pub errors: usize,
    /// Reset requests.
    pub resets: usize,
}

/// Why a line was not used: the message and the time, if it was read before the problem.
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

/// `s`, cut to [`MAX_ECHO_BYTES`] (at a character boundary) with `…` when longer.
fn shorten(s: &str) -> String {
    if s.len() <= MAX_ECHO_BYTES {
        return s.to_owned();
    }
    let mut end = MAX_ECHO_BYTES;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…", &s[..end])
}

/// A serde_json message without its " at line L column C" (a request is one line).
fn without_position(message: &str) -> &str {
    message
        .rfind(" at line ")
        .map_or(message, |i| &message[..i])
}

/// A parsed request line.
enum Request {
    /// `{"t": …, "robots": […]}`: its time; the states are in the caller's buffer.
    Period(f64),
    /// `{"reset": true}`.
    Reset,
}

/// A field name of a request.
enum Key {
    T,
    Robots,
    Reset,
    Obstacles,
    Other(String),
}

impl<'de> Deserialize<'de> for Key {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct KeyVisitor;
        impl Visitor<'_> for KeyVisitor {
            type Value = Key;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a field name")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Key, E> {
                Ok(match v {
                    "t" => Key::T,
                    "robots" => Key::Robots,
                    "reset" => Key::Reset,
                    "obstacles" => Key::Obstacles,
                    other => Key::Other(shorten(other)),
                })
            }
        }
        d.deserialize_identifier(KeyVisitor)
    }
}

/// Any JSON value, kept only if it is a number or a boolean (for `t` and `reset`);
/// arrays and objects are skipped without being stored.
enum Scalar {
    Number(f64),
    Bool(bool),
    Other(&'static str),
}

impl Scalar {
    fn describe(&self) -> String {
        match self {
            Scalar::Number(x) => format!("the number {}", Num(*x)),
            Scalar::Bool(b) => format!("{b}"),
            Scalar::Other(kind) => (*kind).to_owned(),
        }
    }
}

impl<'de> Deserialize<'de> for Scalar {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct ScalarVisitor;
        impl<'de> Visitor<'de> for ScalarVisitor {
            type Value = Scalar;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("any JSON value")
            }
            fn visit_bool<E: de::Error>(self, v: bool) -> Result<Scalar, E> {
                Ok(Scalar::Bool(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Scalar, E> {
                Ok(Scalar::Number(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Scalar, E> {
                Ok(Scalar::Number(v as f64))
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Scalar, E> {
                Ok(Scalar::Number(v))
            }
            fn visit_str<E: de::Error>(self, _: &str) -> Result<Scalar, E> {
                Ok(Scalar::Other("a string"))
            }
            fn visit_unit<E: de::Error>(self) -> Result<Scalar, E> {
                Ok(Scalar::Other("null"))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Scalar, A::Error> {
                while seq.next_element::<IgnoredAny>()?.is_some() {}
                Ok(Scalar::Other("an array"))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Scalar, A::Error> {
                while map.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
                Ok(Scalar::Other("an object"))
            }
        }
        d.deserialize_any(ScalarVisitor)
    }
}

/// The `robots` array, streamed: the first `robots` entries into `states`, the others
/// only counted (never stored). Its value is the number of entries.
struct Robots<'a> {
    robots: usize,
    t: Option<f64>,
    states: &'a mut Vec<Telemetry>,
    problem: &'a mut Option<LineError>,
}

impl Robots<'_> {
    fn not_an_array<E: de::Error>(self, kind: &str) -> Result<usize, E> {
        *self.problem = Some(line_error(
            self.t,
            format!("`robots` must be an array of robot states, got {kind}"),
        ));
        Err(E::custom("refused"))
    }
}

impl<'de> DeserializeSeed<'de> for Robots<'_> {
    type Value = usize;
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<usize, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Robots<'_> {
    type Value = usize;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("an array of robot states")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<usize, A::Error> {
        self.states.clear();
        let mut count = 0usize;
        loop {
            if count < self.robots {
                match seq.next_element::<RobotState>() {
                    Ok(Some(s)) => self.states.push(s.into()),
                    Ok(None) => break,
                    Err(e) => {
                        // used if `e` is a data error (not malformed JSON)
                        let message = e.to_string();
                        *self.problem = Some(line_error(
                            self.t,
                            format!("robots[{count}]: {}", shorten(without_position(&message))),
                        ));
                        return Err(e);
                    }
                }
            } else if seq.next_element::<IgnoredAny>()?.is_none() {
                break;
            }
            count += 1;
        }
        Ok(count)
    }
    fn visit_bool<E: de::Error>(self, _: bool) -> Result<usize, E> {
        self.not_an_array("a boolean")
    }
    fn visit_i64<E: de::Error>(self, _: i64) -> Result<usize, E> {
        self.not_an_array("a number")
    }
    fn visit_u64<E: de::Error>(self, _: u64) -> Result<usize, E> {
        self.not_an_array("a number")
    }
    fn visit_f64<E: de::Error>(self, _: f64) -> Result<usize, E> {
        self.not_an_array("a number")
    }
    fn visit_str<E: de::Error>(self, _: &str) -> Result<usize, E> {
        self.not_an_array("a string")
    }
    fn visit_unit<E: de::Error>(self) -> Result<usize, E> {
        self.not_an_array("null")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<usize, A::Error> {
        while map.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
        self.not_an_array("an object")
    }
}

/// A whole request, streamed. Problems that are not malformed JSON are put in
/// `problem` (the serde error returned with them only stops the parser).
struct RequestVisitor<'a> {
    robots: usize,
    states: &'a mut Vec<Telemetry>,
    obstacles: &'a mut Vec<Obstacle>,
    problem: &'a mut Option<LineError>,
}

const EXPECTED_OBJECT: &str =
    "expected a JSON object {\"t\": ..., \"robots\": [...]} or {\"reset\": true}";

impl<'de> Visitor<'de> for RequestVisitor<'_> {
    type Value = Request;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(EXPECTED_OBJECT)
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Request, A::Error> {
        let problem = self.problem;
        let mut refuse = |t: Option<f64>, message: String| {
            *problem = Some(line_error(t, message));
            Err(de::Error::custom("refused"))
        };
        let mut t = None;
        let mut count = None;
        let mut reset = false;
        let mut unknown = None;
        let mut obstacles = false;
        self.obstacles.clear();
        while let Some(key) = map.next_key::<Key>()? {
            match key {
                Key::T => {
                    if t.is_some() {
                        return refuse(t, "duplicate field `t`".into());
                    }
                    match map.next_value::<Scalar>()? {
                        Scalar::Number(x) => t = Some(x),
                        other => {
                            return refuse(
                                None,
                                format!(
                                    "`t` must be a number (time in seconds), got {}",
                                    other.describe()
                                ),
                            );
                        }
                    }
                }
                Key::Robots => {
                    if count.is_some() {
                        return refuse(t, "duplicate field `robots`".into());
                    }
                    let mut inner = None;
                    let seed = Robots {
                        robots: self.robots,
                        t,
                        states: &mut *self.states,
                        problem: &mut inner,
                    };
                    match map.next_value_seed(seed) {
                        Ok(n) => count = Some(n),
                        Err(e) => {
                            if let Some(p) = inner {
                                return refuse(p.t, p.message).or(Err(e));
                            }
                            return Err(e);
                        }
                    }
                }
                Key::Reset => {
                    if reset {
                        return refuse(t, "duplicate field `reset`".into());
                    }
                    match map.next_value::<Scalar>()? {
                        Scalar::Bool(true) => reset = true,
                        other => {
                            return refuse(
                                t,
                                format!("`reset` must be true, got {}", other.describe()),
                            );
                        }
                    }
                }
                Key::Obstacles => {
                    if obstacles {
                        return refuse(t, "duplicate field `obstacles`".into());
                    }
                    obstacles = true;
                    let list: Vec<ObstacleIn> = match map.next_value() {
                        Ok(l) => l,
                        Err(e) => {
                            return refuse(
                                t,
                                format!(
                                    "`obstacles` must be an array of {{\"x\", \"y\", \"radius\", \"vx\", \"vy\"}}: {}",
                                    shorten(without_position(&e.to_string()))
                                ),
                            );
                        }
                    };
                    self.obstacles.extend(list.iter().map(|o| Obstacle::Circle {
                        center: [o.x, o.y],
                        radius: o.radius,
                        velocity: [o.vx, o.vy],
                    }));
                }
                Key::Other(name) => {
                    map.next_value::<IgnoredAny>()?;
                    unknown.get_or_insert(name);
                }
            }
        }
        if let Some(name) = unknown {
            return refuse(
                t,
                format!("unknown field `{name}` (a request has `t` and `robots`, or only `reset`)"),
            );
        }
        if reset {
            if t.is_some() || count.is_some() || obstacles {
                return refuse(
                    t,
                    "a reset request has only the field `reset`: {\"reset\":true}".into(),
                );
            }
            return Ok(Request::Reset);
        }
        let Some(t) = t else {
            return refuse(None, "missing field `t` (time in seconds)".into());
        };
        let Some(count) = count else {
            return refuse(Some(t), "missing field `robots`".into());
        };
        if count != self.robots {
            return refuse(
                Some(t),
                format!(
                    "`robots` has {count} entries, the formation has {} robots",
                    self.robots
                ),
            );
        }
        Ok(Request::Period(t))
    }
}

/// Parses one request line for a formation of `robots` robots; a period's states go
/// into `states` (never more than `robots` of them).
fn parse_request(
    text: &str,
    robots: usize,
    states: &mut Vec<Telemetry>,
    obstacles: &mut Vec<Obstacle>,
) -> Result<Request, LineError> {
    let mut problem = None;
    let mut de = serde_json::Deserializer::from_str(text);
    let visitor = RequestVisitor {
        robots,
        states,
        obstacles,
        problem: &mut problem,
    };
    let result = de
        .deserialize_map(visitor)
        .and_then(|r| de.end().map(|()| r));
    result.map_err(|e| match (e.classify(), problem) {
        (serde_json::error::Category::Data, Some(p)) => p,
        (serde_json::error::Category::Data, None) => line_error(None, EXPECTED_OBJECT),
        _ => {
            let message = e.to_string();
            line_error(
                None,
                format!(
                    "malformed JSON at column {}: {}",
                    e.column(),
                    shorten(without_position(&message))
                ),
            )
        }
    })
}

/// An I/O error with what was being done.
fn context(e: io::Error, what: &str) -> io::Error {
    io::Error::new(e.kind(), format!("{what}: {e}"))
}

fn write_json(out: &mut impl Write, value: &impl Serialize) -> io::Result<()> {
    serde_json::to_writer(&mut *out, value)
        .map_err(io::Error::from)
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush())
        .map_err(|e| context(e, "writing a reply"))
}

/// Reads one line into `buf`, its line end removed. `None` at end of input; otherwise
/// whether the line is longer than [`MAX_LINE_BYTES`]: such a line is consumed up to
/// its newline, but at most `MAX_LINE_BYTES + 2` bytes of it are kept in `buf`.
fn read_line(input: &mut impl BufRead, buf: &mut Vec<u8>) -> io::Result<Option<bool>> {
    buf.clear();
    // the content and a `\r\n`
    let cap = MAX_LINE_BYTES as u64 + 2;
    let n = input.by_ref().take(cap).read_until(b'\n', buf)?;
    if n == 0 {
        return Ok(None);
    }
    if buf.last() == Some(&b'\n') {
        buf.pop();
        if buf.last() == Some(&b'\r') {
            buf.pop();
        }
    } else if n as u64 == cap {
        skip_line(input)?;
        return Ok(Some(true));
    }
    Ok(Some(buf.len() > MAX_LINE_BYTES))
}

/// Consumes the input up to and including the next newline (or to its end), chunk by
/// chunk, keeping nothing.
fn skip_line(input: &mut impl BufRead) -> io::Result<()> {
    loop {
        let chunk = match input.fill_buf() {
            Ok(c) => c,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if chunk.is_empty() {
            return Ok(());
        }
        if let Some(i) = chunk.iter().position(|&b| b == b'\n') {
            input.consume(i + 1);
            return Ok(());
        }
        let len = chunk.len();
        input.consume(len);
    }
}

/// Runs the protocol (see the [module documentation](self)) on `input` and `output`
/// until end of input.
///
/// # Errors
/// Only I/O errors on `input` or `output` (bad lines are answered, not returned); the
/// error keeps the [`io::ErrorKind`] (e.g. `BrokenPipe` when the reader of `output`
/// went away).
pub fn serve<M: FormationMap>(
    control: &mut ScenarioLoop<M>,
    scenario: &str,
    mut input: impl BufRead,
    mut output: impl Write,
) -> io::Result<Session> {
    let components = control.components();
    let ready = Ready {
        ready: true,
        scenario,
        robots: control.robots(),
        control_period: control.config().control_period,
        states: components.iter().map(|c| c.name.as_str()).collect(),
        units: components.iter().map(|c| c.kind.unit()).collect(),
        max_line_bytes: MAX_LINE_BYTES,
    };
    write_json(&mut output, &ready)?;
    let n = control.robots();
    let mut session = Session::default();
    let mut states = Vec::with_capacity(n);
    let mut obstacles: Vec<Obstacle> = Vec::with_capacity(MOVING_OBSTACLES_RESERVED);
    let mut commands: Vec<CommandOut> = Vec::with_capacity(n);
    let mut buf = Vec::new();
    let mut number = 0;
    while let Some(overlong) =
        read_line(&mut input, &mut buf).map_err(|e| context(e, "reading the input"))?
    {
        number += 1;
        let result = if overlong {
            Err(line_error(
                None,
                format!(
                    "the line is longer than the limit of {MAX_LINE_BYTES} bytes (MAX_LINE_BYTES); skipped"
                ),
            ))
        } else {
            match std::str::from_utf8(&buf) {
                Err(e) => Err(line_error(
                    None,
                    format!(
                        "the line is not valid UTF-8 (invalid byte at column {})",
                        e.valid_up_to() + 1
                    ),
                )),
                Ok(text) if text.trim().is_empty() => continue,
                Ok(text) => parse_request(text, n, &mut states, &mut obstacles),
            }
        };
        let result = result.and_then(|request| match request {
            Request::Reset => {
                control.reset();
                Ok(None)
            }
            Request::Period(t) => {
                match control.safety_mut() {
                    Some(stage) => stage
                        .set_moving_obstacles(&obstacles)
                        .map_err(|e| line_error(Some(t), format!("obstacles: {e}")))?,
                    None if !obstacles.is_empty() => {
                        return Err(line_error(
                            Some(t),
                            "`obstacles` need a safety filter: the scenario has no `safety` field (or `filter: Off`)",
                        ));
                    }
                    None => {}
                }
                control
                    .update(t, &states)
                    .map(|_| Some(t))
                    .map_err(|e| line_error(Some(t), describe(&e)))
            }
        });
        match result {
            Ok(None) => {
                session.resets += 1;
                write_json(
                    &mut output,
                    &ResetReply {
                        line: number,
                        reset: true,
                    },
                )?;
            }
            Ok(Some(t)) => {
                // the loop sends only finite commands, z and z_des (it refuses others)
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
                session.commands += 1;
                write_json(
                    &mut output,
                    &Reply {
                        t,
                        commands: &commands,
                        saturated: control.saturated(),
                        z: control.z1(),
                        z_des: control.z1_desired(),
                        safety: control.safety().map(safety_out),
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

/// The safety part of a reply from the stage's last period.
fn safety_out(stage: &SafetyStage) -> SafetyOut {
    use formation_core::safety::{FilterStatus, body_clearance};
    let r = stage.report();
    let robots = stage.robots();
    let mut min: Option<(f64, [usize; 2])> = None;
    for i in 0..robots.len() {
        for j in i + 1..robots.len() {
            let (a, b) = (&robots[i], &robots[j]);
            let c = body_clearance(a.h, a.psi, &a.body, b.h, b.psi, &b.body);
            if min.is_none_or(|(m, _)| c < m) {
                min = Some((c, [i + 1, j + 1]));
            }
        }
    }
    SafetyOut {
        changed: r.active,
        status: match r.status {
            FilterStatus::Inactive => "inactive",
            FilterStatus::Solved => "solved",
            FilterStatus::AlmostSolved => "almost_solved",
        },
        slack: r.slack,
        min_distance: min.map(|m| m.0),
        min_distance_robots: min.map(|m| m.1),
        min_obstacle_clearance: r
            .min_obstacle_clearance
            .is_finite()
            .then_some(r.min_obstacle_clearance),
        deadlocks: stage.monitor().deadlocks.len(),
    }
}

/// The message of a loop error, in the protocol's terms: robots of the request are
/// array positions (`robots[0]`), as in the request.
fn describe(e: &ControlLoopError) -> String {
    match e {
        ControlLoopError::RobotCount { expected, got } => {
            format!("`robots` has {got} entries, the formation has {expected} robots")
        }
        ControlLoopError::NonFinite {
            index,
            field,
            value,
        } => format!("robots[{index}].{field} = {} is not finite", Num(*value)),
        ControlLoopError::NonFiniteCommand {
            index,
            field,
            value,
            ..
        } => format!(
            "the command for robots[{index}] is not finite ({field} = {}): the measured states are beyond what the controller can compute; no command for this request",
            Num(*value)
        ),
        ControlLoopError::TimeNotIncreasing { t, previous } => format!(
            "time t = {} s does not increase (the last request that got commands was at t = {} s); send {{\"reset\":true}} to start again",
            Num(*t),
            Num(*previous)
        ),
        other => other.to_string(),
    }
}
