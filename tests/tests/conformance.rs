//! The public conformance suite (`formation_core::testing`) run on every built-in
//! formation, one line each, plus checks that the suite itself can fail, and cannot be
//! escaped by a panicking or NaN-returning map.

mod common;
use common::mutants::{Defect, Mutant};
use formation_core::testing::{
    Case, CaseKind, Check, Conformance, ConformanceError, Method, Tolerances, check_point,
    strategies::via_inverse,
};
use formation_core::{FormationMap, conformance_test};
use formations::{CentroidAndSpread, Chain, LeaderDistanceAngle, MIN_DISTANCE, PaperPair};
use proptest::collection::vec;
use proptest::prelude::*;
use std::f64::consts::PI;

/// `z¹` strategy of the link formations: `[x1, y1, (d, θ) per link]`, d in [0.05, 3] m,
/// θ anywhere in [−7, 7] rad (every branch position).
fn link_z(n: usize) -> impl Strategy<Value = Vec<f64>> {
    (
        -5.0..5.0f64,
        -5.0..5.0f64,
        vec((0.05..3.0f64, -7.0..7.0f64), n - 1),
    )
        .prop_map(|(x, y, links)| {
            let mut z = vec![x, y];
            for (d, t) in links {
                z.push(d);
                z.push(t);
            }
            z
        })
}

/// Points of a chain/star given the per-link offsets `h_j = h_parent − v_j`.
fn placed(n: usize, chain: bool, offsets: &[(f64, f64)]) -> Vec<f64> {
    let mut xi = vec![0.3, -0.2];
    for j in 1..n {
        let p = if chain { j - 1 } else { 0 };
        let (vx, vy) = offsets[(j - 1) % offsets.len()];
        xi.push(xi[2 * p] - vx);
        xi.push(xi[2 * p + 1] - vy);
    }
    xi
}

fn velocities(m: usize) -> Vec<f64> {
    (0..m).map(|k| 0.3 * ((k as f64) * 1.3).sin()).collect()
}

/// Edge cases and rejections shared by the link formations.
fn link_suite<F: FormationMap + Clone + 'static>(map: F, chain: bool) -> Conformance<F> {
    let n = map.robot_count();
    let m = 2 * n;
    let mut bad_nan = placed(n, chain, &[(1.0, 0.5)]);
    bad_nan[m - 1] = f64::NAN;
    let mut coincident = placed(n, chain, &[(1.0, 0.5)]);
    // last robot on top of its parent
    let p = if chain { n - 2 } else { 0 };
    coincident[m - 2] = coincident[2 * p];
    coincident[m - 1] = coincident[2 * p + 1];
    let mut almost = coincident.clone();
    almost[m - 2] += 0.4 * MIN_DISTANCE;
    let good_z = {
        let mut z = vec![0.0; m];
        map.forward(&placed(n, chain, &[(1.0, 0.5)]), &mut z)
            .unwrap();
        z
    };
    let with = |k: usize, v: f64| {
        let mut z = good_z.clone();
        z[k] = v;
        z
    };
    Conformance::new(map.clone())
        .random(via_inverse(map, link_z(n), 1.0), 64)
        .edge(
            "bearing exactly at the branch cut ζ = 0",
            placed(n, chain, &[(1.0, 0.0)]),
            velocities(m),
        )
        .edge(
            "bearing just below the branch cut (2π − 1e-12)",
            placed(n, chain, &[(1.0, -1e-12)]),
            velocities(m),
        )
        .edge(
            "bearing at atan2's own cut (π)",
            placed(n, chain, &[(-1.0, 0.0), (-1.0, -1e-13)]),
            velocities(m),
        )
        .edge(
            "nearly coincident robots (1e-3 m)",
            placed(n, chain, &[(1e-3, 2e-4), (0.7, 0.1)]),
            velocities(m),
        )
        .edge(
            "collinear robots (all on a line, alternating sides)",
            placed(n, chain, &[(1.2, 0.0), (-0.8, 0.0)]),
            velocities(m),
        )
        .edge("at rest", placed(n, chain, &[(0.5, 0.9)]), vec![0.0; m])
        .reject_forward("coincident robots", coincident)
        .reject_forward("robots closer than MIN_DISTANCE", almost)
        .reject_forward("NaN in ξ", bad_nan)
        .reject_inverse("zero distance", with(m - 2, 0.0))
        .reject_inverse("negative distance", with(2, -1.0))
        .reject_inverse("NaN bearing", with(m - 1, f64::NAN))
        .reject_inverse("infinite position", with(0, f64::INFINITY))
}

