//! Errors of `formation-core`, one enum per concern, composed upward with `#[from]`.

use crate::io::Num;
use thiserror::Error;

/// A time \[s\] as messages print it: three decimals (`12.000`) up to 1e9 s, beyond that
/// as [`Num`] writes it (`1e300`, not 301 digits).
///
/// ```
/// use formation_core::error::Seconds;
/// assert_eq!(Seconds(12.0).to_string(), "12.000");
/// assert_eq!(Seconds(1e300).to_string(), "1e300");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seconds(pub f64);

impl std::fmt::Display for Seconds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0.abs() < 1e9 {
            write!(f, "{:.3}", self.0)
        } else {
            write!(f, "{}", Num(self.0))
        }
    }
}

/// A formation map evaluated outside its domain (its singular set or an invalid state).
///
/// Robot indices are 1-based, as in the paper.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum FormationError {
    /// Two robots' points `h` (nearly) coincide: distances and bearings are undefined.
    #[error(
        "robots {i} and {j} coincide: their distance {distance:.3e} m is below {min:.1e} m, where the formation map is singular"
    )]
    Coincident {
        /// First robot (1-based).
        i: usize,
        /// Second robot (1-based).
        j: usize,
        /// Their distance \[m\].
        distance: f64,
        /// The smallest distance the map accepts \[m\].
        min: f64,
    },
    /// A formation-state component is outside the domain of φ₁⁻¹ (e.g. a negative distance).
    #[error("formation state z{component} = {} is outside the domain: {reason}", Num(*value))]
    OutOfDomain {
        /// Component index (1-based).
        component: usize,
        /// Its value.
        value: f64,
        /// What the domain requires.
        reason: &'static str,
    },
    /// A configuration on the singular set that is not a coincidence (e.g. collinear robots).
    #[error("robots {robots:?} are in a degenerate configuration: {reason} (value {value:.3e})")]
    Degenerate {
        /// The robots involved (1-based).
        robots: Vec<usize>,
        /// The quantity that vanished.
        value: f64,
        /// What is degenerate.
        reason: &'static str,
    },
    /// A value that is not finite (NaN or infinite) reached the map.
    #[error("non-finite value {} in {what} component {index}", Num(*value))]
    NonFinite {
        /// "ξ" or "z¹" or "z²".
        what: &'static str,
        /// Component index (1-based).
        index: usize,
        /// The value.
        value: f64,
    },
    /// A slice of the wrong length was passed.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    Dimension {
        /// Which argument.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

impl FormationError {
    /// `Ok` if the slice `what` has the `expected` length, else
    /// [`FormationError::Dimension`].
    ///
    /// # Errors
    /// `got ≠ expected`.
    pub fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), Self> {
        if expected == got {
            Ok(())
        } else {
            Err(Self::Dimension {
                what,
                expected,
                got,
            })
        }
    }

    /// `Ok` if robots `i` and `j` (1-based) are at least `min` \[m\] apart, else
    /// [`FormationError::Coincident`]; a NaN `distance` is rejected too.
    ///
    /// # Errors
    /// `distance < min` or NaN.
    pub fn check_separated(i: usize, j: usize, distance: f64, min: f64) -> Result<(), Self> {
        if distance >= min {
            Ok(())
        } else {
            Err(Self::Coincident {
                i,
                j,
                distance,
                min,
            })
        }
    }

    /// `Ok` if every value of `v` is finite, else [`FormationError::NonFinite`] naming
    /// `what` (e.g. "ξ", "z¹") and the first bad component (1-based). The check every
    /// map's `forward` and `inverse` start with, for any scalar (dual parts are not
    /// checked).
    ///
    /// # Errors
    /// The first NaN or infinite value.
    pub fn check_finite<T: crate::Real>(what: &'static str, v: &[T]) -> Result<(), Self> {
        match v.iter().position(|x| !x.re().is_finite()) {
            None => Ok(()),
            Some(k) => Err(Self::NonFinite {
                what,
                index: k + 1,
                value: v[k].re(),
            }),
        }
    }
}

/// Why one step of the [`CentralizedController`](crate::CentralizedController) (eq. 31
/// and 14) produced no commands.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum StepError {
    /// The desired trajectory or one of its first two derivatives is not finite at the
    /// step's time (it overflowed): the controller cannot follow it. Checked first, before
    /// the measured states are used.
    #[error("the desired trajectory is not finite: {what} component {component} = {}", Num(*value))]
    DesiredNotFinite {
        /// "z¹_d", "ż¹_d" or "z̈¹_d".
        what: &'static str,
        /// Component (1-based).
        component: usize,
        /// Its value (NaN or infinite).
        value: f64,
    },
    /// The measured configuration is outside the formation map's domain.
    #[error(transparent)]
    Formation(#[from] FormationError),
}

