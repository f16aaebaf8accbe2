//! [`CbfFilter`]: the barrier-certificate QP as a [`SafetyFilter`].

use crate::barrier::{BarrierRow, EndRow, Gains, Hold, obstacle_row, pair_row, robust_tightening};
use crate::config::CbfConfig;
use crate::neighbours::CellGrid;
use crate::qp::{self, Kind, Pattern, Row, key, unkey};
use formation_core::nalgebra::Vector2;
use formation_core::safety::{
    Constraint, FilterStatus, SafetyReport, body_clearance, check_geometry, check_robot,
    pair_distance,
};
use formation_core::{Obstacle, SafetyError, SafetyFilter, SafetyInput, SafetyRobot};
use std::time::Instant;

/// Coefficient norm below which a command does not depend on `υ` (its limit rows are
/// vacuous).
const NO_DEPENDENCE: f64 = 1e-12;

/// The barrier-certificate safety filter: a QP solved by Clarabel each period (see the
/// [crate documentation](crate) for the mathematics).
///
/// Allocates when it is built, at its first solve and whenever its sparsity pattern is
/// rebuilt (a pair or robot–obstacle pair entered the sensing range that the pattern does
/// not hold); otherwise a period allocates nothing of its own (Clarabel's `solve()` makes
/// one small allocation for its timers, see the [crate documentation](crate)).
pub struct CbfFilter {
    config: CbfConfig,
    gains: Gains,
    grid: CellGrid,
    rows: Vec<Row>,
    /// The rows [`CbfConfig::prune_redundant`] left out this period, with their values (for
    /// the right-hand bias): they enter the pattern as vacuous `0·x ≤ 1` rows when it is
    /// built, so that a row that becomes needed later is updated in place instead of
    /// rebuilding (allocating).
    spare: Vec<Row>,
    map: Vec<u32>,
    /// The pattern rows of `spare` (scratch of the reuse check).
    spare_map: Vec<u32>,
    mark: Vec<bool>,
    x_nom: Vec<f64>,
    q: Vec<f64>,
    p_diag: Vec<f64>,
    pattern: Option<Pattern>,
    /// The robots at the predicted state (delay compensation), reused every period.
    predicted: Vec<SafetyRobot>,
    /// The `υ` sent in the last `delay_periods` periods (`2n` each), a ring.
    history: Vec<f64>,
    /// The ring's oldest slot.
    history_at: usize,
    /// Per robot, the bound `U_i` on `|υ_i|` from its limit rows (∞ without one), for
    /// [`CbfConfig::prune_redundant`].
    reach: Vec<f64>,
    started: bool,
    last_solved: bool,
    rebuilds: usize,
}

impl std::fmt::Debug for CbfFilter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CbfFilter")
            .field("config", &self.config)
            .field("rows", &self.rows.len())
            .field("rebuilds", &self.rebuilds)
            .finish_non_exhaustive()
    }
}

/// What one row of the last QP stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// A barrier (pair or robot–obstacle): at the sample, or (`end`) at the end of the
    /// hold.
    Barrier {
        /// Which barrier.
        constraint: Constraint,
        /// The end-of-hold row of the sampled-data margin.
        end: bool,
    },
    /// Robot `robot`'s limit on command channel `channel` (0 `u_ref`, 1 `ω_ref`, 2 `v_ref`):
    /// the upper bound when `upper`, else the lower.
    Limit {
        /// The robot (0-based).
        robot: usize,
        /// The channel.
        channel: usize,
        /// Upper or lower bound.
        upper: bool,
    },
    /// Robot `robot`'s acceleration bound on axis `axis` (0 x, 1 y).
    Accel {
        /// The robot (0-based).
        robot: usize,
        /// The axis.
        axis: usize,
        /// Upper or lower bound.
        upper: bool,
    },
    /// `σ ≥ 0`.
    Slack,
}

