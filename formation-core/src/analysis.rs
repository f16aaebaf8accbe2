//! Stability analysis of the closed loop (32)-(37): the error-dynamics matrix A_z (34),
//! the Lyapunov matrix P of (36), and the ultimate bound of (37) for bounded uncertainty.
//!
//! # Math
//! With the controller (31) and `ξ̈ = μ + Π` (26), the formation error
//! `z̃ = [z̃¹; z̃²]` (angle components of `z̃¹` wrapped into `(−π, π]`) obeys
//!
//! ```text
//! z̃' = A_z z̃ − [0; Π̄],   A_z = [[0, I], [−K1, −K2]]   (34),   Π̄ = J̄⁻¹ Π
//! ```
//!
//! `A_z` is Hurwitz for symmetric positive definite K1, K2. `P` solves the Lyapunov
//! equation `A_zᵀ P + P A_z = −Q` (36), `Q` symmetric positive definite (`Q = I` in the
//! paper). Along solutions, `V = z̃ᵀ P z̃` has
//! `V̇ = −z̃ᵀ Q z̃ − 2 z̃ᵀ P [0; Π̄] ≤ −λmin(Q) ‖z̃‖² + 2 ‖z̃‖ ‖P [0; Π̄]‖`,
//! so with `‖Π̄‖ ≤ π̄` V decreases outside the ball (37)
//!
//! ```text
//! ‖z̃‖ > r = 2 π̄ σmax(P_R) / λmin(Q),   P_R = P[:, m..2m] (P's right block column)
//! ```
//!
//! and the error ends up in the smallest level set `{V ≤ λmax(P) r²}` containing that ball,
//! inside `‖z̃‖ ≤ r √(λmax(P) / λmin(P))` (the *ultimate bound*). With `π̄ = 0`, `z̃ → 0`.
//!
//! # Solvers
//! - [`lyapunov_diagonal`]: for diagonal K1, K2 and Q the equation decouples into one 2 × 2
//!   problem per formation coordinate with the closed form given there.
//! - [`lyapunov_schur`]: Bartels–Stewart for any Hurwitz A: real Schur form `A = U T Uᵀ`,
//!   then the quasi-triangular equation `Tᵀ Y + Y T = −Uᵀ Q U` block by block
//!   (1 × 1 and 2 × 2 diagonal blocks), `P = U Y Uᵀ`.
//!
//! faer 0.24 keeps its real Schur decomposition crate-private, so the Schur factor comes
//! from nalgebra's Francis double-shift QR; the spectrum of A_z (Hurwitz test), the
//! eigenvalues of P and the singular values of P_R come from faer, independently.
//!
//! # References
//! De La Cruz & Carelli (2006), Section IV, eqs. (32)-(37); R. H. Bartels and
//! G. W. Stewart, "Solution of the matrix equation AX + XB = C", CACM 15 (1972).

use crate::controller::Gains;
use nalgebra::DMatrix;
use serde::Serialize;
use thiserror::Error;

/// Why an analysis could not be done.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum AnalysisError {
    /// A_z (34) has an eigenvalue with non-negative real part: no P solves (36) with P
    /// positive definite, and the closed loop is not asymptotically stable.
    #[error(
        "A_z (34) is not Hurwitz: eigenvalue {re:+.6e} {im:+.6e}i has real part >= 0, so no positive definite P solves (36); check that K1 and K2 are symmetric positive definite"
    )]
    NotHurwitz {
        /// Real part of the rightmost eigenvalue.
        re: f64,
        /// Its imaginary part.
        im: f64,
    },
    /// Matrices of incompatible or wrong shapes, or non-finite entries.
    #[error("invalid {what}: {reason}")]
    Invalid {
        /// Which argument.
        what: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A numerical step failed (Schur iteration did not converge, singular block).
    #[error("numerical failure in {step}")]
    Numerical {
        /// Which step.
        step: &'static str,
    },
}

/// A `2m × 2m` matrix of the analysis (A_z, Q, P), kept in the structure it has.
///
/// With diagonal K1, K2 and Q every one of them is `[[diag a, diag b], [diag c, diag d]]`:
/// four diagonal `m × m` blocks, O(m) storage instead of 4m² (a 1000-robot chain's P is
/// 32 KB instead of 128 MB). Anything else is dense. Entries are read with `matrix[(i, j)]`;
/// [`to_dense`](Self::to_dense) builds the dense matrix when one is needed. It serializes
/// as its rows (a list of `2m` lists of `2m` numbers, the same JSON for both forms),
/// streamed row by row without building the dense matrix.
#[derive(Debug, Clone, PartialEq)]
pub enum BlockMatrix {
    /// `[[diag tl, diag tr], [diag bl, diag br]]`, each of length m.
    DiagonalBlocks {
        /// The top-left block's diagonal.
        tl: Vec<f64>,
        /// The top-right block's diagonal.
        tr: Vec<f64>,
        /// The bottom-left block's diagonal.
        bl: Vec<f64>,
        /// The bottom-right block's diagonal.
        br: Vec<f64>,
    },
    /// Any `2m × 2m` matrix.
    Dense(DMatrix<f64>),
}

static ZERO: f64 = 0.0;

impl BlockMatrix {
    /// The diagonal matrix `diag(d)` (length 2m) in block form.
    pub fn diagonal(d: &[f64]) -> Self {
        let m = d.len() / 2;
        Self::DiagonalBlocks {
            tl: d[..m].to_vec(),
            tr: vec![0.0; m],
            bl: vec![0.0; m],
            br: d[m..2 * m].to_vec(),
        }
    }

    /// The `2m × 2m` identity in block form.
    pub fn identity(m: usize) -> Self {
        Self::diagonal(&vec![1.0; 2 * m])
    }

