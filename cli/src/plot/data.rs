//! What the plots read: `trajectory.csv` (the header contract of [`crate::run::csv_header`])
//! and `summary.json` (names, units, bounds, settle time and the run's [`RunSetup`]).

use super::PlotError;
use crate::scenario::{FormationSource, Scenario};
use formation_core::{FormationMap, ParameterError, RobotModel, wrap_to_pi};
use formations::FormationSpec;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// One robot's limits as plotted. `None` where a limit is absent (infinite).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotSetup {
    /// The robot's model name (e.g. a preset name).
    pub name: String,
    /// Largest |u_ref| [m/s], if limited.
    pub u_max: Option<f64>,
    /// Largest |ω_ref| [rad/s], if limited.
    pub w_max: Option<f64>,
}

/// What a run was, beyond its trajectory: written into `summary.json` as `setup` so that
/// `formation plot DIR` can redraw without the scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSetup {
    /// Control period T \[s\].
    pub control_period: f64,
    /// The formation (to map z¹_d back to each robot's desired point by φ₁⁻¹, eq. 28).
    pub formation: FormationSpec,
    /// Per robot, in the formation's order.
    pub robots: Vec<RobotSetup>,
    /// Robot pairs (1-based) drawn as the formation's links: every distance component
    /// named `d{i}{j}` or `d{i}_{j}`, else a chain 1-2-…-n.
    pub links: Vec<[usize; 2]>,
}

impl RunSetup {
    /// The setup of `scenario`.
    ///
    /// # Errors
    /// An invalid robot (as [`Scenario::robot`]), or a formation that is not built in
    /// (the pictures rebuild the map from its description).
    pub fn from_scenario<F: FormationSource>(
        scenario: &Scenario<F>,
    ) -> Result<Self, ParameterError> {
        let formation = scenario.formation.builtin().ok_or_else(|| {
            ParameterError::new(
                "formation",
                format!("{:?}", scenario.formation),
                "pictures are drawn for built-in formations only",
            )
        })?;
        let finite = |v: f64| v.is_finite().then_some(v);
        let robots = (0..scenario.robots.len())
            .map(|i| {
                scenario.robot(i).map(|r| RobotSetup {
                    name: r.name().to_string(),
                    u_max: finite(r.limits().u_max).filter(|_| scenario.saturate),
                    w_max: finite(r.limits().w_max).filter(|_| scenario.saturate),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let map = scenario.formation_map();
        let names: Vec<String> = map.components().into_iter().map(|c| c.name).collect();
        Ok(Self {
            control_period: scenario.control_period,
            formation,
            links: links_from_names(&names, map.robot_count()),
            robots,
        })
    }
}

/// Links from component names `d{i}{j}` / `d{i}_{j}` (1-based robots), else a chain.
pub fn links_from_names(names: &[String], robots: usize) -> Vec<[usize; 2]> {
    let mut links = Vec::new();
    for name in names {
        let Some(rest) = name.strip_prefix('d') else {
            continue;
        };
        let pair = if let Some((a, b)) = rest.split_once('_') {
            a.parse().ok().zip(b.parse().ok())
        } else if rest.len() == 2 && rest.chars().all(|c| c.is_ascii_digit()) {
            rest[..1].parse().ok().zip(rest[1..].parse().ok())
        } else {
            None
        };
        if let Some((i, j)) = pair
            && (1..=robots).contains(&i)
            && (1..=robots).contains(&j)
            && i != j
        {
            links.push([i, j]);
        }
    }
    if links.is_empty() {
        links = (1..robots).map(|i| [i, i + 1]).collect();
    }
    links
}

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
    /// ignored; robots are `1..` while `x{i}` exists, states `1..` while `z{k}` exists.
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
        for (r, s) in data.robots.iter_mut().zip(&sat_cols) {
            if s.is_some() {
                r.saturated = Some(Vec::new());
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
            for ((trace, cols), sat) in data.robots.iter_mut().zip(&robot_cols).zip(&sat_cols) {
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
            .map(|(d, z)| if angle { wrap_to_pi(d - z) } else { d - z })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_come_from_distance_names_or_a_chain() {
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            links_from_names(&names(&["d12", "x1", "y1", "theta_c"]), 2),
            vec![[1, 2]]
        );
        assert_eq!(
            links_from_names(&names(&["d1_2", "d2_3", "d13", "x1"]), 3),
            vec![[1, 2], [2, 3], [1, 3]]
        );
        // out of range or malformed names do not make links; then a chain
        assert_eq!(
            links_from_names(&names(&["d19", "dx", "d1_1", "x1"]), 3),
            vec![[1, 2], [2, 3]]
        );
    }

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