fn chain(n: usize) -> Conformance<Chain> {
    link_suite(Chain::new(n, 0.0).unwrap(), true)
}

fn leader(n: usize) -> Conformance<LeaderDistanceAngle> {
    link_suite(LeaderDistanceAngle::new(n, 0.0).unwrap(), false)
}

fn paper() -> Conformance<PaperPair> {
    let map = PaperPair { zeta: 0.0 };
    // The paper's z¹ = [d12, x1, y1, θc].
    let z = (0.05..3.0f64, -5.0..5.0f64, -5.0..5.0f64, -7.0..7.0f64)
        .prop_map(|(d, x, y, t)| vec![d, x, y, t]);
    Conformance::new(map)
        .random(via_inverse(map, z, 1.0), 64)
        .edge(
            "θc at the branch cut",
            vec![1.0, 0.0, 0.0, 0.0],
            velocities(4),
        )
        .edge(
            "θc = π (Section V)",
            vec![0.5, 0.0, 1.7, 0.0],
            velocities(4),
        )
        .edge(
            "nearly coincident",
            vec![0.0, 0.0, -1e-3, 0.0],
            velocities(4),
        )
        .reject_forward("coincident", vec![1.0, 2.0, 1.0, 2.0])
        .reject_forward("NaN", vec![f64::NAN, 0.0, 1.0, 0.0])
        .reject_inverse("zero distance", vec![0.0, 0.0, 0.0, 1.0])
        .reject_inverse("negative distance", vec![-1.2, 0.0, 0.0, 1.0])
}

/// `z¹` strategy of centroid-and-spread: `|q| < 0.9`.
fn centroid_z(n: usize) -> impl Strategy<Value = Vec<f64>> {
    let k = (2 * n - 4).max(1) as f64;
    let a = 0.9 / k.sqrt();
    (
        -5.0..5.0f64,
        -5.0..5.0f64,
        -7.0..7.0f64,
        0.1..3.0f64,
        vec(-a..a, 2 * n - 4),
    )
        .prop_map(|(x, y, h, s, q)| {
            let mut z = vec![x, y, h, s];
            z.extend(q);
            z
        })
}

fn centroid(n: usize) -> Conformance<CentroidAndSpread> {
    let map = CentroidAndSpread::new(n, 0.0).unwrap();
    let m = 2 * n;
    let ring = |r: f64| -> Vec<f64> {
        (0..n)
            .flat_map(|i| {
                let a = 2.0 * PI * i as f64 / n as f64 + 0.3;
                [1.0 + r * a.cos(), -0.5 + r * a.sin()]
            })
            .collect()
    };
    let line: Vec<f64> = (0..n).flat_map(|i| [0.7 * i as f64 - 1.0, 0.25]).collect();
    let mut cut = ring(1.0);
    // robot 1 exactly +x of robot 2: heading at the branch cut
    cut[0] = cut[2] + 0.8;
    cut[1] = cut[3];
    let mut close = ring(1.0);
    if n > 3 {
        close[6] = close[4] + 1e-3;
        close[7] = close[5];
    }
    let mut near12 = ring(1.0);
    near12[2] = near12[0] + 0.2;
    near12[3] = near12[1];
    let mut coincident = ring(1.0);
    coincident[2] = coincident[0];
    coincident[3] = coincident[1];
    let zero_spread = vec![0.4; m];
    let mut nan = ring(1.0);
    nan[1] = f64::NAN;
    let mut good_z = vec![0.0; m];
    map.forward(&ring(1.0), &mut good_z).unwrap();
    let with = |k: usize, v: f64| {
        let mut z = good_z.clone();
        z[k] = v;
        z
    };
    let mut suite = Conformance::new(map)
        .random(via_inverse(map, centroid_z(n), 1.0), 64)
        .edge("robots on a ring", ring(1.3), velocities(m))
        .edge("collinear robots", line, velocities(m))
        .edge("heading exactly at the branch cut", cut, velocities(m))
        .edge("robots 1 and 2 close (0.2 m)", near12, velocities(m))
        .edge("small spread (1e-3 m)", ring(1e-3), velocities(m))
        .reject_forward("robots 1 and 2 coincide", coincident)
        .reject_forward("zero spread (all robots at one point)", zero_spread)
        .reject_forward("NaN", nan)
        .reject_inverse("zero spread", with(3, 0.0))
        .reject_inverse("negative spread", with(3, -1.0));
    if n > 2 {
        suite = suite
            .edge(
                "robots 3 and 4 nearly coincide (1e-3 m)",
                close,
                velocities(m),
            )
            .reject_inverse("|q| = 1 (robots 1 and 2 coincide)", with(4, 1.0))
            .reject_inverse("|q| > 1", with(4, 1.5));
    }
    suite
}