fn row_kind(k: u64) -> RowKind {
    let (kind, a, b) = unkey(k);
    match kind {
        0 | 1 => RowKind::Barrier {
            constraint: Constraint::Pair {
                first: a,
                second: b,
            },
            end: kind == 1,
        },
        2 | 3 => RowKind::Barrier {
            constraint: Constraint::Obstacle {
                robot: a,
                obstacle: b,
            },
            end: kind == 3,
        },
        4 => RowKind::Limit {
            robot: a,
            channel: b / 2,
            upper: b % 2 == 0,
        },
        5 => RowKind::Accel {
            robot: a,
            axis: b / 2,
            upper: b % 2 == 0,
        },
        _ => RowKind::Slack,
    }
}

/// A copy of the last solved QP (unscaled), for checking its optimality conditions:
/// `min ½xᵀPx + qᵀx` s.t. `Ax + s = b`, `s ≥ 0`, with multipliers `z ≥ 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct QpSnapshot {
    /// The diagonal of `P`.
    pub p_diag: Vec<f64>,
    /// `q`.
    pub q: Vec<f64>,
    /// `A` in CSC form: column pointers.
    pub colptr: Vec<usize>,
    /// Row index of each nonzero.
    pub rowval: Vec<usize>,
    /// Value of each nonzero.
    pub nzval: Vec<f64>,
    /// `b`.
    pub b: Vec<f64>,
    /// What each row stands for.
    pub kinds: Vec<RowKind>,
    /// Whether each row was one of this period's rows (not a pattern row made vacuous,
    /// `0·x ≤ 1`: a pruned row or one of a pair out of range; a limit row that is vacuous
    /// by itself, on a channel that does not depend on `υ`, counts as live).
    pub live: Vec<bool>,
    /// The solution `x = [υ; σ]`.
    pub x: Vec<f64>,
    /// The multipliers `z`.
    pub z: Vec<f64>,
    /// The slacks `s`.
    pub s: Vec<f64>,
}

impl CbfFilter {
    /// A filter with `config`.
    ///
    /// # Errors
    /// [`SafetyError::Config`] for an invalid setting.
    pub fn new(config: CbfConfig) -> Result<Self, SafetyError> {
        config.validate()?;
        Ok(Self {
            gains: config.gains(),
            config,
            grid: CellGrid::new(),
            rows: Vec::new(),
            spare: Vec::new(),
            map: Vec::new(),
            spare_map: Vec::new(),
            mark: Vec::new(),
            x_nom: Vec::new(),
            q: Vec::new(),
            p_diag: Vec::new(),
            pattern: None,
            predicted: Vec::new(),
            history: Vec::new(),
            history_at: 0,
            reach: Vec::new(),
            started: false,
            last_solved: false,
            rebuilds: 0,
        })
    }

    /// The settings.
    pub fn config(&self) -> &CbfConfig {
        &self.config
    }

    /// The barrier gains.
    pub fn gains(&self) -> &Gains {
        &self.gains
    }

    /// How many times the QP's pattern has been (re)built.
    pub fn rebuilds(&self) -> usize {
        self.rebuilds
    }

    /// The QP of the last period if it was solved (`None` after a period whose nominal
    /// passed unchanged). Allocates: for tests and diagnostics.
    pub fn last_qp(&self) -> Option<QpSnapshot> {
        let p = self.pattern.as_ref().filter(|_| self.last_solved)?;
        let sol = p.solution();
        let mut live = vec![false; p.keys.len()];
        for &m in &self.map {
            live[m as usize] = true;
        }
        Some(QpSnapshot {
            p_diag: p.p_diag.clone(),
            q: p.q.clone(),
            colptr: p.colptr.clone(),
            rowval: p.rowval.clone(),
            nzval: p.nzval.clone(),
            b: p.b.clone(),
            kinds: p.keys.iter().map(|&k| row_kind(k)).collect(),
            live,
            x: sol.x.to_vec(),
            z: sol.z.to_vec(),
            s: sol.s.to_vec(),
        })
    }

