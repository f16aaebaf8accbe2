//! The Lyapunov analysis (34)-(37): P solves (36), is symmetric positive definite, the
//! closed form and Bartels–Stewart agree, and non-Hurwitz requests are clear errors.

use formation_core::Gains;
use formation_core::analysis::{
    AnalysisError, Lyapunov, LyapunovMethod, closed_loop_matrix, lyapunov_diagonal,
    lyapunov_residual, lyapunov_schur,
};
use formation_core::nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

/// Independent oracle: the Kronecker-vectorized equation
/// `(I ⊗ Aᵀ + Aᵀ ⊗ I) vec(P) = −vec(Q)` solved by dense LU.
fn kronecker_solve(a: &DMatrix<f64>, q: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let at = a.transpose();
    let mut k = DMatrix::zeros(n * n, n * n);
    for col in 0..n {
        for r in 0..n {
            for s in 0..n {
                // (I ⊗ Aᵀ): block (col, col) is Aᵀ
                k[(col * n + r, col * n + s)] += at[(r, s)];
                // (Aᵀ ⊗ I) vec(P) = vec(P A): column col of PA = Σ_s P[:, s] A[s, col]
                k[(col * n + r, s * n + r)] += a[(s, col)];
            }
        }
    }
    let b = -DVector::from_column_slice(q.as_slice());
    let x = k.lu().solve(&b).expect("nonsingular for Hurwitz A");
    DMatrix::from_column_slice(n, n, x.as_slice())
}

fn is_spd(p: &DMatrix<f64>) -> bool {
    (p - p.transpose()).norm() <= 1e-12 * p.norm() && p.clone().cholesky().is_some()
}

/// A random SPD matrix `B Bᵀ + c I` from entries in [−1, 1].
fn spd(m: usize, entries: &[f64], c: f64) -> DMatrix<f64> {
    let b = DMatrix::from_row_slice(m, m, &entries[..m * m]);
    &b * b.transpose() + DMatrix::identity(m, m) * c
}

fn full(m: &DMatrix<f64>) -> Gains {
    Gains::Full(
        (0..m.nrows())
            .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
            .collect(),
    )
}

proptest! {
    #[test]
    fn diagonal_gains_closed_form_solves_36_and_matches_schur(
        k1 in proptest::collection::vec(0.01..20.0f64, 1..7),
        k2s in proptest::collection::vec(0.01..20.0f64, 7),
        qs in proptest::collection::vec(0.1..10.0f64, 14),
    ) {
        let m = k1.len();
        let k2 = k2s[..m].to_vec();
        let (q1, q2) = (&qs[..m], &qs[7..7 + m]);
        let p = lyapunov_diagonal(&k1, &k2, q1, q2).unwrap();
        let a = closed_loop_matrix(
            &DMatrix::from_diagonal(&DVector::from_vec(k1.clone())),
            &DMatrix::from_diagonal(&DVector::from_vec(k2.clone())),
        ).unwrap();
        let mut qd = q1.to_vec();
        qd.extend_from_slice(q2);
        let q = DMatrix::from_diagonal(&DVector::from_vec(qd));
        let res = lyapunov_residual(&a, &p, &q);
        prop_assert!(res < 1e-10, "residual {res}");
        prop_assert!(is_spd(&p));
        let bs = lyapunov_schur(&a, &q).unwrap();
        let diff = (&bs - &p).norm() / p.norm();
        prop_assert!(diff < 1e-9, "closed form vs Bartels–Stewart: {diff}");
        let kr = kronecker_solve(&a, &q);
        prop_assert!((&kr - &p).norm() / p.norm() < 1e-8);
        // the library entry point picks the closed form and reports the cross-check
        let l = Lyapunov::new(&Gains::Diagonal(k1), &Gains::Diagonal(k2), Some(&q.clone().into()))
            .unwrap();
        prop_assert_eq!(l.method, LyapunovMethod::ClosedForm);
        prop_assert!(l.cross_check.unwrap() < 1e-9);
    }

    #[test]
    fn full_spd_gains_schur_solves_36(
        m in 1usize..6,
        e1 in proptest::collection::vec(-1.0..1.0f64, 25),
        e2 in proptest::collection::vec(-1.0..1.0f64, 25),
        c1 in 0.05..3.0f64,
        c2 in 0.05..3.0f64,
    ) {
        let k1 = spd(m, &e1, c1);
        let k2 = spd(m, &e2, c2);
        let l = Lyapunov::new(&full(&k1), &full(&k2), None).unwrap();
        prop_assert_eq!(l.method, LyapunovMethod::BartelsStewart);
        prop_assert!(l.residual < 1e-10, "residual {}", l.residual);
        let p = l.p.to_dense();
        prop_assert!(is_spd(&p));
        prop_assert!(l.p_eigenvalues[0] > 0.0);
        let kr = kronecker_solve(&l.a_z.to_dense(), &l.q.to_dense());
        let diff = (&kr - &p).norm() / p.norm();
        prop_assert!(diff < 1e-7, "Bartels–Stewart vs Kronecker: {diff}");
    }
}

