//! Robot footprints for the safety filter: the radius of the disc about the wheel axle's
//! centre (the centre of rotation of a differential drive) that covers the robot, with
//! its source. The filter keeps such discs apart (`formation_core::safety::Body`).
//!
//! # References
//! - Pioneer 3-DX: Adept MobileRobots, *Pioneer 3-DX* datasheet and *Pioneer 3
//!   Operations Manual* (2011): body 455 mm long, 381 mm wide, "swing radius" 26.7 cm,
//!   the radius of the circle the robot sweeps turning in place about its axle centre,
//!   i.e. the covering disc used here.
//! - Khepera III: K-Team, *Khepera III User Manual* (2008): a round body of 130 mm
//!   diameter centred on the wheel axle.

/// A robot's covering disc about its axle centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Radius \[m\] of the disc about the axle centre that covers the robot.
    pub radius: f64,
    /// Where the number comes from.
    pub source: &'static str,
}

/// The Pioneer 3-DX's swing radius: 0.267 m (datasheet; see the module docs).
pub const PIONEER3DX: Footprint = Footprint {
    radius: 0.267,
    source: "Adept MobileRobots, Pioneer 3-DX datasheet (2011): swing radius 26.7 cm (body 455 mm x 381 mm)",
};

/// The Khepera III's body radius: 0.065 m (a 130 mm disc).
pub const KHEPERA3: Footprint = Footprint {
    radius: 0.065,
    source: "K-Team, Khepera III User Manual (2008): 130 mm diameter",
};

/// The footprint of the preset named `preset` ([`crate::presets()`]), where a maker
/// publishes one: the four Pioneer 3-DX sets and the Khepera III. `None` for the others
/// (the Pioneer 2 and the wheelchairs: give `radius` in the scenario's `safety`).
pub fn footprint(preset: &str) -> Option<Footprint> {
    match preset {
        "pioneer3dx-camera" | "pioneer3dx-laser" | "pioneer3dx-no-laser" | "pioneer3dx-laut" => {
            Some(PIONEER3DX)
        }
        "khepera3" => Some(KHEPERA3),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Pioneer's disc is wider than half its body's width (it must cover the body
    /// on both sides of the axle) and not much beyond its half-diagonal; exactly the
    /// Pioneer 3-DX and Khepera III presets have one.
    #[test]
    fn footprints_are_plausible_and_name_real_presets() {
        let half_width = 0.381 / 2.0;
        let half_diagonal = (0.455f64.powi(2) + 0.381f64.powi(2)).sqrt() / 2.0;
        assert!(PIONEER3DX.radius > half_width && PIONEER3DX.radius < half_diagonal + 0.05);
        for p in crate::presets() {
            let f = footprint(p.name);
            assert_eq!(
                f.is_some(),
                p.name.starts_with("pioneer3dx") || p.name == "khepera3"
            );
        }
        assert_eq!(footprint("khepera3").unwrap().radius, 0.065);
        assert_eq!(footprint("nope"), None);
    }
}
