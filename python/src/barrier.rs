//! The velocity-level barrier certificates of [`formation_safety::velocity`] with the
//! Robotarium's signatures: `barrier_certificate(dxi, x)`,
//! `create_single_integrator_barrier_certificate(...)(dxi, x)` and
//! `create_unicycle_barrier_certificate(...)(dxu, x)`, on (2, N) and (3, N) float64
//! arrays (one column per robot, as the Robotarium's).

use formation_safety::velocity::{
    BarrierCertificate, BarrierShape, SpeedLimit, UnicycleBarrierCertificate, VelocityConfig,
    VelocityError, VelocityReport, uni_to_si_states,
};
use numpy::PyUntypedArrayMethods;
use pyo3::exceptions::{PyRuntimeError, PyRuntimeWarning, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::ffi::CString;
use std::time::Instant;

/// The Robotarium's defaults.
const SAFETY_RADIUS: f64 = 0.17;
const UNI_SAFETY_RADIUS: f64 = 0.12;
const BARRIER_GAIN: f64 = 100.0;
const MAGNITUDE_LIMIT: f64 = 0.2;
const PROJECTION_DISTANCE: f64 = 0.05;

/// A [`VelocityError`] as a Python exception: bad settings and inputs `ValueError`, a
/// solver failure `RuntimeError`.
fn velocity_error(e: &VelocityError) -> PyErr {
    match e {
        VelocityError::Solver { .. } => PyRuntimeError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// The columns of `obj` as `[f64; K]` per robot: `obj` must be a 2-D array of shape
/// (rows, N) with rows in `allowed`; returns the rows and the columns.
fn columns(
    obj: &Bound<'_, PyAny>,
    name: &str,
    allowed: &[usize],
    meaning: &str,
) -> PyResult<(usize, Vec<[f64; 3]>)> {
    let arr = crate::f64_array(obj).map_err(|_| {
        PyTypeError::new_err(format!(
            "{name} must be a float array of shape {meaning}, got {}",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_else(|_| "an object".into())
        ))
    })?;
    let shape = arr.shape().to_vec();
    if shape.len() != 2 || !allowed.contains(&shape[0]) {
        return Err(PyValueError::new_err(format!(
            "{name} must have shape {meaning}, got shape {}",
            shape_text(&shape)
        )));
    }
    let (rows, n) = (shape[0], shape[1]);
    let view = arr.as_array();
    let mut out = vec![[0.0; 3]; n];
    for (i, o) in out.iter_mut().enumerate() {
        for r in 0..rows {
            let v = view[[r, i].as_slice()];
            if !v.is_finite() {
                return Err(PyValueError::new_err(format!(
                    "{name} of shape {} holds {v} at [{r}, {i}] (robot {i}): every value must be finite",
                    shape_text(&shape)
                )));
            }
            o[r] = v;
        }
    }
    Ok((rows, out))
}

fn shape_text(shape: &[usize]) -> String {
    match shape {
        [a] => format!("({a},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

fn same_count(a: &str, na: usize, b: &str, nb: usize) -> PyResult<()> {
    if na == nb {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{a} has {na} robots (columns) but {b} has {nb}: both must be (·, N) with the same N"
        )))
    }
}

/// A (2, N) array of the rows `[x…], [y…]`.
fn to_array<'py>(py: Python<'py>, v: &[[f64; 2]]) -> PyResult<Bound<'py, PyAny>> {
    let n = v.len();
    let mut data = Vec::with_capacity(2 * n);
    data.extend(v.iter().map(|p| p[0]));
    data.extend(v.iter().map(|p| p[1]));
    crate::array(py, data, &[2, n])
}

/// `speed_limit` of the certificates: `"octagon"`, `"box"` or a number of polygon sides.
fn parse_speed_limit(speed_limit: &Bound<'_, PyAny>) -> PyResult<SpeedLimit> {
    if let Ok(s) = speed_limit.extract::<String>() {
        match s.as_str() {
            "octagon" => Ok(SpeedLimit::Polygon { sides: 8 }),
            "box" => Ok(SpeedLimit::Box),
            other => Err(PyValueError::new_err(format!(
                "invalid speed_limit = {other:?}: \"octagon\", \"box\" or a number of polygon sides (3 to 64)"
            ))),
        }
    } else if let Ok(k) = speed_limit.extract::<i64>() {
        if !(3..=64).contains(&k) {
            return Err(PyValueError::new_err(format!(
                "invalid speed_limit = {k}: a polygon needs 3 to 64 sides"
            )));
        }
        Ok(SpeedLimit::Polygon { sides: k as u8 })
    } else {
        Err(PyTypeError::new_err(
            "speed_limit must be \"octagon\", \"box\" or an int (polygon sides)",
        ))
    }
}

fn parse_config(
    barrier_gain: f64,
    safety_radius: f64,
    magnitude_limit: f64,
    barrier: &str,
    speed_limit: Option<&Bound<'_, PyAny>>,
    sensing_range: Option<f64>,
    right_hand_bias: f64,
) -> PyResult<VelocityConfig> {
    let shape = match barrier {
        "cubic" => BarrierShape::Cubic,
        "linear" => BarrierShape::Linear,
        other => {
            return Err(PyValueError::new_err(format!(
                "invalid barrier = {other:?}: \"cubic\" (h³, the Robotarium's) or \"linear\" (h)"
            )));
        }
    };
    let speed = if let Some(speed_limit) = speed_limit {
        parse_speed_limit(speed_limit)?
    } else {
        // the Robotarium's octagon
        SpeedLimit::Polygon { sides: 8 }
    };
    let config = VelocityConfig {
        safety_radius,
        barrier_gain,
        shape,
        magnitude_limit,
        speed_limit: speed,
        sensing_range,
        right_hand_bias,
        ..VelocityConfig::default()
    };
    config.validate().map_err(|e| velocity_error(&e))?;
    Ok(config)
}

enum Inner {
    Single(BarrierCertificate),
    Unicycle(UnicycleBarrierCertificate),
}

/// A barrier certificate with the Robotarium's call signature (built by
/// `create_single_integrator_barrier_certificate` or
/// `create_unicycle_barrier_certificate`); `report` describes its last call.
#[pyclass(module = "formation", name = "BarrierCertificate")]
pub struct PyBarrierCertificate {
    inner: Inner,
    last: Option<(VelocityReport, f64)>,
    warn: bool,
}

fn report_dict<'py>(
    py: Python<'py>,
    r: &VelocityReport,
    seconds: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("active", r.active)?;
    d.set_item("almost_solved", r.almost_solved)?;
    d.set_item("pairs", r.pairs)?;
    d.set_item("slack", r.slack)?;
    d.set_item("relaxed", r.relaxed)?;
    d.set_item("worst_pair", r.worst_pair)?;
    d.set_item("min_distance", r.min_distance)?;
    d.set_item("closest_pair", r.closest_pair)?;
    d.set_item("inside", r.inside)?;
    d.set_item("scaled", r.scaled)?;
    d.set_item("correction", r.correction)?;
    d.set_item("iterations", r.iterations)?;
    d.set_item("rebuilt", r.rebuilt)?;
    d.set_item("seconds", seconds)?;
    Ok(d)
}

