//! Typed failures of the conformance suites: which user method, on which input, gave
//! which values.

use crate::error::{FormationError, ParameterError};
use std::fmt;

/// A user method that the conformance suites call: the methods of
/// [`FormationMap`](crate::FormationMap) and of the robot capability traits
/// ([`StateSpace`](crate::StateSpace), [`Dynamics`](crate::Dynamics),
/// [`OutputLinearization`](crate::OutputLinearization), [`TelemetryMap`](crate::TelemetryMap)).
///
/// Its `Display` is the method's name as written in Rust (`jbar_dot_z2`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Method {
    /// [`FormationMap::robot_count`](crate::FormationMap::robot_count).
    RobotCount,
    /// [`FormationMap::dim`](crate::FormationMap::dim).
    Dim,
    /// [`FormationMap::components`](crate::FormationMap::components).
    Components,
    /// [`FormationMap::forward`](crate::FormationMap::forward), φ₁ (27).
    Forward,
    /// [`FormationMap::inverse`](crate::FormationMap::inverse), φ₁⁻¹ (28).
    Inverse,
    /// [`FormationMap::check_inverse`](crate::FormationMap::check_inverse): the domain
    /// of φ₁⁻¹.
    CheckInverse,
    /// [`FormationMap::state`](crate::FormationMap::state): `z¹`, `z² = J ξ̇`.
    State,
    /// [`FormationMap::jbar_mul`](crate::FormationMap::jbar_mul): `J̄ r` (28).
    JbarMul,
    /// [`FormationMap::jbar_dot_z2`](crate::FormationMap::jbar_dot_z2): `J̄̇ z²` (29).
    JbarDotZ2,
    /// [`FormationMap::acceleration`](crate::FormationMap::acceleration): μ of (31).
    Acceleration,
    /// [`FormationMap::jbar`](crate::FormationMap::jbar): the dense `J̄`.
    Jbar,
    /// [`FormationMap::jacobian`](crate::FormationMap::jacobian): the dense `J`.
    Jacobian,
    /// [`StateSpace::name`](crate::StateSpace::name).
    Name,
    /// [`StateSpace::state_dim`](crate::StateSpace::state_dim).
    StateDim,
    /// [`Dynamics::derivative`](crate::Dynamics::derivative), the model (7).
    Derivative,
    /// [`OutputLinearization::output`](crate::OutputLinearization::output), `h`, `ḣ` (12).
    Output,
    /// [`OutputLinearization::linearizing_input`](crate::OutputLinearization::linearizing_input) (14).
    LinearizingInput,
    /// [`OutputLinearization::limits`](crate::OutputLinearization::limits).
    Limits,
    /// [`TelemetryMap::telemetry`](crate::TelemetryMap::telemetry).
    Telemetry,
    /// [`TelemetryMap::state_from_telemetry`](crate::TelemetryMap::state_from_telemetry).
    StateFromTelemetry,
    /// [`TelemetryMap::lateral`](crate::TelemetryMap::lateral).
    Lateral,
}

