//! Studies that scale (issue 12, point 3): the closed-form per-coordinate Lyapunov
//! analysis against the dense solvers, the σ(J̄) scan that skips unchanged J̄ against a
//! dense SVD at every point, and the grouped eigenvalue printout.

use formation_core::FormationMap;
use formation_core::Gains;
use formation_core::Workspace;
use formation_core::analysis::{
    CROSS_CHECK_MAX_DIM, DiagonalLyapunov, Lyapunov, LyapunovMethod, closed_loop_matrix,
    eigenvalues, lyapunov_residual, lyapunov_schur, sigma_max, sort_complex, symmetric_eigenvalues,
};
use formation_core::nalgebra::DMatrix;
use formation_scenario::analyze::{JbarSigma, analyze, format_analysis, group_repeated};
use formations::Chain;
use proptest::prelude::*;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

proptest! {
    /// Every closed-form quantity equals its dense counterpart to 1e-10 relative.
    #[test]
    fn closed_form_spectra_match_the_dense_solvers(
        k1 in proptest::collection::vec(0.01..20.0f64, 1..12),
        k2s in proptest::collection::vec(0.01..20.0f64, 12),
        qs in proptest::collection::vec(0.1..10.0f64, 24),
    ) {
        let m = k1.len();
        let k2 = k2s[..m].to_vec();
        let (q1, q2) = (&qs[..m], &qs[12..12 + m]);
        let cf = DiagonalLyapunov::new(&k1, &k2, q1, q2).unwrap();
        let a = closed_loop_matrix(
            &DMatrix::from_diagonal(&k1.clone().into()),
            &DMatrix::from_diagonal(&k2.clone().into()),
        ).unwrap();
        let mut qd = q1.to_vec();
        qd.extend_from_slice(q2);
        let q = DMatrix::from_diagonal(&qd.into());
        let p = cf.dense();
        let bs = lyapunov_schur(&a, &q).unwrap();
        prop_assert!((&p - &bs).norm() / p.norm() < 1e-10);
        // P's spectrum
        let dense_p = symmetric_eigenvalues(&p).unwrap();
        for (x, y) in cf.p_eigenvalues().iter().zip(&dense_p) {
            prop_assert!(rel(*x, *y) < 1e-10, "{x} vs {y}");
        }
        // A_z's spectrum, both in the canonical order (match by nearest, as ties of
        // the real part may order conjugates differently in rounding)
        let mut dense_a = eigenvalues(&a).unwrap();
        sort_complex(&mut dense_a);
        let closed_a = cf.a_z_eigenvalues();
        prop_assert_eq!(closed_a.len(), 2 * m);
        for &(re, im) in &closed_a {
            let best = dense_a
                .iter()
                .map(|&(r, i)| (r - re).hypot(i - im))
                .fold(f64::INFINITY, f64::min);
            prop_assert!(best < 1e-10 * (1.0 + re.hypot(im)), "({re}, {im}): {best}");
        }
        // σmax of P's right block column, and the residual of (36)
        let sp = sigma_max(&p.columns(m, m).clone_owned()).unwrap();
        prop_assert!(rel(cf.sigma_p_right(), sp) < 1e-10);
        let r_dense = lyapunov_residual(&a, &p, &q);
        prop_assert!((cf.residual() - r_dense).abs() < 1e-12, "{} vs {r_dense}", cf.residual());
    }

    /// The scan of σ(J̄) that reuses unchanged J̄ gives exactly the extremes of a dense SVD
    /// at every point, on chains of up to 6 robots with shapes that change or repeat.
    #[test]
    fn jbar_sigma_matches_a_dense_svd_at_every_point(
        n in 2usize..7,
        shapes in proptest::collection::vec(
            (0.2..3.0f64, -3.0..3.0f64, -5.0..5.0f64), 1..5),
        repeats in proptest::collection::vec(1usize..4, 5),
    ) {
        let map = Chain::new(n, 0.0).unwrap();
        let m = map.dim();
        let mut ws = Workspace::new(m);
        let mut scan = JbarSigma::new(m);
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        let mut points = 0;
        for (s, (d, th, x)) in shapes.iter().enumerate() {
            for r in 0..repeats[s] {
                // the head moves at every point; the shape only between groups
                let mut z1 = vec![0.0; m];
                z1[0] = *x + r as f64;
                z1[1] = 0.5 * r as f64;
                for j in 1..n {
                    z1[2 * j] = d * (1.0 + 0.1 * j as f64);
                    z1[2 * j + 1] = th + 0.3 * j as f64;
                }
                scan.add(&map, 0.0, &z1, &mut ws).unwrap();
                points += 1;
                let sv = map.jbar(&z1).unwrap().singular_values();
                lo = lo.min(sv.min());
                hi = hi.max(sv.max());
            }
        }
        prop_assert_eq!(scan.points, points);
        // one SVD per group of equal shapes (consecutive groups may coincide only by chance)
        prop_assert!(scan.svds <= shapes.len());
        prop_assert!(rel(scan.min, lo) < 1e-12, "{} vs {lo}", scan.min);
        prop_assert!(rel(scan.max, hi) < 1e-12, "{} vs {hi}", scan.max);
    }
}