    /// Number of rows (= columns), 2m.
    pub fn dim(&self) -> usize {
        match self {
            Self::DiagonalBlocks { tl, .. } => 2 * tl.len(),
            Self::Dense(a) => a.nrows(),
        }
    }

    /// Whether the matrix is square (block form always is).
    pub fn is_square(&self) -> bool {
        match self {
            Self::DiagonalBlocks { .. } => true,
            Self::Dense(a) => a.is_square(),
        }
    }

    /// The dense matrix (O(m²) memory).
    pub fn to_dense(&self) -> DMatrix<f64> {
        match self {
            Self::Dense(a) => a.clone(),
            Self::DiagonalBlocks { tl, tr, bl, br } => {
                let m = tl.len();
                let mut a = DMatrix::zeros(2 * m, 2 * m);
                for i in 0..m {
                    a[(i, i)] = tl[i];
                    a[(i, m + i)] = tr[i];
                    a[(m + i, i)] = bl[i];
                    a[(m + i, m + i)] = br[i];
                }
                a
            }
        }
    }

    /// The diagonal entries, if the matrix is diagonal (every off-diagonal entry zero).
    pub fn diagonal_entries(&self) -> Option<Vec<f64>> {
        match self {
            Self::DiagonalBlocks { tl, tr, bl, br } => (tr.iter().chain(bl).all(|&v| v == 0.0))
                .then(|| tl.iter().chain(br).copied().collect()),
            Self::Dense(q) => (0..q.nrows())
                .all(|i| (0..q.ncols()).all(|j| i == j || q[(i, j)] == 0.0))
                .then(|| q.diagonal().iter().copied().collect()),
        }
    }

    /// Whether the matrix is the identity.
    pub fn is_identity(&self) -> bool {
        self.diagonal_entries()
            .is_some_and(|d| d.iter().all(|&v| v == 1.0))
    }

    /// Row `i` (length 2m).
    pub fn row(&self, i: usize) -> Vec<f64> {
        (0..self.dim()).map(|j| self[(i, j)]).collect()
    }

    /// The quadratic form `zᵀ M z` for `z = [e1; e2]` (each of length m), O(m) in block
    /// form.
    pub fn quadratic_form(&self, e1: &[f64], e2: &[f64]) -> f64 {
        match self {
            Self::DiagonalBlocks { tl, tr, bl, br } => (0..tl.len())
                .map(|i| {
                    let (x, y) = (e1[i], e2[i]);
                    x * tl[i] * x + x * tr[i] * y + y * bl[i] * x + y * br[i] * y
                })
                .sum(),
            Self::Dense(p) => {
                let m = e1.len();
                let z = |i: usize| if i < m { e1[i] } else { e2[i - m] };
                let mut v = 0.0;
                for i in 0..2 * m {
                    for j in 0..2 * m {
                        v += z(i) * p[(i, j)] * z(j);
                    }
                }
                v
            }
        }
    }
}

impl From<DMatrix<f64>> for BlockMatrix {
    fn from(a: DMatrix<f64>) -> Self {
        Self::Dense(a)
    }
}

impl std::ops::Index<(usize, usize)> for BlockMatrix {
    type Output = f64;
    /// Entry `(i, j)`.
    ///
    /// # Panics
    /// An index out of range.
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        match self {
            Self::Dense(a) => &a[(i, j)],
            Self::DiagonalBlocks { tl, tr, bl, br } => {
                let m = tl.len();
                assert!(i < 2 * m && j < 2 * m, "({i}, {j}) outside {0}×{0}", 2 * m);
                let (bi, bj, ii, jj) = (i / m, j / m, i % m, j % m);
                if ii != jj {
                    return &ZERO;
                }
                match (bi, bj) {
                    (0, 0) => &tl[ii],
                    (0, _) => &tr[ii],
                    (_, 0) => &bl[ii],
                    _ => &br[ii],
                }
            }
        }
    }
}

impl Serialize for BlockMatrix {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        struct Row<'a>(&'a BlockMatrix, usize);
        impl Serialize for Row<'_> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let n = self.0.dim();
                let mut seq = s.serialize_seq(Some(n))?;
                for j in 0..n {
                    seq.serialize_element(&self.0[(self.1, j)])?;
                }
                seq.end()
            }
        }
        let n = self.dim();
        let mut seq = s.serialize_seq(Some(n))?;
        for i in 0..n {
            seq.serialize_element(&Row(self, i))?;
        }
        seq.end()
    }
}

/// A_z of (34): `[[0, I], [−K1, −K2]]`, size `2m × 2m` for `m × m` gains.
///
/// # Errors
/// Non-square or mismatched gains, non-finite entries.
pub fn closed_loop_matrix(
    k1: &DMatrix<f64>,
    k2: &DMatrix<f64>,
) -> Result<DMatrix<f64>, AnalysisError> {
    let m = k1.nrows();
    check_gains(k1.shape(), k2.shape(), k1.iter().chain(k2.iter()))?;
    let mut a = DMatrix::zeros(2 * m, 2 * m);
    for i in 0..m {
        a[(i, m + i)] = 1.0;
        for j in 0..m {
            a[(m + i, j)] = -k1[(i, j)];
            a[(m + i, m + j)] = -k2[(i, j)];
        }
    }
    Ok(a)
}

/// K1 and K2 of shapes `s1`, `s2` are both m × m with finite `entries`.
fn check_gains<'a>(
    s1: (usize, usize),
    s2: (usize, usize),
    mut entries: impl Iterator<Item = &'a f64>,
) -> Result<(), AnalysisError> {
    if s1.0 != s1.1 || s2 != s1 {
        return Err(AnalysisError::Invalid {
            what: "gains",
            reason: format!(
                "K1 is {}×{}, K2 is {}×{}: both must be m×m",
                s1.0, s1.1, s2.0, s2.1
            ),
        });
    }
    if entries.any(|v| !v.is_finite()) {
        return Err(AnalysisError::Invalid {
            what: "gains",
            reason: "non-finite entry".into(),
        });
    }
    Ok(())
}

