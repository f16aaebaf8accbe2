//! Published parameter sets θ₁..θ₆ of model (7), as data with units and sources.
//!
//! Units: θ₁ \[s\], θ₂ \[s\], θ₃ [s·m/rad²], θ₄ [–], θ₅ [s/m], θ₆ [–].
//!
//! # References
//! - De La Cruz & Carelli (2006), Section V: the Pioneer 3-DX with omnidirectional camera.
//! - F. N. Martins, "Velocity-based dynamic model and adaptive controller for
//!   differential steered mobile robot", MATLAB Central File Exchange no. 44850 (2017),
//!   building on De La Cruz & Carelli, Robotica 26 (2008), and Martins et al.,
//!   J. Intell. Robot. Syst. (2017), doi 10.1007/s10846-016-0381-9: all other sets.

use crate::unicycle::{Theta, Unicycle};
use formation_core::{CommandLimits, ParameterError};

/// A named, published parameter set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Preset {
    /// Name used in scenario files (`preset: "pioneer3dx-camera"`).
    pub name: &'static str,
    /// What robot it is.
    pub description: &'static str,
    /// θ₁..θ₆.
    pub theta: Theta,
    /// Where the numbers come from.
    pub source: &'static str,
    /// Command limits commonly used for this robot (unbounded where none are published:
    /// the Pioneer 3-DX limits of `robot-parameters.md` are given only for the 3-DX
    /// presets, not for the Pioneer 2, the wheelchair or the Khepera III).
    pub limits: CommandLimits,
}

impl Preset {
    /// A [`Unicycle`] with this θ, offset `a` \[m\] and the preset's limits.
    ///
    /// # Errors
    /// `a = 0` or non-finite.
    pub fn robot(&self, a: f64) -> Result<Unicycle, ParameterError> {
        Ok(Unicycle::new(self.theta, a, self.limits)?.named(self.name))
    }
}

const PAPER: &str = "De La Cruz & Carelli (2006), Section V";
const MARTINS: &str = "F. N. Martins, MATLAB Central File Exchange no. 44850 (2017)";

/// Pioneer 3-DX limits: |u_ref| ≤ 0.75 m/s, |ω_ref| ≤ 1.745 rad/s,
/// |u̇| ≤ 0.3 m/s², |ω̇| ≤ 1.745 rad/s².
pub const PIONEER_LIMITS: CommandLimits = CommandLimits {
    u_max: 0.75,
    w_max: 1.745,
    v_max: f64::INFINITY,
    du_max: Some(0.3),
    dw_max: Some(1.745),
};

const fn p(
    name: &'static str,
    description: &'static str,
    theta: [f64; 6],
    source: &'static str,
    limits: CommandLimits,
) -> Preset {
    Preset {
        name,
        description,
        theta: Theta(theta),
        source,
        limits,
    }
}

const NONE: CommandLimits = CommandLimits::unbounded();

static PRESETS: [Preset; 9] = [
    p(
        "pioneer3dx-camera",
        "Pioneer 3-DX with omnidirectional camera (the paper's robot)",
        [0.26038, 0.25095, -0.00049969, 0.99646, 0.002629, 1.0768],
        PAPER,
        PIONEER_LIMITS,
    ),
    p(
        "pioneer3dx-laser",
        "Pioneer 3-DX with Sick laser (rounded)",
        [0.2604, 0.2509, -0.000499, 0.9965, 0.00263, 1.0768],
        MARTINS,
        PIONEER_LIMITS,
    ),
    p(
        "pioneer3dx-no-laser",
        "Pioneer 3-DX without laser",
        [0.5338, 0.2168, -0.0134, 0.9560, -0.0843, 1.0590],
        MARTINS,
        PIONEER_LIMITS,
    ),
    p(
        "pioneer3dx-laut",
        "Pioneer 3-DX (Laut)",
        [0.2183, 0.1918, -0.0050, 0.9993, -0.0279, 1.0142],
        MARTINS,
        PIONEER_LIMITS,
    ),
    p(
        "pioneer2",
        "Pioneer 2, no on-board computer",
        [0.1992, 0.13736, 0.001954, 0.9907, 0.01554, 0.9866],
        MARTINS,
        NONE,
    ),
    p(
        "pioneer2-computer",
        "Pioneer 2, with on-board computer",
        [0.3037, 0.2768, -0.0004018, 0.9835, 0.003818, 1.0725],
        MARTINS,
        NONE,
    ),
    p(
        "wheelchair-55kg",
        "robotic wheelchair, 55 kg person",
        [0.3759, 0.0188, 0.0128, 1.0027, -0.0015, 0.9808],
        MARTINS,
        NONE,
    ),
    p(
        "wheelchair-125kg",
        "robotic wheelchair, 125 kg person",
        [0.4263, 0.0289, 0.0058, 0.9883, 0.0134, 0.9931],
        MARTINS,
        NONE,
    ),
    p(
        "khepera3",
        "Khepera III",
        [0.0228, 0.0568, -0.0001, 1.0030, 0.0732, 0.9981],
        MARTINS,
        NONE,
    ),
];

/// All presets.
pub fn presets() -> &'static [Preset] {
    &PRESETS
}

/// The preset named `name`, if any.
pub fn preset(name: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_builds_and_names_are_unique() {
        for (i, p) in presets().iter().enumerate() {
            p.robot(0.12).unwrap();
            assert!(presets()[i + 1..].iter().all(|q| q.name != p.name));
        }
        assert_eq!(preset("pioneer3dx-camera").unwrap().theta.0[3], 0.99646);
    }
}
