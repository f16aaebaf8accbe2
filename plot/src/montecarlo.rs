//! Pictures of a Monte Carlo study (`formation montecarlo`):
//!
//! - `errors_histogram.svg`/`.png`: histograms over the completed runs of each run's
//!   largest post-settle error — the norm `max‖z̃‖` for `t ≥ settle time` (the
//!   `max_error_norm_after_settle` column of `runs.csv`) with the ultimate bound (37)
//!   marked when known, and per formation-state component the largest `|z̃_k|`
//!   (`z{k}_max_abs_error_after_settle`), distances/positions \[m\] and angles \[rad\] on
//!   separate panels.
//! - `paths.svg`/`.png`: every recorded run's path of each robot's point h (thin
//!   semi-transparent lines, one colour per robot; at most the first
//!   [`PATH_RUNS`] runs), with the desired paths
//!   `φ₁⁻¹(z¹_d(t))` (eq. 28). Equal aspect.

use super::figures::{
    BOUND, Chart, Draw, MARGIN, R, X_LABEL, Y_LABEL, color, de, draw_desired_paths, draw_legend,
    extent, legend_corner, line_legend, pad, panel_info, render_svg_png, series_info,
};
use super::{FONT, Figure, PanelInfo, PlotError, SeriesInfo, register_fonts};
use formation_core::FormationMap;
use formation_scenario::Scenario;
use formation_scenario::montecarlo::{MonteCarloSummary, PATH_RUNS, RunPath, RunResult, Tally};
use formation_scenario::scenario::{FilterSource, FormationSource, RobotSource};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Size of `errors_histogram.svg/.png` \[px\].
pub const HISTOGRAM_SIZE: (u32, u32) = (1200, 900);
/// Size of `paths.svg/.png` \[px\].
pub const PATHS_SIZE: (u32, u32) = (1000, 760);

/// One histogram drawn: `counts[b]` values lie in `[edges[b], edges[b+1])` (the last bin
/// is closed on the right).
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    /// Title of the panel it is drawn in.
    pub panel: String,
    /// The `runs.csv` column it counts.
    pub column: String,
    /// Legend label.
    pub label: String,
    /// Bin edges (one more than the counts), in the column's unit.
    pub edges: Vec<f64>,
    /// Runs per bin.
    pub counts: Vec<usize>,
}

/// What [`plot_montecarlo`] drew.
#[derive(Debug, Clone, PartialEq)]
pub struct McFigures {
    /// `errors_histogram.svg/.png`.
    pub histogram: Figure,
    /// The histograms in it.
    pub histograms: Vec<Histogram>,
    /// `paths.svg/.png`.
    pub paths: Figure,
    /// How many runs' paths are overlaid.
    pub runs_drawn: usize,
}

/// Counts of `values` in `bins` equal bins over `[lo, hi]` (the last closed). Values
/// outside, or not finite, are not counted (and none with `bins = 0`).
pub fn bin_counts(values: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<usize> {
    let mut counts = vec![0; bins];
    if bins == 0 {
        return counts;
    }
    let w = (hi - lo) / bins as f64;
    for &v in values {
        if !(v.is_finite() && v >= lo && v <= hi) {
            continue;
        }
        let b = (((v - lo) / w).floor() as usize).min(bins - 1);
        counts[b] += 1;
    }
    counts
}

/// Equal bin edges covering `values`: `⌈√n⌉` bins clamped to 5…30; a single value gets
/// a bin of ±5 % around it.
fn edges_for(values: &[f64]) -> Option<Vec<f64>> {
    let (lo, hi) = extent(values.iter().copied())?;
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        let p = (lo.abs() * 0.05).max(1e-12);
        (lo - p, hi + p)
    };
    let bins = ((values.len() as f64).sqrt().ceil() as usize).clamp(5, 30);
    let w = (hi - lo) / bins as f64;
    let mut e: Vec<f64> = (0..bins).map(|b| lo + b as f64 * w).collect();
    e.push(hi);
    Some(e)
}

/// One panel's worth of histograms: `(column, label, values)` binned on shared edges.
fn make_panel(panel: &str, cols: Vec<(String, String, Vec<f64>)>) -> Vec<Histogram> {
    let all: Vec<f64> = cols.iter().flat_map(|c| c.2.iter().copied()).collect();
    let Some(edges) = edges_for(&all) else {
        return Vec::new();
    };
    let (lo, hi, bins) = (edges[0], edges[edges.len() - 1], edges.len() - 1);
    cols.into_iter()
        .map(|(column, label, v)| Histogram {
            panel: panel.to_string(),
            column,
            label,
            counts: bin_counts(&v, lo, hi, bins),
            edges: edges.clone(),
        })
        .collect()
}