#[test]
fn a_changed_shape_is_seen_and_an_unchanged_one_skipped() {
    let map = Chain::new(3, 0.0).unwrap();
    let mut ws = Workspace::new(6);
    let mut scan = JbarSigma::new(6);
    let z = [0.0, 0.0, 1.0, 3.0, 1.0, 3.0];
    scan.add(&map, 0.0, &z, &mut ws).unwrap();
    // translation of the head: J̄ of a chain does not depend on x1, y1
    scan.add(&map, 0.1, &[5.0, -2.0, 1.0, 3.0, 1.0, 3.0], &mut ws)
        .unwrap();
    assert_eq!((scan.points, scan.svds), (2, 1));
    // the smallest change of one link length is a new J̄
    let d = 1.0 + 1e-9;
    scan.add(&map, 0.2, &[0.0, 0.0, 1.0, 3.0, d, 3.0], &mut ws)
        .unwrap();
    assert_eq!((scan.points, scan.svds), (3, 2));
}

#[test]
fn large_diagonal_analysis_is_closed_form_without_the_dense_check() {
    // 2m = 400 > CROSS_CHECK_MAX_DIM: no O(m³) step; the values are the per-coordinate ones
    let m = 200;
    assert!(2 * m > CROSS_CHECK_MAX_DIM);
    let k1: Vec<f64> = (0..m).map(|i| 0.25 + 0.01 * (i % 3) as f64).collect();
    let k2: Vec<f64> = (0..m).map(|i| 1.0 + 0.1 * (i % 2) as f64).collect();
    let l = Lyapunov::new(
        &Gains::Diagonal(k1.clone()),
        &Gains::Diagonal(k2.clone()),
        None,
    )
    .unwrap();
    assert_eq!(l.method, LyapunovMethod::ClosedForm);
    assert_eq!(l.cross_check, None);
    assert!(l.residual < 1e-14, "{}", l.residual);
    assert_eq!(l.p_eigenvalues.len(), 2 * m);
    assert_eq!(l.a_z_eigenvalues.len(), 2 * m);
    // coordinate 0: a = 0.25, b = 1: p12 = 2, p22 = 2.5, so σ(P_R col) = √(4 + 6.25)
    assert!((l.p[(0, m)] - 2.0).abs() < 1e-14);
    assert!((l.p[(m, m)] - 2.5).abs() < 1e-14);
    let expected = k1
        .iter()
        .zip(&k2)
        .map(|(&a, &b)| (1.0 / (2.0 * a)).hypot((1.0 / a + 1.0) / (2.0 * b)))
        .fold(0.0, f64::max);
    assert!(rel(l.sigma_p_right, expected) < 1e-14);
    // the rightmost eigenvalue of A_z: a = 0.25, b = 1.1 (real roots, the slow one
    // (−1.1 + √0.21)/2); a = 0.25, b = 1 is a double root −1/2, the others complex at −1/2
    let right = l
        .a_z_eigenvalues
        .iter()
        .map(|e| e.0)
        .fold(f64::NEG_INFINITY, f64::max);
    let slow = (-1.1 + 0.21f64.sqrt()) / 2.0;
    assert!((right - slow).abs() < 1e-12, "{right} vs {slow}");
}

#[test]
fn grouping_counts_repeated_values() {
    let g = group_repeated(&[0.5, 0.5, 0.5 + 1e-14, 1.0, 2.0, 2.0]);
    let v: Vec<(f64, usize)> = g.iter().map(|r| (r.value, r.multiplicity)).collect();
    assert_eq!(v, vec![(0.5, 3), (1.0, 1), (2.0, 2)]);
    assert!(group_repeated(&[]).is_empty());
    assert_eq!(group_repeated(&[0.0, 0.0])[0].multiplicity, 2);
}