fn to_faer(a: &DMatrix<f64>) -> faer::Mat<f64> {
    faer::Mat::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)])
}

/// Eigenvalues `(re, im)` of a square matrix, by faer's dense eigensolver.
///
/// # Errors
/// The eigenvalue iteration did not converge.
pub fn eigenvalues(a: &DMatrix<f64>) -> Result<Vec<(f64, f64)>, AnalysisError> {
    let ev = to_faer(a)
        .eigenvalues()
        .map_err(|_| AnalysisError::Numerical {
            step: "eigenvalues of A_z",
        })?;
    Ok(ev.iter().map(|c| (c.re, c.im)).collect())
}

/// Eigenvalues of a symmetric matrix in non-decreasing order (faer).
///
/// # Errors
/// The iteration did not converge.
pub fn symmetric_eigenvalues(p: &DMatrix<f64>) -> Result<Vec<f64>, AnalysisError> {
    to_faer(p)
        .self_adjoint_eigenvalues(faer::Side::Lower)
        .map_err(|_| AnalysisError::Numerical {
            step: "eigenvalues of P",
        })
}

/// Largest singular value of a matrix (faer's SVD).
///
/// # Errors
/// The SVD did not converge.
pub fn sigma_max(a: &DMatrix<f64>) -> Result<f64, AnalysisError> {
    let s = to_faer(a)
        .singular_values()
        .map_err(|_| AnalysisError::Numerical {
            step: "singular values",
        })?;
    Ok(s.first().copied().unwrap_or(0.0))
}

/// All singular values of a matrix, non-increasing (faer's SVD).
///
/// # Errors
/// The SVD did not converge.
pub fn singular_values(a: &DMatrix<f64>) -> Result<Vec<f64>, AnalysisError> {
    to_faer(a)
        .singular_values()
        .map_err(|_| AnalysisError::Numerical {
            step: "singular values",
        })
}

/// Up to this many columns [`singular_value_extremes`] uses the SVD; beyond, the
/// eigenvalues of the Gram matrix.
pub const GRAM_MIN_COLS: usize = 64;

/// `(σmin, σmax)` of a matrix with at least one row and column.
///
/// # Math
/// Up to [`GRAM_MIN_COLS`] columns: faer's SVD. Beyond: `σ = √λ(AᵀA)` from the symmetric
/// eigenvalues of the Gram matrix (a matrix product and a tridiagonalization, a few
/// times cheaper than the SVD); squaring costs accuracy at the small end: the absolute
/// error of σmin² is about `ε σmax²`, so σmin has relative error about
/// `ε κ(A)² / 2` (1e-9 for κ = 3000, a chain of 1000 robots).
///
/// # Errors
/// An empty matrix, or the SVD / eigenvalue iteration not converging.
pub fn singular_value_extremes(a: &DMatrix<f64>) -> Result<(f64, f64), AnalysisError> {
    if a.nrows() == 0 || a.ncols() == 0 {
        return Err(AnalysisError::Invalid {
            what: "matrix",
            reason: "empty".into(),
        });
    }
    if a.ncols() <= GRAM_MIN_COLS {
        let sv = singular_values(a)?;
        let lo = sv.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = sv.iter().copied().fold(0.0, f64::max);
        return Ok((lo, hi));
    }
    let f = to_faer(a);
    let g = f.as_ref().transpose() * f.as_ref();
    let ev =
        g.self_adjoint_eigenvalues(faer::Side::Lower)
            .map_err(|_| AnalysisError::Numerical {
                step: "eigenvalues of J̄ᵀJ̄",
            })?;
    let lo = ev.iter().copied().fold(f64::INFINITY, f64::min).max(0.0);
    let hi = ev.iter().copied().fold(0.0, f64::max);
    Ok((lo.sqrt(), hi.sqrt()))
}

/// The widest half-bandwidth [`banded_gram_extremes`] accepts.
pub const MAX_HALF_BANDWIDTH: usize = 16;