    fn hold(&self, period: f64, robots: usize) -> Option<Hold> {
        self.config.hold_margin.then_some(Hold {
            period,
            // |υ_i − υ_j| ≤ |υ_i| + |υ_j| ≤ 2·√2·A for a pair, √2·A for one robot
            accel: std::f64::consts::SQRT_2 * self.config.accel_max * robots as f64,
        })
    }

    fn validate(&self, input: &SafetyInput<'_>, upsilon: &[f64]) -> Result<(), SafetyError> {
        let n = input.robots.len();
        for (what, got) in [
            ("nominal υ", input.nominal.len()),
            ("filtered υ", upsilon.len()),
        ] {
            if got != 2 * n {
                return Err(SafetyError::Dimension {
                    what,
                    expected: 2 * n,
                    got,
                });
            }
        }
        const MAX_ITEMS: usize = (1 << 30) - 1;
        if n > MAX_ITEMS || input.obstacles.len() > MAX_ITEMS {
            return Err(SafetyError::Dimension {
                what: "robots or obstacles (at most 2³⁰ − 1)",
                expected: MAX_ITEMS,
                got: n.max(input.obstacles.len()),
            });
        }
        if !(input.period.is_finite() && input.period > 0.0) {
            return Err(SafetyError::Config {
                field: "period",
                value: input.period,
                reason: "the control period must be finite and > 0",
            });
        }
        if let Some(&v) = input.nominal.iter().find(|v| !v.is_finite()) {
            return Err(SafetyError::Config {
                field: "nominal υ",
                value: v,
                reason: "every nominal acceleration must be finite",
            });
        }
        // the two largest reaches: the largest D_ij, or the one reach that meets obstacles
        let (mut first, mut second): (f64, f64) = (0.0, 0.0);
        for (i, r) in input.robots.iter().enumerate() {
            check_robot(i, r)?;
            let reach = r.body.reach();
            if reach > first {
                (first, second) = (reach, first);
            } else if reach > second {
                second = reach;
            }
        }
        let range = self.config.sensing_range;
        if first + second >= range || first >= range {
            return Err(SafetyError::Config {
                field: "sensing_range",
                value: range,
                reason: "must exceed every pair distance D_ij = r_i + r_j + |a_i| + |a_j| and every r_i + |a_i|",
            });
        }
        for (k, o) in input.obstacles.iter().enumerate() {
            o.validate(k + 1)?;
        }
        Ok(())
    }

    /// Predicts every robot `d = delay_periods` periods ahead into `self.predicted`: the
    /// double integrator `ḧ = υ` from the measured `(h, ḣ)` with the `υ` sent in each of
    /// the last d periods, oldest first (`h ← h + ḣT + ½υT²`, `ḣ ← ḣ + υT`); zeros before
    /// d periods have been sent. `ψ`, the command map and the limits stay the measured ones.
    fn predict(&mut self, input: &SafetyInput<'_>) {
        let n = input.robots.len();
        let d = self.config.delay_periods as usize;
        if self.history.len() != 2 * n * d {
            self.history.clear();
            self.history.resize(2 * n * d, 0.0);
            self.history_at = 0;
        }
        self.predicted.clear();
        self.predicted.extend_from_slice(input.robots);
        let t = input.period;
        for k in 0..d {
            let slot = (self.history_at + k) % d;
            let u = &self.history[2 * n * slot..2 * n * (slot + 1)];
            for (i, r) in self.predicted.iter_mut().enumerate() {
                let a = Vector2::new(u[2 * i], u[2 * i + 1]);
                r.h += r.h_dot * t + 0.5 * a * t * t;
                r.h_dot += a * t;
            }
        }
    }

    /// A period without a filtered `υ` (an error): the robots keep their held command, so
    /// the ring records the newest `υ` once more and stays in step with the periods.
    fn remember_held(&mut self, n2: usize) {
        let d = self.config.delay_periods as usize;
        if d == 0 || self.history.len() != n2 * d {
            return;
        }
        let newest = (self.history_at + d - 1) % d;
        let slot = self.history_at;
        self.history
            .copy_within(n2 * newest..n2 * (newest + 1), n2 * slot);
        self.history_at = (slot + 1) % d;
    }

