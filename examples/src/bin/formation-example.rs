//! `formation-example`: the `formation` program, every command of it, for scenarios
//! whose formation is a built-in one or the triangle, whose robots are built-in models
//! or wheel-speed unicycles, and whose safety filter is a built-in one or the separation
//! filter.

use formation_examples::{SeparationSpec, TriangleSpec, WheelSpec};
use std::process::ExitCode;

fn main() -> ExitCode {
    formation_cli::main_with_filter::<TriangleSpec, WheelSpec, SeparationSpec>()
}