impl Method {
    /// The method's name as written in Rust.
    pub const fn name(self) -> &'static str {
        match self {
            Method::RobotCount => "robot_count",
            Method::Dim => "dim",
            Method::Components => "components",
            Method::Forward => "forward",
            Method::Inverse => "inverse",
            Method::CheckInverse => "check_inverse",
            Method::State => "state",
            Method::JbarMul => "jbar_mul",
            Method::JbarDotZ2 => "jbar_dot_z2",
            Method::Acceleration => "acceleration",
            Method::Jbar => "jbar",
            Method::Jacobian => "jacobian",
            Method::Name => "name",
            Method::StateDim => "state_dim",
            Method::Derivative => "derivative",
            Method::Output => "output",
            Method::LinearizingInput => "linearizing_input",
            Method::Limits => "limits",
            Method::Telemetry => "telemetry",
            Method::StateFromTelemetry => "state_from_telemetry",
            Method::Lateral => "lateral",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One call of a user method with its arguments: enough to replay it.
///
/// Arguments are named as in the paper (`ξ`, `ξ̇`, `z¹`, `z²`, `r`, `state`, `υ`, …);
/// an argument evaluated on dual numbers says so in its name (`z² (dual part)`).
#[derive(Debug, Clone, PartialEq)]
pub struct Call {
    /// The method called.
    pub method: Method,
    /// Its arguments, by name, in order.
    pub args: Vec<(&'static str, Vec<f64>)>,
}

impl Call {
    /// A call of `method` without arguments (add them with [`arg`](Self::arg)).
    pub fn new(method: Method) -> Self {
        Self {
            method,
            args: Vec::new(),
        }
    }
    /// The call with one more argument `name = value`.
    pub fn arg(mut self, name: &'static str, value: &[f64]) -> Self {
        self.args.push((name, value.to_vec()));
        self
    }
    /// The argument called `name`, if any.
    pub fn get(&self, name: &str) -> Option<&[f64]> {
        self.args
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| v.as_slice())
    }
}

impl fmt::Display for Call {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}(", self.method)?;
        for (k, (name, v)) in self.args.iter().enumerate() {
            if k > 0 {
                f.write_str(", ")?;
            }
            write!(f, "{name} = {v:?}")?;
        }
        f.write_str(")")
    }
}

/// The property of a formation map that a [`ConformanceError::Mismatch`] found violated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Check {
    /// `φ₁⁻¹(φ₁(ξ)) = ξ`.
    RoundTripXi,
    /// `φ₁(φ₁⁻¹(z¹)) = z¹` (angles compared wrapped).
    RoundTripZ,
    /// The map's `state` gives `z¹ = φ₁(ξ)`.
    StateZ1,
    /// The map's `state` gives the derived `z² = J(ξ)ξ̇` (27, 38).
    StateZ2,
    /// `J̄(z¹)` equals central finite differences of φ₁⁻¹ (28).
    JbarFiniteDifference,
    /// `J̄(z¹) J(ξ) = I` (Remark 2, eq. 38).
    Identity,
    /// `J̄̇(z)z²` equals a central finite difference of `J̄ z²` along `z²` (29).
    JbarDotZ2FiniteDifference,
    /// The map's `jbar_dot_z2` equals the derived (hyper-dual) one.
    JbarDotZ2Derived,
    /// The map's `jbar_mul` equals the derived (dual) one.
    JbarMulDerived,
    /// The map's `acceleration` equals `J̄ r + J̄̇ z²` (31).
    AccelerationSum,
}

impl fmt::Display for Check {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Check::RoundTripXi => "φ₁⁻¹(φ₁(ξ)) = ξ",
            Check::RoundTripZ => "φ₁(φ₁⁻¹(z¹)) = z¹",
            Check::StateZ1 => "state: z¹ = φ₁(ξ)",
            Check::StateZ2 => "state: z² = J(ξ)ξ̇ (the derived value)",
            Check::JbarFiniteDifference => "J̄ against finite differences of φ₁⁻¹ (28)",
            Check::Identity => "J̄ J = I (38)",
            Check::JbarDotZ2FiniteDifference => "J̄̇z² against finite differences of J̄z² (29)",
            Check::JbarDotZ2Derived => "jbar_dot_z2 against the derived J̄̇z²",
            Check::JbarMulDerived => "jbar_mul against the derived J̄r",
            Check::AccelerationSum => "acceleration = J̄r + J̄̇z² (31)",
        })
    }
}

/// Which list of a suite was empty.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum CaseKind {
    /// Random configurations (or a count of 0).
    Random,
    /// Curated edge cases.
    Edge,
    /// Inputs that must be rejected.
    Rejection,
    /// Robot states (`check_robot` with `cases == 0`).
    RobotState,
}

impl fmt::Display for CaseKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CaseKind::Random => "random cases",
            CaseKind::Edge => "edge cases",
            CaseKind::Rejection => "inputs that must be rejected",
            CaseKind::RobotState => "robot states",
        })
    }
}

/// One random case of the formation suite, as its strategy drew it.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Case {
    /// A configuration `ξ` \[m\] with velocities `ξ̇` [m/s] to check.
    Point {
        /// Stacked points ξ.
        xi: Vec<f64>,
        /// Stacked velocities ξ̇.
        xi_dot: Vec<f64>,
    },
    /// Drawing the configuration already failed: the user method the strategy called
    /// panicked or returned a non-finite or incomplete result (e.g. `inverse` in
    /// [`via_inverse`](crate::testing::strategies::via_inverse)). The error names the call.
    Invalid(Box<ConformanceError>),
}