/// Warns (`RuntimeWarning`) when the call had to relax a pair: the robots were already
/// closer than the certificate can undo in one period.
fn warn_relaxed(py: Python<'_>, r: &VelocityReport) -> PyResult<()> {
    if r.relaxed == 0 {
        return Ok(());
    }
    let (i, j) = r.worst_pair.unwrap_or((0, 0));
    let msg = format!(
        "barrier certificate relaxed {} pair(s) (robots already closer than the safety radius: {} pair(s)); \
         the worst, robots {i} and {j}, by {:.3e} m/s: the velocities part them as fast as the limit allows",
        r.relaxed, r.inside, r.slack
    );
    let msg = CString::new(msg).expect("no NUL in the message");
    PyErr::warn(py, &py.get_type::<PyRuntimeWarning>(), &msg, 1)
}

#[pymethods]
impl PyBarrierCertificate {
    /// Safe velocities: for a single-integrator certificate `(dxi, x)`, dxi (2, N) [m/s]
    /// and x (2, N) [m] -> (2, N) [m/s]; for a unicycle certificate `(dxu, x)`, dxu (2, N)
    /// [v m/s; omega rad/s] and x (3, N) [x m; y m; theta rad] -> (2, N) [v; omega].
    /// Raises ValueError for a wrong shape or a value that is not finite, RuntimeError
    /// when the QP solver fails; warns (RuntimeWarning) when a pair had to be relaxed.
    /// The inputs are not modified.
    fn __call__<'py>(
        &mut self,
        py: Python<'py>,
        dxi: &Bound<'py, PyAny>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let start = Instant::now();
        let (report, out) = match &mut self.inner {
            Inner::Single(cert) => {
                let (_, v) = columns(dxi, "dxi", &[2], "(2, N): x, y velocities [m/s] per robot")?;
                let (_, p) = columns(x, "x", &[2], "(2, N): x, y positions [m] per robot")?;
                same_count("dxi", v.len(), "x", p.len())?;
                let v: Vec<[f64; 2]> = v.iter().map(|c| [c[0], c[1]]).collect();
                let p: Vec<[f64; 2]> = p.iter().map(|c| [c[0], c[1]]).collect();
                let mut out = vec![[0.0; 2]; p.len()];
                let r = cert
                    .filter(&v, &p, &mut out)
                    .map_err(|e| velocity_error(&e))?;
                (r, out)
            }
            Inner::Unicycle(cert) => {
                let (_, u) = columns(dxi, "dxu", &[2], "(2, N): v [m/s], omega [rad/s] per robot")?;
                let (_, p) = columns(x, "x", &[3], "(3, N): x [m], y [m], theta [rad] per robot")?;
                same_count("dxu", u.len(), "x", p.len())?;
                let u: Vec<[f64; 2]> = u.iter().map(|c| [c[0], c[1]]).collect();
                let mut out = vec![[0.0; 2]; p.len()];
                let r = cert
                    .filter(&u, &p, &mut out)
                    .map_err(|e| velocity_error(&e))?;
                (r, out)
            }
        };
        self.last = Some((report, start.elapsed().as_secs_f64()));
        if self.warn {
            warn_relaxed(py, &report)?;
        }
        to_array(py, &out)
    }

    /// What the last call did, as a dict (None before the first call): ``active`` (the QP
    /// was solved; False: the nominal met every barrier and passed unchanged),
    /// ``pairs`` in range, ``slack`` (the largest relaxation [m/s], 0 when every barrier
    /// holds), ``relaxed`` (pairs relaxed), ``worst_pair``, ``min_distance`` [m] and
    /// ``closest_pair`` over the pairs in range, ``inside`` (pairs already closer than
    /// the safety radius), ``scaled`` (nominals scaled to the magnitude limit),
    /// ``correction`` [m/s], ``iterations``, ``rebuilt``, ``almost_solved``, ``seconds``
    /// (the call's time).
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.last
            .as_ref()
            .map(|(r, s)| report_dict(py, r, *s))
            .transpose()
    }

    /// The distance kept between the points [m] (for unicycles safety_radius + 2 d).
    #[getter]
    fn point_distance(&self) -> f64 {
        self.points().config().safety_radius
    }

    /// The range [m] beyond which pairs are left out (by default the range beyond which
    /// no barrier can bind, so leaving them out changes nothing).
    #[getter]
    fn sensing_range(&self) -> f64 {
        self.points().sensing_range()
    }

    /// The longest control period [s] at which the barrier keeps single integrators with
    /// held velocities safe at every sample (1/gain for the linear barrier).
    #[getter]
    fn max_safe_period(&self) -> f64 {
        self.points().max_safe_period()
    }

    /// "single_integrator" or "unicycle".
    #[getter]
    fn kind(&self) -> &'static str {
        match self.inner {
            Inner::Single(_) => "single_integrator",
            Inner::Unicycle(_) => "unicycle",
        }
    }

    fn __repr__(&self) -> String {
        let c = self.points().config();
        format!(
            "BarrierCertificate(kind={:?}, point_distance={}, barrier_gain={}, magnitude_limit={}, sensing_range={:.4})",
            self.kind(),
            c.safety_radius,
            c.barrier_gain,
            c.magnitude_limit,
            self.sensing_range()
        )
    }
}