#[test]
fn ultimate_bound_follows_its_definition() {
    let k1 = Gains::Diagonal(vec![0.36, 0.25, 0.25, 0.25]);
    let k2 = Gains::Diagonal(vec![1.2, 1.0, 1.0, 1.0]);
    let l = Lyapunov::new(&k1, &k2, None).unwrap();
    let b = l.bound(0.02);
    // σmax of P[:, 4..8] by an independent route: sqrt of λmax(P_Rᵀ P_R)
    let pr = l.p.to_dense().columns(4, 4).clone_owned();
    let g = pr.transpose() * &pr;
    let smax = g.symmetric_eigen().eigenvalues.max().sqrt();
    assert!((b.worst_case - 2.0 * 0.02 * smax).abs() < 1e-12);
    assert!((b.ball_radius - b.worst_case).abs() < 1e-15, "Q = I");
    let ev = l.p.to_dense().symmetric_eigen().eigenvalues;
    let ratio = (ev.max() / ev.min()).sqrt();
    assert!((b.ultimate_bound - b.ball_radius * ratio).abs() < 1e-12);
    assert!((b.level - ev.max() * b.ball_radius.powi(2)).abs() < 1e-12);
    assert_eq!(l.bound(0.0).ultimate_bound, 0.0);
}

#[test]
fn non_hurwitz_requests_are_clear_errors() {
    // a zero gain puts an eigenvalue at 0
    let e = Lyapunov::new(
        &Gains::Diagonal(vec![0.36, 0.0]),
        &Gains::Diagonal(vec![1.2, 1.0]),
        None,
    )
    .unwrap_err();
    assert!(matches!(e, AnalysisError::NotHurwitz { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains("not Hurwitz") && msg.contains("(34)"), "{msg}");
    // negative damping: eigenvalues in the right half plane
    let e = Lyapunov::new(
        &Gains::Diagonal(vec![1.0]),
        &Gains::Diagonal(vec![-0.5]),
        None,
    )
    .unwrap_err();
    match e {
        AnalysisError::NotHurwitz { re, .. } => assert!((re - 0.25).abs() < 1e-9, "{re}"),
        other => panic!("{other}"),
    }
    // an indefinite full K1
    let k1 = Gains::Full(vec![vec![1.0, 2.0], vec![2.0, 1.0]]);
    let k2 = Gains::Full(vec![vec![1.0, 0.0], vec![0.0, 1.0]]);
    let e = Lyapunov::new(&k1, &k2, None).unwrap_err();
    assert!(
        matches!(e, AnalysisError::NotHurwitz { re, .. } if re > 0.0),
        "{e}"
    );
    // a Q that is not positive definite
    let q = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, -1.0]));
    let e = Lyapunov::new(
        &Gains::Diagonal(vec![1.0]),
        &Gains::Diagonal(vec![1.0]),
        Some(&q.into()),
    )
    .unwrap_err();
    assert!(e.to_string().contains("Q"), "{e}");
}

#[test]
fn analyze_reports_the_contract_keys() {
    let sc = formation_scenario::Scenario::paper();
    let a = formation_scenario::analyze::analyze(&sc, Some(0.01), None).unwrap();
    let v = serde_json::to_value(&a).unwrap();
    for key in [
        "hurwitz",
        "p_eigenvalues",
        "ball_radius",
        "ultimate_bound",
        "a_min",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["hurwitz"], true);
    assert_eq!(a.p_eigenvalues.len(), 8);
    // (16) from the trajectory: max‖ḣ_d‖ = 0.05 m/s plus C_pe, over ω_max = 1.745 rad/s
    let expected = (0.05 + a.c_pe) / 1.745;
    assert!(
        (a.a_min - expected).abs() < 1e-9,
        "{} vs {expected}",
        a.a_min
    );
    // without uncertainty the error converges: zero bound
    let a0 = formation_scenario::analyze::analyze(&sc, None, None).unwrap();
    assert_eq!(a0.ultimate_bound, Some(0.0));
    assert!((a0.a_min - 0.05 / 1.745).abs() < 1e-9);
    assert!(formation_scenario::analyze::analyze(&sc, Some(-1.0), None).is_err());
    assert!(formation_scenario::analyze::parse_q("1,2,3", 4).is_err());
    let q = formation_scenario::analyze::parse_q("2", 4).unwrap();
    let aq = formation_scenario::analyze::analyze(&sc, Some(0.01), Some(&q)).unwrap();
    // P scales with Q, and so does the radius / λmin(Q) cancel: same ball radius
    assert!((aq.p_eigenvalues[0] - 2.0 * a.p_eigenvalues[0]).abs() < 1e-9);
    assert!((aq.ball_radius.unwrap() - a.ball_radius.unwrap()).abs() < 1e-9);
}
