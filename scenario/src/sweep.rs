//! Parameter sweeps (scenario field `sweep`): a grid of scenario variants, each studied by
//! `formation montecarlo` with the same `--runs N` seeded draws.
//!
//! ```ron
//! sweep: Some((
//!     gain_scale: [0.5, 1.0, 2.0],
//!     control_period: [0.05, 0.1, 0.2],
//! )),
//! ```
//!
//! Every field is a list of values; a field left out is not swept, a field given must
//! hold at least one value. The grid is the product of the lists, enumerated in the order
//! of the fields below with the last one varying fastest ([`Sweep::point`]):
//!
//! - `gain_scale` (> 0): K1 and K2 both multiplied by the value (applied after `k1`/`k2`).
//! - `k1`, `k2`: explicit lists of gains replacing the scenario's (`Diagonal([..])` or
//!   `Full([[..], ..])`, validated as the scenario's own).
//! - `control_period` (> 0) \[s\]: the control period T; a whole multiple of `dt` that
//!   divides `duration`, as the scenario's own.
//! - `a` \[m\]: the output point's offset of every robot (each robot's `model:` must have a
//!   field `a`).
//! - `disturbance_scale` (≥ 0): multiplies the amplitudes of the scenario's
//!   `uncertainty.disturbance` (the Monte Carlo draw `montecarlo.disturbance_scale`, if
//!   any, then scales the result).
//! - `theta_mismatch` (> −1): a relative plant mismatch `θ_plant,k = θ_k (1 + r)` of every
//!   θ₁..θ₆ of every robot's plant, composed with the scenario's `uncertainty.plant` (and
//!   then with the draw `montecarlo.theta_relative`); needs unicycle robots.
//!
//! Run `r` of every grid point is drawn from the generator seeded by
//! [`run_seed`](crate::montecarlo::run_seed)`(seed, r)`: the grid points share their draws
//! (common random numbers), so two grid points differ only by their parameters, and a
//! result depends on `(seed, g, r)` alone, never on how the work was split.

use crate::scenario::{FilterSource, FormationSource, PlantSpec, RobotSource, Scenario};
use formation_core::ParameterError;
use formation_core::controller::Gains;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The most grid points of one sweep.
pub const MAX_POINTS: usize = 10_000;

/// The scenario field `sweep`: lists of values to vary (see the module docs).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Scales of K1 and K2 together (each > 0).
    #[serde(
        default,
        deserialize_with = "present",
        serialize_with = "inner",
        skip_serializing_if = "Option::is_none"
    )]
    pub gain_scale: Option<Vec<f64>>,
    /// Explicit K1 gains [1/s²].
    #[serde(
        default,
        deserialize_with = "present",
        serialize_with = "inner",
        skip_serializing_if = "Option::is_none"
    )]
    pub k1: Option<Vec<Gains>>,
    /// Explicit K2 gains [1/s].
    #[serde(
        default,
        deserialize_with = "present",
        serialize_with = "inner",
        skip_serializing_if = "Option::is_none"
    )]
    pub k2: Option<Vec<Gains>>,
    /// Control periods T \[s\].
    #[serde(
        default,
        deserialize_with = "present",
        serialize_with = "inner",
        skip_serializing_if = "Option::is_none"
    )]
    pub control_period: Option<Vec<f64>>,
    /// Output point offsets a \[m\] (every robot).
    #[serde(
        default,
        deserialize_with = "present",
        serialize_with = "inner",
        skip_serializing_if = "Option::is_none"
    )]
    pub a: Option<Vec<f64>>,
    /// Scales of the disturbance amplitudes (each ≥ 0).
    #[serde(
        default,
        deserialize_with = "present",
        serialize_with = "inner",
        skip_serializing_if = "Option::is_none"
    )]
    pub disturbance_scale: Option<Vec<f64>>,
    /// Relative plant-θ mismatches r (each > −1).
    #[serde(
        default,
        deserialize_with = "present",
        serialize_with = "inner",
        skip_serializing_if = "Option::is_none"
    )]
    pub theta_mismatch: Option<Vec<f64>>,
}

/// A field that is written is swept (even with an empty list, an error later).
fn present<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<Vec<T>>, D::Error> {
    Vec::<T>::deserialize(d).map(Some)
}

