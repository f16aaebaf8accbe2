//! A structure-aware fuzz target for the JSON-lines control protocol (`formation
//! control`): proptest builds sessions by mutating valid requests (extreme finite values
//! such as 1e160, 1e308, -0.0 and subnormals; number literals that overflow to ±∞; NaN
//! and Infinity literals; missing, extra, repeated and mistyped fields; wrong robot
//! counts; non-increasing and huge times; resets; invalid UTF-8; overlong, blank,
//! truncated and CRLF lines) and drives `serve` on an in-memory input, in the paper's
//! scenario with the Pioneer's rate limits and in the mixed fleet (`scenarios/mixed.ron`).
//!
//! Properties, for every session:
//! - `serve` never panics and returns `Ok`;
//! - exactly one reply line per non-blank input line, after the ready line;
//! - every reply is a JSON object: a command reply whose numbers are all finite, with
//!   commands within the scenario's speed limits and, relative to the previous accepted
//!   command, its rate limits; or a reset reply; or an error reply naming its line (and
//!   never "robot 0");
//! - a rejected request changes no state: a fresh loop fed only the accepted requests
//!   (and resets) accepts them all and gives, byte for byte, the same command replies;
//!   and a fresh loop fed the session without any one refused line gives, byte for
//!   byte, the same replies to every other line (line numbers aside), so a refused line
//!   cannot change what is accepted or refused after it.
//!
//! The case budget is [`CASES`], so that the run stays within seconds in release; set
//! `CONTROL_FUZZ_CASES` for a longer run.

use formation_core::CommandLimits;
use formation_scenario::Scenario;
use formation_scenario::control::{MAX_LINE_BYTES, ScenarioLoop, control_loop, serve};
use proptest::prelude::*;
use serde_json::Value;
use std::sync::OnceLock;

/// Sessions tried (each of 1 to 40 lines, in one of the two scenarios).
const CASES: u32 = 3000;

/// Sessions per run unless `CONTROL_FUZZ_CASES` says otherwise.
fn cases() -> u32 {
    std::env::var("CONTROL_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(CASES)
}

fn scenarios() -> &'static [Scenario; 2] {
    static SCENARIOS: OnceLock<[Scenario; 2]> = OnceLock::new();
    SCENARIOS.get_or_init(|| {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let paper = std::fs::read_to_string(root.join("scenarios/paper.ron")).unwrap();
        let limited = paper.replace(
            "limits: Some((u_max: 0.75, w_max: 1.745))",
            "limits: Some((u_max: 0.75, w_max: 1.745, du_max: Some(0.3), dw_max: Some(1.745)))",
        );
        assert_ne!(limited, paper, "the paper scenario gets rate limits");
        [
            Scenario::from_ron(&limited, "scenarios/paper.ron + rate limits").unwrap(),
            Scenario::load(&root.join("scenarios/mixed.ron")).unwrap(),
        ]
    })
}

/// SplitMix64: the choices of one line, from the seed proptest gives it.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// Number literals and other values that replace a field's value.
const EXTREMES: &[&str] = &[
    "1e160",
    "-1e160",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "-0.0",
    "0",
    "5e-324",
    "2.2250738585072014e-308",
    "1e-300",
    "123456789012345678901234567890",
    "-9223372036854775808",
    "1e400",
    "-1e400",
    "NaN",
    "Infinity",
    "-Infinity",
    "null",
    "true",
    "\"1.0\"",
    "[]",
    "[1,2]",
    "{}",
    "{\"x\":1}",
];

/// A request as text pieces, so that mutations can break it in every way.
struct Request {
    t: Option<String>,
    robots: Option<Vec<Vec<(String, String)>>>,
    extra: Vec<(String, String)>,
}