conformance_test!(paper_pair, paper());
conformance_test!(leader_2, leader(2));
conformance_test!(leader_4, leader(4));
conformance_test!(leader_9, leader(9));
conformance_test!(chain_2, chain(2));
conformance_test!(chain_5, chain(5));
conformance_test!(chain_12, chain(12));
conformance_test!(centroid_2, centroid(2));
conformance_test!(centroid_3, centroid(3));
conformance_test!(centroid_6, centroid(6));

#[test]
fn suite_without_cases_fails() {
    let map = Chain::new(3, 0.0).unwrap();
    let e = Conformance::new(map).run().unwrap_err();
    assert_eq!(e, ConformanceError::NoCases(CaseKind::Random), "{e}");
    assert!(e.to_string().contains("no random cases"), "{e}");
    let e = Conformance::new(map)
        .random(via_inverse(map, link_z(3), 1.0), 4)
        .run()
        .unwrap_err();
    assert_eq!(e, ConformanceError::NoCases(CaseKind::Edge), "{e}");
    let e = chain(3)
        .random(via_inverse(map, link_z(3), 1.0), 0)
        .run()
        .unwrap_err();
    assert_eq!(e, ConformanceError::NoCases(CaseKind::Random), "{e}");
}

#[test]
fn suite_catches_wrong_maps() {
    let c = Chain::new(4, 0.0).unwrap();
    // J̄̇z² off by 1 %
    let wrong = Mutant::new(
        c,
        Defect::ScaledJbarDotZ2 {
            component: None,
            factor: 1.01,
        },
    );
    let e = link_suite(wrong, true).run().unwrap_err();
    assert!(
        matches!(
            e.innermost(),
            ConformanceError::Mismatch {
                check: Check::JbarDotZ2FiniteDifference | Check::JbarDotZ2Derived,
                ..
            }
        ),
        "{e}"
    );
    // an inverse that does not reject negative distances
    let lenient = Mutant::new(c, Defect::InverseAcceptsAll);
    let e = link_suite(lenient, true).run().unwrap_err();
    assert!(
        matches!(&e, ConformanceError::Rejection { source, .. }
            if matches!(**source, ConformanceError::Accepted { call: ref c, .. } if c.method == Method::Inverse)),
        "{e}"
    );
}

/// A persistence file of its own for one test run.
fn scratch_file(name: &str) -> &'static str {
    let p = std::env::temp_dir().join(format!("formation-{name}-{}.txt", std::process::id()));
    let _ = std::fs::remove_file(&p);
    Box::leak(p.to_string_lossy().into_owned().into_boxed_str())
}

