//! Pictures of a run, drawn from its saved `trajectory.csv` and `summary.json`:
//!
//! - `trajectory.svg`/`.png`: every robot's path of its output point `h`, its desired
//!   path `φ₁⁻¹(z¹_d(t))` (eq. 28), and the robots drawn as circles with their heading at
//!   regular intervals, joined by the formation's links (the paper's Fig. 4). Equal
//!   aspect ratio.
//!
//! Everything is drawn from data alone, so any run is redrawn, a user's formation
//! included, without knowing its type: the desired paths are the `x{i}_des, y{i}_des`
//! columns of `trajectory.csv` (a CSV without them, written by an earlier version, is
//! drawn without desired paths) and the links are `setup.links` of `summary.json` (the
//! map's `FormationMap::links`).
//! - `errors.svg`/`.png`: each formation-state error `z¹_d − z¹` against time (angles
//!   wrapped into (−π, π]), distances/positions \[m\] and angles \[rad\] on separate axes,
//!   with the settle time and the bounds marked, and a zoom on `t ≥ settle time`
//!   (the paper's Fig. 5).
//! - `commands.svg`/`.png`: `u_ref` and `ω_ref` per robot with the limits; intervals in
//!   which a robot's command was clipped are shaded.
//!
//! Plotting is pure Rust ([`plotters`]); text is rendered from the embedded DejaVu Sans
//! (`plot/assets/fonts`, Bitstream Vera licence beside it), so nothing is needed from the
//! system. Every picture is drawn in memory and written through
//! `formation_core::io::write_atomic`: a failed write is an error naming the file and
//! leaves the previous picture as it was, never a truncated one.

mod data;
mod figures;
pub mod montecarlo;
pub mod replay;
pub mod sweep;

pub use data::{
    RobotSetup, RobotTrace, RunData, RunInfo, RunSetup, SafetyInfo, StateInfo, StateTrace,
};
pub use figures::{COMMANDS_SIZE, ERRORS_SIZE, TRAJECTORY_SIZE};

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use thiserror::Error;

/// The embedded font (DejaVu Sans 2.37, Debian fonts-dejavu-core).
static DEJAVU_SANS: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

/// The font family name the plots use.
pub(crate) const FONT: &str = "sans-serif";

/// Registers the embedded font with plotters (once per process).
///
/// # Errors
/// Only if the embedded font were invalid.
pub fn register_fonts() -> Result<(), PlotError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(FONT, plotters::style::FontStyle::Normal, DEJAVU_SANS)
            .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Draw {
            file: "DejaVuSans.ttf (embedded)".into(),
            message: "invalid font".into(),
        })
    }
}

/// Why the plots could not be drawn.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PlotError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// `trajectory.csv` is malformed.
    #[error("{file}:{line}: {message}")]
    Csv {
        /// The file.
        file: String,
        /// 1-based line (0 if unknown).
        line: u64,
        /// What is wrong.
        message: String,
    },
    /// `summary.json` is malformed.
    #[error("{file}: {message}")]
    Summary {
        /// The file.
        file: String,
        /// What is wrong (with line and column).
        message: String,
    },
    /// Drawing failed.
    #[error("cannot draw {file}: {message}")]
    Draw {
        /// The image.
        file: String,
        /// What failed.
        message: String,
    },
}

/// One plotted line: its legend label, colour, number of points and data ranges.
#[derive(Debug, Clone, PartialEq)]
pub struct SeriesInfo {
    /// Legend label.
    pub label: String,
    /// Stroke colour as `#RRGGBB` (unique within its panel).
    pub color: String,
    /// Number of points.
    pub points: usize,
    /// Smallest and largest x plotted.
    pub x: (f64, f64),
    /// Smallest and largest y plotted.
    pub y: (f64, f64),
}

/// One chart of a figure: its axes' ranges, where they are in pixels, and its lines.
#[derive(Debug, Clone, PartialEq)]
pub struct PanelInfo {
    /// Title.
    pub title: String,
    /// x axis range (data units).
    pub x_range: (f64, f64),
    /// y axis range (data units).
    pub y_range: (f64, f64),
    /// Pixel position of the data point `(x_range.0, y_range.0)` (lower left corner).
    pub pixel_min: (i32, i32),
    /// Pixel position of `(x_range.1, y_range.1)` (upper right corner).
    pub pixel_max: (i32, i32),
    /// The data lines drawn (not bounds, limits or markers): on the trajectory panel
    /// each robot's path of h, then each desired path `φ₁⁻¹(z¹_d)` (28) the CSV holds.
    pub series: Vec<SeriesInfo>,
    /// The robot pairs (1-based) joined by formation links in the snapshots (the
    /// trajectory panel; empty on the others): the run's `setup.links`, else a chain.
    pub links: Vec<[usize; 2]>,
}

/// A figure written as SVG and PNG.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// The SVG file.
    pub svg: PathBuf,
    /// The PNG file.
    pub png: PathBuf,
    /// Size in pixels (both files).
    pub size: (u32, u32),
    /// Its charts.
    pub panels: Vec<PanelInfo>,
}

/// Reads `dir/trajectory.csv` and (if present) `dir/summary.json` and writes the three
/// figures beside them. Returns what was drawn.
///
/// # Errors
/// A missing or malformed CSV, a malformed summary, or a drawing/writing failure.
pub fn plot_dir(dir: &Path) -> Result<Vec<Figure>, PlotError> {
    let data = RunData::read(&dir.join("trajectory.csv"))?;
    let summary = dir.join("summary.json");
    let info = if summary.exists() {
        RunInfo::read(&summary)?
    } else {
        RunInfo::fallback(&data)
    };
    plot(&data, &info, dir)
}

/// Draws the three figures of `data` into `dir`.
///
/// # Errors
/// Drawing or writing failed.
pub fn plot(data: &RunData, info: &RunInfo, dir: &Path) -> Result<Vec<Figure>, PlotError> {
    register_fonts()?;
    [
        figures::Kind::Trajectory,
        figures::Kind::Errors,
        figures::Kind::Commands,
    ]
    .into_iter()
    .map(|kind| figures::render(dir, kind, data, info))
    .collect()
}

/// Draws the figures of a run just written to `dir`; returns the line saying where they
/// are (`Wrote trajectory.svg/.png, …, replay.gif in DIR`), with the animated replay
/// ([`replay::replay`]).
///
/// # Errors
/// As [`plot_dir`]: the caller fails the command (exit status 1).
pub fn after_run(dir: &Path) -> Result<String, PlotError> {
    let figs = plot_dir(dir)?;
    let data = RunData::read(&dir.join("trajectory.csv"))?;
    let summary = dir.join("summary.json");
    let info = if summary.exists() {
        RunInfo::read(&summary)?
    } else {
        RunInfo::fallback(&data)
    };
    replay::replay(&data, &info, &dir.join("replay.gif"))?;
    let names: Vec<String> = figs
        .iter()
        .map(|f| {
            let stem = f.svg.file_stem().unwrap_or_default().to_string_lossy();
            format!("{stem}.svg/.png")
        })
        .collect();
    Ok(format!(
        "Wrote {}, replay.gif in {}\n",
        names.join(", "),
        dir.display()
    ))
}
