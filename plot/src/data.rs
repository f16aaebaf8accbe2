//! What the plots read: `trajectory.csv` (the header contract of `formation_scenario::run::csv_header`,
//! and when present the desired points `x{i}_des, y{i}_des` of
//! `formation_scenario::run::desired_header`) and `summary.json` (names, units, bounds,
//! settle time and the run's [`RunSetup`]: limits and links). Nothing here depends on the
//! formation's type.

use super::PlotError;
use formation_core::component_error;
pub use formation_scenario::setup::{RobotSetup, RunSetup};
use serde::Deserialize;
use std::collections::HashMap;
use std::path::Path;

/// One robot's columns of `trajectory.csv`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RobotTrace {
    /// x of h \[m\].
    pub x: Vec<f64>,
    /// y of h \[m\].
    pub y: Vec<f64>,
    /// Heading ψ \[rad\].
    pub psi: Vec<f64>,
    /// Forward velocity u [m/s].
    pub u: Vec<f64>,
    /// Angular velocity ω [rad/s].
    pub w: Vec<f64>,
    /// Sent u_ref [m/s].
    pub u_ref: Vec<f64>,
    /// Sent ω_ref [rad/s].
    pub w_ref: Vec<f64>,
    /// Saturation flags, when the CSV has a `saturated{i}` or `sat{i}` column.
    pub saturated: Option<Vec<bool>>,
    /// The desired point `φ₁⁻¹(z¹_d(t))` (eq. 28) `(x, y)` \[m\] per row, when the CSV has
    /// `x{i}_des` and `y{i}_des` (runs written before these columns have not); `NaN`
    /// where `z¹_d` left the map's domain.
    pub desired: Option<Vec<(f64, f64)>>,
}

/// One formation state's columns `z{k}`, `z{k}_des`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StateTrace {
    /// z¹_k.
    pub z: Vec<f64>,
    /// Desired z¹_k.
    pub z_des: Vec<f64>,
}

/// The contents of `trajectory.csv`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunData {
    /// Time \[s\].
    pub t: Vec<f64>,
    /// Per robot.
    pub robots: Vec<RobotTrace>,
    /// Per formation state.
    pub states: Vec<StateTrace>,
}

const ROBOT_COLUMNS: [&str; 7] = ["x", "y", "psi", "u", "w", "u_ref", "w_ref"];

