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