/// The histograms of the completed runs: the norm, then per component grouped by unit.
pub fn histograms(results: &[RunResult]) -> Vec<Histogram> {
    histograms_of(&Tally::of(results))
}

/// As [`histograms`], from a study's [`Tally`].
pub fn histograms_of(tally: &Tally) -> Vec<Histogram> {
    let mut out = make_panel(
        "max ‖z̃‖ after settle",
        vec![(
            "max_error_norm_after_settle".into(),
            "max ‖z̃‖ after settle".into(),
            tally.norm_after().to_vec(),
        )],
    );
    if tally.runs() == 0 {
        return out;
    }
    for (unit, title) in [
        ("m", "distances and positions [m]"),
        ("rad", "angles [rad]"),
        ("", "dimensionless components"),
    ] {
        let cols: Vec<(String, String, Vec<f64>)> = tally
            .components()
            .iter()
            .enumerate()
            .filter(|(_, (_, u))| u == unit)
            .map(|(k, (name, _))| {
                (
                    format!("z{}_max_abs_error_after_settle", k + 1),
                    format!("max |z̃{}| = |{}_d − {}|", k + 1, name, name),
                    tally.state_after(k).to_vec(),
                )
            })
            .collect();
        if !cols.is_empty() {
            out.extend(make_panel(title, cols));
        }
    }
    out
}

/// Draws both figures into `dir` from the study's results. Any formation source works:
/// the desired paths are `φ₁⁻¹(z¹_d)` of the base scenario's own map.
///
/// # Errors
/// Drawing or writing failed.
pub fn plot_montecarlo<F: FormationSource, R: RobotSource, S: FilterSource>(
    dir: &Path,
    base: &Scenario<F, R, S>,
    results: &[RunResult],
    summary: &MonteCarloSummary,
) -> Result<McFigures, PlotError> {
    let paths: Vec<&RunPath> = results
        .iter()
        .take(PATH_RUNS)
        .filter_map(|r| r.path.as_ref())
        .collect();
    plot_study(dir, base, &Tally::of(results), &paths, summary)
}

/// Draws both figures into `dir` from a study's [`Tally`] and its recorded paths (the
/// first [`PATH_RUNS`] runs, in run order): what the streaming command keeps.
///
/// # Errors
/// Drawing or writing failed.
pub fn plot_study<F: FormationSource, R: RobotSource, S: FilterSource>(
    dir: &Path,
    base: &Scenario<F, R, S>,
    tally: &Tally,
    paths: &[&RunPath],
    summary: &MonteCarloSummary,
) -> Result<McFigures, PlotError> {
    register_fonts()?;
    let hists = histograms_of(tally);
    let histogram = render_svg_png(
        dir,
        "errors_histogram",
        HISTOGRAM_SIZE,
        &Fig::Histograms(&hists, summary),
    )?;
    let paths = &paths[..paths.len().min(PATH_RUNS)];
    let desired = desired_paths(base, paths);
    let runs_drawn = paths.len();
    let paths = render_svg_png(
        dir,
        "paths",
        PATHS_SIZE,
        &Fig::Paths(paths, desired.as_deref(), summary),
    )?;
    Ok(McFigures {
        histogram,
        histograms: hists,
        paths,
        runs_drawn,
    })
}

enum Fig<'a> {
    Histograms(&'a [Histogram], &'a MonteCarloSummary),
    Paths(
        &'a [&'a RunPath],
        Option<&'a [Vec<(f64, f64)>]>,
        &'a MonteCarloSummary,
    ),
}

impl Draw for Fig<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> R<Vec<PanelInfo>> {
        match *self {
            Fig::Histograms(h, s) => draw_histograms(root, h, s),
            Fig::Paths(r, d, s) => draw_paths(root, r, d, s),
        }
    }
}