impl RunData {
    /// Reads `trajectory.csv`. Columns are found by name, so extra columns (anywhere) are
    /// ignored; robots are `1..` while `x{i}` exists, states `1..` while `z{k}` exists;
    /// robot i's desired points are read when both `x{i}_des` and `y{i}_des` exist.
    ///
    /// # Errors
    /// A missing file, a missing column of the contract, or a cell that is not a number
    /// (naming the file, line and column).
    pub fn read(path: &Path) -> Result<Self, PlotError> {
        let file = path.display().to_string();
        let csv_err = |line: u64, message: String| PlotError::Csv {
            file: file.clone(),
            line,
            message,
        };
        let text = formation_core::io::read_text(path).map_err(|e| match e {
            formation_core::io::ReadError::Io(source) => PlotError::Io {
                path: path.to_path_buf(),
                source,
            },
            other => csv_err(0, other.to_string()),
        })?;
        let mut reader = csv::ReaderBuilder::new().from_reader(text.as_bytes());
        let headers = reader
            .headers()
            .map_err(|e| csv_err(1, e.to_string()))?
            .clone();
        let index: HashMap<&str, usize> = headers.iter().enumerate().map(|(i, h)| (h, i)).collect();
        let col = |name: &str| -> Result<usize, PlotError> {
            index
                .get(name)
                .copied()
                .ok_or_else(|| csv_err(1, format!("missing column `{name}` in the header")))
        };
        let t_col = col("t")?;
        let mut robot_cols = Vec::new();
        let mut sat_cols = Vec::new();
        let mut des_cols = Vec::new();
        for i in 1.. {
            if !index.contains_key(format!("x{i}").as_str()) {
                break;
            }
            let cols = ROBOT_COLUMNS
                .iter()
                .map(|c| col(&format!("{c}{i}")))
                .collect::<Result<Vec<_>, _>>()?;
            robot_cols.push(cols);
            sat_cols.push(
                index
                    .get(format!("saturated{i}").as_str())
                    .or_else(|| index.get(format!("sat{i}").as_str()))
                    .copied(),
            );
            des_cols.push(
                index
                    .get(format!("x{i}_des").as_str())
                    .copied()
                    .zip(index.get(format!("y{i}_des").as_str()).copied()),
            );
        }
        if robot_cols.is_empty() {
            return Err(csv_err(
                1,
                "missing column `x1`: no robots in the header".into(),
            ));
        }
        let mut state_cols = Vec::new();
        for k in 1.. {
            let Some(&z) = index.get(format!("z{k}").as_str()) else {
                break;
            };
            state_cols.push((z, col(&format!("z{k}_des"))?));
        }
        let mut data = RunData {
            t: Vec::new(),
            robots: vec![RobotTrace::default(); robot_cols.len()],
            states: vec![StateTrace::default(); state_cols.len()],
        };
        for ((r, s), d) in data.robots.iter_mut().zip(&sat_cols).zip(&des_cols) {
            if s.is_some() {
                r.saturated = Some(Vec::new());
            }
            if d.is_some() {
                r.desired = Some(Vec::new());
            }
        }
        for record in reader.records() {
            let record =
                record.map_err(|e| csv_err(e.position().map_or(0, |p| p.line()), e.to_string()))?;
            let line = record.position().map_or(0, |p| p.line());
            let num = |c: usize| -> Result<f64, PlotError> {
                let cell = record.get(c).unwrap_or("");
                cell.trim().parse::<f64>().map_err(|_| {
                    csv_err(
                        line,
                        format!(
                            "column {} (`{}`): {cell:?} is not a number",
                            c + 1,
                            &headers[c]
                        ),
                    )
                })
            };
            data.t.push(num(t_col)?);
            for (((trace, cols), sat), des) in data
                .robots
                .iter_mut()
                .zip(&robot_cols)
                .zip(&sat_cols)
                .zip(&des_cols)
            {
                if let (Some((cx, cy)), Some(points)) = (des, trace.desired.as_mut()) {
                    points.push((num(*cx)?, num(*cy)?));
                }
                trace.x.push(num(cols[0])?);
                trace.y.push(num(cols[1])?);
                trace.psi.push(num(cols[2])?);
                trace.u.push(num(cols[3])?);
                trace.w.push(num(cols[4])?);
                trace.u_ref.push(num(cols[5])?);
                trace.w_ref.push(num(cols[6])?);
                if let (Some(c), Some(flags)) = (sat, trace.saturated.as_mut()) {
                    let cell = record.get(*c).unwrap_or("").trim();
                    let flag = match cell {
                        "true" | "1" => true,
                        "false" | "0" | "" => false,
                        other => other.parse::<f64>().map(|v| v != 0.0).map_err(|_| {
                            csv_err(
                                line,
                                format!(
                                    "column {} (`{}`): {other:?} is not a flag",
                                    c + 1,
                                    &headers[*c]
                                ),
                            )
                        })?,
                    };
                    flags.push(flag);
                }
            }
            for (trace, &(z, zd)) in data.states.iter_mut().zip(&state_cols) {
                trace.z.push(num(z)?);
                trace.z_des.push(num(zd)?);
            }
        }
        if data.t.is_empty() {
            return Err(csv_err(1, "no data rows".into()));
        }
        Ok(data)
    }
}

/// One state's entry in `summary.json` (the fields the plots use).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct StateInfo {
    /// Name (e.g. `d12`).
    pub name: String,
    /// Unit (`m`, `rad`, `-`).
    pub unit: String,
    /// The bound on |error| after the settle time, if any.
    #[serde(default)]
    pub bound: Option<f64>,
}

