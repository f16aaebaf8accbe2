//! The multi-robot formation scenarios (chain, wedge, centroid) converge: each runs to
//! its end and every post-settle error is within the scenario's bounds (the shape
//! coordinates, which have no unit bound, below 1e-3).

use formation_scenario::{Scenario, ScenarioError, run_scenario};
use std::path::PathBuf;

fn scenario(name: &str) -> Scenario {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn converges(name: &str) {
    let sc = scenario(name);
    let r = run_scenario(&sc, None).unwrap_or_else(|e| panic!("{name}: {e}"));
    let s = &r.summary;
    assert!(s.completed, "{name}: {:?}", s.error);
    assert_eq!(s.within_bounds, Some(true), "{name}: {s:#?}");
    for st in &s.states {
        assert!(
            st.max_abs_error_after_settle < st.bound.unwrap_or(1e-3),
            "{name}: {} error {} after settle",
            st.name,
            st.max_abs_error_after_settle
        );
    }
}

#[test]
fn chain_of_5_follows_a_circle() {
    converges("chain5_circle.ron");
}

#[test]
fn wedge_of_4_follows_a_lemniscate() {
    converges("wedge4_lemniscate.ron");
}

#[test]
fn centroid_group_of_6_grows_while_moving() {
    converges("centroid6_spread.ron");
    // the spread really grows: desired 1 m at t = 0 and 2 m at the end
    let sc = scenario("centroid6_spread.ron");
    let d = sc.desired_trajectory();
    let (mut z1, mut z2, mut z3) = (vec![0.0; 12], vec![0.0; 12], vec![0.0; 12]);
    d.sample(0.0, &mut z1, &mut z2, &mut z3);
    assert!((z1[3] - 1.0).abs() < 1e-12);
    d.sample(sc.duration, &mut z1, &mut z2, &mut z3);
    assert!((z1[3] - 2.0).abs() < 1e-12);
}

fn invalid(text: &str) -> String {
    match Scenario::from_ron(text, "bad.ron") {
        Err(e @ ScenarioError::Invalid { .. }) => e.to_string(),
        other => panic!("expected an invalid-value error, got {other:?}"),
    }
}

#[test]
fn bad_formations_and_paths_are_reported_by_field() {
    let base = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/chain5_circle.ron"),
    )
    .unwrap();
    let e = invalid(&base.replace("radius: 4.0", "radius: -4.0"));
    assert!(e.contains("desired.path.radius") && e.contains("-4"), "{e}");
    let e = invalid(&base.replace("Chain(robots: 5", "Chain(robots: 1"));
    assert!(e.contains("formation.robots"), "{e}");
    let e = invalid(&base.replace("Chain(robots: 5", "Chain(robots: 4"));
    assert!(e.contains("robots"), "{e}");
    let e = invalid(&base.replace("reference: 0", "reference: 9"));
    assert!(e.contains("desired"), "{e}");
}