impl From<(Vec<f64>, Vec<f64>)> for Case {
    fn from((xi, xi_dot): (Vec<f64>, Vec<f64>)) -> Self {
        Case::Point { xi, xi_dot }
    }
}

impl fmt::Display for Case {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Case::Point { xi, xi_dot } => write!(f, "ξ = {xi:?}, ξ̇ = {xi_dot:?}"),
            Case::Invalid(e) => write!(f, "that could not be drawn ({})", e.call_name()),
        }
    }
}

/// Why a conformance check failed.
///
/// Variants that concern one call of a user method carry that [`Call`] (method and
/// arguments); the wrappers [`Edge`](Self::Edge), [`Random`](Self::Random),
/// [`Rejection`](Self::Rejection) and [`Robot`](Self::Robot) say which case of a suite it
/// was. [`innermost`](Self::innermost) unwraps them.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ConformanceError {
    /// A suite with nothing of this kind to check (it must not pass vacuously).
    #[error("the conformance suite was given no {0}")]
    NoCases(CaseKind),
    /// A user method panicked.
    #[error("{call} panicked: {message}")]
    Panicked {
        /// The call that panicked.
        call: Call,
        /// The panic message (`"<non-string panic payload>"` when it is not a string).
        message: String,
    },
    /// A user method returned an error on an input in its domain.
    #[error("{call} failed on an input in the domain: {source}")]
    Failed {
        /// The call.
        call: Call,
        /// The map's error.
        source: FormationError,
    },
    /// A user method left an entry of its output unwritten: it wrote fewer entries than
    /// the dimension asks for.
    #[error("{call} left {output}[{index}] unwritten (it must write all {len} entries)")]
    Unwritten {
        /// The call.
        call: Call,
        /// The output (`z¹`, `ξ`, `Ẋ`, …).
        output: &'static str,
        /// The first entry not written (0-based).
        index: usize,
        /// The number of entries it must write.
        len: usize,
    },
    /// A user method returned a NaN or infinite value for a finite input.
    #[error("{call} returned the non-finite {output}[{index}] = {value}")]
    NonFinite {
        /// The call.
        call: Call,
        /// The output (`z¹`, `ξ`, `J̄`, `Ẋ`, `command`, …).
        output: &'static str,
        /// The entry (0-based; row-major for matrices).
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A user method returned a matrix of the wrong shape.
    #[error("{call} returned a {rows}×{cols} matrix, not {dim}×{dim}")]
    Shape {
        /// The call.
        call: Call,
        /// Rows returned.
        rows: usize,
        /// Columns returned.
        cols: usize,
        /// The map's dimension `m = 2n`.
        dim: usize,
    },
    /// A list or an input has the wrong length.
    #[error("{what} has {got} entries, but the map's dimension is {want}")]
    Length {
        /// What it is (`components()`, `ξ`, `ξ̇`).
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length required.
        want: usize,
    },
    /// `dim()` is not `2 · robot_count()`, or there are no robots.
    #[error("dim() is {dim} and robot_count() is {robots}: dim must be 2 · robot_count ≥ 2")]
    Dimension {
        /// `robot_count()`.
        robots: usize,
        /// `dim()`.
        dim: usize,
    },
    /// A property of the map does not hold at one entry.
    #[error("{check}: entry {} is {got}, but {want} is expected", entry(*row, *col))]
    Mismatch {
        /// The property.
        check: Check,
        /// Row (or vector component), 0-based.
        row: usize,
        /// Column of a matrix property, 0-based.
        col: Option<usize>,
        /// The map's value.
        got: f64,
        /// The value the property requires.
        want: f64,
    },
    /// A user method accepted an input it must reject.
    #[error("{call} accepted it (and gave {output:?})")]
    Accepted {
        /// The call that returned `Ok`.
        call: Call,
        /// What it wrote.
        output: Vec<f64>,
    },
    /// A curated edge case failed.
    #[error("edge case {name:?}: {source}")]
    Edge {
        /// Its name.
        name: String,
        /// What failed.
        source: Box<ConformanceError>,
    },
    /// A random case failed; `case` is the shrunk (minimal) one, and its seed is in the
    /// suite's persistence file when one is set.
    #[error("random case {case} (shrunk): {source}")]
    Random {
        /// The minimal failing case.
        case: Case,
        /// What failed.
        source: Box<ConformanceError>,
    },
    /// proptest gave up (e.g. the strategy rejected too many draws).
    #[error("random cases: proptest aborted: {reason}")]
    Aborted {
        /// proptest's reason.
        reason: String,
    },
    /// A rejection was not rejected (or made a method panic).
    #[error("rejection {name:?}: {source}")]
    Rejection {
        /// Its name.
        name: String,
        /// What failed.
        source: Box<ConformanceError>,
    },
    /// The closed-loop check's setup is invalid (its gains).
    #[error("closed loop: {0}")]
    Setup(ParameterError),
    /// The closed loop (31) left the map's domain.
    #[error("closed loop: at t = {t} s the controller left the domain: {source}")]
    LeftDomain {
        /// Time \[s\].
        t: f64,
        /// The map's error.
        source: FormationError,
    },
    /// The controller (31), evaluating the map, panicked.
    #[error("closed loop: at t = {t} s the controller panicked inside the map: {message}")]
    ControllerPanicked {
        /// Time \[s\] of the step.
        t: f64,
        /// The panic message.
        message: String,
    },
    /// A check of the closed loop failed at time `t`.
    #[error("closed loop: at t = {t} s: {source}")]
    AtTime {
        /// Time \[s\].
        t: f64,
        /// What failed.
        source: Box<ConformanceError>,
    },
    /// The closed loop's error left the linear oracle (32).
    #[error(
        "closed loop (32): at t = {t:.3} s the error z̃{component} = {got} but the linear oracle gives {oracle}"
    )]
    Oracle {
        /// Time \[s\].
        t: f64,
        /// Component (1-based).
        component: usize,
        /// The error of the closed loop.
        got: f64,
        /// The oracle's.
        oracle: f64,
    },
    /// A robot model's state is too short (`x, y, ψ` come first).
    #[error("state_dim is {dim}, but x, y, ψ come first (at least 3)")]
    StateDim {
        /// `state_dim()`.
        dim: usize,
    },
    /// The linearizing input (14) does not give `ḧ = υ`.
    #[error(
        "the linearizing input {command:?} (u_ref, w_ref, v_ref) gives ḧ = {h_ddot:?}, not υ = {upsilon:?} (state {state:?})"
    )]
    Linearization {
        /// The state.
        state: Vec<f64>,
        /// The requested `υ` [m/s²].
        upsilon: [f64; 2],
        /// The model's command.
        command: [f64; 3],
        /// `ḧ` of the model under it [m/s²].
        h_ddot: [f64; 2],
    },
    /// `ḣ` of `output` is not the rate of change of `h` along the model's own `Ẋ`.
    #[error(
        "output gives ḣ = {h_dot:?}, but h changes at {rate:?} along the model's Ẋ (state {state:?})"
    )]
    OutputRate {
        /// The state.
        state: Vec<f64>,
        /// `ḣ` of `output` [m/s].
        h_dot: [f64; 2],
        /// `dh/dt` along `Ẋ` (central difference) [m/s].
        rate: [f64; 2],
    },
    /// The disturbance δ does not enter `derivative` additively.
    #[error(
        "derivative is not additive in δ: Ẋ[{index}] changes by {got} for δ[{index}] = {want} (state {state:?})"
    )]
    NotAdditive {
        /// The state.
        state: Vec<f64>,
        /// The component (0-based).
        index: usize,
        /// `derivative(X, c, δ) − derivative(X, c, 0)` at it.
        got: f64,
        /// δ at it.
        want: f64,
    },
    /// [`Dynamics::fleet_derivative`](crate::Dynamics::fleet_derivative) differs from the
    /// per-robot loop [`fleet_derivative_loop`](crate::fleet_derivative_loop).
    #[error(
        "{method} differs from the per-robot loop at entry {index}: {got} against {want} (stacked states {states:?})"
    )]
    FleetDerivative {
        /// The fleet method: `fleet_derivative`, `fleet_outputs` (ξ or ξ̇) or
        /// `fleet_linearizing_input`.
        method: &'static str,
        /// The stacked states of the fleet.
        states: Vec<f64>,
        /// The entry (0-based) of the stacked derivative.
        index: usize,
        /// `fleet_derivative`'s value.
        got: f64,
        /// The loop's value.
        want: f64,
    },
    /// The model's limits are invalid.
    #[error("limits: {0}")]
    InvalidLimits(ParameterError),
    /// A limited command exceeds a bound.
    #[error(
        "the limited command has {bound} = {value}, beyond {max} (previous command {previous})"
    )]
    Limits {
        /// The bound (`u_max`, `w_max`, `v_max`, `du_max`, `dw_max`).
        bound: &'static str,
        /// The command's value (the change per period for a rate bound).
        value: f64,
        /// The bound (times the period for a rate bound).
        max: f64,
        /// The previous command's value of the same component.
        previous: f64,
    },
    /// `state_from_telemetry` then `telemetry` does not return the telemetry.
    #[error("telemetry round trip {before:?} → {after:?}")]
    TelemetryRoundTrip {
        /// `telemetry(state)`: x, y, ψ, u, ω, v.
        before: [f64; 6],
        /// `telemetry(state_from_telemetry(before))`.
        after: [f64; 6],
    },
    /// The telemetry's `x, y` are not the output point `h`.
    #[error("telemetry x, y = {xy:?} are not the output point h = {h:?}")]
    TelemetryNotOutput {
        /// Telemetry `x, y` \[m\].
        xy: [f64; 2],
        /// `h` of `output` \[m\].
        h: [f64; 2],
    },
    /// `lateral()` is false, but the model uses the lateral channel.
    #[error(
        "lateral() is false, but {method} uses the lateral velocity: {what} = {value} (state {state:?})"
    )]
    LateralUsed {
        /// The method that uses it.
        method: Method,
        /// `v_ref`, `v`, or the largest change of `Ẋ` under `v_ref`.
        what: &'static str,
        /// Its value.
        value: f64,
        /// The state.
        state: Vec<f64>,
    },
    /// A case of the robot conformance check failed; it is reproducible from
    /// `(seed, case)` alone.
    #[error("{robot}: case {case} (seed {seed}): {source}")]
    Robot {
        /// The model's name.
        robot: String,
        /// The case (0-based).
        case: usize,
        /// The seed.
        seed: u64,
        /// What failed.
        source: Box<ConformanceError>,
    },
}