/// An `inverse` that panics on some inputs (the last link longer than 2 m) does not
/// escape the suite: the suite returns a failed random case naming `inverse`, the panic
/// message and the input, shrunk to the boundary of the panicking region, and persists it
/// so that the next run replays it first.
#[test]
fn a_panicking_inverse_is_a_shrunk_failed_case() {
    let c = Chain::new(3, 0.0).unwrap();
    // z¹ = [x1, y1, d2, θ2, d3, θ3]: panics where d3 > 2 m, which no edge case reaches
    let map = Mutant::new(
        c,
        Defect::InversePanicsBeyond {
            component: 4,
            above: 2.0,
        },
    );
    let file = scratch_file("inverse-panics");
    let e = link_suite(map, true)
        .persist_failures(file)
        .run()
        .unwrap_err();
    let ConformanceError::Random { case, source } = &e else {
        panic!("not a random case: {e}");
    };
    let ConformanceError::Panicked { call, message } = &**source else {
        panic!("not a panic: {e}");
    };
    assert_eq!(call.method, Method::Inverse, "{e}");
    assert!(message.contains("is beyond 2"), "{message}");
    assert!(matches!(case, Case::Invalid(_)), "{case:?}");
    let z = call.get("z¹").expect("the input is reported");
    assert_eq!(z.len(), 6);
    // shrunk: every component that does not matter at its simplest value (proptest
    // shrinks a float towards 0 or its range's bound; a random draw is never exactly it),
    // d3 still past the threshold
    assert_eq!(
        [z[0], z[1], z[2], z[3], z[5]],
        [0.0, 0.0, 0.05, 0.0, 0.0],
        "not shrunk: {z:?}"
    );
    assert!(z[4] > 2.0, "{z:?}");
    let text = e.to_string();
    assert!(
        text.contains("inverse(z¹ = [") && text.contains("panicked"),
        "{text}"
    );
    // saved like any other failure, and replayed first by the next run
    let saved = std::fs::read_to_string(file).expect("the failing case is persisted");
    assert!(saved.lines().any(|l| l.starts_with("cc ")), "{saved}");
    let again = link_suite(map, true)
        .persist_failures(file)
        .run()
        .unwrap_err();
    assert_eq!(again.call().and_then(|c| c.get("z¹")), Some(z), "{again}");
    std::fs::remove_file(file).unwrap();
}

/// A NaN that `forward` produces is blamed on `forward`, not on `inverse` rejecting it.
#[test]
fn a_nan_from_forward_is_blamed_on_forward() {
    let map = Mutant::new(
        Chain::new(3, 0.0).unwrap(),
        Defect::ForwardNan { component: 3 },
    );
    let e = link_suite(map, true).run().unwrap_err();
    assert!(matches!(e, ConformanceError::Edge { .. }), "{e}");
    match e.innermost() {
        ConformanceError::NonFinite {
            call,
            output,
            index,
            value,
        } => {
            assert_eq!(call.method, Method::Forward, "{e}");
            assert_eq!((*output, *index), ("z¹", 3), "{e}");
            assert!(value.is_nan());
            assert_eq!(call.get("ξ").map(<[f64]>::len), Some(6));
        }
        other => panic!("not blamed on forward's output: {other}"),
    }
    // through check_point alone too
    let xi = placed(3, true, &[(1.0, 0.5)]);
    let e = check_point(&map, &xi, &velocities(6), Tolerances::default()).unwrap_err();
    assert_eq!(e.method(), Some(Method::Forward), "{e}");
}

/// A `forward` that writes fewer entries than the map's dimension is reported as such.
#[test]
fn a_forward_of_the_wrong_length_is_reported() {
    let map = Mutant::new(Chain::new(4, 0.0).unwrap(), Defect::ForwardShort);
    let e = link_suite(map, true).run().unwrap_err();
    match e.innermost() {
        ConformanceError::Unwritten {
            call,
            output,
            index,
            len,
        } => {
            assert_eq!(call.method, Method::Forward, "{e}");
            assert_eq!((*output, *index, *len), ("z¹", 7, 8), "{e}");
        }
        other => panic!("not reported as forward's length: {other}"),
    }
    assert!(e.to_string().contains("unwritten"), "{e}");
}

/// A hand-written Jacobian method that panics (index out of bounds) is a failed case
/// naming it and carrying the panic message, not a panic of the suite.
#[test]
fn a_panicking_jbar_dot_z2_is_a_failed_case() {
    let map = Mutant::new(Chain::new(3, 0.0).unwrap(), Defect::JbarDotZ2OutOfBounds);
    let e = link_suite(map, true).run().unwrap_err();
    match e.innermost() {
        ConformanceError::Panicked { call, message } => {
            assert_eq!(call.method, Method::JbarDotZ2, "{e}");
            assert!(message.contains("index out of bounds"), "{message}");
            assert!(call.get("z¹").is_some() && call.get("z²").is_some());
        }
        other => panic!("not a panic of jbar_dot_z2: {other}"),
    }
}