    /// Records the `υ` sent this period in the prediction's ring.
    fn remember(&mut self, upsilon: &[f64]) {
        let d = self.config.delay_periods as usize;
        if d == 0 {
            return;
        }
        let n2 = upsilon.len();
        let slot = self.history_at;
        self.history[n2 * slot..n2 * (slot + 1)].copy_from_slice(upsilon);
        self.history_at = (slot + 1) % d;
    }

    /// The rows of one period into `self.rows` (sorted), with the report's geometry:
    /// barriers at `robots` (measured, or predicted with delay compensation), clearances
    /// of the `measured` robots.
    fn build_rows(
        &mut self,
        input: &SafetyInput<'_>,
        robots: &[SafetyRobot],
        report: &mut SafetyReport,
    ) {
        let measured = input.robots;
        let n = robots.len();
        let config = self.config;
        let sigma = (2 * n) as u32;
        let range = self.config.sensing_range;
        let gains = self.gains;
        let hold_pair = self.hold(input.period, 2);
        let hold_one = self.hold(input.period, 1);
        let Self {
            grid,
            rows,
            spare,
            reach,
            ..
        } = self;
        rows.clear();
        spare.clear();
        reach.clear();
        if config.prune_redundant {
            reach.extend(
                robots
                    .iter()
                    .map(|r| accel_reach(r, input.period, config.accel_max)),
            );
        } else {
            reach.resize(n, f64::INFINITY);
        }
        let reach = &*reach;
        let note = |row: &BarrierRow, report: &mut SafetyReport| {
            report.min_barrier_gap = report.min_barrier_gap.min(row.distance - row.required);
            if !row.start_condition_holds(&gains) {
                report.start_condition_violations += 1;
            }
        };

        grid.build(n, range, |i| robots[i].h);
        grid.for_each_pair(
            |i| robots[i].h,
            |i, j| {
                let (a, b) = (&robots[i], &robots[j]);
                report.pairs += 1;
                let (ma, mb) = (&measured[i], &measured[j]);
                let clearance = body_clearance(ma.h, ma.psi, &ma.body, mb.h, mb.psi, &mb.body);
                if clearance < report.min_pair_clearance {
                    report.min_pair_clearance = clearance;
                    report.closest_pair = Some(Constraint::Pair {
                        first: i,
                        second: j,
                    });
                }
                let required = pair_distance(&a.body, &b.body);
                let Some(mut row) = pair_row(
                    &gains,
                    hold_pair.as_ref(),
                    a.h,
                    a.h_dot,
                    b.h,
                    b.h_dot,
                    required,
                ) else {
                    // coincident points: no direction to separate them along
                    report.start_condition_violations += 1;
                    report.min_barrier_gap = report.min_barrier_gap.min(-required);
                    return;
                };
                let eps = config.robust_bound(a.h_dot.norm()) + config.robust_bound(b.h_dot.norm());
                if eps > 0.0 {
                    robust_tightening(&mut row, eps);
                }
                note(&row, report);
                let nrm = row.normal;
                let (ci, cj) = (2 * i as u32, 2 * j as u32);
                let bound = reach[i] + reach[j];
                let pair = Row {
                    key: key(Kind::Pair, i, j),
                    cols: [ci, ci + 1, cj, cj + 1, sigma],
                    coef: [-nrm.x, -nrm.y, nrm.x, nrm.y, -1.0],
                    len: 5,
                    rhs: row.rhs,
                };
                keep(rows, spare, pair, needed(row.rhs, bound));
                if let Some(end) = row.end {
                    let g = end.direction;
                    let end_row = Row {
                        key: key(Kind::PairEnd, i, j),
                        cols: [ci, ci + 1, cj, cj + 1, sigma],
                        coef: [-g.x, -g.y, g.x, g.y, -1.0],
                        len: 5,
                        rhs: end.rhs,
                    };
                    keep(rows, spare, end_row, !redundant(&end, bound));
                }
            },
        );

        for (i, r) in robots.iter().enumerate() {
            let m = &measured[i];
            for (k, o) in input.obstacles.iter().enumerate() {
                let nearest = o.nearest(r.h);
                if nearest.distance - o.inflation() > range {
                    continue;
                }
                report.obstacle_pairs += 1;
                let clearance = o.body_clearance(m.h, m.psi, &m.body);
                if clearance < report.min_obstacle_clearance {
                    report.min_obstacle_clearance = clearance;
                    report.closest_obstacle = Some(Constraint::Obstacle {
                        robot: i,
                        obstacle: k,
                    });
                }
                let segment = match *o {
                    Obstacle::Segment { start, end } => {
                        Some((Vector2::from(start), Vector2::from(end)))
                    }
                    _ => None,
                };
                let required = o.required_distance(&r.body);
                let Some(mut row) = obstacle_row(
                    &gains,
                    hold_one.as_ref(),
                    r.h,
                    r.h_dot,
                    &nearest,
                    o.velocity(),
                    segment,
                    required,
                ) else {
                    report.start_condition_violations += 1;
                    report.min_barrier_gap = report.min_barrier_gap.min(-required);
                    continue;
                };
                let eps = config.robust_bound(r.h_dot.norm());
                if eps > 0.0 {
                    robust_tightening(&mut row, eps);
                }
                note(&row, report);
                let ci = 2 * i as u32;
                let obstacle = Row {
                    key: key(Kind::Obstacle, i, k),
                    cols: [ci, ci + 1, sigma, 0, 0],
                    coef: [-row.normal.x, -row.normal.y, -1.0, 0.0, 0.0],
                    len: 3,
                    rhs: row.rhs,
                };
                keep(rows, spare, obstacle, needed(row.rhs, reach[i]));
                if let Some(end) = row.end {
                    let g = end.direction;
                    let end_row = Row {
                        key: key(Kind::ObstacleEnd, i, k),
                        cols: [ci, ci + 1, sigma, 0, 0],
                        coef: [-g.x, -g.y, -1.0, 0.0, 0.0],
                        len: 3,
                        rhs: end.rhs,
                    };
                    keep(rows, spare, end_row, !redundant(&end, reach[i]));
                }
            }
        }

        for (i, r) in robots.iter().enumerate() {
            limit_rows(i, r, input.period, rows, report);
        }

        let a = self.config.accel_max;
        if a.is_finite() {
            for i in 0..n {
                for axis in 0..2 {
                    for (side, sign) in [(0, 1.0), (1, -1.0)] {
                        self.rows.push(Row {
                            key: key(Kind::Accel, i, 2 * axis + side),
                            cols: [(2 * i + axis) as u32, 0, 0, 0, 0],
                            coef: [sign, 0.0, 0.0, 0.0, 0.0],
                            len: 1,
                            rhs: a,
                        });
                    }
                }
            }
        }
        self.rows.push(Row {
            key: key(Kind::Slack, 0, 0),
            cols: [sigma, 0, 0, 0, 0],
            coef: [-1.0, 0.0, 0.0, 0.0, 0.0],
            len: 1,
            rhs: 0.0,
        });
        self.rows.sort_unstable_by_key(|r| r.key);
        self.spare.sort_unstable_by_key(|r| r.key);
    }
}