/// Written back as the plain list it was read from.
fn inner<S: Serializer, T: Serialize>(v: &Option<Vec<T>>, s: S) -> Result<S::Ok, S::Error> {
    match v {
        Some(v) => v.serialize(s),
        None => s.serialize_none(),
    }
}

/// One swept parameter's value at a grid point.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A number (scales, T, a, r).
    Number(f64),
    /// A gain matrix (`k1`, `k2`), with its index in the list.
    Gains(usize, Gains),
}

impl Value {
    /// The number drawn on a picture's axis: the value, or a gain's index in its list.
    pub fn coordinate(&self) -> f64 {
        match self {
            Value::Number(v) => *v,
            Value::Gains(i, _) => *i as f64,
        }
    }

    /// The value as written in `sweep.csv`: a number as Rust prints it (it reads back
    /// exactly), a gain as RON (`Diagonal([0.36,0.25])`).
    pub fn text(&self) -> String {
        match self {
            Value::Number(v) => v.to_string(),
            Value::Gains(_, g) => ron::to_string(g).unwrap_or_default(),
        }
    }

    /// The value in `summary.json`.
    pub fn json(&self) -> serde_json::Value {
        match self {
            Value::Number(v) => serde_json::json!(v),
            Value::Gains(_, g) => serde_json::to_value(g).unwrap_or(serde_json::Value::Null),
        }
    }
}

/// One axis of the grid: a field name and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The `sweep` field (`gain_scale`, `k1`, …).
    pub name: &'static str,
    /// Its values, in the order written.
    pub values: Vec<Value>,
}

impl Axis {
    /// The unit of the axis's values, for labels (empty when none).
    pub fn unit(&self) -> &'static str {
        match self.name {
            "control_period" => "s",
            "a" => "m",
            _ => "",
        }
    }
}

/// A checked sweep: its axes (only the fields written, in the fixed field order).
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// The axes; the last varies fastest.
    pub axes: Vec<Axis>,
}

impl SweepSpec {
    /// Checks the lists (none empty, values in range), naming the field and the value,
    /// and returns the grid.
    ///
    /// # Errors
    /// An empty list, a non-finite or out-of-range value, or more than [`MAX_POINTS`]
    /// grid points.
    pub fn grid(&self) -> Result<Sweep, ParameterError> {
        let mut axes = Vec::new();
        let numbers = |name: &'static str,
                       v: &Option<Vec<f64>>,
                       ok: fn(f64) -> bool,
                       need: &str,
                       axes: &mut Vec<Axis>|
         -> Result<(), ParameterError> {
            if let Some(v) = v {
                if v.is_empty() {
                    return Err(empty(name));
                }
                for (i, &x) in v.iter().enumerate() {
                    if !(x.is_finite() && ok(x)) {
                        return Err(ParameterError::new(
                            format!("sweep.{name}[{i}]"),
                            x,
                            format!("must be finite and {need}"),
                        ));
                    }
                }
                axes.push(Axis {
                    name,
                    values: v.iter().map(|&x| Value::Number(x)).collect(),
                });
            }
            Ok(())
        };
        let gains = |name: &'static str, v: &Option<Vec<Gains>>, axes: &mut Vec<Axis>| {
            if let Some(v) = v {
                if v.is_empty() {
                    return Err(empty(name));
                }
                axes.push(Axis {
                    name,
                    values: v
                        .iter()
                        .enumerate()
                        .map(|(i, g)| Value::Gains(i, g.clone()))
                        .collect(),
                });
            }
            Ok(())
        };
        numbers(
            "gain_scale",
            &self.gain_scale,
            |x| x > 0.0,
            "> 0",
            &mut axes,
        )?;
        gains("k1", &self.k1, &mut axes)?;
        gains("k2", &self.k2, &mut axes)?;
        numbers(
            "control_period",
            &self.control_period,
            |x| x > 0.0,
            "> 0",
            &mut axes,
        )?;
        numbers("a", &self.a, |_| true, "a number", &mut axes)?;
        numbers(
            "disturbance_scale",
            &self.disturbance_scale,
            |x| x >= 0.0,
            ">= 0",
            &mut axes,
        )?;
        numbers(
            "theta_mismatch",
            &self.theta_mismatch,
            |x| x > -1.0,
            "> -1 (θ1, θ2 must stay positive)",
            &mut axes,
        )?;
        if axes.is_empty() {
            return Err(ParameterError::new(
                "sweep",
                "()",
                "names no parameter: give at least one of gain_scale, k1, k2, control_period, a, disturbance_scale, theta_mismatch (or leave sweep out)",
            ));
        }
        let sweep = Sweep { axes };
        let n = sweep
            .axes
            .iter()
            .try_fold(1usize, |n, a| n.checked_mul(a.values.len()));
        match n {
            Some(n) if n <= MAX_POINTS => Ok(sweep),
            _ => Err(ParameterError::new(
                "sweep",
                format!(
                    "{} grid points",
                    sweep
                        .axes
                        .iter()
                        .map(|a| a.values.len().to_string())
                        .collect::<Vec<_>>()
                        .join(" × ")
                ),
                format!("at most {MAX_POINTS} grid points (MAX_POINTS)"),
            )),
        }
    }
}

