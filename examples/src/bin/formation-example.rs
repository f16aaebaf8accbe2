//! `formation-example`: the `formation` program, every command of it, for scenarios
//! whose formation is a built-in one or the triangle and whose robots are built-in models
//! or wheel-speed unicycles.

use formation_examples::{TriangleSpec, WheelSpec};
use std::process::ExitCode;

fn main() -> ExitCode {
    formation_cli::main_with::<TriangleSpec, WheelSpec>()
}
