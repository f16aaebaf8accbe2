//! The safety-filter seam: what a filter between the formation law (31) and the robots
//! receives each control period, what it returns, and the geometry it keeps apart.
//!
//! After the linearizing input (14) every robot's output point is an exact double
//! integrator, `ḧ_i = υ_i`, and the command it is sent is affine in `υ_i`:
//!
//! ```text
//! (u_ref, ω_ref, v_ref)_i = M_i υ_i + c_i                  (M_i ∈ R^{3×2}, c_i ∈ R^3)
//! ```
//!
//! A [`SafetyFilter`] takes the nominal `υ_nom` of (31) for every robot (2n values) and
//! writes a filtered `υ` that keeps the robots' bodies apart and off the [`Obstacle`]s
//! within the command limits, with a [`SafetyReport`]. The filter sees each robot as a
//! [`SafetyRobot`]: `h_i`, `ḣ_i`, `ψ_i`, the affine map [`AffineCommandMap`] (obtained
//! from any model's `linearizing_input` by three evaluations), its [`CommandLimits`],
//! its previous command (for the rate limits) and its [`Body`].
//!
//! # Geometry
//! Robot i's body is a disc of radius `r_i` about its axle centre
//! `c_i = h_i − a_i (cos ψ_i, sin ψ_i)`, where `a_i` is the offset of the output point `h`
//! ahead of the axle (eq. 12). Since `|c_i − c_j| ≥ |h_i − h_j| − |a_i| − |a_j|`, keeping
//!
//! ```text
//! |h_i − h_j| ≥ D_ij = r_i + r_j + |a_i| + |a_j|                 (pair_distance)
//! ```
//!
//! keeps the bodies apart whatever the headings. No smaller heading-independent `D_ij`
//! does: with both robots facing away from each other along `h_i − h_j`,
//! `|c_i − c_j| = |h_i − h_j| − |a_i| − |a_j|`, so the bodies touch at `|h_i − h_j| = D_ij`.
//! (A sharper bound must use the headings, whose dynamics are not the double integrator.)
//! Likewise, since the distance to a set is 1-Lipschitz, `dist(h_i, S) ≥ R + r_i + |a_i|`
//! keeps the body off an obstacle `S` inflated by `R` ([`Obstacle::required_distance`]).
//!
//! # Errors
//! [`check_geometry`] rejects bad geometry before a run ([`GeometryError`]: a negative
//! radius, a non-finite value, two robots or a robot and an obstacle closer at the start
//! than the distance the barrier keeps, naming both).

use crate::io::Num;
use crate::robot_model::{Command, CommandLimits, OutputLinearization};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::time::Duration;
use thiserror::Error;

/// A robot's footprint as the safety filter sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Radius `r` \[m\] of the disc about the axle centre that covers the robot, `r ≥ 0`.
    pub radius: f64,
    /// Offset `a` \[m\] of the output point `h` ahead of the axle centre (eq. 12); may be
    /// negative (a point behind the axle).
    pub offset: f64,
}

impl Body {
    /// A body of `radius` \[m\] whose output point is `offset` \[m\] ahead of the axle.
    ///
    /// # Errors
    /// [`GeometryError::NegativeRadius`] for `radius < 0`, [`GeometryError::NonFinite`] for
    /// a non-finite value (robot index 1 in the message: the caller's
    /// [`check_geometry`] names the robot).
    pub fn new(radius: f64, offset: f64) -> Result<Self, GeometryError> {
        let body = Self { radius, offset };
        body.validate(1)?;
        Ok(body)
    }

    /// Checks `radius ≥ 0` and both values finite; `robot` (1-based) names it in errors.
    pub fn validate(&self, robot: usize) -> Result<(), GeometryError> {
        for (what, value) in [("robot radius", self.radius), ("robot offset", self.offset)] {
            if !value.is_finite() {
                return Err(GeometryError::NonFinite {
                    what,
                    index: robot,
                    value,
                });
            }
        }
        if self.radius < 0.0 {
            return Err(GeometryError::NegativeRadius {
                what: "robot",
                index: robot,
                radius: self.radius,
            });
        }
        Ok(())
    }

    /// `r + |a|` \[m\]: the radius of the disc about `h` that covers the body for every
    /// heading.
    pub fn reach(&self) -> f64 {
        self.radius + self.offset.abs()
    }

    /// The axle centre `c = h − a (cos ψ, sin ψ)` \[m\], the centre of the body disc.
    pub fn centre(&self, h: Vector2<f64>, psi: f64) -> Vector2<f64> {
        let (s, c) = psi.sin_cos();
        h - self.offset * Vector2::new(c, s)
    }
}

/// `D_ij = r_i + r_j + |a_i| + |a_j|` \[m\]: the distance between output points that keeps
/// the two bodies apart for all headings, and the smallest such constant (module docs).
pub fn pair_distance(a: &Body, b: &Body) -> f64 {
    a.reach() + b.reach()
}

/// The true body-to-body clearance `|c_i − c_j| − r_i − r_j` \[m\] of two robots with
/// output points `h`, headings `ψ` and bodies (negative when the discs overlap).
pub fn body_clearance(
    h_i: Vector2<f64>,
    psi_i: f64,
    body_i: &Body,
    h_j: Vector2<f64>,
    psi_j: f64,
    body_j: &Body,
) -> f64 {
    (body_i.centre(h_i, psi_i) - body_j.centre(h_j, psi_j)).norm() - body_i.radius - body_j.radius
}