/// Invalid construction parameters (gains, periods, robot parameters...).
#[derive(Debug, Clone, PartialEq, Error)]
#[error("invalid {field} = {value}: {reason}")]
pub struct ParameterError {
    /// The field, named as in scenario files (e.g. `k1[2]`, `theta[0]`).
    pub field: String,
    /// The offending value, printed.
    pub value: String,
    /// What is required.
    pub reason: String,
}

impl ParameterError {
    /// Builds an error for `field = value`. A value that prints as a number is written as
    /// [`Num`] writes it (`1e308`, not 309 digits), except an integer of
    /// up to 20 digits, kept exactly (`18446744073709551615`).
    pub fn new(field: impl Into<String>, value: impl ToString, reason: impl Into<String>) -> Self {
        let value = value.to_string();
        // an integer of at most 20 digits (a count, a u64) is kept exactly as written
        let integer = value.len() <= 20 && value.parse::<i128>().is_ok();
        let value = match value.parse::<f64>() {
            Ok(x) if x.is_finite() && !integer => crate::io::Num(x).to_string(),
            _ => value,
        };
        Self {
            field: field.into(),
            value,
            reason: reason.into(),
        }
    }
}

/// Requires `value` to be finite and strictly positive.
pub fn require_positive(field: impl Into<String>, value: f64) -> Result<(), ParameterError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParameterError::new(field, value, "must be finite and > 0"))
    }
}

/// Requires `value` to be finite.
pub fn require_finite(field: impl Into<String>, value: f64) -> Result<(), ParameterError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ParameterError::new(field, value, "must be a finite number"))
    }
}

/// Why an [`Observer`](crate::Observer) stopped a run.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ObserverError {
    /// The observer was asked to stop the run early (e.g. a signal, or a study that
    /// ends): the run itself did not fail. Match this variant, not a message.
    #[error("the run was interrupted")]
    Interrupted,
    /// The observer failed (e.g. an I/O error while writing its record).
    #[error(transparent)]
    Failed(Box<dyn std::error::Error + Send + Sync>),
}

impl ObserverError {
    /// [`ObserverError::Failed`] from any error (or a message).
    pub fn failed(source: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        Self::Failed(source.into())
    }
}

/// Errors of a simulation run. The trajectory up to the failure has been handed to the
/// observer before this is returned.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SimError {
    /// The robots left the formation map's domain at time `t`.
    #[error("at t = {} s the formation left its domain: {source}", Seconds(*t))]
    LeftDomain {
        /// Simulated time \[s\].
        t: f64,
        /// What happened.
        source: FormationError,
    },
    /// The state became non-finite (the integration diverged).
    #[error(
        "at t = {} s robot {robot}'s state became non-finite (component {component})",
        Seconds(*t)
    )]
    Diverged {
        /// Simulated time \[s\].
        t: f64,
        /// Robot (1-based).
        robot: usize,
        /// State component (0-based).
        component: usize,
    },
    /// The desired trajectory or one of its first two derivatives is not finite at `t`
    /// (it overflowed): the controller cannot follow it.
    #[error(
        "at t = {} s the desired trajectory is not finite: {what} component {component} = {}",
        Seconds(*t),
        Num(*value)
    )]
    DesiredNotFinite {
        /// Simulated time \[s\].
        t: f64,
        /// "z¹_d", "ż¹_d" or "z̈¹_d".
        what: &'static str,
        /// Component (1-based).
        component: usize,
        /// Its value (NaN or infinite).
        value: f64,
    },
    /// Bad configuration.
    #[error(transparent)]
    Parameter(#[from] ParameterError),
    /// The command computed for a robot (eq. 14 with μ of eq. 31, before or after the
    /// limits) is not finite: the state is beyond what the controller can compute in
    /// floating point (e.g. ω = 1e160). No such command reaches the plant.
    #[error(
        "at t = {} s the command of robot {robot} is not finite ({field} = {}): the state is beyond what the controller can compute",
        Seconds(*t),
        Num(*value)
    )]
    NonFiniteCommand {
        /// Simulated time \[s\].
        t: f64,
        /// Robot (1-based).
        robot: usize,
        /// `u_ref`, `w_ref` or `v_ref`.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// The control loop refused a period for another reason (e.g. a measurement that a
    /// [`SensorNoise`](crate::SensorNoise) made non-finite).
    #[error("at t = {} s the control loop refused the period: {source}", Seconds(*t))]
    Control {
        /// Simulated time \[s\].
        t: f64,
        /// What the loop reported.
        source: crate::control_loop::ControlLoopError,
    },
    /// An observer stopped the run ([`ObserverError::Interrupted`]), or failed (e.g. an
    /// I/O error while logging).
    #[error("observer failed at t = {} s: {source}", Seconds(*t))]
    Observer {
        /// Simulated time \[s\].
        t: f64,
        /// Why.
        source: ObserverError,
    },
}