/// `(λmin, λmax)` of the Gram matrix `JᵀJ` of a sparse square `m × m` matrix `J` given by
/// its columns (`columns[c]` lists the nonzero entries `(row, value)` of column c), when
/// `JᵀJ` is banded: O(m w²) per bisection step for half-bandwidth `w`, O(m w) memory.
/// Returns `None` when `w` exceeds [`MAX_HALF_BANDWIDTH`] (the caller then uses a dense
/// method), or for an empty or non-finite matrix.
///
/// # Math
/// `(JᵀJ)_ab = Σ_r J_ra J_rb` is assembled from the rows' nonzeros in band storage. The
/// number of eigenvalues below a shift s is the number of negative pivots of the
/// `LDLᵀ` factorization of `JᵀJ − sI` (Sylvester's law of inertia; the band
/// factorization without pivoting, a zero pivot replaced by `−ε‖JᵀJ‖`). Bisection on
/// that count from the Gershgorin interval gives λmin and λmax to a relative width of
/// 4ε (at most 200 steps). As for any method on `JᵀJ`, the absolute error of λmin is
/// about `ε λmax`.
///
/// For a chain the rows of `J = ∂φ₁/∂ξ` (the link of robot j involves robots j and its
/// parent only) make `JᵀJ` block tridiagonal: `w = 3`.
pub fn banded_gram_extremes(m: usize, columns: &[Vec<(usize, f64)>]) -> Option<(f64, f64)> {
    if m == 0 || columns.len() != m {
        return None;
    }
    // rows' nonzeros
    let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); m];
    for (c, col) in columns.iter().enumerate() {
        for &(r, v) in col {
            if r >= m || !v.is_finite() {
                return None;
            }
            if v != 0.0 {
                rows[r].push((c, v));
            }
        }
    }
    let w = rows
        .iter()
        .filter_map(|r| {
            let lo = r.iter().map(|e| e.0).min()?;
            let hi = r.iter().map(|e| e.0).max()?;
            Some(hi - lo)
        })
        .max()
        .unwrap_or(0);
    if w > MAX_HALF_BANDWIDTH {
        return None;
    }
    // band[i * (w + 1) + k] = A(i, i − k), k = 0..=w
    let stride = w + 1;
    let mut band = vec![0.0; m * stride];
    for r in &rows {
        for &(a, va) in r {
            for &(b, vb) in r {
                if b <= a {
                    band[a * stride + (a - b)] += va * vb;
                }
            }
        }
    }
    // Gershgorin interval
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..m {
        let mut radius = 0.0;
        for k in 1..=w {
            if i >= k {
                radius += band[i * stride + k].abs();
            }
            if i + k < m {
                radius += band[(i + k) * stride + k].abs();
            }
        }
        let d = band[i * stride];
        lo = lo.min(d - radius);
        hi = hi.max(d + radius);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let norm = hi.abs().max(lo.abs()).max(f64::MIN_POSITIVE);
    let (lo, hi) = (lo.max(0.0) - 1e-3 * norm, hi + 1e-3 * norm);
    // L stored like the band (unit diagonal implicit), pivots d
    let mut l = vec![0.0; m * stride];
    let mut d = vec![0.0; m];
    let mut below = |s: f64| -> usize {
        let mut negative = 0;
        for i in 0..m {
            let j0 = i.saturating_sub(w);
            // L(i, j) for j in j0..i: (A(i, j) − Σ_k L(i,k) d_k L(j,k)) / d_j
            for j in j0..i {
                let mut v = band[i * stride + (i - j)];
                let k0 = j0.max(j.saturating_sub(w));
                for k in k0..j {
                    v -= l[i * stride + (i - k)] * d[k] * l[j * stride + (j - k)];
                }
                l[i * stride + (i - j)] = v / d[j];
            }
            let mut v = band[i * stride] - s;
            for k in j0..i {
                let lik = l[i * stride + (i - k)];
                v -= lik * lik * d[k];
            }
            if v == 0.0 {
                v = -f64::EPSILON * norm;
            }
            d[i] = v;
            if v < 0.0 {
                negative += 1;
            }
        }
        negative
    };
    // λmin = inf{s : below(s) ≥ 1}, λmax = inf{s : below(s) ≥ m}
    let mut bisect = |count: usize| -> f64 {
        let (mut a, mut b) = (lo, hi);
        for _ in 0..200 {
            let mid = 0.5 * (a + b);
            if below(mid) >= count {
                b = mid;
            } else {
                a = mid;
            }
            if b - a <= 4.0 * f64::EPSILON * b.abs().max(a.abs()) {
                break;
            }
        }
        0.5 * (a + b)
    };
    let (min, max) = (bisect(1), bisect(m));
    (min.is_finite() && max.is_finite()).then_some((min.max(0.0), max))
}

/// Checks that `a` is Hurwitz: every eigenvalue has a negative real part. Returns the
/// rightmost eigenvalue `(re, im)`.
///
/// # Errors
/// [`AnalysisError::NotHurwitz`] naming the rightmost eigenvalue.
pub fn require_hurwitz(a: &DMatrix<f64>) -> Result<(f64, f64), AnalysisError> {
    let ev = eigenvalues(a)?;
    let right = ev
        .iter()
        .copied()
        .max_by(|x, y| x.0.total_cmp(&y.0))
        .unwrap_or((f64::NEG_INFINITY, 0.0));
    if right.0 < 0.0 {
        Ok(right)
    } else {
        Err(AnalysisError::NotHurwitz {
            re: right.0,
            im: right.1,
        })
    }
}

/// Closed-form solution of (36) for diagonal gains `K1 = diag(k1)`, `K2 = diag(k2)` and
/// `Q = diag(q1, q2)` (`q1` weighting z̃¹, `q2` weighting z̃², each of length m).
///
/// # Math
/// Per coordinate, `A = [[0, 1], [−a, −b]]` (a = k1ᵢ [1/s²], b = k2ᵢ [1/s]) and
/// `Q = diag(q₁, q₂)`; `AᵀP + PA = −Q` gives
///
/// ```text
/// p₁₂ = q₁ / (2a),   p₂₂ = (q₁/a + q₂) / (2b),   p₁₁ = b p₁₂ + a p₂₂
/// ```
///
/// (for `Q = I`: `p₁₂ = 1/(2a)`, `p₂₂ = (1 + a)/(2ab)`, `p₁₁ = (1 + a)/(2b) + b/(2a)`).
/// P is assembled in the order `z̃ = [z̃¹; z̃²]`: `P = [[diag p₁₁, diag p₁₂], [diag p₁₂, diag p₂₂]]`.
///
/// # Errors
/// Lengths differ, or an entry of k1, k2 is not finite and > 0 (then A_z is not
/// Hurwitz: [`AnalysisError::NotHurwitz`] with the offending eigenvalue), or q not > 0.
pub fn lyapunov_diagonal(
    k1: &[f64],
    k2: &[f64],
    q1: &[f64],
    q2: &[f64],
) -> Result<DMatrix<f64>, AnalysisError> {
    Ok(DiagonalLyapunov::new(k1, k2, q1, q2)?.dense())
}

/// Above this size of A_z (`2m`), [`Lyapunov::new`] does not cross-check the closed form
/// against the O(m³) Bartels–Stewart solver (the tests compare them on small formations).
pub const CROSS_CHECK_MAX_DIM: usize = 128;

/// Sorts eigenvalues `(re, im)` by real part, then imaginary part (a canonical order for
/// both solvers).
pub fn sort_complex(ev: &mut [(f64, f64)]) {
    ev.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
}

