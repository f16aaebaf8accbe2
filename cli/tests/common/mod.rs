//! Helpers shared by the `formation` binary's tests: the binary, scratch folders, the
//! workspace's files, a success check that shows stderr, and readers of the outputs.
#![allow(dead_code)]

pub mod outputs;

use std::path::PathBuf;
use std::process::{Command, Output};

/// The path of the `formation` binary of this build (built by cargo for these tests).
pub fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_formation")
}

/// The `formation` binary of this build.
pub fn bin() -> Command {
    Command::new(exe())
}

/// The workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// A fresh scratch folder, unique to this test binary, `name` and process.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "formation-{}-{name}-{}",
        env!("CARGO_CRATE_NAME"),
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `scenarios/NAME` of the workspace.
pub fn scenario(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios")).join(name)
}

/// Fails the test with the command's stderr unless it succeeded.
#[track_caller]
pub fn assert_ok(out: &Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// What one `formation control` session gave back.
pub struct ControlSession {
    /// The exit status.
    pub code: Option<i32>,
    /// Every line of standard output, parsed as JSON (the ready line first).
    pub replies: Vec<serde_json::Value>,
    /// Standard error.
    pub stderr: String,
    /// Whether all of the input was written (a session may end before reading it all).
    pub written: std::io::Result<()>,
}

/// Runs `formation control scenario` on raw `input` bytes (which need not be UTF-8),
/// writing them from another thread while the replies are read.
pub fn control_session(input: &[u8], scenario: &std::path::Path) -> ControlSession {
    use std::io::Write as _;
    use std::process::Stdio;
    let mut child = bin()
        .arg("control")
        .arg(scenario)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let input = input.to_vec();
    let writer = std::thread::spawn(move || stdin.write_all(&input));
    let out = child.wait_with_output().unwrap();
    let written = writer.join().unwrap();
    let replies = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("reply {l:?}: {e}")))
        .collect();
    ControlSession {
        code: out.status.code(),
        replies,
        stderr: String::from_utf8_lossy(&out.stderr).into(),
        written,
    }
}