/// The point of the segment `[a, b]` closest to `p`, and its parameter `t ∈ [0, 1]`
/// (`a + t (b − a)`); `t = 0` for a degenerate segment (`a = b`).
pub fn closest_point_on_segment(
    p: Vector2<f64>,
    a: Vector2<f64>,
    b: Vector2<f64>,
) -> (Vector2<f64>, f64) {
    let d = b - a;
    let len2 = d.norm_squared();
    if len2 <= 0.0 {
        return (a, 0.0);
    }
    let t = ((p - a).dot(&d) / len2).clamp(0.0, 1.0);
    (a + t * d, t)
}

/// The Euclidean distance \[m\] from `p` to the segment `[a, b]`.
pub fn distance_to_segment(p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    (p - closest_point_on_segment(p, a, b).0).norm()
}

/// An obstacle: a disc (possibly moving at constant velocity) or a wall segment.
///
/// Polygons are given as their edges (one [`Obstacle::Segment`] each): keeping every
/// robot off every edge keeps it outside a polygon it starts outside.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum Obstacle {
    /// A disc of `radius` \[m\] ≥ 0 about `center` \[m\], moving at `velocity` [m/s]
    /// (zero for a fixed obstacle; the barrier assumes it does not accelerate).
    Circle {
        /// Centre \[m\].
        center: [f64; 2],
        /// Radius \[m\].
        radius: f64,
        /// Velocity [m/s] (default 0).
        #[serde(default)]
        velocity: [f64; 2],
    },
    /// A wall: the line segment from `start` to `end` \[m\] (zero thickness).
    Segment {
        /// One end \[m\].
        start: [f64; 2],
        /// The other end \[m\].
        end: [f64; 2],
    },
}

/// Where the closest point of an obstacle's reference set lies (see [`Obstacle::nearest`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nearest {
    /// The closest point `q` of the reference set (a circle's centre, a segment's closest
    /// point) \[m\].
    pub point: Vector2<f64>,
    /// `|h − q|` \[m\].
    pub distance: f64,
    /// For a segment whose closest point is strictly inside it: the unit tangent `t` of the
    /// segment (the squared distance is then `((h − q)·n)²` with `n ⟂ t`, whose Hessian is
    /// `2 n nᵀ`); `None` at an end point or for a circle (Hessian `2 I`).
    pub tangent: Option<Vector2<f64>>,
}

impl Obstacle {
    /// A fixed disc.
    pub const fn circle(center: [f64; 2], radius: f64) -> Self {
        Self::Circle {
            center,
            radius,
            velocity: [0.0, 0.0],
        }
    }

    /// A wall segment.
    pub const fn segment(start: [f64; 2], end: [f64; 2]) -> Self {
        Self::Segment { start, end }
    }

    /// Checks that every value is finite and the radius ≥ 0; `index` (1-based) names the
    /// obstacle in errors.
    pub fn validate(&self, index: usize) -> Result<(), GeometryError> {
        let check =
            |what: &'static str, values: &[f64]| match values.iter().find(|v| !v.is_finite()) {
                Some(&value) => Err(GeometryError::NonFinite { what, index, value }),
                None => Ok(()),
            };
        match *self {
            Self::Circle {
                center,
                radius,
                velocity,
            } => {
                check("obstacle centre", &center)?;
                check("obstacle radius", &[radius])?;
                check("obstacle velocity", &velocity)?;
            }
            Self::Segment { start, end } => {
                check("segment start", &start)?;
                check("segment end", &end)?;
            }
        }
        if let Self::Circle { radius, .. } = *self
            && radius < 0.0
        {
            return Err(GeometryError::NegativeRadius {
                what: "obstacle",
                index,
                radius,
            });
        }
        Ok(())
    }

    /// The obstacle at time `t` \[s\]: a moving disc advanced by `velocity·t` from where
    /// it is given (a fixed obstacle is unchanged).
    pub fn at(&self, t: f64) -> Self {
        match *self {
            Self::Circle {
                center,
                radius,
                velocity,
            } if velocity != [0.0, 0.0] => Self::Circle {
                center: [center[0] + velocity[0] * t, center[1] + velocity[1] * t],
                radius,
                velocity,
            },
            other => other,
        }
    }

    /// The obstacle's velocity [m/s] (zero for a segment).
    pub fn velocity(&self) -> Vector2<f64> {
        match *self {
            Self::Circle { velocity, .. } => Vector2::from(velocity),
            Self::Segment { .. } => Vector2::zeros(),
        }
    }

    /// The inflation `R` \[m\] of the reference set: a circle's radius, 0 for a segment.
    pub fn inflation(&self) -> f64 {
        match *self {
            Self::Circle { radius, .. } => radius,
            Self::Segment { .. } => 0.0,
        }
    }

    /// The closest point to `h` of the obstacle's reference set (a circle's centre, the
    /// segment itself).
    pub fn nearest(&self, h: Vector2<f64>) -> Nearest {
        match *self {
            Self::Circle { center, .. } => {
                let q = Vector2::from(center);
                Nearest {
                    point: q,
                    distance: (h - q).norm(),
                    tangent: None,
                }
            }
            Self::Segment { start, end } => {
                let (a, b) = (Vector2::from(start), Vector2::from(end));
                let (q, t) = closest_point_on_segment(h, a, b);
                let d = b - a;
                let tangent = (t > 0.0 && t < 1.0).then(|| d / d.norm());
                Nearest {
                    point: q,
                    distance: (h - q).norm(),
                    tangent,
                }
            }
        }
    }

    /// `D = R + r + |a|` \[m\]: the distance from the output point `h` to the reference set
    /// that keeps the body off the obstacle (`R` = [`inflation`](Self::inflation)).
    pub fn required_distance(&self, body: &Body) -> f64 {
        self.inflation() + body.reach()
    }

    /// The true clearance \[m\] between a robot's body disc and the obstacle:
    /// `dist(c, S) − R − r` (negative on overlap).
    pub fn body_clearance(&self, h: Vector2<f64>, psi: f64, body: &Body) -> f64 {
        self.nearest(body.centre(h, psi)).distance - self.inflation() - body.radius
    }
}

