//! The QP in Clarabel's form and its sparsity pattern.
//!
//! `min ½ xᵀPx + qᵀx  s.t.  Ax + s = b, s ≥ 0` with `x = [υ_1x, υ_1y, …, υ_nx, υ_ny, σ]`,
//! `P = diag(1, …, 1, ρ₂)`, `q = [−υ_nom; ρ₁]`: the cost is `½Σ|υ_i − υ_nom,i|² + ρ₁σ + ½ρ₂σ²`
//! up to a constant. Every row is an inequality `a_rᵀx ≤ b_r` (Clarabel's nonnegative
//! cone).
//!
//! # Pattern
//! A row has a sorted key (kind, robot, other) and at most five nonzeros. The solver is
//! built for a set of rows (a *pattern*) and afterwards updated in place (`update_P`,
//! `update_q`, `update_A`, `update_b` with the same sparsity: no allocation). A period
//! whose rows are a subset of the pattern reuses it, the missing rows becoming vacuous
//! (`0·x ≤ 1`, their structural zeros kept); a period with a row the pattern lacks (a pair
//! entered the sensing range), or whose pattern has more vacuous rows than live ones,
//! rebuilds it, which allocates.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};
use formation_core::safety::SolverFailure;

/// The kinds of rows, in the order they appear in `A`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(u8)]
pub enum Kind {
    /// A pair of robots (other = the second robot).
    Pair = 0,
    /// The end-of-hold row of a pair.
    PairEnd = 1,
    /// A robot and an obstacle (other = the obstacle).
    Obstacle = 2,
    /// The end-of-hold row of a robot and a disc.
    ObstacleEnd = 3,
    /// A command limit (other = 2·channel + side).
    Limit = 4,
    /// An acceleration bound (other = 2·axis + side).
    Accel = 5,
    /// `σ ≥ 0`.
    Slack = 6,
}

/// A row's sort key: kind, robot, other.
pub fn key(kind: Kind, robot: usize, other: usize) -> u64 {
    ((kind as u64) << 60) | ((robot as u64) << 30) | other as u64
}

/// The kind, robot and other index of a key.
pub fn unkey(k: u64) -> (u8, usize, usize) {
    (
        (k >> 60) as u8,
        ((k >> 30) & 0x3FFF_FFFF) as usize,
        (k & 0x3FFF_FFFF) as usize,
    )
}

/// One row `Σ coef·x[col] ≤ rhs` (at most five entries).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Sort key.
    pub key: u64,
    /// Columns of the entries (distinct).
    pub cols: [u32; 5],
    /// Their coefficients.
    pub coef: [f64; 5],
    /// Number of entries.
    pub len: u8,
    /// Right-hand side.
    pub rhs: f64,
}

impl Row {
    /// `aᵀx` for the stacked decision `x`.
    pub fn dot(&self, x: &[f64]) -> f64 {
        (0..self.len as usize)
            .map(|e| self.coef[e] * x[self.cols[e] as usize])
            .sum()
    }
}

/// A built solver and its pattern.
pub struct Pattern {
    /// Keys of the pattern's rows, sorted.
    pub keys: Vec<u64>,
    /// Number of decision variables `2n + 1`.
    pub vars: usize,
    /// Per pattern row, the `nzval` index of each entry.
    slots: Vec<[u32; 5]>,
    /// Per pattern row, its entry count.
    lens: Vec<u8>,
    /// `A`'s CSC structure and current values (unscaled).
    pub colptr: Vec<usize>,
    /// Row index of each nonzero.
    pub rowval: Vec<usize>,
    /// Value of each nonzero.
    pub nzval: Vec<f64>,
    /// Current right-hand sides (unscaled).
    pub b: Vec<f64>,
    /// Current linear cost.
    pub q: Vec<f64>,
    /// Diagonal of `P`.
    pub p_diag: Vec<f64>,
    solver: DefaultSolver<f64>,
}

/// Settings for the solver: quiet; no presolve and no dropped structural zeros (both
/// would forbid in-place updates); the given tolerance; and no iterative refinement of
/// the KKT solves, which costs a third of the solve time on these small problems and does
/// not change the solution beyond the tolerance (measured on the benchmark problems:
/// |Δx| ≤ 1e-7; the KKT tests check returned solutions to ten times the tolerance).
pub fn settings(tolerance: f64, max_iter: u32) -> DefaultSettings<f64> {
    let mut s = DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .iterative_refinement_enable(false)
        .max_iter(max_iter)
        .tol_gap_abs(tolerance)
        .tol_gap_rel(tolerance)
        .tol_feas(tolerance)
        .build()
        .expect("the builder has a default for every field");
    // the "reduced accuracy" of AlmostSolved: two orders looser
    s.reduced_tol_gap_abs = tolerance * 100.0;
    s.reduced_tol_gap_rel = tolerance * 100.0;
    s.reduced_tol_feas = tolerance * 100.0;
    s
}