impl SimError {
    /// The error of the simulator's control loop at time `t` \[s\] as a run error: the
    /// formation leaving its domain and the desired trajectory overflowing keep their
    /// own variants.
    pub(crate) fn from_control(t: f64, e: crate::control_loop::ControlLoopError) -> Self {
        use crate::control_loop::ControlLoopError as E;
        match e {
            E::Formation { t, source } => Self::LeftDomain { t, source },
            E::DesiredNotFinite {
                t,
                what,
                component,
                value,
            } => Self::DesiredNotFinite {
                t,
                what,
                component,
                value,
            },
            E::NonFiniteCommand {
                index,
                t,
                field,
                value,
            } => Self::NonFiniteCommand {
                t,
                robot: index + 1,
                field,
                value,
            },
            source => Self::Control { t, source },
        }
    }
}

/// Why a text file (a scenario, a robot file) could not be loaded: the messages name the
/// file, and the line and column of a syntax error.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum LoadError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The I/O error, or the file too large or not UTF-8.
        source: crate::io::ReadError,
    },
    /// Malformed text.
    #[error("{file}:{line}:{col}: {message}")]
    Syntax {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        col: usize,
        /// What is wrong.
        message: String,
    },
    /// A well-formed file with a bad value.
    #[error("{file}: {source}")]
    Invalid {
        /// The file.
        file: String,
        /// The field, its value and the requirement.
        source: ParameterError,
    },
}

impl LoadError {
    /// Reads `path` to a string, at most [`MAX_TEXT_BYTES`](crate::io::MAX_TEXT_BYTES)
    /// bytes; the error names the file.
    ///
    /// # Errors
    /// [`LoadError::Io`]: unreadable, larger than the limit, or not UTF-8.
    pub fn read(path: &std::path::Path) -> Result<String, LoadError> {
        crate::io::read_text(path).map_err(|source| LoadError::Io {
            file: path.display().to_string(),
            source,
        })
    }
}

/// Whether every value of `v` is finite, without a branch per value: [`all_fields_finite`]
/// over groups of [`LANES`](crate::simd::LANES) values (independent accumulators, which
/// vectorizes), then the rest. For the hot paths' common case; the slower per-value
/// checks then name the first bad value.
///
/// Compiled for the widest instruction set this CPU has ([`dispatch!`](crate::dispatch)):
/// code outside the kernels is compiled for the baseline (SSE2 on x86-64), where a group
/// takes four 2-wide vectors.
#[inline(always)]
pub fn all_finite(v: &[f64]) -> bool {
    // a short slice (a few robots' states) in line: a call costs more than it saves
    if v.len() < 4 * crate::simd::LANES {
        return all_finite_groups(v);
    }
    crate::dispatch!(
        crate::simd::Isa::detect(),
        all_finite_groups,
        all_finite_avx2,
        all_finite_avx512,
        (v)
    )
}

/// [`all_finite`] for the instruction set of its caller: four groups of
/// [`LANES`](crate::simd::LANES) accumulators at a time (the sums are a chain of
/// dependent additions per accumulator, so four independent chains go four times as
/// fast), then single groups, then the rest.
#[inline(always)]
fn all_finite_groups(v: &[f64]) -> bool {
    use crate::simd::LANES;
    let (quads, rest) = v.as_chunks::<{ 4 * LANES }>();
    let (groups, rest) = rest.as_chunks::<LANES>();
    all_fields_finite(quads, |g| *g)
        && all_fields_finite(groups, |g| *g)
        && all_fields_finite(rest, |&x| [x])
}

crate::isa_variants!(all_finite_groups, all_finite_avx2, all_finite_avx512, (v: &[f64]) -> bool);

/// Whether every value of `fields(item)` of every item is finite, without a branch per
/// value: `x − x` is 0 for a finite `x` and NaN otherwise, summed in one accumulator per
/// field (each measurement's or command's fields; a group of values for [`all_finite`]).
#[inline(always)]
#[allow(clippy::eq_op)] // x − x is the test, not a slip
pub fn all_fields_finite<T, const K: usize>(items: &[T], fields: impl Fn(&T) -> [f64; K]) -> bool {
    let mut acc = [0.0; K];
    for item in items {
        for (a, x) in acc.iter_mut().zip(fields(item)) {
            *a += x - x;
        }
    }
    acc.iter().all(|&a| a == 0.0)
}