/// The affine map from `υ` [m/s²] to a robot's command: `command = M υ + c`, rows
/// `(u_ref, ω_ref, v_ref)`.
///
/// # Math
/// For the unicycle, (14) reads `[u_ref; ω_ref] = diag(θ₁, θ₂) M(ψ)⁻¹ (υ − drift) + [−θ₃ω² +
/// θ₄u; θ₅uω + θ₆ω]`, so `M = diag(θ₁, θ₂) M(ψ)⁻¹` and `c` is its value at `υ = 0`. Every
/// model whose `ḧ` is affine in its command with an invertible gain,
/// `ḧ = f(X) + G(X)·command`, has the affine inverse `command = G⁻¹(υ − f)`; this is what
/// the filter requires of [`OutputLinearization::linearizing_input`].
/// [`from_model`](Self::from_model) recovers `M` and `c` exactly from three evaluations,
/// `c = L(0)`, `M e_k = L(e_k) − L(0)`, with the rounding of one subtraction
/// (≈ 1e-16·(|c| + |M|)); [`defect`](Self::defect) measures how far a model is from affine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AffineCommandMap {
    /// `M` (rows `u_ref` [m/s], `ω_ref` [rad/s], `v_ref` [m/s] per m/s² of `υ_x`, `υ_y`).
    pub m: [[f64; 2]; 3],
    /// `c`: the command at `υ = 0`.
    pub c: [f64; 3],
}

fn command_row(c: Command) -> [f64; 3] {
    [c.u_ref, c.w_ref, c.v_ref]
}

impl AffineCommandMap {
    /// `M` and `c` from three evaluations of `model.linearizing_input(state, ·)` at `0`,
    /// `e_x` and `e_y` (1 m/s² each). Exact when the input is affine in `υ` (see the type's
    /// docs); `state` has the model's `state_dim()` entries.
    pub fn from_model<R: OutputLinearization + ?Sized>(model: &R, state: &[f64]) -> Self {
        let c = command_row(model.linearizing_input(state, Vector2::zeros()));
        let ex = command_row(model.linearizing_input(state, Vector2::new(1.0, 0.0)));
        let ey = command_row(model.linearizing_input(state, Vector2::new(0.0, 1.0)));
        let mut m = [[0.0; 2]; 3];
        for r in 0..3 {
            m[r] = [ex[r] - c[r], ey[r] - c[r]];
        }
        Self { m, c }
    }

    /// The command `M υ + c` for `υ` [m/s²].
    pub fn apply(&self, upsilon: Vector2<f64>) -> Command {
        let row = |r: usize| self.m[r][0] * upsilon.x + self.m[r][1] * upsilon.y + self.c[r];
        Command {
            u_ref: row(0),
            w_ref: row(1),
            v_ref: row(2),
        }
    }

    /// `max_r |L(υ)_r − (M υ + c)_r|` for this map built from `model` at `state`: 0 up to
    /// rounding for a model whose linearizing input is affine in `υ`.
    pub fn defect<R: OutputLinearization + ?Sized>(
        model: &R,
        state: &[f64],
        upsilon: Vector2<f64>,
    ) -> f64 {
        let map = Self::from_model(model, state);
        let exact = command_row(model.linearizing_input(state, upsilon));
        let affine = command_row(map.apply(upsilon));
        (0..3)
            .map(|r| (exact[r] - affine[r]).abs())
            .fold(0.0, f64::max)
    }
}

/// One robot as the filter sees it in one control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyRobot {
    /// Output point `h` \[m\] (eq. 12).
    pub h: Vector2<f64>,
    /// Its velocity `ḣ` [m/s].
    pub h_dot: Vector2<f64>,
    /// Heading ψ \[rad\] (places the body disc; see [`Body::centre`]).
    pub psi: f64,
    /// The affine map from `υ` to the command, through (14).
    pub map: AffineCommandMap,
    /// The command limits the actuator will apply.
    pub limits: CommandLimits,
    /// The command sent in the previous period (for the rate limits), if any.
    pub previous: Option<Command>,
    /// The body.
    pub body: Body,
}

impl SafetyRobot {
    /// The robot `model` at `state` (`h`, `ḣ` from [`OutputLinearization::output`],
    /// `ψ = state[2]`, the map from [`AffineCommandMap::from_model`], the model's limits).
    ///
    /// # Panics
    /// If `state` has fewer than 3 entries (a model's state has `state_dim() ≥ 3`).
    pub fn from_model<R: OutputLinearization + ?Sized>(
        model: &R,
        state: &[f64],
        body: Body,
        previous: Option<Command>,
    ) -> Self {
        let out = model.output(state);
        Self {
            h: out.h,
            h_dot: out.h_dot,
            psi: state[2],
            map: AffineCommandMap::from_model(model, state),
            limits: *model.limits(),
            previous,
            body,
        }
    }
}