fn draw_histograms<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    hists: &[Histogram],
    summary: &MonteCarloSummary,
) -> R<Vec<PanelInfo>> {
    root.fill(&WHITE).map_err(de)?;
    let title = format!(
        "Largest post-settle errors over {} of {} runs (completed) — scenario \"{}\"",
        summary.completed, summary.runs, summary.scenario
    );
    let area = root.titled(&title, (FONT, 22)).map_err(de)?;
    let mut panels: Vec<&str> = Vec::new();
    for h in hists {
        if !panels.contains(&h.panel.as_str()) {
            panels.push(&h.panel);
        }
    }
    if panels.is_empty() {
        area.draw(&Text::new(
            "no completed run: nothing to count",
            (40, 60),
            (FONT, 20),
        ))
        .map_err(de)?;
        return Ok(Vec::new());
    }
    let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
    let rest = panels.len() - 1;
    let bottoms: Vec<DrawingArea<DB, Shift>> = if rest > 0 {
        bottom.split_evenly((1, rest))
    } else {
        Vec::new()
    };
    let mut infos = Vec::new();
    for (p, title) in panels.iter().enumerate() {
        let a = if p == 0 { &top } else { &bottoms[p - 1] };
        let hs: Vec<&Histogram> = hists.iter().filter(|h| h.panel == *title).collect();
        let bound = if p == 0 { summary.ultimate_bound } else { None };
        infos.push(histogram_panel(a, title, &hs, bound)?);
    }
    Ok(infos)
}

fn histogram_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    hs: &[&Histogram],
    bound: Option<f64>,
) -> R<PanelInfo> {
    let edges = &hs[0].edges;
    let (lo, hi) = (edges[0], edges[edges.len() - 1]);
    // The bound is drawn on the axis when it is within 3× the largest error, else named.
    let shown = bound.filter(|&b| b.is_finite() && b <= 3.0 * hi.max(0.0) + 1e-300);
    let mut x = (lo.min(0.0), hi);
    if let Some(b) = shown {
        x.1 = x.1.max(b);
    }
    let x = (x.0, x.1 + 0.04 * (x.1 - x.0).max(1e-12));
    let top = hs
        .iter()
        .flat_map(|h| h.counts.iter().copied())
        .max()
        .unwrap_or(0);
    let y = (0.0, (top as f64 * 1.25).max(1.0));
    let unit = if title.contains("[rad]") {
        "rad"
    } else if title.contains("[m]") {
        "m"
    } else {
        ""
    };
    let x_desc = if title.contains('‖') {
        "max ‖z̃‖ after settle (z̃ = [z¹_d − z¹; z²_d − z²], mixed units m, rad, /s)".to_string()
    } else if unit.is_empty() {
        "largest |error| after settle".to_string()
    } else {
        format!("largest |error| after settle [{unit}]")
    };
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 18))
        .margin(MARGIN)
        .x_label_area_size(X_LABEL)
        .y_label_area_size(Y_LABEL)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("runs")
        .x_labels(7)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(242, 242, 242))
        .draw()
        .map_err(de)?;
    let mut series = Vec::new();
    let mut pts = Vec::new();
    for (i, h) in hs.iter().enumerate() {
        let c = color(i);
        let bars: Vec<[(f64, f64); 2]> = h
            .counts
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(b, &n)| [(h.edges[b], 0.0), (h.edges[b + 1], n as f64)])
            .collect();
        let fill = c.mix(if hs.len() > 1 { 0.35 } else { 0.6 }).filled();
        chart
            .draw_series(bars.iter().map(|r| Rectangle::new(*r, fill)))
            .map_err(de)?
            .label(format!(
                "{} ({} runs)",
                h.label,
                h.counts.iter().sum::<usize>()
            ))
            .legend(move |(px, py)| Rectangle::new([(px, py - 6), (px + 20, py + 6)], fill));
        chart
            .draw_series(bars.iter().map(|r| Rectangle::new(*r, c.stroke_width(1))))
            .map_err(de)?;
        let tops: Vec<(f64, f64)> = bars
            .iter()
            .flat_map(|r| [(r[0].0, r[1].1), (r[1].0, r[1].1)])
            .collect();
        pts.extend(tops.iter().copied());
        let mut si = series_info(h.label.clone(), c, &tops);
        si.points = h.counts.len();
        si.x = (lo, hi);
        series.push(si);
    }
    if let Some(b) = bound {
        let label = match shown {
            Some(_) => format!("ultimate bound (37) = {b:.3e}"),
            None => format!("ultimate bound (37) = {b:.3e} (off scale, right)"),
        };
        let s = chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(shown.unwrap_or(x.1), y.0), (shown.unwrap_or(x.1), y.1)],
                BOUND.stroke_width(if shown.is_some() { 2 } else { 0 }),
            )))
            .map_err(de)?;
        s.label(label).legend(line_legend(BOUND, 2));
        if let Some(b) = shown {
            pts.extend([(b, 0.0), (b, y.1)]);
        }
    }
    draw_legend(&mut chart, legend_corner(x, y, &pts))?;
    Ok(panel_info(&chart, title, x, y, series))
}

