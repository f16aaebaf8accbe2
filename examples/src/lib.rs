#![doc = include_str!("../README.md")]
#![warn(missing_docs)]
// Domain checks are written `!(d >= MIN)` on purpose: they reject NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod separation;
pub mod spec;
pub mod triangle;
pub mod wheel;

pub use separation::SeparationFilter;
pub use spec::{SeparationSpec, TriangleSpec, WheelSpec};
pub use triangle::Triangle;
pub use wheel::{WheelUnicycle, Wheels};

use formation_scenario::plugin::Plugin;
use formation_scenario::safety::FilterSpec;
use formation_scenario::scenario::{ModelSpec, Scenario};
use formations::FormationSpec;

/// A scenario file of the CLI's format (every field, check and output of `formation run`)
/// whose formation is the triangle and whose robots are built-in models: read it with
/// [`Scenario::read`], run it with [`formation_scenario::run::run_scenario`].
pub type TriangleScenario = Scenario<TriangleSpec>;

/// What `formation-example` reads: any built-in formation or the triangle, any built-in
/// robot model or the wheel-speed unicycle, any built-in safety filter or the separation
/// filter, in one file.
pub type ExampleScenario = Scenario<
    Plugin<FormationSpec, TriangleSpec>,
    Plugin<ModelSpec, WheelSpec>,
    Plugin<FilterSpec, SeparationSpec>,
>;