/// Everything a [`SafetyFilter`] gets in one control period.
#[derive(Debug, Clone, Copy)]
pub struct SafetyInput<'a> {
    /// The robots, in the formation's order.
    pub robots: &'a [SafetyRobot],
    /// The obstacles.
    pub obstacles: &'a [Obstacle],
    /// `υ_nom = [υ_1x, υ_1y, …, υ_nx, υ_ny]` [m/s²] from (31): `2n` values.
    pub nominal: &'a [f64],
    /// The control period `T` \[s\] > 0: the command is held for `T` (rate limits and the
    /// sampled-data margin use it).
    pub period: f64,
}

/// Which barrier a report names (indices are 0-based into [`SafetyInput`]'s slices).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Constraint {
    /// Robots `first < second`.
    Pair {
        /// First robot (0-based).
        first: usize,
        /// Second robot (0-based).
        second: usize,
    },
    /// A robot and an obstacle.
    Obstacle {
        /// The robot (0-based).
        robot: usize,
        /// The obstacle (0-based).
        obstacle: usize,
    },
}

/// How a period's filtered `υ` was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FilterStatus {
    /// `υ_nom` satisfied every constraint and is returned unchanged (it is the QP's
    /// solution; no solve was needed).
    #[default]
    Inactive,
    /// The QP was solved to the requested accuracy.
    Solved,
    /// The QP was solved to a reduced accuracy (the solver's "almost solved").
    AlmostSolved,
}

/// What one period of filtering did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyReport {
    /// How `υ` was obtained.
    pub status: FilterStatus,
    /// Whether `υ` differs from `υ_nom` (some constraint was active).
    pub active: bool,
    /// The slack σ ≥ 0 [m/s²] the barriers needed (0 when they can all be met; positive:
    /// the constraints conflict and the barriers were relaxed by that much relative
    /// acceleration along the line of centres).
    pub slack: f64,
    /// `‖υ − υ_nom‖` [m/s²] (its integral over time is the cost of safety).
    pub correction: f64,
    /// Smallest true body-to-body clearance \[m\] among the pairs within the sensing
    /// range (`+∞` when none).
    pub min_pair_clearance: f64,
    /// The pair with that clearance.
    pub closest_pair: Option<Constraint>,
    /// Smallest true body-to-obstacle clearance \[m\] among the robot–obstacle pairs within
    /// the sensing range (`+∞` when none).
    pub min_obstacle_clearance: f64,
    /// The robot and obstacle with that clearance.
    pub closest_obstacle: Option<Constraint>,
    /// Smallest `distance − D` \[m\] over the barriers of this period (the certificate's
    /// own margin, ≥ 0 inside the safe set; `+∞` when none).
    pub min_barrier_gap: f64,
    /// The barrier with the largest multiplier when the QP was solved (the one that
    /// shaped `υ` most; when `slack > 0`, the robots that could not be kept safe).
    pub binding: Option<Constraint>,
    /// Robot pairs within the sensing range.
    pub pairs: usize,
    /// Robot–obstacle pairs within the sensing range.
    pub obstacle_pairs: usize,
    /// Barriers whose start condition `ḃ + p b ≥ 0` fails (the invariance argument does
    /// not cover them this period: a pair entered the range too fast, or the slack or the
    /// sampling let it slip).
    pub start_condition_violations: usize,
    /// Command limits the filter cannot enforce this period (the command does not depend
    /// on `υ` there, or the speed and rate windows do not meet); the actuator clamps them.
    pub unenforceable_limits: usize,
    /// Whether the QP's sparsity pattern was rebuilt this period.
    pub rebuilt: bool,
    /// Interior-point iterations (0 when no solve was needed).
    pub iterations: u32,
    /// Wall-clock time of the whole filter step.
    pub solve_time: Duration,
}

impl Default for SafetyReport {
    fn default() -> Self {
        Self {
            status: FilterStatus::Inactive,
            active: false,
            slack: 0.0,
            correction: 0.0,
            min_pair_clearance: f64::INFINITY,
            closest_pair: None,
            min_obstacle_clearance: f64::INFINITY,
            closest_obstacle: None,
            min_barrier_gap: f64::INFINITY,
            binding: None,
            pairs: 0,
            obstacle_pairs: 0,
            start_condition_violations: 0,
            unenforceable_limits: 0,
            rebuilt: false,
            iterations: 0,
            solve_time: Duration::ZERO,
        }
    }
}

/// A filter between the formation law and the robots: each control period it turns the
/// nominal `υ_nom` into a safe `υ`.
///
/// # Requirements
/// - [`filter`](Self::filter) writes all `2n` entries of `upsilon` when it returns `Ok`,
///   and the report says truthfully how they were obtained: it never substitutes zeros or
///   `υ_nom` for a solution it could not find; it returns `Err` instead (then `upsilon`
///   is unspecified and must not be sent).
/// - When the constraints conflict it relaxes them as little as it can and reports the
///   relaxation ([`SafetyReport::slack`], [`SafetyReport::binding`]).
/// - Inputs that are not finite, or slices of the wrong length, are an `Err`, never a
///   panic.
/// - After its first period it should not allocate while the set of constraints is
///   unchanged (the control loop's hot path).
pub trait SafetyFilter: Send {
    /// A short name for messages and logs.
    fn name(&self) -> &str;