impl Request {
    fn text(&self) -> String {
        let mut fields = Vec::new();
        if let Some(t) = &self.t {
            fields.push(format!("\"t\":{t}"));
        }
        if let Some(robots) = &self.robots {
            let rs: Vec<String> = robots
                .iter()
                .map(|r| {
                    let kv: Vec<String> = r.iter().map(|(k, v)| format!("\"{k}\":{v}")).collect();
                    format!("{{{}}}", kv.join(","))
                })
                .collect();
            fields.push(format!("\"robots\":[{}]", rs.join(",")));
        }
        for (k, v) in &self.extra {
            fields.push(format!("\"{k}\":{v}"));
        }
        format!("{{{}}}", fields.join(","))
    }
}

fn num(x: f64) -> String {
    serde_json::to_string(&x).unwrap()
}

/// What a line must get.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    /// No reply.
    Blank,
    /// `{"line":N,"reset":true}`.
    Reset,
    /// An error mentioning this.
    Error(&'static str),
    /// Commands or an error.
    Any,
}

/// The session generator: the time of the last valid request written and the formation.
struct Gen {
    t: f64,
    robots: usize,
}

impl Gen {
    /// A plausible request at a time later than the last.
    fn valid(&mut self, rng: &mut Rng) -> Request {
        let dt = *rng.pick(&[0.1, 0.1, 0.1, 0.05, 0.3, 1.0, 1e-9, 1e-300]);
        self.t += dt;
        let centres = [(0.0, -0.3), (-1.0, 1.5)];
        let robots = (0..self.robots)
            .map(|i| {
                let (cx, cy) = centres[i % 2];
                let mut r = vec![
                    ("x".to_string(), num(cx + rng.range(-0.5, 0.5))),
                    ("y".to_string(), num(cy + rng.range(-0.5, 0.5))),
                    ("psi".to_string(), num(rng.range(-4.0, 4.0))),
                    ("u".to_string(), num(rng.range(-0.8, 0.8))),
                    ("w".to_string(), num(rng.range(-2.0, 2.0))),
                ];
                if rng.below(2) == 0 {
                    r.push(("v".to_string(), num(rng.range(-0.5, 0.5))));
                }
                r
            })
            .collect();
        Request {
            t: Some(num(self.t)),
            robots: Some(robots),
            extra: Vec::new(),
        }
    }

    /// One mutation of a valid request.
    fn mutate(&mut self, rng: &mut Rng, mut q: Request) -> Request {
        let n = self.robots;
        // robot mutations need robots (an earlier mutation may have removed them)
        let has_robots = q.robots.as_ref().is_some_and(|r| r.len() == n);
        let choice = rng.below(14);
        let choice = if has_robots || matches!(choice, 6..=9) {
            choice
        } else {
            6 + rng.below(4)
        };
        match choice {
            12 | 13 => {
                // an extreme but finite value in a robot's field
                let r = &mut q.robots.as_mut().unwrap()[rng.below(n)];
                let k = rng.below(r.len());
                r[k].1 = rng
                    .pick(&[
                        "1e160", "-1e160", "1e308", "-1e308", "1e100", "-0.0", "5e-324",
                    ])
                    .to_string();
            }
            0..=2 => {
                // an extreme value in a robot's field
                let r = &mut q.robots.as_mut().unwrap()[rng.below(n)];
                let k = rng.below(r.len());
                r[k].1 = rng.pick(EXTREMES).to_string();
            }
            3 => {
                let r = &mut q.robots.as_mut().unwrap()[rng.below(n)];
                let k = rng.below(r.len());
                r.remove(k);
            }
            4 => {
                let r = &mut q.robots.as_mut().unwrap()[rng.below(n)];
                r.push((rng.pick(&["q", "x", "V", "u_ref"]).to_string(), "1".into()));
            }
            5 => {
                // another number of robots
                let robots = q.robots.as_mut().unwrap();
                match rng.below(3) {
                    0 => {
                        robots.pop();
                    }
                    1 => {
                        let copy = robots[0].clone();
                        for _ in 0..1 + rng.below(40) {
                            robots.push(copy.clone());
                        }
                    }
                    _ => robots.clear(),
                }
            }
            6 => {
                // a time that does not increase, or an extreme one
                let t = match rng.below(6) {
                    0 => num(self.t - 0.1),
                    1 => num(self.t - 0.1 + 0.1), // about the same time again
                    2 => "1e308".into(),
                    3 => "-1e308".into(),
                    4 => "-0.0".into(),
                    _ => rng.pick(EXTREMES).to_string(),
                };
                q.t = Some(t);
            }
            7 => {
                // a missing field
                if rng.below(2) == 0 {
                    q.t = None;
                } else {
                    q.robots = None;
                }
            }
            8 => {
                // an extra or repeated field
                let (k, v) = rng
                    .pick(&[
                        ("extra", "1"),
                        ("t", "0.5"),
                        ("robots", "[]"),
                        ("reset", "true"),
                        ("reset", "false"),
                    ])
                    .to_owned();
                q.extra.push((k.into(), v.into()));
            }
            9 => {
                // `robots` of another type
                q.robots = None;
                q.extra
                    .push(("robots".into(), rng.pick(EXTREMES).to_string()));
            }
            10 => {
                // the same robot twice: coincident robots
                let robots = q.robots.as_mut().unwrap();
                if robots.len() > 1 {
                    robots[1] = robots[0].clone();
                }
            }
            _ => {
                // all the positions far away (overflowing distances)
                for r in q.robots.as_mut().unwrap() {
                    for (k, v) in r.iter_mut() {
                        if k == "x" || k == "y" {
                            *v = rng
                                .pick(&["1e308", "-1e308", "1e160", "1e-320"])
                                .to_string();
                        }
                    }
                }
            }
        }
        q
    }

