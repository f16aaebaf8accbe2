//! The user's triangle through the shared conformance suite, and its scenario.

use formation_core::testing::{Conformance, strategies::via_inverse};
use formation_examples::{Triangle, TriangleScenario};
use formation_scenario::run::run_scenario;
use proptest::prelude::*;
use std::path::PathBuf;

fn triangle_suite() -> Conformance<Triangle> {
    let map = Triangle { zeta: 0.0 };
    let z = (
        -5.0..5.0f64,
        -5.0..5.0f64,
        -7.0..7.0f64,
        0.1..3.0f64,
        0.1..3.0f64,
        0.05..3.09f64,
    )
        .prop_map(|(x, y, h, a, b, g)| vec![x, y, h, a, b, g]);
    let v = vec![0.2, -0.1, 0.05, 0.3, -0.2, 0.1];
    Conformance::new(map)
        .random(via_inverse(map, z, 1.0), 64)
        .edge(
            "heading at the branch cut",
            vec![0.0, 0.0, 1.0, 0.0, 0.5, 0.8],
            v.clone(),
        )
        .edge(
            "nearly collinear (γ ≈ 0.01)",
            vec![0.0, 0.0, 1.0, 0.0, 1.0, 0.01],
            v.clone(),
        )
        .edge(
            "nearly flat the other way (γ ≈ π − 0.01)",
            vec![0.0, 0.0, 1.0, 0.0, -1.0, 0.01],
            v.clone(),
        )
        .edge(
            "short side (1e-3 m)",
            vec![0.0, 0.0, 1e-3, 0.0, 0.3, 0.9],
            v.clone(),
        )
        .reject_forward("collinear robots", vec![0.0, 0.0, 1.0, 0.0, 2.0, 0.0])
        .reject_forward("clockwise triangle", vec![0.0, 0.0, 1.0, 0.0, 0.3, -0.8])
        .reject_forward(
            "robots 1 and 2 coincide",
            vec![0.5, 0.5, 0.5, 0.5, 0.3, 0.8],
        )
        .reject_forward("NaN", vec![0.0, f64::NAN, 1.0, 0.0, 0.3, 0.8])
        .reject_inverse("zero side", vec![0.0, 0.0, 0.0, 0.0, 1.0, 1.0])
        .reject_inverse(
            "angle π",
            vec![0.0, 0.0, 0.0, 1.0, 1.0, std::f64::consts::PI],
        )
        .reject_inverse("negative angle", vec![0.0, 0.0, 0.0, 1.0, 1.0, -0.5])
}

formation_core::conformance_test!(triangle, triangle_suite());

#[test]
fn triangle_scenario_converges() {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/examples/triangle.ron");
    let sc = TriangleScenario::read(&p).unwrap();
    let out = std::env::temp_dir().join(format!("formation-triangle-{}", std::process::id()));
    let s = run_scenario(&sc, Some(&out)).unwrap().summary;
    assert!(s.completed);
    assert!(
        (s.final_time - sc.duration).abs() < 1e-6,
        "{}",
        s.final_time
    );
    eprintln!("{}", formation_scenario::run::format_table(&s));
    assert_eq!(s.within_bounds, Some(true), "{s:#?}");
    // the same outputs as `formation run`: a header and one CSV row per control period
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + s.periods);
    assert!(csv.starts_with("t,"), "{}", &csv[..40]);
    assert!(out.join("summary.json").exists());
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn triangle_scenario_errors_name_the_field() {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/examples/triangle.ron");
    let text = std::fs::read_to_string(&p).unwrap();
    let bad = text.replace("Triangle(zeta: 0.0)", "Triangle(zeta: inf)");
    let e = TriangleScenario::parse(&bad, "bad.ron", None).unwrap_err();
    assert!(e.to_string().contains("formation.zeta"), "{e}");
    let two = text.replacen("(model: Unicycle", "// (model: Unicycle", 1);
    let e = TriangleScenario::parse(&two, "two.ron", None).unwrap_err();
    assert!(e.to_string().contains("robots"), "{e}");
}