    /// Filters one period: `input.nominal` (2n values) into `upsilon` (2n values).
    ///
    /// # Errors
    /// Bad input ([`SafetyError::Dimension`], [`SafetyError::Geometry`]), bad geometry at
    /// the first period after construction or [`reset`](Self::reset), or a solver failure
    /// ([`SafetyError::Solver`]).
    fn filter(
        &mut self,
        input: &SafetyInput<'_>,
        upsilon: &mut [f64],
    ) -> Result<SafetyReport, SafetyError>;

    /// Forgets the past (the next period is a start again). Default: nothing to forget.
    fn reset(&mut self) {}
}

impl<F: SafetyFilter + ?Sized> SafetyFilter for Box<F> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn filter(
        &mut self,
        input: &SafetyInput<'_>,
        upsilon: &mut [f64],
    ) -> Result<SafetyReport, SafetyError> {
        (**self).filter(input, upsilon)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
}

/// Geometry the filter cannot accept. Robot and obstacle indices are 1-based, as the paper
/// numbers robots.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum GeometryError {
    /// A radius below zero.
    #[error("{what} {index} has a negative radius {} m", Num(*radius))]
    NegativeRadius {
        /// "robot" or "obstacle".
        what: &'static str,
        /// Which one (1-based).
        index: usize,
        /// The radius \[m\].
        radius: f64,
    },
    /// A value that is not finite.
    #[error("{what} of item {index} is not finite ({})", Num(*value))]
    NonFinite {
        /// Which quantity.
        what: &'static str,
        /// Which robot or obstacle (1-based).
        index: usize,
        /// The value.
        value: f64,
    },
    /// Two robots closer than the distance the barrier keeps (`D_ij`).
    #[error(
        "robots {first} and {second} overlap: their output points are {distance:.3} m apart, closer than the {required:.3} m (r_i + r_j + |a_i| + |a_j|) the safety filter keeps"
    )]
    RobotsOverlap {
        /// First robot (1-based).
        first: usize,
        /// Second robot (1-based).
        second: usize,
        /// `|h_i − h_j|` \[m\].
        distance: f64,
        /// `D_ij` \[m\].
        required: f64,
    },
    /// A robot closer to an obstacle than the distance the barrier keeps.
    #[error(
        "robot {robot} overlaps obstacle {obstacle}: its output point is {distance:.3} m from it, closer than the {required:.3} m (R + r + |a|) the safety filter keeps"
    )]
    ObstacleOverlap {
        /// The robot (1-based).
        robot: usize,
        /// The obstacle (1-based).
        obstacle: usize,
        /// `dist(h, S)` \[m\] (to a circle's centre, to a segment).
        distance: f64,
        /// `R + r + |a|` \[m\].
        required: f64,
    },
}

/// Why a solver gave no usable solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SolverFailure {
    /// The hard constraints (command and acceleration limits) cannot all hold.
    PrimalInfeasible,
    /// The problem is unbounded (cannot happen with a positive-definite cost).
    DualInfeasible,
    /// The iteration limit was reached.
    MaxIterations,
    /// The time limit was reached.
    MaxTime,
    /// A numerical error or lack of progress.
    Numerical,
    /// The solver could not be set up (its message is not kept).
    Setup,
}

/// Why a filter step failed.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SafetyError {
    /// Bad geometry (or a non-finite state).
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// A slice of the wrong length.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// An invalid filter setting or input parameter.
    #[error("{field} = {} is invalid: {reason}", Num(*value))]
    Config {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// The QP had no usable solution: the command is not safe to send.
    #[error(
        "the safety QP failed ({failure:?}) with {pairs} robot pairs and {obstacle_pairs} robot–obstacle pairs in range"
    )]
    Solver {
        /// What went wrong.
        failure: SolverFailure,
        /// Robot pairs in range.
        pairs: usize,
        /// Robot–obstacle pairs in range.
        obstacle_pairs: usize,
    },
}

/// Checks geometry before a run: every body and obstacle valid, every state finite, and
/// no two robots (no robot and obstacle) closer than the barrier keeps them,
/// `|h_i − h_j| ≥ D_ij`, `dist(h_i, S_k) ≥ R_k + r_i + |a_i|` (the barrier's safe set
/// `b ≥ 0` must contain the start). Checks all `n(n−1)/2` pairs once.
///
/// # Errors
/// The first [`GeometryError`] found, naming the robots or obstacle (1-based).
pub fn check_geometry(robots: &[SafetyRobot], obstacles: &[Obstacle]) -> Result<(), GeometryError> {
    for (i, r) in robots.iter().enumerate() {
        check_robot(i, r)?;
    }
    for (k, o) in obstacles.iter().enumerate() {
        o.validate(k + 1)?;
    }
    for i in 0..robots.len() {
        for j in i + 1..robots.len() {
            let distance = (robots[i].h - robots[j].h).norm();
            let required = pair_distance(&robots[i].body, &robots[j].body);
            if distance < required {
                return Err(GeometryError::RobotsOverlap {
                    first: i + 1,
                    second: j + 1,
                    distance,
                    required,
                });
            }
        }
        for (k, o) in obstacles.iter().enumerate() {
            let distance = o.nearest(robots[i].h).distance;
            let required = o.required_distance(&robots[i].body);
            if distance < required {
                return Err(GeometryError::ObstacleOverlap {
                    robot: i + 1,
                    obstacle: k + 1,
                    distance,
                    required,
                });
            }
        }
    }
    Ok(())
}

