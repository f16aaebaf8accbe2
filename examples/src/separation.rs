//! A user's own safety filter: pairwise separation by exponential barriers on the gaps,
//! enforced one barrier at a time (no QP).
//!
//! # Math
//! After the linearization (14) each robot's output point is a double integrator,
//! `ḧ_i = υ_i` (eq. 14). For two robots with output points `h_i`, `h_j` and bodies that the
//! built-in filter keeps `D_ij = r_i + r_j + |a_i| + |a_j|` apart, the gap
//! `b = ‖h_i − h_j‖ − D_ij` \[m\] has, with `n = (h_i − h_j)/‖h_i − h_j‖`,
//!
//! - `ḃ = (ḣ_i − ḣ_j)·n` [m/s],
//! - `b̈ = (υ_i − υ_j)·n + ‖(ḣ_i − ḣ_j)_⊥‖² / ‖h_i − h_j‖ ≥ (υ_i − υ_j)·n` [m/s²]
//!   (the second term, the relative velocity across the line of centres, only helps).
//!
//! The filter asks `b̈ + 2k ḃ + k² b ≥ 0` with the gain `k` [1/s] > 0 (an exponential
//! barrier with a double root at `−k`: if `b(0) ≥ 0` and `ḃ(0) + k b(0) ≥ 0`, then
//! `b(t) ≥ 0` for all `t` in continuous time). Each pair whose gap is below `range` \[m\]
//! is checked in turn: when the current `υ` gives `(υ_i − υ_j)·n < −2k ḃ − k² b`, the
//! deficit `δ` is split evenly, `υ_i += δ/2 n`, `υ_j −= δ/2 n` (the least change of
//! `‖υ_i‖² + ‖υ_j‖²` that meets that one barrier). An obstacle is one more barrier per
//! robot, `b = dist(h_i, S) − (R + r_i + |a_i|)` with the obstacle's velocity in `ḃ`, and
//! the whole deficit goes to the robot. One sweep over the barriers, in the order of the
//! robots: a later correction may undo an earlier one where barriers conflict, so this
//! is a light filter for sparse encounters, not the built-in QP (`Cbf`), which meets all
//! of them at once or reports its slack. It never changes `υ` where no barrier is near.
//!
//! It allocates nothing per period (the counting-allocator test of the built-in filter
//! holds for it too: it works in place on `upsilon`).

use formation_core::SafetyFilter;
use formation_core::nalgebra::Vector2;
use formation_core::safety::{
    Constraint, FilterStatus, Obstacle, SafetyError, SafetyInput, SafetyReport, body_clearance,
    pair_distance,
};
use std::time::Instant;

/// The separation filter (see the [module documentation](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeparationFilter {
    gain: f64,
    range: f64,
}

impl SeparationFilter {
    /// A filter with barrier gain `gain` = k [1/s] and sensing range `range` \[m\] (pairs
    /// whose gap `b` is at least `range` are not looked at).
    ///
    /// # Errors
    /// [`SafetyError::Config`] naming `gain` or `range` when it is not finite and > 0.
    pub fn new(gain: f64, range: f64) -> Result<Self, SafetyError> {
        for (field, value) in [("gain", gain), ("range", range)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SafetyError::Config {
                    field,
                    value,
                    reason: "must be finite and > 0",
                });
            }
        }
        Ok(Self { gain, range })
    }

    /// The gain k [1/s].
    pub fn gain(&self) -> f64 {
        self.gain
    }

    /// The sensing range \[m\].
    pub fn range(&self) -> f64 {
        self.range
    }

    /// The relative acceleration along `n` that the barrier `b̈ + 2k ḃ + k² b ≥ 0` asks for
    /// at gap `b` \[m\] and rate `ḃ` [m/s]: `−2k ḃ − k² b` [m/s²].
    pub fn required_acceleration(&self, b: f64, b_dot: f64) -> f64 {
        -2.0 * self.gain * b_dot - self.gain * self.gain * b
    }
}

fn finite(v: Vector2<f64>) -> bool {
    v.x.is_finite() && v.y.is_finite()
}

impl SafetyFilter for SeparationFilter {
    fn name(&self) -> &str {
        "separation"
    }