    /// One input line (without its line end) and what it must get.
    fn line(&mut self, kind: u8, rng: &mut Rng) -> (Vec<u8>, Expect) {
        match kind % 16 {
            0..=5 => (self.valid(rng).text().into_bytes(), Expect::Any),
            6..=8 => {
                let q = self.valid(rng);
                let t = q.t.clone();
                let q = self.mutate(rng, q);
                let mut q = if rng.below(4) == 0 {
                    self.mutate(rng, q)
                } else {
                    q
                };
                if q.t == t && rng.below(2) == 0 {
                    // a time ahead of the next valid requests': if this request is
                    // refused, they must still be accepted
                    q.t = Some(num(self.t + rng.range(0.0, 1.0)));
                }
                (q.text().into_bytes(), Expect::Any)
            }
            9 => (b"{\"reset\":true}".to_vec(), Expect::Reset),
            10 => {
                let line = *rng.pick(&[
                    "{\"reset\":false}",
                    "{\"reset\":1}",
                    "{\"reset\":true,\"t\":0.1}",
                    "{\"reset\":true,\"reset\":true}",
                    "[\"reset\"]",
                    "{\"reset\":null}",
                ]);
                (line.as_bytes().to_vec(), Expect::Error(""))
            }
            11 => {
                // invalid UTF-8 inside a valid request
                let mut bytes = self.valid(rng).text().into_bytes();
                let at = rng.below(bytes.len() + 1);
                const BAD: [&[u8]; 6] = [
                    &[0xff],
                    &[0xfe],
                    &[0xc0, 0x80],
                    &[0x80],
                    &[0xed, 0xa0, 0x80],
                    &[0xe2, 0x82],
                ];
                let bad = rng.pick(&BAD);
                bytes.splice(at..at, bad.iter().copied());
                (bytes, Expect::Error("UTF-8"))
            }
            12 => {
                // blank
                let line = *rng.pick(&["", " ", "\t", "   \t  ", "\r"]);
                (line.as_bytes().to_vec(), Expect::Blank)
            }
            13 => {
                // truncated or garbage
                let text = self.valid(rng).text();
                let cut = rng.below(text.len());
                let line = match rng.below(4) {
                    0 => text[..cut].to_string(),
                    1 => format!("{text} x"),
                    2 => format!("[{text}]"),
                    _ => rng
                        .pick(&[
                            "not json", "{", "}", "null", "42", "\"t\"", "{\"t\":}", "{,}",
                        ])
                        .to_string(),
                };
                let expect = if line.trim().is_empty() {
                    Expect::Blank
                } else {
                    Expect::Error("")
                };
                (line.into_bytes(), expect)
            }
            14 => {
                // deeply nested values
                let depth = 1 + rng.below(300);
                let line = format!(
                    "{{\"t\":{},\"robots\":{}{}}}",
                    num(self.t + 0.1),
                    "[".repeat(depth),
                    "]".repeat(depth)
                );
                (line.into_bytes(), Expect::Error(""))
            }
            _ => {
                // around the line limit: padded with blanks inside the object
                let text = self.valid(rng).text();
                if rng.below(8) != 0 {
                    // rare, they are large: mostly a valid request instead
                    return (text.into_bytes(), Expect::Any);
                }
                let over = rng.below(2) == 0;
                let target = if over {
                    MAX_LINE_BYTES + 1 + rng.below(3)
                } else {
                    MAX_LINE_BYTES
                };
                let pad = target - text.len();
                let line = format!("{{{}{}", " ".repeat(pad), &text[1..]);
                assert_eq!(line.len(), target);
                let expect = if over {
                    Expect::Error("longer than")
                } else {
                    Expect::Any
                };
                (line.into_bytes(), expect)
            }
        }
    }
}