/// Checks one robot's body and that its state and map are finite (index 0-based here,
/// 1-based in the error).
pub fn check_robot(index: usize, robot: &SafetyRobot) -> Result<(), GeometryError> {
    robot.body.validate(index + 1)?;
    let finite = [
        robot.h.x,
        robot.h.y,
        robot.h_dot.x,
        robot.h_dot.y,
        robot.psi,
    ];
    if let Some(&value) = finite.iter().find(|v| !v.is_finite()) {
        return Err(GeometryError::NonFinite {
            what: "robot state (h, ḣ, ψ)",
            index: index + 1,
            value,
        });
    }
    let map = robot.map.m.iter().flatten().chain(robot.map.c.iter());
    if let Some(&value) = map.into_iter().find(|v| !v.is_finite()) {
        return Err(GeometryError::NonFinite {
            what: "robot command map (M, c)",
            index: index + 1,
            value,
        });
    }
    Ok(())
}

/// When the control loop calls a stall a *deadlock*: the filter active, robots nearly
/// still and held back by it, and the formation still far from its goal, for longer
/// than a set time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeadlockConfig {
    /// A robot is "nearly still" below this output-point speed `|ḣ|` [m/s]. Default 0.02.
    pub speed: f64,
    /// The formation is "far from its goal" while `‖z¹_d − z¹‖` (Euclidean over all
    /// components, angles wrapped) exceeds this [m, rad]. Default 0.1.
    pub error: f64,
    /// How long \[s\] the stall must last. Default 3.
    pub time: f64,
}

impl Default for DeadlockConfig {
    fn default() -> Self {
        Self {
            speed: 0.02,
            error: 0.1,
            time: 3.0,
        }
    }
}

impl DeadlockConfig {
    /// Checks every value finite and > 0; `prefix` names the field in the error.
    ///
    /// # Errors
    /// The first invalid value.
    pub fn validate(&self) -> Result<(), SafetyError> {
        for (field, value) in [
            ("deadlock.speed", self.speed),
            ("deadlock.error", self.error),
            ("deadlock.time", self.time),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SafetyError::Config {
                    field,
                    value,
                    reason: "must be finite and > 0",
                });
            }
        }
        Ok(())
    }
}

/// Consecutive periods in which the barriers needed slack (the filter could not keep
/// every pair safe as asked): the honest-failure record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlackEpisode {
    /// First period's time \[s\].
    pub start: f64,
    /// Last period's time \[s\].
    pub end: f64,
    /// Largest slack σ [m/s²] in the episode.
    pub max_slack: f64,
    /// The barrier binding when the slack was largest (the robots not kept safe).
    pub binding: Option<Constraint>,
}

/// A detected deadlock (see [`DeadlockConfig`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Deadlock {
    /// When the stall began \[s\].
    pub start: f64,
    /// When it had lasted [`DeadlockConfig::time`] \[s\].
    pub detected: f64,
    /// The robots (0-based) nearly still and held back by the filter at detection.
    pub robots: Vec<usize>,
    /// `‖z¹_d − z¹‖` at detection.
    pub error: f64,
}

/// Slack below this [m/s²] is the interior-point method's residue (its tolerance is of
/// this order), not a relaxed barrier: the monitor counts and records only larger slack.
pub const SLACK_REPORTED: f64 = 1e-6;

/// The most slack episodes and deadlocks a monitor keeps (later ones are counted only);
/// room for them is reserved at construction, so recording allocates nothing but a
/// deadlock's robot list.
pub const MAX_EPISODES: usize = 64;

/// Log-spaced histogram of the filter's time per period: bins of 2 % from 100 ns to
/// about 40 s; quantiles are exact to the bin (±1 %).
#[derive(Debug, Clone)]
struct TimeHistogram {
    counts: Vec<u32>,
    total: u64,
    max: f64,
}

const HIST_START: f64 = 1e-7;
const HIST_RATIO: f64 = 1.02;
const HIST_BINS: usize = 1000;

impl TimeHistogram {
    fn new() -> Self {
        Self {
            counts: vec![0; HIST_BINS],
            total: 0,
            max: 0.0,
        }
    }
    fn clear(&mut self) {
        self.counts.iter_mut().for_each(|c| *c = 0);
        self.total = 0;
        self.max = 0.0;
    }
    fn add(&mut self, seconds: f64) {
        let k = if seconds <= HIST_START {
            0
        } else {
            ((seconds / HIST_START).ln() / HIST_RATIO.ln()).floor() as usize
        };
        self.counts[k.min(HIST_BINS - 1)] += 1;
        self.total += 1;
        self.max = self.max.max(seconds);
    }
    /// The `q`-quantile \[s\] (nearest rank; the bin's geometric centre, at most the
    /// largest sample), `None` without samples.
    fn quantile(&self, q: f64) -> Option<f64> {
        if self.total == 0 {
            return None;
        }
        let rank = ((q * self.total as f64).ceil() as u64).clamp(1, self.total);
        let mut seen = 0u64;
        for (k, &c) in self.counts.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank {
                let centre = HIST_START * HIST_RATIO.powf(k as f64 + 0.5);
                return Some(centre.min(self.max));
            }
        }
        Some(self.max)
    }
}