/// Puts `row` into the QP's `rows` when `needed`, else into `spare` (a pruned row: in the
/// pattern as the vacuous `0·x ≤ 1`, not in the QP; its values kept for the right-hand
/// bias, which looks at every pair row that `υ_nom` violates, pruned or not).
fn keep(rows: &mut Vec<Row>, spare: &mut Vec<Row>, row: Row, needed: bool) {
    if needed {
        rows.push(row);
    } else {
        spare.push(row);
    }
}

/// Whether the barrier row `−n·α − σ ≤ rhs` is needed when `|α| ≤ bound` on the
/// feasible set: always for an infinite `bound` (no pruning, or a robot without limits),
/// else when `rhs < bound` (a NaN `rhs` is kept, for the solver to report).
fn needed(rhs: f64, bound: f64) -> bool {
    bound.is_infinite() || rhs.is_nan() || rhs < bound
}

/// Whether the end-of-hold row `−ĝ·α − σ ≤ rhs` holds for every `|α| ≤ bound` (and
/// `σ ≥ 0`): `rhs ≥ bound`, or `rhs ≥ 0` for a row that does not depend on `α`.
/// Never for an infinite `bound` (no pruning, or a robot without limits): the row is then
/// kept as it is.
fn redundant(end: &EndRow, bound: f64) -> bool {
    if bound.is_infinite() {
        false
    } else if end.direction == Vector2::zeros() {
        end.rhs >= 0.0
    } else {
        end.rhs >= bound
    }
}

