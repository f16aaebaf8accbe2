//! `formation control FILE` driven as a subprocess with a scripted session (issue 6):
//! every line gets one reply, malformed lines get an error line naming the problem and
//! the loop goes on, commands equal the library's, and end of input ends it cleanly.

mod common6;

use common6::{formation_exe, root};
use formation_cli::Scenario;
use formation_cli::control::control_loop;
use formation_core::Telemetry;
use serde_json::Value;
use std::io::Write;
use std::process::{Command, Stdio};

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
    let mut child = Command::new(formation_exe())
        .arg("control")
        .arg(scenario)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8(out.stdout).unwrap();
    let lines = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("reply {l:?}: {e}")))
        .collect();
    (
        out.status.code(),
        lines,
        String::from_utf8_lossy(&out.stderr).into(),
    )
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

    let dir = common6::scratch("bad-scenario");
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