/// What a control loop's safety stage did over a run: filled once per accepted period
/// by [`record`](Self::record), read by the run's summary and the control protocol.
#[derive(Debug, Clone)]
pub struct SafetyMonitor {
    config: DeadlockConfig,
    /// Periods filtered.
    pub periods: usize,
    /// Periods in which the filter changed `υ` ([`SafetyReport::active`]).
    pub active_periods: usize,
    /// Periods per [`FilterStatus`]: `[Inactive, Solved, AlmostSolved]`.
    pub statuses: [usize; 3],
    /// Periods whose slack exceeded [`SLACK_REPORTED`].
    pub slack_periods: usize,
    /// Largest slack σ [m/s²], its time \[s\] and binding barrier.
    pub max_slack: f64,
    /// When the slack was largest \[s\].
    pub max_slack_time: Option<f64>,
    /// The slack episodes (at most [`MAX_EPISODES`]).
    pub slack_episodes: Vec<SlackEpisode>,
    /// The deadlocks (at most [`MAX_EPISODES`]).
    pub deadlocks: Vec<Deadlock>,
    /// Episodes and deadlocks beyond [`MAX_EPISODES`], counted only.
    pub dropped: usize,
    /// `∫ ‖υ − υ_nom‖ dt` [m/s] (the correction held over each period): the cost of
    /// safety.
    pub correction_integral: f64,
    /// Barriers whose start condition failed, summed over the periods.
    pub start_condition_violations: usize,
    /// Smallest body-to-body clearance \[m\] the filter saw (measured states, pairs in
    /// range) and when.
    pub min_pair_clearance: f64,
    /// When \[s\].
    pub min_pair_time: Option<f64>,
    /// Smallest body-to-obstacle clearance \[m\] the filter saw, and when.
    pub min_obstacle_clearance: f64,
    /// When \[s\].
    pub min_obstacle_time: Option<f64>,
    times: TimeHistogram,
    stall_start: Option<f64>,
    stall_reported: bool,
    slack_open: bool,
}

impl SafetyMonitor {
    /// An empty monitor judging deadlocks by `config`.
    pub fn new(config: DeadlockConfig) -> Self {
        Self {
            config,
            periods: 0,
            active_periods: 0,
            statuses: [0; 3],
            slack_periods: 0,
            max_slack: 0.0,
            max_slack_time: None,
            slack_episodes: Vec::with_capacity(MAX_EPISODES),
            deadlocks: Vec::with_capacity(MAX_EPISODES),
            dropped: 0,
            correction_integral: 0.0,
            start_condition_violations: 0,
            min_pair_clearance: f64::INFINITY,
            min_pair_time: None,
            min_obstacle_clearance: f64::INFINITY,
            min_obstacle_time: None,
            times: TimeHistogram::new(),
            stall_start: None,
            stall_reported: false,
            slack_open: false,
        }
    }

    /// The deadlock settings.
    pub fn config(&self) -> &DeadlockConfig {
        &self.config
    }

    /// Forgets everything recorded (keeps the settings and the reserved room).
    pub fn clear(&mut self) {
        let mut fresh = Self::new(self.config);
        std::mem::swap(&mut fresh.slack_episodes, &mut self.slack_episodes);
        std::mem::swap(&mut fresh.deadlocks, &mut self.deadlocks);
        fresh.slack_episodes.clear();
        fresh.deadlocks.clear();
        std::mem::swap(&mut fresh.times, &mut self.times);
        fresh.times.clear();
        *self = fresh;
    }

    /// Median and 99th percentile (nearest rank, ±1 %) of the filter's time per period
    /// \[s\]; `None` before the first period.
    pub fn time_quantiles(&self) -> Option<(f64, f64)> {
        Some((self.times.quantile(0.5)?, self.times.quantile(0.99)?))
    }