fn run(control: &mut ScenarioLoop, input: &[u8]) -> Vec<String> {
    let mut out = Vec::new();
    serve(control, "fuzz", input, &mut out).expect("only I/O errors are returned");
    String::from_utf8(out)
        .expect("replies are UTF-8")
        .lines()
        .map(str::to_owned)
        .collect()
}

fn finite_numbers(v: &Value) -> Result<Vec<f64>, String> {
    v.as_array()
        .ok_or_else(|| format!("not an array: {v}"))?
        .iter()
        .map(|x| {
            x.as_f64()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("not a finite number: {x}"))
        })
        .collect()
}

/// Checks one session; `Err` describes the first property that fails.
fn check(
    scenario: usize,
    ops: &[(u8, u64)],
    crlf: bool,
    final_newline: bool,
) -> Result<(), String> {
    let sc = &scenarios()[scenario];
    let mut control = control_loop(sc).unwrap();
    let n = control.robots();
    let limits: Vec<CommandLimits> = control
        .controller()
        .fleet()
        .robots()
        .iter()
        .map(|r| *r.limits())
        .collect();
    let mut generator = Gen { t: -0.1, robots: n };
    let mut lines = Vec::new();
    for (i, &(kind, seed)) in ops.iter().enumerate() {
        let mut rng = Rng(seed ^ (i as u64) << 56);
        lines.push(generator.line(kind, &mut rng));
    }
    let mut input = Vec::new();
    for (i, (bytes, _)) in lines.iter().enumerate() {
        input.extend_from_slice(bytes);
        if i + 1 < lines.len() || final_newline {
            input.extend_from_slice(if crlf { b"\r\n" } else { b"\n" });
        }
    }
    let replies = run(&mut control, &input);
    let answered: Vec<(usize, &(Vec<u8>, Expect))> = lines
        .iter()
        .enumerate()
        .filter(|(_, (_, e))| *e != Expect::Blank)
        .map(|(i, l)| (i + 1, l))
        .collect();
    if replies.len() != 1 + answered.len() {
        return Err(format!(
            "{} replies for {} non-blank lines:\n{}",
            replies.len(),
            answered.len(),
            replies.join("\n")
        ));
    }
    let ready: Value = serde_json::from_str(&replies[0]).map_err(|e| e.to_string())?;
    if ready["ready"] != true || ready["robots"] != n {
        return Err(format!("ready line {ready}"));
    }
    // the accepted lines, for the reference run, and their replies
    let mut accepted: Vec<&[u8]> = Vec::new();
    let mut accepted_replies: Vec<(Value, &str)> = Vec::new();
    let mut previous: Option<(f64, Vec<(f64, f64)>)> = None;
    for ((number, (bytes, expect)), text) in answered.iter().zip(&replies[1..]) {
        let reply: Value =
            serde_json::from_str(text).map_err(|e| format!("reply {text:?}: {e}"))?;
        let shown = String::from_utf8_lossy(&bytes[..bytes.len().min(300)]).into_owned();
        if let Some(msg) = reply.get("error") {
            let msg = msg.as_str().ok_or(format!("error not a string: {reply}"))?;
            if reply["line"] != *number {
                return Err(format!("line {number}: error reply {reply}"));
            }
            if reply.get("commands").is_some() || msg.contains("robot 0") {
                return Err(format!("line {number}: {reply}"));
            }
            match expect {
                Expect::Error(w) if !msg.contains(w) => {
                    return Err(format!("line {number} {shown:?}: {msg:?} lacks {w:?}"));
                }
                Expect::Reset => return Err(format!("line {number}: reset refused: {msg}")),
                _ => {}
            }
            if !(reply["t"].is_null() || reply["t"].is_number()) {
                return Err(format!("line {number}: {reply}"));
            }
            continue;
        }
        if reply.get("reset").is_some() {
            if *expect != Expect::Reset
                || reply != serde_json::json!({"line": number, "reset": true})
            {
                return Err(format!("line {number} {shown:?}: {reply}"));
            }
            previous = None;
            accepted.push(bytes);
            accepted_replies.push((reply, text));
            continue;
        }
        // a command reply
        if matches!(expect, Expect::Error(_) | Expect::Reset) {
            return Err(format!("line {number} {shown:?} got commands: {reply}"));
        }
        let t = reply["t"]
            .as_f64()
            .filter(|t| t.is_finite())
            .ok_or(format!("line {number}: t in {reply}"))?;
        let commands = reply["commands"]
            .as_array()
            .ok_or(format!("line {number}: {reply}"))?;
        if commands.len() != n || reply["saturated"].as_array().map(Vec::len) != Some(n) {
            return Err(format!("line {number}: {reply}"));
        }
        let m = control.components().len();
        for key in ["z", "z_des"] {
            if finite_numbers(&reply[key])
                .map_err(|e| format!("line {number} {key}: {e}"))?
                .len()
                != m
            {
                return Err(format!("line {number}: {key} in {reply}"));
            }
        }
        let mut now = Vec::new();
        for (i, c) in commands.iter().enumerate() {
            let get = |k: &str| {
                c[k].as_f64()
                    .filter(|x| x.is_finite())
                    .ok_or(format!("line {number}: robots[{i}].{k} in {reply}"))
            };
            let (u, w) = (get("u_ref")?, get("w_ref")?);
            let l = &limits[i];
            if u.abs() > l.u_max || w.abs() > l.w_max {
                return Err(format!("line {number}: speed limits broken: {reply}"));
            }
            if c.get("v_ref").is_some() && get("v_ref")?.abs() > l.v_max {
                return Err(format!("line {number}: v limit broken: {reply}"));
            }
            if let Some((t0, prev)) = &previous {
                let elapsed = t - t0;
                let (pu, pw) = prev[i];
                for (x, p, rate) in [(u, pu, l.du_max), (w, pw, l.dw_max)] {
                    if let Some(rate) = rate {
                        let s = rate * elapsed;
                        if (x - p).abs() > s + 1e-12 * (1.0 + p.abs() + s) {
                            return Err(format!(
                                "line {number}: rate limit broken ({p} -> {x} in {elapsed} s): {reply}"
                            ));
                        }
                    }
                }
            }
            now.push((u, w));
        }
        previous = Some((t, now));
        accepted.push(bytes);
        accepted_replies.push((reply, text));
    }
    // removing any one refused line changes no reply after it (the line numbers aside)
    let key = |text: &str| -> String {
        match text.strip_prefix("{\"line\":") {
            Some(rest) => rest[rest.find(',').unwrap_or(rest.len())..].to_owned(),
            None => text.to_owned(),
        }
    };
    let mut reply_of = vec![None; lines.len()];
    for ((number, _), text) in answered.iter().zip(&replies[1..]) {
        reply_of[number - 1] = Some(text.as_str());
    }
    for (k, reply) in reply_of.iter().enumerate() {
        if !reply.is_some_and(|r| r.contains("\"error\":")) {
            continue;
        }
        let mut without = Vec::new();
        for (i, (bytes, _)) in lines.iter().enumerate() {
            if i != k {
                without.extend_from_slice(bytes);
                without.push(b'\n');
            }
        }
        let mut fresh = control_loop(sc).unwrap();
        let got = run(&mut fresh, &without);
        let want: Vec<String> = reply_of
            .iter()
            .enumerate()
            .filter(|(i, r)| *i != k && r.is_some())
            .map(|(_, r)| key(r.unwrap()))
            .collect();
        let got: Vec<String> = got[1..].iter().map(|r| key(r)).collect();
        if got != want {
            let first = got.iter().zip(&want).position(|(a, b)| a != b);
            return Err(format!(
                "without the refused line {}, the replies differ (first at reply {first:?}):\n{}\nvs\n{}",
                k + 1,
                got.join("\n"),
                want.join("\n")
            ));
        }
    }
    // the reference: a fresh loop fed only the accepted lines
    let mut reference_input = Vec::new();
    for bytes in &accepted {
        reference_input.extend_from_slice(bytes);
        reference_input.push(b'\n');
    }
    let mut fresh = control_loop(sc).unwrap();
    let reference = run(&mut fresh, &reference_input);
    if reference.len() != 1 + accepted.len() {
        return Err(format!("reference: {} replies", reference.len()));
    }
    for (k, (text, (got, got_text))) in reference[1..].iter().zip(&accepted_replies).enumerate() {
        let want: Value = serde_json::from_str(text).unwrap();
        let same = if got.get("reset").is_some() {
            want.get("reset") == Some(&Value::Bool(true))
        } else {
            // byte for byte: the same numbers, bit for bit
            want.get("error").is_none() && text == got_text
        };
        if !same {
            return Err(format!(
                "accepted request {k}: the session gave\n{got}\na loop that saw only the accepted requests gives\n{want}"
            ));
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: cases(),
        max_shrink_iters: 2000,
        ..ProptestConfig::default()
    })]

    #[test]
    fn control_protocol_sessions(
        scenario in 0usize..2,
        ops in prop::collection::vec((any::<u8>(), any::<u64>()), 1..40),
        crlf in prop::bool::weighted(0.2),
        final_newline in prop::bool::weighted(0.8),
    ) {
        if let Err(e) = check(scenario, &ops, crlf, final_newline) {
            return Err(TestCaseError::fail(e));
        }
    }
}