/// The closed-form solution of (36) for diagonal gains and diagonal Q, kept per
/// coordinate: O(m) storage, and every spectrum of the analysis in closed form.
///
/// # Math
/// Coordinate i decouples into `A = [[0, 1], [−a, −b]]` (a = k1ᵢ [1/s²], b = k2ᵢ [1/s]),
/// `Q = diag(q₁, q₂)`, with P as in [`lyapunov_diagonal`]. Then exactly:
/// - the eigenvalues of A_z (34) are the roots of `s² + b s + a` for every i;
/// - the eigenvalues of P are those of each 2 × 2 block,
///   `(p₁₁ + p₂₂)/2 ± √(((p₁₁ − p₂₂)/2)² + p₁₂²)`;
/// - the columns of P's right block column `P_R = P[:, m..2m]` are orthogonal (column i
///   has `p₁₂` in row i and `p₂₂` in row m + i), so `σmax(P_R) = maxᵢ √(p₁₂² + p₂₂²)`;
/// - the residual of (36) is the Frobenius sum of the 2 × 2 residuals.
#[derive(Debug, Clone, PartialEq)]
pub struct DiagonalLyapunov {
    /// Per coordinate `[a, b, q₁, q₂, p₁₁, p₁₂, p₂₂]`.
    coords: Vec<[f64; 7]>,
}

impl DiagonalLyapunov {
    /// Solves (36) per coordinate (see [`lyapunov_diagonal`] for the formulas).
    ///
    /// # Errors
    /// As [`lyapunov_diagonal`]: lengths differ, a gain not finite and > 0
    /// ([`AnalysisError::NotHurwitz`]), or a Q entry not finite and > 0.
    pub fn new(k1: &[f64], k2: &[f64], q1: &[f64], q2: &[f64]) -> Result<Self, AnalysisError> {
        let m = k1.len();
        if k2.len() != m || q1.len() != m || q2.len() != m {
            return Err(AnalysisError::Invalid {
                what: "diagonal gains",
                reason: format!(
                    "lengths k1 {}, k2 {}, q1 {}, q2 {} must agree",
                    m,
                    k2.len(),
                    q1.len(),
                    q2.len()
                ),
            });
        }
        let mut coords = Vec::with_capacity(m);
        for i in 0..m {
            let (a, b) = (k1[i], k2[i]);
            if !(a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0) {
                // roots of s² + b s + a: report the rightmost
                let disc = b * b - 4.0 * a;
                let (re, im) = if disc >= 0.0 {
                    ((-b + disc.sqrt()) / 2.0, 0.0)
                } else {
                    (-b / 2.0, (-disc).sqrt() / 2.0)
                };
                return Err(AnalysisError::NotHurwitz { re, im });
            }
            if !(q1[i] > 0.0 && q2[i] > 0.0 && q1[i].is_finite() && q2[i].is_finite()) {
                return Err(AnalysisError::Invalid {
                    what: "Q",
                    reason: format!("diagonal entries must be finite and > 0 (coordinate {i})"),
                });
            }
            let p12 = q1[i] / (2.0 * a);
            let p22 = (q1[i] / a + q2[i]) / (2.0 * b);
            let p11 = b * p12 + a * p22;
            coords.push([a, b, q1[i], q2[i], p11, p12, p22]);
        }
        Ok(Self { coords })
    }

    /// Number of formation components m.
    pub fn m(&self) -> usize {
        self.coords.len()
    }

    /// P in block form, in the order `z̃ = [z̃¹; z̃²]`: `[[diag p₁₁, diag p₁₂], [diag p₁₂, diag p₂₂]]`.
    pub fn blocks(&self) -> BlockMatrix {
        BlockMatrix::DiagonalBlocks {
            tl: self.coords.iter().map(|c| c[4]).collect(),
            tr: self.coords.iter().map(|c| c[5]).collect(),
            bl: self.coords.iter().map(|c| c[5]).collect(),
            br: self.coords.iter().map(|c| c[6]).collect(),
        }
    }

    /// The dense `2m × 2m` P in the order `z̃ = [z̃¹; z̃²]`.
    pub fn dense(&self) -> DMatrix<f64> {
        let m = self.m();
        let mut p = DMatrix::zeros(2 * m, 2 * m);
        for (i, c) in self.coords.iter().enumerate() {
            p[(i, i)] = c[4];
            p[(i, m + i)] = c[5];
            p[(m + i, i)] = c[5];
            p[(m + i, m + i)] = c[6];
        }
        p
    }

    /// The 2m eigenvalues of A_z (34), roots of `s² + k2ᵢ s + k1ᵢ`, sorted by
    /// [`sort_complex`] \[1/s\].
    pub fn a_z_eigenvalues(&self) -> Vec<(f64, f64)> {
        let mut ev = Vec::with_capacity(2 * self.m());
        for c in &self.coords {
            let (a, b) = (c[0], c[1]);
            let disc = b * b - 4.0 * a;
            if disc >= 0.0 {
                // the root of larger magnitude without cancellation, the other from a = s₁s₂
                let s1 = -(b + disc.sqrt()) / 2.0;
                ev.push((s1, 0.0));
                ev.push((a / s1, 0.0));
            } else {
                let im = (-disc).sqrt() / 2.0;
                ev.push((-b / 2.0, -im));
                ev.push((-b / 2.0, im));
            }
        }
        sort_complex(&mut ev);
        ev
    }

    /// The 2m eigenvalues of P, non-decreasing.
    pub fn p_eigenvalues(&self) -> Vec<f64> {
        let mut ev = Vec::with_capacity(2 * self.m());
        for c in &self.coords {
            let (p11, p12, p22) = (c[4], c[5], c[6]);
            let mean = 0.5 * (p11 + p22);
            let r = (0.5 * (p11 - p22)).hypot(p12);
            let hi = mean + r;
            // the smaller from det = λ₁λ₂ (no cancellation)
            let lo = (p11 * p22 - p12 * p12) / hi;
            ev.push(lo);
            ev.push(hi);
        }
        ev.sort_by(f64::total_cmp);
        ev
    }