/// The desired path of each robot, φ₁⁻¹(z¹_d(t)) (28), from the first recorded run
/// (every run follows the same reference), by the base scenario's map, whatever its
/// type (a validated scenario's map: the study ran it).
fn desired_paths<F: FormationSource, R: RobotSource, S: FilterSource>(
    base: &Scenario<F, R, S>,
    paths: &[&RunPath],
) -> Option<Vec<Vec<(f64, f64)>>> {
    let path = paths.first()?;
    base.validate().ok()?;
    let map = base.formation_map();
    let (n, m) = (map.robot_count(), map.dim());
    if n != path.h.len() {
        return None;
    }
    let mut out = vec![Vec::with_capacity(path.t.len()); n];
    let mut xi = vec![0.0; 2 * n];
    for z in &path.z1_desired {
        if z.len() == m && map.inverse::<f64>(z, &mut xi).is_ok() {
            for (i, p) in out.iter_mut().enumerate() {
                p.push((xi[2 * i], xi[2 * i + 1]));
            }
        }
    }
    Some(out)
}

fn draw_paths<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    recorded: &[&RunPath],
    desired: Option<&[Vec<(f64, f64)>]>,
    summary: &MonteCarloSummary,
) -> R<Vec<PanelInfo>> {
    root.fill(&WHITE).map_err(de)?;
    let title = format!(
        "Paths of h in {} of {} Monte Carlo runs — scenario \"{}\"",
        recorded.len(),
        summary.runs,
        summary.scenario
    );
    let area = root.titled(&title, (FONT, 22)).map_err(de)?;
    let all = recorded
        .iter()
        .flat_map(|p| p.h.iter().flatten().copied())
        .chain(desired.into_iter().flatten().flatten().copied());
    let (mut xs, mut ys) = (None, None);
    for (px, py) in all {
        xs = super::figures::merge(xs, extent([px]));
        ys = super::figures::merge(ys, extent([py]));
    }
    let x = pad(xs.ok_or("no finite positions")?, 0.08);
    let y = pad(ys.ok_or("no finite positions")?, 0.08);
    let (mut chart, _): (Chart<'_, DB>, f64) = super::figures::equal_aspect_chart(&area, x, y)?;
    let robots = recorded.first().map_or(0, |p| p.h.len());
    let alpha = (8.0 / recorded.len().max(1) as f64).clamp(0.12, 0.6);
    let mut series = Vec::new();
    let mut pts = Vec::new();
    for i in 0..robots {
        let c = color(i);
        let mut info: Option<SeriesInfo> = None;
        for r in recorded {
            let Some(p) = r.h.get(i) else {
                continue;
            };
            let s = chart
                .draw_series(LineSeries::new(
                    p.iter().copied(),
                    c.mix(alpha).stroke_width(1),
                ))
                .map_err(de)?;
            if info.is_none() {
                let label = if summary.runs > recorded.len() {
                    format!(
                        "robot {} path of h (first {} of {} runs)",
                        i + 1,
                        recorded.len(),
                        summary.runs
                    )
                } else {
                    format!("robot {} path of h ({} runs)", i + 1, recorded.len())
                };
                s.label(label.clone()).legend(line_legend(c, 3));
                info = Some(series_info(label, c, p));
            } else if let Some(si) = info.as_mut() {
                let o = series_info(String::new(), c, p);
                si.points += o.points;
                si.x = (si.x.0.min(o.x.0), si.x.1.max(o.x.1));
                si.y = (si.y.0.min(o.y.0), si.y.1.max(o.y.1));
            }
            pts.extend(p.iter().step_by(10).copied());
        }
        series.extend(info);
    }
    if let Some(desired) = desired {
        series.extend(draw_desired_paths(&mut chart, desired, (8, 6), 2)?);
        pts.extend(desired.iter().flatten().copied());
    }
    draw_legend(&mut chart, legend_corner(x, y, &pts))?;
    Ok(vec![panel_info(&chart, "paths of h", x, y, series)])
}