#[test]
fn chain_scenario_analysis_uses_one_svd_and_prints_multiplicities() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/chain5_circle.ron");
    let sc = formation_scenario::Scenario::load(&path).unwrap();
    let a = analyze(&sc, Some(0.01), None).unwrap();
    // the shape is constant along z¹_d: J̄ is evaluated at every period, factored once
    assert_eq!(a.sigma_points, 1201);
    assert_eq!(a.sigma_svds, 1);
    // against the dense SVD of J̄(z¹_d(0))
    let map = sc.formation_map();
    let m = map.dim();
    let (mut z1, mut z2, mut z2d) = (vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    sc.desired_trajectory()
        .sample(0.0, &mut z1, &mut z2, &mut z2d);
    let sv = map.jbar(&z1).unwrap().singular_values();
    assert!(rel(a.sigma_min_jbar, sv.min()) < 1e-12);
    assert!(rel(a.sigma_max_jbar, sv.max()) < 1e-12);
    // 20 eigenvalues of P: two coordinate kinds (k = 0.25/1 and 0.36/1.2), each giving two
    let total: usize = a.p_eigenvalue_groups.iter().map(|g| g.multiplicity).sum();
    assert_eq!(total, 20);
    assert!(
        a.p_eigenvalue_groups.len() <= 4,
        "{:?}",
        a.p_eigenvalue_groups
    );
    let text = format_analysis(&a);
    assert!(text.contains(" × "), "{text}");
    assert!(text.contains("20 in all"), "{text}");
}

proptest! {
    /// The block form of A_z, Q and P is their dense matrix entry for entry, serializes
    /// as the dense matrix's rows, and its quadratic form V is the dense one.
    #[test]
    fn block_form_is_its_dense_matrix(
        k1 in proptest::collection::vec(0.05..5.0f64, 1..9),
        k2s in proptest::collection::vec(0.05..5.0f64, 9),
        qs in proptest::collection::vec(0.1..4.0f64, 18),
        e in proptest::collection::vec(-2.0..2.0f64, 18),
    ) {
        use formation_core::analysis::BlockMatrix;
        let m = k1.len();
        let k2 = k2s[..m].to_vec();
        let mut qd = qs[..m].to_vec();
        qd.extend_from_slice(&qs[9..9 + m]);
        let q = BlockMatrix::diagonal(&qd);
        let l = Lyapunov::new(&Gains::Diagonal(k1.clone()), &Gains::Diagonal(k2.clone()), Some(&q))
            .unwrap();
        let blocks = matches!(l.p, BlockMatrix::DiagonalBlocks { .. });
        prop_assert!(blocks, "P not in block form");
        let a = closed_loop_matrix(
            &DMatrix::from_diagonal(&k1.clone().into()),
            &DMatrix::from_diagonal(&k2.clone().into()),
        )
        .unwrap();
        prop_assert_eq!(l.a_z.to_dense(), a.clone());
        prop_assert_eq!(l.q.to_dense(), DMatrix::from_diagonal(&qd.clone().into()));
        let p = l.p.to_dense();
        for i in 0..2 * m {
            for j in 0..2 * m {
                prop_assert_eq!(l.p[(i, j)], p[(i, j)]);
            }
        }
        // the same JSON as the dense rows
        let rows: Vec<Vec<f64>> = (0..2 * m).map(|i| p.row(i).iter().copied().collect()).collect();
        prop_assert_eq!(serde_json::to_string(&l.p).unwrap(), serde_json::to_string(&rows).unwrap());
        // V = z̃ᵀPz̃ against the dense product, and P solves (36) densely
        let z = formation_core::nalgebra::DVector::from_vec(
            e[..m].iter().chain(&e[9..9 + m]).copied().collect());
        let v_dense = (z.transpose() * &p * &z)[(0, 0)];
        let v = l.v(&e[..m], &e[9..9 + m]);
        prop_assert!((v - v_dense).abs() <= 1e-12 * (1.0 + v_dense.abs()), "{v} vs {v_dense}");
        prop_assert!(lyapunov_residual(&a, &p, &l.q.to_dense()) < 1e-12);
        // the dense path gives the same P
        let full = |d: &[f64]| Gains::Full((0..m).map(|i| (0..m).map(|j| if i == j { d[i] } else { 0.0 }).collect()).collect());
        let dense = Lyapunov::new(&full(&k1), &full(&k2), Some(&l.q.to_dense().into())).unwrap();
        let is_dense = matches!(dense.p, BlockMatrix::Dense(_));
        prop_assert!(is_dense, "P not dense");
        prop_assert!((&dense.p.to_dense() - &p).norm() / p.norm() < 1e-10);
    }
}