    /// `σmax(P[:, m..2m]) = maxᵢ √(p₁₂² + p₂₂²)`.
    pub fn sigma_p_right(&self) -> f64 {
        self.coords
            .iter()
            .map(|c| c[5].hypot(c[6]))
            .fold(0.0, f64::max)
    }

    /// The relative residual `‖A_zᵀP + PA_z + Q‖_F / ‖Q‖_F` of (36), in O(m).
    pub fn residual(&self) -> f64 {
        let (mut r2, mut q2) = (0.0, 0.0);
        for c in &self.coords {
            let [a, b, qa, qb, p11, p12, p22] = *c;
            // AᵀP + PA + Q for A = [[0, 1], [−a, −b]]
            let r11 = -2.0 * a * p12 + qa;
            let r12 = p11 - b * p12 - a * p22;
            let r22 = 2.0 * p12 - 2.0 * b * p22 + qb;
            r2 += r11 * r11 + 2.0 * r12 * r12 + r22 * r22;
            q2 += qa * qa + qb * qb;
        }
        r2.sqrt() / q2.sqrt().max(f64::MIN_POSITIVE)
    }
}

/// Solves the Lyapunov equation `AᵀP + PA = −Q` (36) by Bartels–Stewart on the real Schur
/// form of A. Returns the symmetric P.
///
/// # Errors
/// A not square, Q of another size or not symmetric, A not Hurwitz (checked first), or
/// the Schur iteration failing.
pub fn lyapunov_schur(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>, AnalysisError> {
    let n = a.nrows();
    if a.ncols() != n || q.nrows() != n || q.ncols() != n {
        return Err(AnalysisError::Invalid {
            what: "Lyapunov equation",
            reason: format!(
                "A is {}×{} and Q is {}×{}: both must be n×n",
                a.nrows(),
                a.ncols(),
                q.nrows(),
                q.ncols()
            ),
        });
    }
    check_symmetric(q, "Q")?;
    require_hurwitz(a)?;
    let schur = nalgebra::linalg::Schur::try_new(a.clone(), f64::EPSILON, 10_000).ok_or(
        AnalysisError::Numerical {
            step: "real Schur decomposition of A_z",
        },
    )?;
    let (u, t) = schur.unpack();
    let c = -(u.transpose() * q * &u);
    // diagonal blocks of the quasi-triangular T
    let mut starts = Vec::new();
    let mut i = 0;
    while i < n {
        starts.push(i);
        let two = i + 1 < n
            && t[(i + 1, i)].abs() > f64::EPSILON * (t[(i, i)].abs() + t[(i + 1, i + 1)].abs());
        i += if two { 2 } else { 1 };
    }
    starts.push(n);
    let nb = starts.len() - 1;
    let mut y = DMatrix::<f64>::zeros(n, n);
    for bi in 0..nb {
        let (i0, i1) = (starts[bi], starts[bi + 1]);
        for bj in 0..nb {
            let (j0, j1) = (starts[bj], starts[bj + 1]);
            let (p, qn) = (i1 - i0, j1 - j0);
            // rhs = C_IJ − Σ_{K<I} T_KIᵀ Y_KJ − Σ_{K<J} Y_IK T_KJ
            let mut rhs = c.view((i0, j0), (p, qn)).clone_owned();
            if i0 > 0 {
                rhs -= t.view((0, i0), (i0, p)).transpose() * y.view((0, j0), (i0, qn));
            }
            if j0 > 0 {
                rhs -= y.view((i0, 0), (p, j0)) * t.view((0, j0), (j0, qn));
            }
            // T_IIᵀ Y + Y T_JJ = rhs, vectorized column-major:
            // (I_q ⊗ T_IIᵀ + T_JJᵀ ⊗ I_p) vec(Y) = vec(rhs)
            let tii = t.view((i0, i0), (p, p));
            let tjj = t.view((j0, j0), (qn, qn));
            let mut k = DMatrix::<f64>::zeros(p * qn, p * qn);
            for col in 0..qn {
                for r in 0..p {
                    for s in 0..p {
                        k[(col * p + r, col * p + s)] += tii[(s, r)];
                    }
                }
                for col2 in 0..qn {
                    let v = tjj[(col2, col)];
                    for r in 0..p {
                        k[(col * p + r, col2 * p + r)] += v;
                    }
                }
            }
            let b = nalgebra::DVector::from_column_slice(rhs.as_slice());
            let sol = k.lu().solve(&b).ok_or(AnalysisError::Numerical {
                step: "Bartels–Stewart block solve (λi + λj = 0)",
            })?;
            for col in 0..qn {
                for r in 0..p {
                    y[(i0 + r, j0 + col)] = sol[col * p + r];
                }
            }
        }
    }
    let x = &u * y * u.transpose();
    Ok((&x + x.transpose()) * 0.5)
}

fn check_symmetric(q: &DMatrix<f64>, what: &'static str) -> Result<(), AnalysisError> {
    let n = q.nrows();
    for i in 0..n {
        for j in 0..n {
            let (a, b) = (q[(i, j)], q[(j, i)]);
            if !a.is_finite() || (a - b).abs() > 1e-12 * (1.0 + a.abs()) {
                return Err(AnalysisError::Invalid {
                    what,
                    reason: format!(
                        "must be finite and symmetric: [{i}][{j}] = {a}, [{j}][{i}] = {b}"
                    ),
                });
            }
        }
    }
    Ok(())
}

/// The relative residual `‖AᵀP + PA + Q‖_F / ‖Q‖_F` of (36).
pub fn lyapunov_residual(a: &DMatrix<f64>, p: &DMatrix<f64>, q: &DMatrix<f64>) -> f64 {
    let r = a.transpose() * p + p * a + q;
    r.norm() / q.norm().max(f64::MIN_POSITIVE)
}

/// How P was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LyapunovMethod {
    /// [`lyapunov_diagonal`], cross-checked against [`lyapunov_schur`].
    ClosedForm,
    /// [`lyapunov_schur`] (general SPD gains or non-diagonal Q).
    BartelsStewart,
}