    fn filter(
        &mut self,
        input: &SafetyInput<'_>,
        upsilon: &mut [f64],
    ) -> Result<SafetyReport, SafetyError> {
        let start = Instant::now();
        let n = input.robots.len();
        for (what, got) in [("nominal", input.nominal.len()), ("upsilon", upsilon.len())] {
            if got != 2 * n {
                return Err(SafetyError::Dimension {
                    what,
                    expected: 2 * n,
                    got,
                });
            }
        }
        for (i, r) in input.robots.iter().enumerate() {
            let nominal = Vector2::new(input.nominal[2 * i], input.nominal[2 * i + 1]);
            for (what, v) in [("h", r.h), ("h_dot", r.h_dot), ("nominal", nominal)] {
                if !finite(v) {
                    let value = if v.x.is_finite() { v.y } else { v.x };
                    return Err(formation_core::safety::GeometryError::NonFinite {
                        what,
                        index: i + 1,
                        value,
                    }
                    .into());
                }
            }
        }
        upsilon.copy_from_slice(input.nominal);
        let mut report = SafetyReport::default();
        let range = self.range;
        for i in 0..n {
            let ri = &input.robots[i];
            for j in i + 1..n {
                let rj = &input.robots[j];
                let d = ri.h - rj.h;
                let dist = d.norm();
                let b = dist - pair_distance(&ri.body, &rj.body);
                if b >= range || dist == 0.0 {
                    continue;
                }
                report.pairs += 1;
                let clearance = body_clearance(ri.h, ri.psi, &ri.body, rj.h, rj.psi, &rj.body);
                if clearance < report.min_pair_clearance {
                    report.min_pair_clearance = clearance;
                    report.closest_pair = Some(Constraint::Pair {
                        first: i,
                        second: j,
                    });
                }
                report.min_barrier_gap = report.min_barrier_gap.min(b);
                let normal = d / dist;
                let b_dot = (ri.h_dot - rj.h_dot).dot(&normal);
                let relative = (upsilon[2 * i] - upsilon[2 * j]) * normal.x
                    + (upsilon[2 * i + 1] - upsilon[2 * j + 1]) * normal.y;
                let deficit = self.required_acceleration(b, b_dot) - relative;
                if deficit > 0.0 {
                    let half = 0.5 * deficit * normal;
                    upsilon[2 * i] += half.x;
                    upsilon[2 * i + 1] += half.y;
                    upsilon[2 * j] -= half.x;
                    upsilon[2 * j + 1] -= half.y;
                    report.active = true;
                    report.binding = Some(Constraint::Pair {
                        first: i,
                        second: j,
                    });
                }
            }
            for (m, o) in input.obstacles.iter().enumerate() {
                let near = o.nearest(ri.h);
                let b = near.distance - o.required_distance(&ri.body);
                if b >= range || near.distance == 0.0 {
                    continue;
                }
                report.obstacle_pairs += 1;
                let constraint = Constraint::Obstacle {
                    robot: i,
                    obstacle: m,
                };
                let clearance = o.body_clearance(ri.h, ri.psi, &ri.body);
                if clearance < report.min_obstacle_clearance {
                    report.min_obstacle_clearance = clearance;
                    report.closest_obstacle = Some(constraint);
                }
                report.min_barrier_gap = report.min_barrier_gap.min(b);
                let normal = (ri.h - near.point) / near.distance;
                let velocity = match o {
                    Obstacle::Circle { velocity, .. } => Vector2::from(*velocity),
                    _ => Vector2::zeros(),
                };
                let b_dot = (ri.h_dot - velocity).dot(&normal);
                let own = upsilon[2 * i] * normal.x + upsilon[2 * i + 1] * normal.y;
                let deficit = self.required_acceleration(b, b_dot) - own;
                if deficit > 0.0 {
                    upsilon[2 * i] += deficit * normal.x;
                    upsilon[2 * i + 1] += deficit * normal.y;
                    report.active = true;
                    report.binding = Some(constraint);
                }
            }
        }
        report.correction = upsilon
            .iter()
            .zip(input.nominal)
            .map(|(u, v)| (u - v) * (u - v))
            .sum::<f64>()
            .sqrt();
        report.status = if report.active {
            FilterStatus::Solved
        } else {
            FilterStatus::Inactive
        };
        report.solve_time = start.elapsed();
        Ok(report)
    }
}