fn entry(row: usize, col: Option<usize>) -> String {
    match col {
        Some(c) => format!("[{row}, {c}]"),
        None => format!("[{row}]"),
    }
}

impl ConformanceError {
    /// The error inside the case wrappers ([`Edge`](Self::Edge), [`Random`](Self::Random),
    /// [`Rejection`](Self::Rejection), [`AtTime`](Self::AtTime), [`Robot`](Self::Robot)).
    pub fn innermost(&self) -> &ConformanceError {
        match self {
            Self::Edge { source, .. }
            | Self::Random { source, .. }
            | Self::Rejection { source, .. }
            | Self::AtTime { source, .. }
            | Self::Robot { source, .. } => source.innermost(),
            other => other,
        }
    }

    /// The user call the innermost error concerns, if it concerns one.
    pub fn call(&self) -> Option<&Call> {
        match self.innermost() {
            Self::Panicked { call, .. }
            | Self::Failed { call, .. }
            | Self::Unwritten { call, .. }
            | Self::NonFinite { call, .. }
            | Self::Shape { call, .. }
            | Self::Accepted { call, .. } => Some(call),
            _ => None,
        }
    }

    /// The user method to blame, if the innermost error concerns one call.
    pub fn method(&self) -> Option<Method> {
        self.call().map(|c| c.method)
    }

    fn call_name(&self) -> &'static str {
        self.method().map_or("a user method failed", Method::name)
    }
}
