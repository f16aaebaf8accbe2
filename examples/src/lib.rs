#![doc = include_str!("../README.md")]
#![warn(missing_docs)]
// Domain checks are written `!(d >= MIN)` on purpose: they reject NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod triangle;

pub use triangle::Triangle;

use formation_core::{ParameterError, error::require_finite};
use formation_scenario::scenario::{FormationSource, Scenario};
use serde::{Deserialize, Serialize};

/// `formation: Triangle(zeta: …)` in a scenario file: what a scenario needs to know of
/// the user's formation (its values' checks and how to build the map).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum TriangleSpec {
    /// The [`Triangle`] with heading branch start ζ \[rad\].
    Triangle {
        /// ζ \[rad\], default 0.
        #[serde(default)]
        zeta: f64,
    },
}

impl FormationSource for TriangleSpec {
    type Map = Triangle;
    fn validate(&self) -> Result<(), ParameterError> {
        let Self::Triangle { zeta } = *self;
        require_finite("formation.zeta", zeta)
    }
    fn build(&self) -> Triangle {
        let Self::Triangle { zeta } = *self;
        Triangle { zeta }
    }
}

/// A scenario file of the CLI's format (every field, check and output of `formation run`)
/// whose formation is the triangle: read it with [`Scenario::read`], run it with
/// [`formation_scenario::run::run_scenario`].
pub type TriangleScenario = Scenario<TriangleSpec>;