fn empty(name: &str) -> ParameterError {
    ParameterError::new(
        format!("sweep.{name}"),
        "[]",
        "an empty list: give at least one value, or leave the field out",
    )
}

impl Sweep {
    /// The number of grid points (the product of the list lengths).
    pub fn len(&self) -> usize {
        self.axes.iter().map(|a| a.values.len()).product()
    }

    /// Whether the grid is empty (never, for a checked sweep).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values at grid point `g` (`0..len()`), one per axis: mixed radix, the last
    /// axis varying fastest.
    pub fn point(&self, g: usize) -> Vec<&Value> {
        let mut rest = g;
        let mut out = vec![None; self.axes.len()];
        for (k, a) in self.axes.iter().enumerate().rev() {
            let n = a.values.len();
            out[k] = Some(&a.values[rest % n]);
            rest /= n;
        }
        out.into_iter().flatten().collect()
    }

    /// `name = value, …` of grid point `g`, for messages.
    pub fn describe(&self, g: usize) -> String {
        self.axes
            .iter()
            .zip(self.point(g))
            .map(|(a, v)| format!("{} = {}", a.name, v.text()))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The scenario of grid point `g`: `base` with the point's values applied (see the
    /// module docs) and no `sweep`, validated.
    ///
    /// # Errors
    /// The variant is not a valid scenario (e.g. a control period that does not divide
    /// the duration), named with the grid point and its values.
    pub fn apply<F: FormationSource, R: RobotSource, S: FilterSource>(
        &self,
        base: &Scenario<F, R, S>,
        g: usize,
    ) -> Result<Scenario<F, R, S>, ParameterError> {
        let wrap = |e: ParameterError| {
            ParameterError::new(
                format!("sweep point {g} ({})", self.describe(g)),
                format!("{} = {}", e.field, e.value),
                e.reason,
            )
        };
        let mut sc = base.clone();
        sc.sweep = None;
        let values = self.point(g);
        let mut scale = None;
        let mut mismatch = None;
        for (axis, v) in self.axes.iter().zip(&values) {
            match (axis.name, v) {
                ("k1", Value::Gains(_, k)) => sc.k1 = k.clone(),
                ("k2", Value::Gains(_, k)) => sc.k2 = k.clone(),
                ("gain_scale", Value::Number(s)) => scale = Some(*s),
                ("control_period", Value::Number(t)) => sc.control_period = *t,
                ("a", Value::Number(a)) => {
                    for (i, r) in sc.robots.iter_mut().enumerate() {
                        r.model = with_offset(&r.model, *a).map_err(|reason| {
                            wrap(ParameterError::new(
                                format!("robots[{i}].model"),
                                "a",
                                reason,
                            ))
                        })?;
                    }
                }
                ("disturbance_scale", Value::Number(d)) => match sc.uncertainty.as_mut() {
                    Some(u) if !u.disturbance.is_off() => {
                        u.disturbance = u.disturbance.scaled(*d);
                    }
                    _ => {
                        return Err(wrap(ParameterError::new(
                            "uncertainty.disturbance",
                            "none",
                            "sweep.disturbance_scale scales the scenario's disturbance: give one",
                        )));
                    }
                },
                ("theta_mismatch", Value::Number(r)) => mismatch = Some(*r),
                _ => {}
            }
        }
        if let Some(s) = scale {
            sc.k1 = scaled(&sc.k1, s);
            sc.k2 = scaled(&sc.k2, s);
        }
        if let Some(r) = mismatch {
            let plant = sc.plant_robots().map_err(wrap)?;
            let mut thetas = Vec::with_capacity(sc.robots.len());
            for i in 0..sc.robots.len() {
                let th = match &plant {
                    Some(p) => p[i].theta().0,
                    None => sc.unicycle(i).map_err(wrap)?.theta().0,
                };
                thetas.push(th.iter().map(|&t| t * (1.0 + r)).collect());
            }
            sc.uncertainty.get_or_insert_with(Default::default).plant =
                Some(PlantSpec::ThetaPerRobot(thetas));
        }
        sc.validate().map_err(wrap)?;
        Ok(sc)
    }
}

/// `k` with every entry multiplied by `s`.
fn scaled(k: &Gains, s: f64) -> Gains {
    match k {
        Gains::Diagonal(d) => Gains::Diagonal(d.iter().map(|x| x * s).collect()),
        Gains::Full(rows) => Gains::Full(
            rows.iter()
                .map(|r| r.iter().map(|x| x * s).collect())
                .collect(),
        ),
    }
}

/// A robot's `model:` with its field `a` set to `a`, whatever the model's type: through
/// its serialized form (`{"Variant": {.., "a": ..}}`), exact for numbers.
fn with_offset<R: RobotSource>(model: &R, a: f64) -> Result<R, String> {
    let mut v = serde_json::to_value(model).map_err(|e| e.to_string())?;
    let fields = v
        .as_object_mut()
        .filter(|o| o.len() == 1)
        .and_then(|o| o.values_mut().next())
        .and_then(serde_json::Value::as_object_mut)
        .filter(|f| f.contains_key("a"))
        .ok_or_else(|| format!("sweep.a needs models with a field `a`; this one is {model:?}"))?;
    fields.insert("a".into(), serde_json::json!(a));
    serde_json::from_value(v).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(text: &str) -> Result<SweepSpec, ron::error::SpannedError> {
        ron::from_str(text)
    }

    #[test]
    fn grid_order_last_axis_fastest() {
        let s = spec("(gain_scale: [1, 2], control_period: [0.1, 0.2, 0.5])")
            .unwrap()
            .grid()
            .unwrap();
        assert_eq!(s.len(), 6);
        let at = |g| {
            s.point(g)
                .iter()
                .map(|v| v.coordinate())
                .collect::<Vec<_>>()
        };
        assert_eq!(at(0), [1.0, 0.1]);
        assert_eq!(at(2), [1.0, 0.5]);
        assert_eq!(at(3), [2.0, 0.1]);
        assert_eq!(at(5), [2.0, 0.5]);
    }

    #[test]
    fn bad_lists_are_named() {
        let e = spec("(a: [])").unwrap().grid().unwrap_err();
        assert_eq!(e.field, "sweep.a");
        let e = spec("(gain_scale: [1, -2])").unwrap().grid().unwrap_err();
        assert_eq!(e.field, "sweep.gain_scale[1]");
        assert!(
            spec("(gains: [1])")
                .unwrap_err()
                .to_string()
                .contains("gains")
        );
        assert_eq!(spec("()").unwrap().grid().unwrap_err().field, "sweep");
    }

    #[test]
    fn applies_each_parameter() {
        let mut base = Scenario::paper();
        base.sweep = Some(
            spec("(gain_scale: [2], a: [0.3], theta_mismatch: [0.1], control_period: [0.05])")
                .unwrap(),
        );
        let grid = base.sweep.as_ref().unwrap().grid().unwrap();
        let sc = grid.apply(&base, 0).unwrap();
        let Gains::Diagonal(k1) = &sc.k1 else {
            panic!()
        };
        let Gains::Diagonal(k1_0) = &base.k1 else {
            panic!()
        };
        assert_eq!(k1[0], 2.0 * k1_0[0]);
        assert_eq!(sc.control_period, 0.05);
        assert_eq!(sc.unicycle(0).unwrap().a(), 0.3);
        let th0 = base.unicycle(1).unwrap().theta().0;
        let Some(PlantSpec::ThetaPerRobot(p)) = &sc.uncertainty.as_ref().unwrap().plant else {
            panic!()
        };
        for k in 0..6 {
            assert_eq!(p[1][k], th0[k] * 1.1);
        }
        assert!(sc.sweep.is_none());
    }
}