/// A_z, P and their spectra for given gains and Q.
///
/// With diagonal K1, K2 and Q every matrix is kept in block form ([`BlockMatrix`]) and
/// every spectrum comes in closed form ([`DiagonalLyapunov`]): O(m) time and memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Lyapunov {
    /// Number of formation components m.
    pub m: usize,
    /// A_z (34), `2m × 2m`.
    pub a_z: BlockMatrix,
    /// Q of (36).
    pub q: BlockMatrix,
    /// P of (36), symmetric positive definite.
    pub p: BlockMatrix,
    /// Eigenvalues of A_z `(re, im)`.
    pub a_z_eigenvalues: Vec<(f64, f64)>,
    /// Eigenvalues of P, non-decreasing.
    pub p_eigenvalues: Vec<f64>,
    /// Eigenvalues of Q, non-decreasing.
    pub q_eigenvalues: Vec<f64>,
    /// Method used for P.
    pub method: LyapunovMethod,
    /// Relative residual of (36) for P.
    pub residual: f64,
    /// Largest relative difference between the closed form and Bartels–Stewart, when
    /// both apply (diagonal gains and Q, `2m ≤` [`CROSS_CHECK_MAX_DIM`]).
    pub cross_check: Option<f64>,
    /// σmax of P's right block column `P[:, m..2m]` (the factor of Π̄ in (37)).
    pub sigma_p_right: f64,
}

/// The bound (37) for a given `π̄ ≥ ‖Π̄‖`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct UltimateBound {
    /// π̄, the bound on ‖Π̄‖ = ‖J̄⁻¹Π‖ [m/s², rad/s² mixed as z̃² is].
    pub pibar: f64,
    /// Worst case of `2‖P[0; Π̄]‖` over `‖Π̄‖ ≤ π̄`: `2 π̄ σmax(P_R)`.
    pub worst_case: f64,
    /// Radius r of the ball outside which V decreases: `worst_case / λmin(Q)`.
    pub ball_radius: f64,
    /// The level `c = λmax(P) r²` of the smallest level set `{V ≤ c}` containing the ball.
    pub level: f64,
    /// The ultimate bound on ‖z̃‖: `r √(λmax(P)/λmin(P))`.
    pub ultimate_bound: f64,
}

/// Q's eigenvalues `ev`, sorted and checked positive.
fn q_spectrum(mut ev: Vec<f64>) -> Result<Vec<f64>, AnalysisError> {
    ev.sort_by(f64::total_cmp);
    if ev.first().is_none_or(|&l| l.is_nan() || l <= 0.0) {
        return Err(AnalysisError::Invalid {
            what: "Q",
            reason: format!(
                "must be positive definite (smallest eigenvalue {:?})",
                ev.first()
            ),
        });
    }
    Ok(ev)
}

impl Lyapunov {
    /// Builds A_z from the gains and solves (36) for `q` (`None`: Q = I).
    ///
    /// Diagonal K1, K2 and Q use the closed form in O(m) (cross-checked against
    /// Bartels–Stewart up to `2m =` [`CROSS_CHECK_MAX_DIM`]); anything else uses
    /// Bartels–Stewart on dense matrices, O(m³).
    ///
    /// # Errors
    /// Mismatched sizes, non-finite gains, a non-Hurwitz A_z
    /// ([`AnalysisError::NotHurwitz`]), Q not symmetric positive definite, a numerical
    /// failure, or the two solvers disagreeing beyond 1e-8 relative.
    pub fn new(k1: &Gains, k2: &Gains, q: Option<&BlockMatrix>) -> Result<Self, AnalysisError> {
        let m = k1.dim();
        if let (Gains::Diagonal(d1), Gains::Diagonal(d2)) = (k1, k2) {
            check_gains((m, m), (d2.len(), d2.len()), d1.iter().chain(d2))?;
        }
        let q = q.cloned().unwrap_or_else(|| BlockMatrix::identity(m));
        if !q.is_square() || q.dim() != 2 * m {
            let (r, c) = match &q {
                BlockMatrix::Dense(a) => (a.nrows(), a.ncols()),
                b => (b.dim(), b.dim()),
            };
            return Err(AnalysisError::Invalid {
                what: "Q",
                reason: format!("is {r}×{c}, A_z is {0}×{0}", 2 * m),
            });
        }
        let q_diag = q.diagonal_entries();
        let this = match (k1, k2, &q_diag) {
            (Gains::Diagonal(d1), Gains::Diagonal(d2), Some(qd)) => {
                if let Some(v) = qd.iter().find(|v| !v.is_finite()) {
                    return Err(AnalysisError::Invalid {
                        what: "Q",
                        reason: format!("must be finite and symmetric: diagonal entry {v}"),
                    });
                }
                let q_eigenvalues = q_spectrum(qd.clone())?;
                let cf = DiagonalLyapunov::new(d1, d2, &qd[..m], &qd[m..])?;
                let a_z = BlockMatrix::DiagonalBlocks {
                    tl: vec![0.0; m],
                    tr: vec![1.0; m],
                    bl: d1.iter().map(|k| -k).collect(),
                    br: d2.iter().map(|k| -k).collect(),
                };
                // the dense Bartels–Stewart check is O(m³): only for small formations
                let cross_check = if 2 * m <= CROSS_CHECK_MAX_DIM {
                    let p = cf.dense();
                    let bs = lyapunov_schur(&a_z.to_dense(), &q.to_dense())?;
                    let diff = (&p - &bs).norm() / p.norm();
                    if diff > 1e-8 {
                        return Err(AnalysisError::Numerical {
                            step: "cross-check of the closed form against Bartels–Stewart",
                        });
                    }
                    Some(diff)
                } else {
                    None
                };
                Self {
                    m,
                    p: cf.blocks(),
                    a_z_eigenvalues: cf.a_z_eigenvalues(),
                    p_eigenvalues: cf.p_eigenvalues(),
                    q_eigenvalues,
                    method: LyapunovMethod::ClosedForm,
                    residual: cf.residual(),
                    cross_check,
                    sigma_p_right: cf.sigma_p_right(),
                    a_z,
                    q,
                }
            }
            _ => {
                let a_z = closed_loop_matrix(&k1.matrix(), &k2.matrix())?;
                let qm = q.to_dense();
                check_symmetric(&qm, "Q")?;
                let q_eigenvalues = q_spectrum(match q_diag {
                    Some(d) => d,
                    None => symmetric_eigenvalues(&qm)?,
                })?;
                let mut a_z_eigenvalues = eigenvalues(&a_z)?;
                sort_complex(&mut a_z_eigenvalues);
                require_hurwitz(&a_z)?;
                let p = lyapunov_schur(&a_z, &qm)?;
                let p_eigenvalues = symmetric_eigenvalues(&p)?;
                let residual = lyapunov_residual(&a_z, &p, &qm);
                let sigma_p_right = sigma_max(&p.columns(m, m).clone_owned())?;
                Self {
                    m,
                    a_z: a_z.into(),
                    q,
                    p: p.into(),
                    a_z_eigenvalues,
                    p_eigenvalues,
                    q_eigenvalues,
                    method: LyapunovMethod::BartelsStewart,
                    residual,
                    cross_check: None,
                    sigma_p_right,
                }
            }
        };
        if this.p_eigenvalues.first().is_none_or(|&l| l <= 0.0) {
            return Err(AnalysisError::Numerical {
                step: "P is not positive definite",
            });
        }
        Ok(this)
    }