/// The generator reaches deep: over a fixed sample of sessions, requests are accepted,
/// refused for each of the protocol's reasons, and rate limits and resets happen.
#[test]
fn the_generator_covers_the_protocol() {
    let mut seen = std::collections::BTreeMap::<&str, usize>::new();
    let keys = [
        ("commands", "\"commands\""),
        ("reset", "\"reset\":true"),
        ("UTF-8", "UTF-8"),
        ("longer than", "longer than"),
        ("not finite", "not finite"),
        ("does not increase", "does not increase"),
        ("entries", "entries, the formation has"),
        ("malformed", "malformed JSON"),
        ("missing", "missing field"),
        ("unknown", "unknown field"),
        ("outside its domain", "outside its domain"),
        ("saturated", "true]"),
    ];
    let mut rng = Rng(7);
    for case in 0..300 {
        let scenario = case % 2;
        let sc = &scenarios()[scenario];
        let mut control = control_loop(sc).unwrap();
        let mut generator = Gen {
            t: -0.1,
            robots: control.robots(),
        };
        let mut input = Vec::new();
        for _ in 0..30 {
            let kind = rng.next() as u8;
            let mut r = Rng(rng.next());
            input.extend(generator.line(kind, &mut r).0);
            input.push(b'\n');
        }
        for reply in run(&mut control, &input) {
            for (name, needle) in keys {
                if reply.contains(needle) {
                    *seen.entry(name).or_default() += 1;
                }
            }
        }
    }
    eprintln!("replies seen: {seen:?}");
    for (name, _) in keys {
        assert!(
            seen.get(name).copied().unwrap_or(0) > 0,
            "never saw {name}: {seen:?}"
        );
    }
}