/// The window `[lo, hi]` of command channel `ch` (0 `u_ref`, 1 `ω_ref`, 2 `v_ref`) of `r`:
/// the speed window met with the rate window around the previous command; when they do
/// not meet, the rate window (`false`: the limits cannot both hold). `None` for a channel
/// without limits.
fn window(r: &SafetyRobot, ch: usize, period: f64) -> Option<(f64, f64, bool)> {
    let l = &r.limits;
    let prev = r.previous;
    let (speed, rate, previous) = match ch {
        0 => (l.u_max, l.du_max, prev.map(|p| p.u_ref)),
        1 => (l.w_max, l.dw_max, prev.map(|p| p.w_ref)),
        _ => (l.v_max, None, prev.map(|p| p.v_ref)),
    };
    if speed.is_infinite() && rate.is_none() {
        return None;
    }
    let (lo, hi) = (-speed, speed);
    if let (Some(rate), Some(p)) = (rate, previous) {
        let (wlo, whi) = (p - rate * period, p + rate * period);
        if lo.max(wlo) <= hi.min(whi) {
            return Some((lo.max(wlo), hi.min(whi), true));
        }
        return Some((wlo, whi, false));
    }
    Some((lo, hi, true))
}

/// A bound `U` [m/s²] on `|υ|` over robot `r`'s limit rows: with finite windows on
/// `u_ref` and `ω_ref` and an invertible `[M_u; M_ω]`, `υ` lies in the parallelogram
/// `lo ≤ M υ + c ≤ hi` and `U` is its largest vertex norm `|M⁻¹(w − c)|` over the four
/// corners `w` of the window box; with `accel_max` also `U ≤ √2·A`. Infinite otherwise.
fn accel_reach(r: &SafetyRobot, period: f64, accel_max: f64) -> f64 {
    let cap = std::f64::consts::SQRT_2 * accel_max;
    let (Some((ulo, uhi, _)), Some((wlo, whi, _))) = (window(r, 0, period), window(r, 1, period))
    else {
        return cap;
    };
    if !(ulo.is_finite() && uhi.is_finite() && wlo.is_finite() && whi.is_finite()) {
        return cap;
    }
    let (mu, mw) = (r.map.m[0], r.map.m[1]);
    let det = mu[0] * mw[1] - mu[1] * mw[0];
    let (nu, nw) = (mu[0].hypot(mu[1]), mw[0].hypot(mw[1]));
    // a channel that does not depend on υ is a vacuous row in the QP (limit_rows): no bound
    if nu <= NO_DEPENDENCE || nw <= NO_DEPENDENCE {
        return cap;
    }
    let scale = nu * nw;
    if det.abs() <= 1e-9 * scale {
        return cap;
    }
    let mut u: f64 = 0.0;
    for a in [ulo, uhi] {
        for b in [wlo, whi] {
            let (p, q) = (a - r.map.c[0], b - r.map.c[1]);
            // [M_u; M_ω]⁻¹ (p, q) by Cramer's rule
            let x = (p * mw[1] - q * mu[1]) / det;
            let y = (q * mu[0] - p * mw[0]) / det;
            u = u.max(x.hypot(y));
        }
    }
    u.min(cap)
}

