//! The example session of the guide's control chapter (`docs/guide/src/control.md`) is
//! replayed through the protocol: every `>` line is sent, every `<` line must be the
//! reply, byte for byte. The guide therefore shows what `formation control` prints.

use formation_scenario::Scenario;
use formation_scenario::control::{control_loop, serve};

#[test]
fn the_guides_control_session_is_what_the_bridge_prints() {
    let chapter = include_str!("../../docs/guide/src/control.md");
    let start = chapter
        .find("$ formation control scenarios/paper.ron")
        .expect("the session block");
    let block = &chapter[start..chapter[start..].find("```").map(|e| start + e).unwrap()];
    let mut input = String::new();
    let mut expected = Vec::new();
    for line in block.lines().skip(1) {
        if let Some(l) = line.strip_prefix("> ") {
            input.push_str(l);
            input.push('\n');
        } else if let Some(l) = line.strip_prefix("< ") {
            expected.push(l.to_string());
        }
    }
    assert!(expected.len() >= 8, "the session has its replies");
    let scenario = Scenario::paper();
    let mut control = control_loop(&scenario).unwrap();
    let mut out = Vec::new();
    serve(&mut control, &scenario.name, input.as_bytes(), &mut out).unwrap();
    let got: Vec<String> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect();
    assert_eq!(got, expected);
}