impl PyBarrierCertificate {
    fn points(&self) -> &BarrierCertificate {
        match &self.inner {
            Inner::Single(c) => c,
            Inner::Unicycle(c) => c.points(),
        }
    }
}

/// A single-integrator barrier certificate, the Robotarium's
/// ``create_single_integrator_barrier_certificate``: returns a callable
/// ``f(dxi, x) -> dxi_safe`` on (2, N) arrays. See ``barrier_certificate`` for the
/// parameters.
#[pyfunction]
#[pyo3(signature = (barrier_gain = BARRIER_GAIN, safety_radius = SAFETY_RADIUS, magnitude_limit = MAGNITUDE_LIMIT, *, barrier = "cubic", speed_limit = None, sensing_range = None, right_hand_bias = 0.0, warn = true))]
#[allow(clippy::too_many_arguments)]
pub fn create_single_integrator_barrier_certificate(
    barrier_gain: f64,
    safety_radius: f64,
    magnitude_limit: f64,
    barrier: &str,
    speed_limit: Option<Bound<'_, PyAny>>,
    sensing_range: Option<f64>,
    right_hand_bias: f64,
    warn: bool,
) -> PyResult<PyBarrierCertificate> {
    let config = parse_config(
        barrier_gain,
        safety_radius,
        magnitude_limit,
        barrier,
        speed_limit.as_ref(),
        sensing_range,
        right_hand_bias,
    )?;
    let cert = BarrierCertificate::new(config).map_err(|e| velocity_error(&e))?;
    Ok(PyBarrierCertificate {
        inner: Inner::Single(cert),
        last: None,
        warn,
    })
}