/// The rows `lo ≤ M_r υ + c_r ≤ hi` of robot `i`'s command channels, normalized by `|M_r|`.
///
/// `[lo, hi]` is the speed window `[−max, max]` met with the rate window
/// `previous ± rate·T`; when they do not meet, the rate window (the actuator's output lies
/// in it).
fn limit_rows(
    i: usize,
    r: &SafetyRobot,
    period: f64,
    rows: &mut Vec<Row>,
    report: &mut SafetyReport,
) {
    let ci = 2 * i as u32;
    for ch in 0..3 {
        let Some((lo, hi, meet)) = window(r, ch, period) else {
            continue;
        };
        if !meet {
            report.unenforceable_limits += 1;
        }
        let m = Vector2::from(r.map.m[ch]);
        let c = r.map.c[ch];
        let norm = m.norm();
        let live = norm > NO_DEPENDENCE;
        if !live && (c < lo || c > hi) {
            report.unenforceable_limits += 1;
        }
        for (side, sign, bound) in [(0, 1.0, hi), (1, -1.0, lo)] {
            let (coef, rhs) = if live && bound.is_finite() {
                (sign * m / norm, sign * (bound - c) / norm)
            } else {
                (Vector2::zeros(), 1.0)
            };
            rows.push(Row {
                key: key(Kind::Limit, i, 2 * ch + side),
                cols: [ci, ci + 1, 0, 0, 0],
                coef: [coef.x, coef.y, 0.0, 0.0, 0.0],
                len: 2,
                rhs,
            });
        }
    }
}

