//! `formation`: simulate centralized formation control of mobile robots
//! (De La Cruz & Carelli). Run with no arguments for the paper's experiment.
//!
//! The whole program is [`formation_cli::main`]; a crate with its own formations and
//! robot models builds the same program for them with [`formation_cli::main_with`].

use std::process::ExitCode;

fn main() -> ExitCode {
    formation_cli::main()
}