    /// Records one accepted period at `t` \[s\] held for `period` \[s\]: the filter's
    /// `report`, the robots it saw, `υ_nom` and `υ` (2n values each), and the formation
    /// error `‖z¹_d − z¹‖`.
    #[allow(clippy::too_many_arguments)]
    pub fn record(
        &mut self,
        t: f64,
        period: f64,
        report: &SafetyReport,
        robots: &[SafetyRobot],
        nominal: &[f64],
        upsilon: &[f64],
        formation_error: f64,
    ) {
        self.periods += 1;
        self.active_periods += usize::from(report.active);
        self.statuses[match report.status {
            FilterStatus::Inactive => 0,
            FilterStatus::Solved => 1,
            FilterStatus::AlmostSolved => 2,
        }] += 1;
        self.correction_integral += report.correction * period;
        self.start_condition_violations += report.start_condition_violations;
        self.times.add(report.solve_time.as_secs_f64());
        if report.min_pair_clearance < self.min_pair_clearance {
            self.min_pair_clearance = report.min_pair_clearance;
            self.min_pair_time = Some(t);
        }
        if report.min_obstacle_clearance < self.min_obstacle_clearance {
            self.min_obstacle_clearance = report.min_obstacle_clearance;
            self.min_obstacle_time = Some(t);
        }
        // slack: honest failure, recorded by episode
        if report.slack > SLACK_REPORTED {
            self.slack_periods += 1;
            if report.slack > self.max_slack {
                self.max_slack = report.slack;
                self.max_slack_time = Some(t);
            }
            match (self.slack_open, self.slack_episodes.last_mut()) {
                (true, Some(e)) => {
                    e.end = t;
                    if report.slack > e.max_slack {
                        e.max_slack = report.slack;
                        e.binding = report.binding;
                    }
                }
                _ => {
                    if self.slack_episodes.len() < MAX_EPISODES {
                        self.slack_episodes.push(SlackEpisode {
                            start: t,
                            end: t,
                            max_slack: report.slack,
                            binding: report.binding,
                        });
                        self.slack_open = true;
                    } else {
                        self.dropped += 1;
                    }
                }
            }
        } else {
            self.slack_open = false;
        }
        // deadlock: active, far from the goal, some robot still and held back
        let held = |i: usize| {
            let (dx, dy) = (
                upsilon[2 * i] - nominal[2 * i],
                upsilon[2 * i + 1] - nominal[2 * i + 1],
            );
            robots[i].h_dot.norm() < self.config.speed && dx.hypot(dy) > 1e-6
        };
        let stalled =
            report.active && formation_error > self.config.error && (0..robots.len()).any(held);
        if !stalled {
            self.stall_start = None;
            self.stall_reported = false;
            return;
        }
        let start = *self.stall_start.get_or_insert(t);
        if !self.stall_reported && t - start >= self.config.time - 1e-9 {
            self.stall_reported = true;
            if self.deadlocks.len() < MAX_EPISODES {
                self.deadlocks.push(Deadlock {
                    start,
                    detected: t,
                    robots: (0..robots.len()).filter(|&i| held(i)).collect(),
                    error: formation_error,
                });
            } else {
                self.dropped += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn segment_distance_interior_and_ends() {
        let (a, b) = (Vector2::new(0.0, 0.0), Vector2::new(2.0, 0.0));
        assert_relative_eq!(distance_to_segment(Vector2::new(1.0, 3.0), a, b), 3.0);
        assert_relative_eq!(distance_to_segment(Vector2::new(-3.0, 4.0), a, b), 5.0);
        assert_relative_eq!(distance_to_segment(Vector2::new(5.0, -4.0), a, b), 5.0);
        assert_relative_eq!(
            distance_to_segment(Vector2::new(1.0, 1.0), a, a),
            2f64.sqrt()
        );
        let wall = Obstacle::segment([0.0, 0.0], [2.0, 0.0]);
        assert!(wall.nearest(Vector2::new(1.0, 1.0)).tangent.is_some());
        assert!(wall.nearest(Vector2::new(3.0, 1.0)).tangent.is_none());
    }

    #[test]
    fn pair_distance_is_tight_for_robots_facing_away() {
        let body = Body::new(0.2, 0.1).unwrap();
        let d = pair_distance(&body, &body);
        assert_relative_eq!(d, 0.6);
        // facing away along the line of centres: the bodies touch at |h_i - h_j| = D
        let (hi, hj) = (Vector2::new(d, 0.0), Vector2::new(0.0, 0.0));
        assert_relative_eq!(
            body_clearance(hi, 0.0, &body, hj, std::f64::consts::PI, &body),
            0.0,
            epsilon = 1e-12
        );
        // any other headings: clear
        for k in 0..16 {
            let (pi, pj) = (0.4 * k as f64, 1.3 * k as f64);
            assert!(body_clearance(hi, pi, &body, hj, pj, &body) >= -1e-12);
        }
    }

    #[test]
    fn geometry_errors_name_both() {
        let body = Body::new(0.2, 0.1).unwrap();
        let robot = |x: f64| SafetyRobot {
            h: Vector2::new(x, 0.0),
            h_dot: Vector2::zeros(),
            psi: 0.0,
            map: AffineCommandMap {
                m: [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]],
                c: [0.0; 3],
            },
            limits: CommandLimits::unbounded(),
            previous: None,
            body,
        };
        let robots = [robot(0.0), robot(1.0), robot(1.5)];
        let err = check_geometry(&robots, &[]).unwrap_err();
        let GeometryError::RobotsOverlap {
            first: 2,
            second: 3,
            distance,
            required,
        } = err
        else {
            panic!("expected robots 2 and 3 to overlap, got {err:?}");
        };
        assert_relative_eq!(distance, 0.5);
        assert_relative_eq!(required, 0.6);
        assert!(err.to_string().contains("robots 2 and 3"));
        let err = check_geometry(&robots[..2], &[Obstacle::circle([0.2, 0.2], 0.1)]).unwrap_err();
        assert!(matches!(
            err,
            GeometryError::ObstacleOverlap {
                robot: 1,
                obstacle: 1,
                ..
            }
        ));
        assert!(matches!(
            Body::new(-0.1, 0.0),
            Err(GeometryError::NegativeRadius { .. })
        ));
        assert!(matches!(
            check_geometry(&robots[..1], &[Obstacle::circle([f64::NAN, 9.0], 0.1)]),
            Err(GeometryError::NonFinite { index: 1, .. })
        ));
        assert!(check_geometry(&robots[..2], &[Obstacle::segment([0.0, 5.0], [3.0, 5.0])]).is_ok());
    }
}