/// Columns of the dense `J` as sparse lists, as the σ scan builds them.
fn sparse_columns(j: &DMatrix<f64>) -> Vec<Vec<(usize, f64)>> {
    (0..j.ncols())
        .map(|c| {
            (0..j.nrows())
                .filter(|&r| j[(r, c)] != 0.0)
                .map(|r| (r, j[(r, c)]))
                .collect()
        })
        .collect()
}

proptest! {
    /// The banded bisection gives the extreme singular values of J̄ = J⁻¹ of chains, to
    /// the accuracy of a method on JᵀJ (1e-9 relative for these shapes), against faer's
    /// dense SVD of J̄; and the σ scan takes that path beyond 64 components.
    #[test]
    fn banded_gram_matches_the_dense_svd_on_chains(
        n in 2usize..60,
        d in proptest::collection::vec(0.3..3.0f64, 60),
        th in proptest::collection::vec(-3.0..3.0f64, 60),
    ) {
        use formation_core::analysis::{banded_gram_extremes, singular_values};
        let map = Chain::new(n, -std::f64::consts::PI).unwrap();
        let m = map.dim();
        let mut z1 = vec![0.0; m];
        z1[0] = 0.4;
        z1[1] = -1.0;
        for j in 1..n {
            z1[2 * j] = d[j];
            z1[2 * j + 1] = th[j];
        }
        let mut xi = vec![0.0; m];
        map.inverse(&z1, &mut xi).unwrap();
        let jac = map.jacobian(&xi).unwrap();
        let (lo, hi) = banded_gram_extremes(m, &sparse_columns(&jac)).unwrap();
        let sv = singular_values(&map.jbar(&z1).unwrap()).unwrap();
        let smin = sv.iter().copied().fold(f64::INFINITY, f64::min);
        let smax = sv.iter().copied().fold(0.0, f64::max);
        prop_assert!(rel(1.0 / hi.sqrt(), smin) < 1e-9, "σmin {} vs {smin}", 1.0 / hi.sqrt());
        prop_assert!(rel(1.0 / lo.sqrt(), smax) < 1e-9, "σmax {} vs {smax}", 1.0 / lo.sqrt());
        // through the scan (banded beyond 64 components, dense below)
        let mut scan = JbarSigma::new(m);
        let mut ws = Workspace::new(m);
        scan.add(&map, 0.0, &z1, &mut ws).unwrap();
        prop_assert!(rel(scan.min, smin) < 1e-9 && rel(scan.max, smax) < 1e-9,
            "scan ({}, {}) vs ({smin}, {smax})", scan.min, scan.max);
    }
}

#[test]
fn a_gram_that_is_not_banded_is_left_to_the_dense_method() {
    use formation_core::analysis::banded_gram_extremes;
    // centroid and spread: every robot enters the centroid rows, so JᵀJ is full
    let map = formations::CentroidAndSpread::new(40, 0.0).unwrap();
    let m = map.dim();
    let xi: Vec<f64> = (0..m).map(|i| (i as f64 * 0.37).sin() * 3.0).collect();
    let jac = map.jacobian(&xi).unwrap();
    assert_eq!(banded_gram_extremes(m, &sparse_columns(&jac)), None);
    // a diagonal J: the Gram's eigenvalues are the squares
    let cols: Vec<Vec<(usize, f64)>> = (0..100).map(|i| vec![(i, 1.0 + i as f64)]).collect();
    let (lo, hi) = banded_gram_extremes(100, &cols).unwrap();
    assert!(
        rel(lo, 1.0) < 1e-14 && rel(hi, 10000.0) < 1e-14,
        "{lo} {hi}"
    );
    // a non-finite entry or a wrong shape is refused
    assert_eq!(banded_gram_extremes(1, &[vec![(0, f64::NAN)]]), None);
    assert_eq!(banded_gram_extremes(2, &[vec![(0, 1.0)]]), None);
}