/// A unicycle barrier certificate, the Robotarium's
/// ``create_unicycle_barrier_certificate``: returns a callable ``f(dxu, x) -> dxu_safe``
/// with dxu (2, N) [v m/s; omega rad/s] and x (3, N) poses. The points
/// ``projection_distance`` ahead are kept ``safety_radius + 2 * projection_distance``
/// apart, so the axles stay ``safety_radius`` apart for every heading;
/// ``angular_velocity_limit`` [rad/s] adds the exact bound |omega| <= limit.
#[pyfunction]
#[pyo3(signature = (barrier_gain = BARRIER_GAIN, safety_radius = UNI_SAFETY_RADIUS, projection_distance = PROJECTION_DISTANCE, magnitude_limit = MAGNITUDE_LIMIT, *, angular_velocity_limit = None, barrier = "cubic", speed_limit = None, sensing_range = None, right_hand_bias = 0.0, warn = true))]
#[allow(clippy::too_many_arguments)]
pub fn create_unicycle_barrier_certificate(
    barrier_gain: f64,
    safety_radius: f64,
    projection_distance: f64,
    magnitude_limit: f64,
    angular_velocity_limit: Option<f64>,
    barrier: &str,
    speed_limit: Option<Bound<'_, PyAny>>,
    sensing_range: Option<f64>,
    right_hand_bias: f64,
    warn: bool,
) -> PyResult<PyBarrierCertificate> {
    let config = parse_config(
        barrier_gain,
        safety_radius,
        magnitude_limit,
        barrier,
        speed_limit.as_ref(),
        sensing_range,
        right_hand_bias,
    )?;
    let cert = UnicycleBarrierCertificate::new(config, projection_distance, angular_velocity_limit)
        .map_err(|e| velocity_error(&e))?;
    Ok(PyBarrierCertificate {
        inner: Inner::Unicycle(cert),
        last: None,
        warn,
    })
}