impl Pattern {
    /// Builds the pattern and the solver for `rows` (sorted by key, entries with distinct
    /// columns `< vars`) with cost diagonal `p_diag` and linear cost `q`.
    pub fn build(
        rows: &[Row],
        vars: usize,
        p_diag: &[f64],
        q: &[f64],
        settings: DefaultSettings<f64>,
    ) -> Result<Self, SolverFailure> {
        let m = rows.len();
        let mut colptr = vec![0usize; vars + 1];
        for r in rows {
            for e in 0..r.len as usize {
                colptr[r.cols[e] as usize + 1] += 1;
            }
        }
        for c in 0..vars {
            colptr[c + 1] += colptr[c];
        }
        let nnz = colptr[vars];
        let mut next = colptr.clone();
        let mut rowval = vec![0usize; nnz];
        let mut nzval = vec![0.0; nnz];
        let mut slots = vec![[0u32; 5]; m];
        let mut lens = vec![0u8; m];
        let mut b = vec![0.0; m];
        let mut keys = Vec::with_capacity(m);
        for (i, r) in rows.iter().enumerate() {
            // rows are visited in increasing order, so each column's row indices are sorted
            for e in 0..r.len as usize {
                let c = r.cols[e] as usize;
                let at = next[c];
                next[c] += 1;
                rowval[at] = i;
                nzval[at] = r.coef[e];
                slots[i][e] = at as u32;
            }
            lens[i] = r.len;
            b[i] = r.rhs;
            keys.push(r.key);
        }
        let p = CscMatrix::new(
            vars,
            vars,
            (0..=vars).collect(),
            (0..vars).collect(),
            p_diag.to_vec(),
        );
        let a = CscMatrix::new(m, vars, colptr.clone(), rowval.clone(), nzval.clone());
        let solver = DefaultSolver::new(&p, q, &a, &b, &[NonnegativeConeT(m)], settings)
            .map_err(|_| SolverFailure::Setup)?;
        Ok(Self {
            keys,
            vars,
            slots,
            lens,
            colptr,
            rowval,
            nzval,
            b,
            q: q.to_vec(),
            p_diag: p_diag.to_vec(),
            solver,
        })
    }

    /// Maps each row of `rows` (sorted) to its pattern row into `map`; `false` when some
    /// row is not in the pattern. Allocation-free once `map` has the capacity.
    pub fn locate(&self, rows: &[Row], map: &mut Vec<u32>) -> bool {
        map.clear();
        let mut p = 0;
        for r in rows {
            while p < self.keys.len() && self.keys[p] < r.key {
                p += 1;
            }
            if p == self.keys.len() || self.keys[p] != r.key || self.lens[p] != r.len {
                return false;
            }
            map.push(p as u32);
            p += 1;
        }
        true
    }

    /// Writes `rows` (located by `map`) and `q` into the solver in place; pattern rows not
    /// in `rows` become `0·x ≤ 1`. `mark` is scratch of the pattern's row count.
    pub fn update(
        &mut self,
        rows: &[Row],
        map: &[u32],
        q: &[f64],
        mark: &mut Vec<bool>,
    ) -> Result<(), SolverFailure> {
        mark.clear();
        mark.resize(self.keys.len(), false);
        for (r, &p) in rows.iter().zip(map) {
            let p = p as usize;
            mark[p] = true;
            for e in 0..r.len as usize {
                self.nzval[self.slots[p][e] as usize] = r.coef[e];
            }
            self.b[p] = r.rhs;
        }
        for p in 0..self.keys.len() {
            if !mark[p] {
                for e in 0..self.lens[p] as usize {
                    self.nzval[self.slots[p][e] as usize] = 0.0;
                }
                self.b[p] = 1.0;
            }
        }
        self.q.copy_from_slice(q);
        let failed = |_| SolverFailure::Setup;
        self.solver.update_A(&self.nzval).map_err(failed)?;
        self.solver.update_b(&self.b).map_err(failed)?;
        self.solver.update_q(&self.q).map_err(failed)?;
        Ok(())
    }

    /// Solves; the solution, multipliers and slacks on success.
    pub fn solve(&mut self) -> Result<Solved<'_>, SolverFailure> {
        self.solver.solve();
        let sol = &self.solver.solution;
        let almost = match sol.status {
            SolverStatus::Solved => false,
            SolverStatus::AlmostSolved => true,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(SolverFailure::PrimalInfeasible);
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                return Err(SolverFailure::DualInfeasible);
            }
            SolverStatus::MaxIterations => return Err(SolverFailure::MaxIterations),
            SolverStatus::MaxTime => return Err(SolverFailure::MaxTime),
            _ => return Err(SolverFailure::Numerical),
        };
        Ok(Solved {
            x: &sol.x,
            z: &sol.z,
            s: &sol.s,
            almost,
            iterations: sol.iterations,
        })
    }

    /// The last solution (valid after a successful [`solve`](Self::solve)).
    pub fn solution(&self) -> Solved<'_> {
        let sol = &self.solver.solution;
        Solved {
            x: &sol.x,
            z: &sol.z,
            s: &sol.s,
            almost: sol.status == SolverStatus::AlmostSolved,
            iterations: sol.iterations,
        }
    }
}

/// A solution of the QP.
#[derive(Debug, Clone, Copy)]
pub struct Solved<'a> {
    /// Primal `x`.
    pub x: &'a [f64],
    /// Multipliers `z ≥ 0`.
    pub z: &'a [f64],
    /// Slacks `s = b − Ax ≥ 0`.
    pub s: &'a [f64],
    /// Reduced accuracy.
    pub almost: bool,
    /// Iterations.
    pub iterations: u32,
}