    /// λmin(P).
    pub fn p_min(&self) -> f64 {
        self.p_eigenvalues[0]
    }
    /// λmax(P).
    pub fn p_max(&self) -> f64 {
        *self.p_eigenvalues.last().expect("P is 2m × 2m, m ≥ 1")
    }

    /// The bound (37) for `‖Π̄‖ ≤ pibar` (see the module docs).
    ///
    /// # Panics
    /// `pibar` negative or NaN (a documented precondition; validate user input first).
    pub fn bound(&self, pibar: f64) -> UltimateBound {
        assert!(pibar >= 0.0, "pibar must be >= 0, got {pibar}");
        let worst_case = 2.0 * pibar * self.sigma_p_right;
        let ball_radius = worst_case / self.q_eigenvalues[0];
        UltimateBound {
            pibar,
            worst_case,
            ball_radius,
            level: self.p_max() * ball_radius * ball_radius,
            ultimate_bound: ball_radius * (self.p_max() / self.p_min()).sqrt(),
        }
    }

    /// `V = z̃ᵀ P z̃` for `z̃ = [e1; e2]` (each of length m); O(m) for diagonal gains.
    pub fn v(&self, e1: &[f64], e2: &[f64]) -> f64 {
        self.p.quadratic_form(e1, e2)
    }
}

/// The internal-dynamics bound (25): `|ψ̇| = |ω| ≤ (C_γ3 + C_γ4) / |a|` [rad/s], with
/// `C_γ3 = C_xpe + C_xpd + C_δx` and `C_γ4 = C_ype + C_ypd + C_δy` [m/s] (23)-(24): bounds
/// of the velocity tracking error, of the desired velocity and of the slip terms of h's
/// x and y velocities. `a ≠ 0` \[m\]; returns +∞ for `a = 0`.
pub fn internal_dynamics_bound(a: f64, c_gamma3: f64, c_gamma4: f64) -> f64 {
    (c_gamma3 + c_gamma4) / a.abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_gains_closed_form_matches_schur() {
        let k1 = Gains::Diagonal(vec![0.36, 0.25, 0.25, 0.25]);
        let k2 = Gains::Diagonal(vec![1.2, 1.0, 1.0, 1.0]);
        let l = Lyapunov::new(&k1, &k2, None).unwrap();
        assert_eq!(l.method, LyapunovMethod::ClosedForm);
        assert!(l.residual < 1e-12, "{}", l.residual);
        assert!(l.cross_check.unwrap() < 1e-10);
        // coordinate 2: a = 0.25, b = 1: p12 = 2, p22 = 1.25 / 0.5 = 2.5, p11 = 2 + 0.625
        assert!((l.p[(1, 5)] - 2.0).abs() < 1e-14);
        assert!((l.p[(5, 5)] - 2.5).abs() < 1e-14);
        assert!((l.p[(1, 1)] - 2.625).abs() < 1e-14);
    }

    #[test]
    fn non_hurwitz_is_an_error() {
        let e = lyapunov_diagonal(&[0.3, -0.1], &[1.0, 1.0], &[1.0; 2], &[1.0; 2]).unwrap_err();
        assert!(
            matches!(e, AnalysisError::NotHurwitz { re, .. } if re > 0.0),
            "{e}"
        );
        let a = closed_loop_matrix(
            &DMatrix::from_diagonal_element(2, 2, 1.0),
            &DMatrix::from_diagonal_element(2, 2, 0.0),
        )
        .unwrap();
        let e = lyapunov_schur(&a, &DMatrix::identity(4, 4)).unwrap_err();
        assert!(e.to_string().contains("not Hurwitz"), "{e}");
    }
}