/// `Real` is implemented for every num-dual number over f64: a second-order dual number
/// (`Dual2_64`, no explicit impl) gives the second directional derivative of the chain's
/// φ₁⁻¹, equal to the library's hyper-dual J̄̇z² and to central finite differences; and
/// a third-order one (`Dual3_64`) the third derivative, against differences of the second.
#[test]
fn other_dual_numbers_differentiate_the_maps() {
    use formation_core::Workspace;
    use formation_core::num_dual::{Dual2_64, Dual3_64};
    for (map, z) in [
        (
            CentroidAndSpread::new(3, 0.0).unwrap(),
            vec![0.3, -0.2, 0.7, 1.4, 0.2, -0.3],
        ),
        (
            CentroidAndSpread::new(2, 0.0).unwrap(),
            vec![1.0, 0.5, -2.0, 0.8],
        ),
    ] {
        let m = map.dim();
        let v: Vec<f64> = (0..m).map(|k| 0.4 * ((k as f64) * 1.7).cos()).collect();
        let second = |z: &[f64]| -> Vec<f64> {
            let zin: Vec<Dual2_64> = (0..m).map(|k| Dual2_64::new(z[k], v[k], 0.0)).collect();
            let mut out = vec![Dual2_64::new(0.0, 0.0, 0.0); m];
            map.inverse(&zin, &mut out).unwrap();
            out.iter().map(|d| d.v2).collect()
        };
        let d2 = second(&z);
        // exact against exact: the library's hyper-dual J̄̇z² with z² = v
        let mut jdot = vec![0.0; m];
        map.jbar_dot_z2(&z, &v, &mut jdot, &mut Workspace::new(m))
            .unwrap();
        // and against (ξ(z + hv) − 2ξ(z) + ξ(z − hv)) / h²
        let h = 1e-4;
        let at = |s: f64| -> Vec<f64> {
            let zs: Vec<f64> = (0..m).map(|k| z[k] + s * v[k]).collect();
            let mut xi = vec![0.0; m];
            map.inverse(&zs, &mut xi).unwrap();
            xi
        };
        let (p, c, n) = (at(h), at(0.0), at(-h));
        let scale = 1.0 + d2.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        for k in 0..m {
            assert!(
                (d2[k] - jdot[k]).abs() < 1e-12 * scale,
                "{k}: {} vs {}",
                d2[k],
                jdot[k]
            );
            let fd = (p[k] - 2.0 * c[k] + n[k]) / (h * h);
            assert!(
                (d2[k] - fd).abs() < 1e-5 * scale,
                "{k}: {} vs fd {fd}",
                d2[k]
            );
        }
        assert!(d2.iter().any(|x| x.abs() > 1e-3), "a nonlinear map: {d2:?}");
        // third derivative by Dual3_64 against central differences of the second
        let zin: Vec<Dual3_64> = (0..m)
            .map(|k| Dual3_64::new(z[k], v[k], 0.0, 0.0))
            .collect();
        let mut out = vec![Dual3_64::new(0.0, 0.0, 0.0, 0.0); m];
        map.inverse(&zin, &mut out).unwrap();
        let shifted =
            |s: f64| -> Vec<f64> { second(&(0..m).map(|k| z[k] + s * v[k]).collect::<Vec<_>>()) };
        let (p, n) = (shifted(h), shifted(-h));
        for k in 0..m {
            assert!((out[k].v2 - d2[k]).abs() < 1e-12 * scale);
            let fd = (p[k] - n[k]) / (2.0 * h);
            assert!(
                (out[k].v3 - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                "{k}: {} vs {fd}",
                out[k].v3
            );
        }
    }
}

/// For n = 2 the leader–distance–angle map and the chain are the paper's map with the
/// components reordered `[x1, y1, d12, θc] ↔ [d12, x1, y1, θc]`.
#[test]
fn two_robots_are_the_paper_pair() {
    let xi = [0.4, -0.3, 1.5, 0.2];
    let (mut a, mut b, mut c) = ([0.0; 4], [0.0; 4], [0.0; 4]);
    PaperPair { zeta: 0.0 }.forward(&xi, &mut a).unwrap();
    LeaderDistanceAngle::new(2, 0.0)
        .unwrap()
        .forward(&xi, &mut b)
        .unwrap();
    Chain::new(2, 0.0).unwrap().forward(&xi, &mut c).unwrap();
    let reordered = [a[1], a[2], a[0], a[3]];
    for k in 0..4 {
        assert!((reordered[k] - b[k]).abs() < 1e-15 && (b[k] - c[k]).abs() < 1e-15);
    }
}

/// A scenario spec with too few robots is rejected by `validate`, and building a map
/// from it anyway is the same error (the constructors validate, once), never a map.
#[test]
fn too_few_robots_are_errors() {
    use formations::FormationSpec;
    for robots in [0, 1] {
        for spec in [
            FormationSpec::Chain { robots, zeta: 0.0 },
            FormationSpec::LeaderDistanceAngle { robots, zeta: 0.0 },
            FormationSpec::CentroidAndSpread { robots, zeta: 0.0 },
        ] {
            let e = spec.validate().unwrap_err();
            assert_eq!(e.field, "formation.robots");
            let e = spec.build().unwrap_err();
            assert_eq!(e.field, "formation.robots", "{spec:?}");
        }
    }
    let e = FormationSpec::PaperPair {
        zeta: f64::INFINITY,
    }
    .build()
    .unwrap_err();
    assert_eq!(e.field, "formation.zeta");
    assert!(Chain::new(1, 0.0).is_err());
    assert!(CentroidAndSpread::new(2, f64::NAN).is_err());
}

/// Eq. (31) on ideal double integrators obeys the linear error dynamics (32) exactly,
/// for every formation (`formation_core::testing::check_closed_loop`).
#[test]
fn closed_loop_matches_the_linear_oracle() {
    use formation_core::testing::check_closed_loop;
    fn run<F: FormationMap + Clone>(map: F, xi: Vec<f64>) {
        let m = map.dim();
        let mut z = vec![0.0; m];
        map.forward(&xi, &mut z).unwrap();
        // aim a little off the start: ±4 cm / ±0.04 rad, shape coordinates 5 % towards
        // the centre of their domain |q| < 1 (the target must lie in the domain)
        let comps = map.components();
        let zd: Vec<f64> = z
            .iter()
            .enumerate()
            .map(|(k, v)| match comps[k].kind {
                formation_core::ComponentKind::Dimensionless => 0.95 * v,
                _ => v + 0.04 * if k % 2 == 0 { 1.0 } else { -0.5 },
            })
            .collect();
        let xid: Vec<f64> = (0..m).map(|k| 0.05 * ((k as f64) * 0.9).sin()).collect();
        let k1: Vec<f64> = (0..m).map(|k| 0.25 + 0.02 * k as f64).collect();
        let k2: Vec<f64> = (0..m).map(|k| 1.0 + 0.05 * k as f64).collect();
        let worst = check_closed_loop(&map, &xi, &xid, &zd, &k1, &k2, 10.0, 0.0025, 1e-10)
            .unwrap_or_else(|e| panic!("{e}"));
        eprintln!("closed loop: worst deviation from (32) {worst:.2e}");
        assert!(worst < 1e-10);
    }
    run(PaperPair { zeta: 0.0 }, vec![0.3, 0.1, -0.8, 0.4]);
    run(
        Chain::new(5, 0.0).unwrap(),
        placed(5, true, &[(1.0, 0.3), (0.8, -0.4)]),
    );
    run(
        LeaderDistanceAngle::new(5, 0.0).unwrap(),
        placed(
            5,
            false,
            &[(1.0, 0.3), (-0.8, 0.9), (0.2, -1.1), (-1.0, -0.7)],
        ),
    );
    let ring: Vec<f64> = (0..6)
        .flat_map(|i| {
            let a = i as f64 + 0.2;
            [a.cos() * (1.0 + 0.1 * a), a.sin()]
        })
        .collect();
    run(CentroidAndSpread::new(6, 0.0).unwrap(), ring);
}