impl CbfFilter {
    /// One period of [`SafetyFilter::filter`] (which keeps the delay ring in step when it
    /// fails).
    fn filter_period(
        &mut self,
        input: &SafetyInput<'_>,
        upsilon: &mut [f64],
    ) -> Result<SafetyReport, SafetyError> {
        let started_at = Instant::now();
        self.last_solved = false;
        self.validate(input, upsilon)?;
        if !self.started {
            check_geometry(input.robots, input.obstacles)?;
            self.started = true;
        }
        let n = input.robots.len();
        let vars = 2 * n + 1;
        let mut report = SafetyReport::default();
        if self.config.delay_periods > 0 {
            self.predict(input);
            let predicted = std::mem::take(&mut self.predicted);
            self.build_rows(input, &predicted, &mut report);
            self.predicted = predicted;
        } else {
            self.build_rows(input, input.robots, &mut report);
        }

        self.x_nom.clear();
        self.x_nom.extend_from_slice(input.nominal);
        self.x_nom.push(0.0);
        let x_nom = &self.x_nom;
        if self.rows.iter().all(|r| r.dot(x_nom) <= r.rhs) {
            // υ_nom is feasible with σ = 0 and has cost 0: it is the QP's unique solution
            upsilon.copy_from_slice(input.nominal);
            self.remember(upsilon);
            report.solve_time = started_at.elapsed();
            return Ok(report);
        }

        self.q.clear();
        self.q.extend(input.nominal.iter().map(|v| -v));
        self.q.push(self.config.slack_linear);
        let beta = self.config.right_hand_bias;
        if beta > 0.0 {
            // every pair whose barrier υ_nom violates steers both robots to their right:
            // the QP's target is υ_nom + β·(right of the direction to the other robot)
            // the pruned rows too: the bias is that of the full QP
            for r in self.rows.iter().chain(&self.spare) {
                if let RowKind::Barrier {
                    constraint: Constraint::Pair { first, second },
                    end: false,
                } = row_kind(r.key)
                    && r.dot(x_nom) > r.rhs
                {
                    // coef = [−n, n, −1] with n = (h_i − h_j)/|h_i − h_j|
                    let (nx, ny) = (-r.coef[0], -r.coef[1]);
                    // right of −n (robot i looks at j) is (−n_y, n_x); j's is the opposite
                    self.q[2 * first] -= beta * -ny;
                    self.q[2 * first + 1] -= beta * nx;
                    self.q[2 * second] -= beta * ny;
                    self.q[2 * second + 1] -= beta * -nx;
                }
            }
        }
        if self.p_diag.len() != vars {
            self.p_diag.clear();
            self.p_diag.resize(vars - 1, 1.0);
            self.p_diag.push(self.config.slack_quadratic);
        }
        let reusable = match &self.pattern {
            Some(p) => {
                p.vars == vars
                    && p.keys.len() <= 2 * (self.rows.len() + self.spare.len()) + 16
                    && p.locate(&self.rows, &mut self.map)
                    // a pruned row new to the pattern (its pair just entered the range) is
                    // a new row too: rebuilt now, so that it can come back in place
                    && p.locate(&self.spare, &mut self.spare_map)
            }
            None => false,
        };
        let failed = |failure| SafetyError::Solver {
            failure,
            pairs: report.pairs,
            obstacle_pairs: report.obstacle_pairs,
        };
        if reusable {
            let p = self.pattern.as_mut().expect("checked above");
            p.update(&self.rows, &self.map, &self.q, &mut self.mark)
                .map_err(failed)?;
        } else {
            self.pattern = None;
            let settings = qp::settings(self.config.tolerance, self.config.max_iterations);
            // the pattern holds the pruned rows too (vacuous now), so that they can come
            // back without a rebuild
            let mut merged = self.rows.clone();
            merged.extend(self.spare.iter().map(|r| Row {
                coef: [0.0; 5],
                rhs: 1.0,
                ..*r
            }));
            merged.sort_unstable_by_key(|r| r.key);
            let p =
                Pattern::build(&merged, vars, &self.p_diag, &self.q, settings).map_err(failed)?;
            let located = p.locate(&self.rows, &mut self.map);
            debug_assert!(located, "the live rows are in the merged pattern");
            self.pattern = Some(p);
            // the scratch of later in-place updates, sized now (a rebuild allocates anyway):
            // while the pattern is reused, the live and the spare rows are each at most
            // the pattern's rows
            let m = merged.len();
            self.mark.clear();
            self.mark.resize(m, false);
            for v in [&mut self.rows, &mut self.spare] {
                v.reserve(m.saturating_sub(v.len()));
            }
            for v in [&mut self.map, &mut self.spare_map] {
                v.reserve(m.saturating_sub(v.len()));
            }
            self.rebuilds += 1;
            report.rebuilt = true;
        }
        let pattern = self.pattern.as_mut().expect("built above");
        let sol = pattern.solve().map_err(failed)?;
        upsilon.copy_from_slice(&sol.x[..2 * n]);
        report.status = if sol.almost {
            FilterStatus::AlmostSolved
        } else {
            FilterStatus::Solved
        };
        report.active = true;
        report.slack = sol.x[2 * n].max(0.0);
        report.iterations = sol.iterations;
        report.correction = upsilon
            .iter()
            .zip(input.nominal)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let mut best = 0.0;
        for (r, &p) in self.rows.iter().zip(&self.map) {
            let z = sol.z[p as usize];
            if let RowKind::Barrier { constraint: c, .. } = row_kind(r.key)
                && z > best
            {
                best = z;
                report.binding = Some(c);
            }
        }
        self.last_solved = true;
        self.remember(upsilon);
        report.solve_time = started_at.elapsed();
        Ok(report)
    }
}

impl SafetyFilter for CbfFilter {
    fn name(&self) -> &str {
        "cbf"
    }

    fn filter(
        &mut self,
        input: &SafetyInput<'_>,
        upsilon: &mut [f64],
    ) -> Result<SafetyReport, SafetyError> {
        let result = self.filter_period(input, upsilon);
        if result.is_err() {
            self.remember_held(2 * input.robots.len());
        }
        result
    }
    fn reset(&mut self) {
        self.started = false;
        self.last_solved = false;
        self.history.fill(0.0);
        self.history_at = 0;
    }
}