/// The fields of `summary.json` the plots use.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct RunInfo {
    /// Scenario name.
    pub scenario: String,
    /// Settle time \[s\].
    pub settle_time: Option<f64>,
    /// Per formation state.
    pub states: Vec<StateInfo>,
    /// The error that stopped the run, if any.
    #[serde(default)]
    pub error: Option<String>,
    /// The run's setup (absent in summaries written before it existed).
    #[serde(default)]
    pub setup: Option<RunSetup>,
    /// Bodies and obstacles (present with a scenario's `safety`).
    #[serde(default)]
    pub safety: Option<SafetyInfo>,
}

/// The fields of `summary.json`'s `safety` the pictures use.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SafetyInfo {
    /// Each robot's body radius \[m\].
    pub body_radii: Vec<f64>,
    /// Each robot's output-point offset `a` \[m\] (0 where absent).
    #[serde(default)]
    pub body_offsets: Vec<f64>,
    /// The obstacles.
    #[serde(default)]
    pub obstacles: Vec<formation_core::safety::Obstacle>,
}

impl SafetyInfo {
    /// Robot `i`'s body disc at output point `(x, y)` and heading `psi`: its centre
    /// `h − a (cos ψ, sin ψ)` and radius, if known.
    pub fn body(&self, i: usize, x: f64, y: f64, psi: f64) -> Option<((f64, f64), f64)> {
        let r = *self.body_radii.get(i)?;
        let a = self.body_offsets.get(i).copied().unwrap_or(0.0);
        Some(((x - a * psi.cos(), y - a * psi.sin()), r))
    }
}

impl RunInfo {
    /// Reads `summary.json`.
    ///
    /// # Errors
    /// Unreadable or malformed (naming the file, line and column).
    pub fn read(path: &Path) -> Result<Self, PlotError> {
        let file = path.display().to_string();
        let text = formation_core::io::read_text(path).map_err(|e| match e {
            formation_core::io::ReadError::Io(source) => PlotError::Io {
                path: path.to_path_buf(),
                source,
            },
            other => PlotError::Summary {
                file: file.clone(),
                message: other.to_string(),
            },
        })?;
        serde_json::from_str(&text).map_err(|e| PlotError::Summary {
            file,
            message: e.to_string(),
        })
    }

    /// What is known without `summary.json`: states named `z{k}` with unknown units.
    pub fn fallback(data: &RunData) -> Self {
        Self {
            scenario: String::new(),
            settle_time: None,
            states: (1..=data.states.len())
                .map(|k| StateInfo {
                    name: format!("z{k}"),
                    unit: "-".into(),
                    bound: None,
                })
                .collect(),
            error: None,
            setup: None,
            safety: None,
        }
    }

    /// Whether state `k` (0-based) is an angle.
    pub fn is_angle(&self, k: usize) -> bool {
        self.states.get(k).is_some_and(|s| s.unit == "rad")
    }

    /// The error `z_des − z` of state `k` over time, wrapped into (−π, π] for angles.
    pub fn errors(&self, data: &RunData, k: usize) -> Vec<f64> {
        let s = &data.states[k];
        let angle = self.is_angle(k);
        s.z_des
            .iter()
            .zip(&s.z)
            .map(|(&d, &z)| component_error(angle, d, z))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_errors_are_wrapped() {
        let data = RunData {
            t: vec![0.0, 1.0],
            robots: vec![],
            states: vec![
                StateTrace {
                    z: vec![0.1, 6.2],
                    z_des: vec![0.3, 0.0],
                },
                StateTrace {
                    z: vec![0.1, 6.2],
                    z_des: vec![0.3, 0.0],
                },
            ],
        };
        let mut info = RunInfo::fallback(&data);
        info.states[0].unit = "rad".into();
        let e = info.errors(&data, 0);
        assert!((e[0] - 0.2).abs() < 1e-12);
        assert!((e[1] - (std::f64::consts::TAU - 6.2)).abs() < 1e-12);
        // not an angle: plain difference
        assert!((info.errors(&data, 1)[1] + 6.2).abs() < 1e-12);
    }
}
