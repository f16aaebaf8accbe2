//! The team of the filter bench (`benches/filter.rs`) and of `examples/step_time.rs`,
//! shared by both through `#[path]`.

use formation_core::Command;
use formation_core::CommandLimits;
use formation_core::nalgebra::Vector2;
use formation_core::safety::{Body, SafetyRobot};
use robots::Unicycle;
use robots::presets::preset;

/// `n` Pioneers on a grid of `cols` columns, `spacing` apart, moving inward, with the
/// nominal pulling them to the centre.
pub fn team(n: usize, cols: usize, spacing: f64) -> (Vec<SafetyRobot>, Vec<f64>) {
    let theta = preset("pioneer3dx-camera").unwrap().theta;
    let limits = CommandLimits {
        u_max: 0.75,
        w_max: 1.745,
        v_max: f64::INFINITY,
        du_max: Some(3.0),
        dw_max: Some(17.45),
    };
    let a = 0.15;
    let model = Unicycle::new(theta, a, limits).unwrap();
    let body = Body::new(0.25, a).unwrap();
    let rows = n.div_ceil(cols);
    let centre = Vector2::new((cols - 1) as f64, (rows - 1) as f64) * (spacing / 2.0);
    let mut robots = Vec::new();
    let mut nominal = Vec::new();
    for i in 0..n {
        let h = Vector2::new((i % cols) as f64, (i / cols) as f64) * spacing;
        let inward = centre - h;
        let psi = inward.y.atan2(inward.x) + 0.1 * (i as f64).sin();
        let x = [h.x, h.y, psi, 0.25, 0.05 * (i as f64).cos()];
        robots.push(SafetyRobot::from_model(
            &model,
            &x,
            body,
            Some(Command::new(0.25, 0.0)),
        ));
        let acc = 0.8 * inward;
        nominal.extend([acc.x, acc.y]);
    }
    (robots, nominal)
}
