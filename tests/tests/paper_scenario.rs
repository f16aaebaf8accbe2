//! The paper's Section V scenario, with sampling (T = 0.1 s) and saturation on, meets the
//! paper's bounds after 17.5 s: distance errors < 0.05 m, angle error < 0.03 rad.

use formation_scenario::{Scenario, run_scenario};

#[test]
fn paper_scenario_meets_the_papers_bounds() {
    let sc = Scenario::paper();
    assert_eq!(sc.control_period, 0.1);
    assert!(sc.saturate);
    let report = run_scenario(&sc, None).expect("the paper scenario runs");
    let s = &report.summary;
    assert!(s.completed);
    assert_eq!(s.states.len(), 4);
    assert!(
        s.saturated_commands > 0,
        "the chosen start should exercise the limits"
    );
    for st in &s.states {
        let bound = if st.unit == "rad" { 0.03 } else { 0.05 };
        assert!(
            st.max_abs_error_after_settle < bound,
            "{}: max |error| after 17.5 s = {} {} (bound {bound})",
            st.name,
            st.max_abs_error_after_settle,
            st.unit
        );
        assert!(st.final_error.abs() < st.max_abs_error_after_settle + 1e-12);
    }
    assert_eq!(s.within_bounds, Some(true));
    // the errors were large at the start: the bound is not met trivially
    let (sim, x0) = sc.build().unwrap();
    drop(sim);
    assert!(
        (x0[5] - 1.7).abs() > 2.0,
        "robot 2 starts far from its place"
    );
}

/// With the same start but gains ten times smaller the formation has not settled by
/// 17.5 s: the bound check above can fail.
#[test]
fn weak_gains_miss_the_bounds() {
    let mut sc = Scenario::paper();
    for g in [&mut sc.k1, &mut sc.k2] {
        if let formation_core::Gains::Diagonal(d) = g {
            d.iter_mut().for_each(|k| *k *= 0.1);
        }
    }
    let s = run_scenario(&sc, None).unwrap().summary;
    assert_eq!(s.within_bounds, Some(false));
}
