//! `formation control FILE` driven as a subprocess with a scripted session:
//! every line gets one reply, malformed lines get an error line naming the problem and
//! the loop goes on, commands equal the library's, and end of input ends it cleanly.

mod common;

use common::{bin, root, tmp};
use formation_core::Telemetry;
use formation_scenario::Scenario;
use formation_scenario::control::control_loop;
use serde_json::Value;
use std::io::Write;
use std::process::Stdio;

/// A line of the script and its expected reply: None = commands, Some(words) = an
/// error line containing them.
type Step = (String, Option<&'static [&'static str]>);

fn robot(x: f64, y: f64, psi: f64, u: f64, w: f64) -> String {
    format!(r#"{{"x":{x},"y":{y},"psi":{psi},"u":{u},"w":{w}}}"#)
}

fn request(t: f64, robots: &[String]) -> String {
    format!(r#"{{"t":{t},"robots":[{}]}}"#, robots.join(","))
}

fn session(input: &str, scenario: &std::path::Path) -> (Option<i32>, Vec<Value>, String) {
    session_bytes(input.as_bytes(), scenario)
}

#[test]
fn scripted_session_matches_the_library() {
    let r1 = robot(0.0, -0.3, 0.0, 0.0, 0.0);
    let r2 = robot(-1.0, 1.5, 0.0, 0.0, 0.0);
    let m1 = robot(0.02, -0.29, 0.05, 0.1, 0.2);
    let m2 = robot(-0.97, 1.49, 0.03, 0.3, 0.4);
    // (line, expected reply: None = commands, Some(words) = error containing them)
    let script: Vec<Step> = vec![
        (request(0.0, &[r1.clone(), r2.clone()]), None),
        ("not json".into(), Some(&["malformed JSON", "column"])),
        (request(0.1, &[m1.clone(), m2.clone()]), None),
        (request(0.2, std::slice::from_ref(&m1)), Some(&["1 entries", "2 robots"])),
        ("".into(), None), // blank: ignored, no reply
        (
            r#"{"t":0.2,"robots":[{"x":0,"y":0,"psi":0,"u":0},{"x":1,"y":1,"psi":0,"u":0,"w":0}]}"#.into(),
            Some(&["robots[0]", "missing field `w`"]),
        ),
        (request(0.1, &[m1.clone(), m2.clone()]), Some(&["does not increase"])),
        (request(0.3, &[m1.clone(), m1.clone()]), Some(&["coincide"])),
        (request(0.4, &[m1.clone(), m2.clone()]), None),
        (
            r#"{"t":0.5,"robots":[{"x":"a","y":0,"psi":0,"u":0,"w":0},{"x":1,"y":1,"psi":0,"u":0,"w":0}]}"#.into(),
            Some(&["robots[0]", "invalid type"]),
        ),
        ("[1, 2]".into(), Some(&["expected a JSON object"])),
        (r#"{"t":0.6,"robots":[],"extra":1}"#.into(), Some(&["unknown field `extra`"])),
        (r#"{"t":1e400,"robots":[]}"#.into(), Some(&["malformed JSON"])),
        (r#"{"robots":[]}"#.into(), Some(&["missing field `t`"])),
        (request(0.7, &[r1.clone(), m2.clone()]), None),
    ];
    let input: String = script.iter().map(|(l, _)| format!("{l}\n")).collect();
    let scenario = root().join("scenarios/paper.ron");
    let (code, replies, stderr) = session(&input, &scenario);
    assert_eq!(code, Some(0), "{stderr}");
    let ready = &replies[0];
    assert_eq!(ready["ready"], true);
    assert_eq!(ready["robots"], 2);
    assert_eq!(
        ready["states"],
        serde_json::json!(["d12", "x1", "y1", "theta_c"])
    );
    assert_eq!(ready["units"], serde_json::json!(["m", "m", "m", "rad"]));
    let answered: Vec<(usize, &Step)> = script
        .iter()
        .enumerate()
        .filter(|(_, (l, _))| !l.trim().is_empty())
        .map(|(i, s)| (i + 1, s))
        .collect();
    assert_eq!(
        replies.len(),
        1 + answered.len(),
        "one reply per non-blank line"
    );

    // the library, fed the same periods
    let mut lib = control_loop(&Scenario::paper()).unwrap();
    let mut commands = 0;
    for ((line_no, (line, expect)), reply) in answered.iter().zip(&replies[1..]) {
        let parsed: Option<(f64, Vec<Telemetry>)> =
            serde_json::from_str::<Value>(line).ok().and_then(|v| {
                let t = v.get("t")?.as_f64()?;
                let robots = v.get("robots")?.as_array()?;
                let tel: Option<Vec<Telemetry>> = robots
                    .iter()
                    .map(|r| {
                        Some(Telemetry {
                            x: r.get("x")?.as_f64()?,
                            y: r.get("y")?.as_f64()?,
                            psi: r.get("psi")?.as_f64()?,
                            u: r.get("u")?.as_f64()?,
                            w: r.get("w")?.as_f64()?,
                            v: r.get("v").map_or(Some(0.0), Value::as_f64)?,
                        })
                    })
                    .collect();
                (v.as_object()?.len() == 2).then_some(())?;
                Some((t, tel?))
            });
        match expect {
            None => {
                let (t, tel) = parsed.expect("a valid line");
                let cmds = lib.update(t, &tel).unwrap().to_vec();
                assert!(reply.get("error").is_none(), "line {line_no}: {reply}");
                assert_eq!(reply["t"].as_f64().unwrap(), t);
                let got = reply["commands"].as_array().unwrap();
                assert_eq!(got.len(), 2);
                for (g, c) in got.iter().zip(&cmds) {
                    let (u, w) = (g["u_ref"].as_f64().unwrap(), g["w_ref"].as_f64().unwrap());
                    assert!(
                        (u - c.u_ref).abs() < 1e-12 && (w - c.w_ref).abs() < 1e-12,
                        "line {line_no}"
                    );
                }
                let sat: Vec<bool> = reply["saturated"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|b| b.as_bool().unwrap())
                    .collect();
                assert_eq!(sat, lib.saturated());
                for (key, lib_z) in [("z", lib.z1()), ("z_des", lib.z1_desired())] {
                    let z: Vec<f64> = reply[key]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_f64().unwrap())
                        .collect();
                    for (a, b) in z.iter().zip(lib_z) {
                        assert!((a - b).abs() < 1e-12, "line {line_no} {key}");
                    }
                }
                commands += 1;
            }
            Some(words) => {
                if let Some((t, tel)) = parsed {
                    // well-formed but refused: the library refuses it too
                    assert!(lib.update(t, &tel).is_err(), "line {line_no}");
                }
                let msg = reply["error"]
                    .as_str()
                    .unwrap_or_else(|| panic!("line {line_no}: {reply}"));
                assert_eq!(
                    reply["line"].as_u64().unwrap() as usize,
                    *line_no,
                    "{reply}"
                );
                for w in *words {
                    assert!(msg.contains(w), "line {line_no}: {msg:?} lacks {w:?}");
                }
                assert!(reply.get("commands").is_none());
            }
        }
    }
    assert_eq!(commands, 4);
    // the error line for a refused period carries its time
    assert_eq!(replies[4]["t"].as_f64(), Some(0.2));
    assert!(replies[2]["t"].is_null());
}

#[test]
fn end_of_input_ends_cleanly_and_bad_scenarios_exit_2() {
    let scenario = root().join("scenarios/paper.ron");
    let (code, replies, _) = session("", &scenario);
    assert_eq!(code, Some(0));
    assert_eq!(replies.len(), 1, "only the ready line");
    // no trailing newline on the last request is fine too
    let r = robot(0.0, -0.3, 0.0, 0.0, 0.0);
    let q = robot(-1.0, 1.5, 0.0, 0.0, 0.0);
    let (code, replies, _) = session(&request(0.0, &[r, q]), &scenario);
    assert_eq!(code, Some(0));
    assert_eq!(replies.len(), 2);
    assert!(replies[1]["commands"].is_array());

    let dir = tmp("bad-scenario");
    let bad = dir.join("bad.ron");
    std::fs::write(&bad, "Scenario(name: \"x\",\n  robots: [],\n  oops)").unwrap();
    let (code, replies, stderr) = session("", &bad);
    assert_eq!(code, Some(2));
    assert!(replies.is_empty());
    assert!(stderr.contains("bad.ron:3:"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// An omnidirectional robot gets `v_ref` and reports `v`; the unicycle gets neither, and
/// its replies are what the library computes from the same telemetry.
#[test]
fn lateral_velocity_in_and_out() {
    let sc_path = root().join("scenarios/mixed.ron");
    let sc = Scenario::load(&sc_path).unwrap();
    let pioneer = robot(0.0, -0.3, 0.1, 0.2, 0.1);
    let omni = |v: f64| format!(r#"{{"x":-1.0,"y":1.5,"psi":0.2,"u":0.3,"w":0.1,"v":{v}}}"#);
    let input = [
        request(0.0, &[pioneer.clone(), omni(0.0)]),
        request(0.1, &[pioneer.clone(), omni(0.25)]),
    ]
    .join("\n")
        + "\n";
    let (code, lines, stderr) = session(&input, &sc_path);
    assert_eq!(code, Some(0), "{stderr}");
    let mut control = control_loop(&sc).unwrap();
    for (k, (t, v)) in [(0.0, 0.0), (0.1, 0.25)].into_iter().enumerate() {
        let reply = &lines[k + 1];
        let cmds = reply["commands"].as_array().unwrap();
        assert!(cmds[0].get("v_ref").is_none(), "{reply}");
        let tel = [
            Telemetry {
                x: 0.0,
                y: -0.3,
                psi: 0.1,
                u: 0.2,
                w: 0.1,
                v: 0.0,
            },
            Telemetry {
                x: -1.0,
                y: 1.5,
                psi: 0.2,
                u: 0.3,
                w: 0.1,
                v,
            },
        ];
        let want = control.update(t, &tel).unwrap().to_vec();
        for (c, w) in cmds.iter().zip(&want) {
            assert!(
                (c["u_ref"].as_f64().unwrap() - w.u_ref).abs() < 1e-12,
                "{reply}"
            );
            assert!(
                (c["w_ref"].as_f64().unwrap() - w.w_ref).abs() < 1e-12,
                "{reply}"
            );
        }
        // v_ref = v + τ_v v̇ depends on the measured v: equal only if v got through
        let v_ref = cmds[1]["v_ref"].as_f64().unwrap();
        assert!((v_ref - want[1].v_ref).abs() < 1e-12, "{reply}");
    }
}

/// Runs `formation control` on raw bytes (which need not be UTF-8).
fn session_bytes(input: &[u8], scenario: &std::path::Path) -> (Option<i32>, Vec<Value>, String) {
    let s = common::control_session(input, scenario);
    (s.code, s.replies, s.stderr)
}

fn commands_of(reply: &Value) -> Vec<(f64, f64)> {
    reply["commands"]
        .as_array()
        .unwrap_or_else(|| panic!("not a command reply: {reply}"))
        .iter()
        .map(|c| (c["u_ref"].as_f64().unwrap(), c["w_ref"].as_f64().unwrap()))
        .collect()
}

fn error_of(reply: &Value) -> &str {
    reply["error"]
        .as_str()
        .unwrap_or_else(|| panic!("not an error reply: {reply}"))
}

/// A line with a byte that is not UTF-8 gets an error reply naming the line, and the
/// loop goes on (before, it ended `formation control` with exit status 1).
#[test]
fn a_non_utf8_line_gets_an_error_and_the_loop_goes_on() {
    let (r1, r2) = (
        robot(0.0, -0.3, 0.0, 0.0, 0.0),
        robot(-1.0, 1.5, 0.0, 0.0, 0.0),
    );
    let mut input = Vec::new();
    input.extend_from_slice(request(0.0, &[r1.clone(), r2.clone()]).as_bytes());
    input.extend_from_slice(b"\n{\"t\":0.1,\"robots\":[\xff\xfe]}\n");
    input.extend_from_slice(request(0.2, &[r1, r2]).as_bytes());
    input.push(b'\n');
    let (code, replies, stderr) = session_bytes(&input, &root().join("scenarios/paper.ron"));
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(replies.len(), 4, "{replies:?}");
    assert_eq!(replies[2]["line"], 2);
    let msg = error_of(&replies[2]);
    assert!(msg.contains("UTF-8") && msg.contains("column 20"), "{msg}");
    assert_eq!(commands_of(&replies[3]).len(), 2);
}

/// A line longer than `MAX_LINE_BYTES` is answered with an error naming the limit and
/// skipped, even when it is otherwise a valid request (padded with blanks); the next
/// line is served.
#[test]
fn an_overlong_line_gets_an_error_and_is_skipped() {
    use formation_scenario::control::MAX_LINE_BYTES;
    let (r1, r2) = (
        robot(0.0, -0.3, 0.0, 0.0, 0.0),
        robot(-1.0, 1.5, 0.0, 0.0, 0.0),
    );
    let good = request(0.0, &[r1.clone(), r2.clone()]);
    let padded = format!("{}{}{}", &good[..1], " ".repeat(MAX_LINE_BYTES), &good[1..]);
    // at the limit exactly, the line is served
    let at_limit = format!(
        "{}{}{}",
        &good[..1],
        " ".repeat(MAX_LINE_BYTES - good.len()),
        &good[1..]
    );
    assert_eq!(at_limit.len(), MAX_LINE_BYTES);
    let input = format!("{padded}\n{}\n{at_limit}\r\n", request(0.1, &[r1, r2]));
    let (code, replies, stderr) =
        session_bytes(input.as_bytes(), &root().join("scenarios/paper.ron"));
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(replies.len(), 4, "{replies:?}");
    assert_eq!(replies[1]["line"], 1);
    let msg = error_of(&replies[1]);
    assert!(
        msg.contains("longer than") && msg.contains(&MAX_LINE_BYTES.to_string()),
        "{msg}"
    );
    assert_eq!(replies[2]["t"], 0.1);
    assert_eq!(commands_of(&replies[2]).len(), 2);
    // t = 0 after t = 0.1: refused for its time, so it was read whole
    assert_eq!(replies[3]["line"], 3);
    assert!(
        error_of(&replies[3]).contains("does not increase"),
        "{}",
        replies[3]
    );
}

/// `{"reset": true}` forgets the previous commands and times: one request at
/// t = 1e308 no longer blocks the loop for good.
#[test]
fn a_reset_request_recovers_from_a_huge_time() {
    let (r1, r2) = (
        robot(0.0, -0.3, 0.0, 0.0, 0.0),
        robot(-1.0, 1.5, 0.0, 0.0, 0.0),
    );
    let m = [
        robot(0.02, -0.29, 0.05, 0.1, 0.2),
        robot(-0.97, 1.49, 0.03, 0.3, 0.4),
    ];
    let input = [
        request(0.0, &[r1.clone(), r2.clone()]),
        request(1e308, &[r1.clone(), r2.clone()]),
        request(0.1, &m),
        r#"{"reset":true}"#.into(),
        request(0.1, &m),
        r#"{"reset":false}"#.into(),
        r#"{"reset":true,"t":0.2}"#.into(),
    ]
    .join("\n")
        + "\n";
    let sc_path = root().join("scenarios/mixed.ron");
    let (code, replies, stderr) = session(&input, &sc_path);
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(replies.len(), 8, "{replies:?}");
    assert!(replies[2]["commands"].is_array(), "{}", replies[2]);
    assert!(error_of(&replies[3]).contains("does not increase"));
    assert!(error_of(&replies[3]).contains("reset"), "{}", replies[3]);
    assert_eq!(replies[4], serde_json::json!({"line": 4, "reset": true}));
    // after the reset, t = 0.1 is the first period of a fresh loop
    let sc = Scenario::load(&sc_path).unwrap();
    let mut fresh = control_loop(&sc).unwrap();
    let tel = |x: f64, y: f64, psi: f64, u: f64, w: f64| Telemetry {
        x,
        y,
        psi,
        u,
        w,
        v: 0.0,
    };
    let want = fresh
        .update(
            0.1,
            &[
                tel(0.02, -0.29, 0.05, 0.1, 0.2),
                tel(-0.97, 1.49, 0.03, 0.3, 0.4),
            ],
        )
        .unwrap()
        .to_vec();
    let got = commands_of(&replies[5]);
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(*g, (w.u_ref, w.w_ref));
    }
    assert!(
        error_of(&replies[6]).contains("`reset` must be true"),
        "{}",
        replies[6]
    );
    assert!(error_of(&replies[7]).contains("only"), "{}", replies[7]);
}

/// In a scenario with rate limits, a request whose command is not finite (ω = 1e160)
/// gets an error reply naming the robot as `robots[i]`, and the next valid request gets
/// exactly the commands it would have got without it (before, the next request panicked
/// and ended the loop with exit status 101).
#[test]
fn a_non_finite_command_is_refused_and_the_next_request_is_unaffected() {
    let sc_path = root().join("scenarios/mixed.ron");
    let p0 = robot(0.0, -0.3, 0.1, 0.2, 0.1);
    let o0 = r#"{"x":-1.0,"y":1.5,"psi":0.2,"u":0.3,"w":0.1,"v":0.1}"#.to_string();
    let p1 = robot(0.05, -0.28, 0.2, 0.5, -0.6);
    let o1 = r#"{"x":-0.95,"y":1.45,"psi":0.1,"u":-0.2,"w":0.4,"v":-0.3}"#.to_string();
    let bad = robot(0.05, -0.28, 0.2, 0.5, 1e160);
    let input = [
        request(0.0, &[p0.clone(), o0.clone()]),
        request(0.1, &[bad, o1.clone()]),
        request(0.2, &[p1.clone(), o1.clone()]),
    ]
    .join("\n")
        + "\n";
    let (code, replies, stderr) = session(&input, &sc_path);
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(replies.len(), 4);
    let msg = error_of(&replies[2]);
    assert!(
        msg.contains("robots[0]") && msg.contains("not finite"),
        "{msg}"
    );
    assert!(!msg.contains("robot 0"), "{msg}");
    assert_eq!(replies[2]["t"], 0.1);
    // the reference: the library fed only the accepted requests
    let sc = Scenario::load(&sc_path).unwrap();
    let mut lib = control_loop(&sc).unwrap();
    let tel = |x, y, psi, u, w, v| Telemetry { x, y, psi, u, w, v };
    lib.update(
        0.0,
        &[
            tel(0.0, -0.3, 0.1, 0.2, 0.1, 0.0),
            tel(-1.0, 1.5, 0.2, 0.3, 0.1, 0.1),
        ],
    )
    .unwrap();
    let want = lib
        .update(
            0.2,
            &[
                tel(0.05, -0.28, 0.2, 0.5, -0.6, 0.0),
                tel(-0.95, 1.45, 0.1, -0.2, 0.4, -0.3),
            ],
        )
        .unwrap()
        .to_vec();
    assert!(lib.saturated()[0], "robot 1's rate limit is exercised");
    let got = commands_of(&replies[3]);
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(*g, (w.u_ref, w.w_ref));
    }
}

/// A closed standard output (the robot stack went away) ends the command quietly with
/// exit status 1, never a panic (101) and never 0.
#[test]
fn a_closed_stdout_ends_quietly_with_status_1() {
    let mut child = bin()
        .arg("control")
        .arg(root().join("scenarios/paper.ron"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let r = [
        robot(0.0, -0.3, 0.0, 0.0, 0.0),
        robot(-1.0, 1.5, 0.0, 0.0, 0.0),
    ];
    let mut stdin = child.stdin.take().unwrap();
    // Requests until the command ends (our write then fails). Not a fixed few: a child
    // that another test thread spawns at the same moment may hold a copy of the read end
    // for a while, and writes into the pipe succeed until it lets go.
    for k in 0..1_000_000 {
        if writeln!(stdin, "{}", request(k as f64 * 0.1, &r)).is_err() {
            break;
        }
    }
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(String::from_utf8_lossy(&out.stderr), "", "quietly");
}

/// A standard output that cannot be written for another reason (a full disk) ends the
/// command with exit status 1 and says so on stderr.
#[test]
fn a_full_stdout_is_exit_1_with_a_message() {
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
        return; // no /dev/full on this system
    };
    let out = bin()
        .arg("control")
        .arg(root().join("scenarios/paper.ron"))
        .stdin(Stdio::null())
        .stdout(full)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.starts_with("error: writing a reply"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}