/// Safe single-integrator velocities (the Robotarium's ``barrier_certificate(dxi, x)``
/// shape, SI units): ``dxi`` (2, N) nominal velocities [m/s] of the points, ``x`` (2, N)
/// their positions [m], or (3, N) unicycle poses [m, m, rad] whose points
/// ``projection_distance`` ahead the velocities are of (then the points are kept
/// ``safety_radius + 2 * projection_distance`` apart). Returns (2, N) [m/s]: the closest
/// velocities (least squares) that keep every pair's
/// ``-2 (p_i - p_j)^T (v_i - v_j) <= barrier_gain * h^3``, ``h = |p_i - p_j|^2 -
/// safety_radius^2``, with every nominal first scaled to ``magnitude_limit`` [m/s] and
/// every output within the speed limit (an octagon inscribed in that disc).
/// ``barrier="linear"`` uses ``barrier_gain * h``; ``speed_limit`` is ``"octagon"``,
/// ``"box"`` or a number of polygon sides; ``right_hand_bias`` [m/s] steers robots whose
/// barrier is active to their right (breaks symmetric deadlocks). Builds a new solver
/// each call: a loop should call the certificate returned by
/// ``create_single_integrator_barrier_certificate`` instead.
#[pyfunction]
#[pyo3(signature = (dxi, x, *, safety_radius = SAFETY_RADIUS, barrier_gain = BARRIER_GAIN, magnitude_limit = MAGNITUDE_LIMIT, projection_distance = PROJECTION_DISTANCE, barrier = "cubic", speed_limit = None, sensing_range = None, right_hand_bias = 0.0, warn = true))]
#[allow(clippy::too_many_arguments)]
pub fn barrier_certificate<'py>(
    py: Python<'py>,
    dxi: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    safety_radius: f64,
    barrier_gain: f64,
    magnitude_limit: f64,
    projection_distance: f64,
    barrier: &str,
    speed_limit: Option<Bound<'py, PyAny>>,
    sensing_range: Option<f64>,
    right_hand_bias: f64,
    warn: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (_, v) = columns(dxi, "dxi", &[2], "(2, N): x, y velocities [m/s] per robot")?;
    let (rows, p) = columns(
        x,
        "x",
        &[2, 3],
        "(2, N) positions [m] or (3, N) unicycle poses [m, m, rad]",
    )?;
    same_count("dxi", v.len(), "x", p.len())?;
    let mut radius = safety_radius;
    let points: Vec<[f64; 2]> = if rows == 3 {
        if !(projection_distance.is_finite() && projection_distance > 0.0) {
            return Err(PyValueError::new_err(format!(
                "invalid projection_distance = {projection_distance}: must be finite and > 0"
            )));
        }
        radius += 2.0 * projection_distance;
        let mut pts = vec![[0.0; 2]; p.len()];
        uni_to_si_states(&p, projection_distance, &mut pts);
        pts
    } else {
        p.iter().map(|c| [c[0], c[1]]).collect()
    };
    let mut cert = create_single_integrator_barrier_certificate(
        barrier_gain,
        radius,
        magnitude_limit,
        barrier,
        speed_limit,
        sensing_range,
        right_hand_bias,
        warn,
    )?;
    let Inner::Single(inner) = &mut cert.inner else {
        unreachable!("built as a single integrator");
    };
    let v: Vec<[f64; 2]> = v.iter().map(|c| [c[0], c[1]]).collect();
    let mut out = vec![[0.0; 2]; points.len()];
    let r = inner
        .filter(&v, &points, &mut out)
        .map_err(|e| velocity_error(&e))?;
    if warn {
        warn_relaxed(py, &r)?;
    }
    to_array(py, &out)
}
