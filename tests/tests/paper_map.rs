//! Properties of the paper's two-robot map (39)-(41): round trips, J̄ against finite
//! differences, J̄·J = I (38), J̄̇z² against finite differences of J̄, hand-written
//! against derived, and rejection of points off the domain.

mod common;
use common::mutants::{Defect, Mutant};
use formation_core::testing::{Tolerances, check_point};
use formation_core::{FormationError, FormationMap, Workspace};
use formations::PaperPair;
use proptest::prelude::*;
use std::f64::consts::{PI, TAU};

/// Configurations with the robots' points at least 5 cm apart, any velocities.
fn configuration() -> impl Strategy<Value = (Vec<f64>, Vec<f64>)> {
    (
        -5.0..5.0f64,
        -5.0..5.0f64,
        0.05..4.0f64,
        0.0..TAU,
        prop::collection::vec(-1.0..1.0f64, 4),
    )
        .prop_map(|(x1, y1, d, th, v)| (vec![x1, y1, x1 - d * th.cos(), y1 - d * th.sin()], v))
}

proptest! {
    #[test]
    fn paper_map_conforms(zeta in -PI..PI, (xi, xid) in configuration()) {
        let map = PaperPair { zeta };
        // Away from the branch cut, where the finite differences of θc are smooth.
        let mut z = [0.0; 4];
        map.forward(&xi, &mut z).unwrap();
        prop_assume!(z[3] - zeta > 1e-3 && zeta + TAU - z[3] > 1e-3);
        prop_assert!(z[3] >= zeta && z[3] < zeta + TAU);
        if let Err(e) = check_point(&map, &xi, &xid, Tolerances::default()) {
            return Err(TestCaseError::fail(e.to_string()));
        }
    }

    #[test]
    fn inverse_then_forward_is_identity(x1 in -5.0..5.0f64, y1 in -5.0..5.0f64,
                                        d in 1e-3..10.0f64, th in 0.0..TAU) {
        let map = PaperPair { zeta: 0.0 };
        let z = [d, x1, y1, th];
        let mut xi = [0.0; 4];
        map.inverse(&z, &mut xi).unwrap();
        let mut z2 = [0.0; 4];
        map.forward(&xi, &mut z2).unwrap();
        prop_assert!((z2[0] - d).abs() < 1e-9 * (1.0 + d));
        prop_assert!((z2[1] - x1).abs() < 1e-12 && (z2[2] - y1).abs() < 1e-12);
        prop_assert!(formation_core::wrap_to_pi(z2[3] - th).abs() < 1e-8 / d.min(1.0));
    }

    #[test]
    fn coincident_robots_are_rejected(x in -5.0..5.0f64, y in -5.0..5.0f64, eps in 0.0..1e-7f64) {
        let map = PaperPair { zeta: 0.0 };
        let mut z = [0.0; 4];
        let r = map.forward(&[x, y, x + eps, y], &mut z);
        let is_coincident = matches!(r, Err(FormationError::Coincident { i: 1, j: 2, .. }));
        prop_assert!(is_coincident, "{r:?}");
    }
}

#[test]
fn non_positive_distance_is_rejected_by_the_inverse_and_jacobians() {
    let map = PaperPair { zeta: 0.0 };
    let mut ws = Workspace::new(4);
    let mut out = [0.0; 4];
    for d in [0.0, -1.0, f64::NAN] {
        let z = [d, 0.0, 0.0, 1.0];
        assert!(map.inverse(&z, &mut out).is_err(), "d = {d}");
        assert!(map.jbar_mul(&z, &[1.0; 4], &mut out, &mut ws).is_err());
        assert!(map.jbar_dot_z2(&z, &[1.0; 4], &mut out, &mut ws).is_err());
        assert!(formation_core::derived::jbar_mul(&map, &z, &[1.0; 4], &mut out, &mut ws).is_err());
    }
    let e = map.forward(&[1.0, 2.0, 1.0, 2.0], &mut out).unwrap_err();
    assert!(e.to_string().contains("robots 1 and 2"), "{e}");
}

/// det J̄ = d12 (up to sign): the map is singular exactly where the robots meet.
#[test]
fn jbar_determinant_is_the_distance() {
    let map = PaperPair { zeta: 0.0 };
    for (d, th) in [(0.3, 0.2), (1.2, PI), (4.0, 5.0)] {
        let j = map.jbar(&[d, 0.5, -0.2, th]).unwrap();
        assert!(
            (j.determinant().abs() - d).abs() < 1e-12,
            "det = {}",
            j.determinant()
        );
    }
}

/// The conformance check does catch a wrong Jacobian.
#[test]
fn a_wrong_jacobian_is_caught() {
    let xi = [0.0, 0.0, 1.0, 0.5];
    let e = check_point(
        &Mutant::new(
            PaperPair::default(),
            // a tiny error in J̄̇z²
            Defect::ScaledJbarDotZ2 {
                component: Some(2),
                factor: 1.0 + 1e-6,
            },
        ),
        &xi,
        &[0.3, -0.2, 0.1, 0.4],
        Tolerances::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("jbar_dot_z2") || e.contains("J̄̇z²"), "{e}");
}
