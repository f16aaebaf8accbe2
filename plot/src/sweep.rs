//! The picture of a parameter sweep (`formation montecarlo` on a scenario with `sweep`):
//! `sweep.svg`/`.png`, the largest post-settle error `max‖z̃‖` (t ≥ settle time) of each
//! grid point's runs against the swept parameters, from the summary's `sweep` part:
//!
//! - one parameter: the median, 95th percentile and maximum over the point's completed
//!   runs against the parameter;
//! - two parameters: a heat map of the median over the grid (first parameter across,
//!   second up), each cell labelled with its median and the fraction of the runs inside
//!   the ultimate bound (37);
//! - more: one panel per parameter, the median of every grid point against that
//!   parameter's value.
//!
//! A gain list (`k1`, `k2`) is drawn at its entries' indices 0, 1, ….

use super::figures::{
    Draw, MARGIN, R, X_LABEL, Y_LABEL, color, de, draw_legend, extent, legend_corner, pad,
    panel_info, render_svg_png, series_info,
};
use super::{FONT, Figure, PanelInfo, PlotError, register_fonts};
use formation_scenario::montecarlo::{MonteCarloSummary, SweepSummary};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Size of `sweep.svg/.png` \[px\].
pub const SWEEP_SIZE: (u32, u32) = (1100, 800);

/// Draws `dir/sweep.svg` and `dir/sweep.png` from a sweep's summary.
///
/// # Errors
/// Drawing or writing failed.
pub fn plot_sweep(
    dir: &Path,
    sweep: &SweepSummary,
    summary: &MonteCarloSummary,
) -> Result<Figure, PlotError> {
    register_fonts()?;
    render_svg_png(dir, "sweep", SWEEP_SIZE, &Fig(sweep, summary))
}

struct Fig<'a>(&'a SweepSummary, &'a MonteCarloSummary);

impl Draw for Fig<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> R<Vec<PanelInfo>> {
        root.fill(&WHITE).map_err(de)?;
        let s = self.0;
        let title = format!(
            "Largest post-settle error max‖z̃‖ over {} grid points × {} runs — scenario \"{}\"",
            s.points.len(),
            s.runs_per_point,
            self.1.scenario
        );
        let area = root.titled(&title, (FONT, 20)).map_err(de)?;
        match s.parameters.len() {
            1 => Ok(vec![line_panel(&area, s)?]),
            2 => Ok(vec![heat_map(&area, s)?]),
            n => {
                let cols = n.min(3);
                let rows = n.div_ceil(cols);
                let areas = area.split_evenly((rows, cols));
                let mut out = Vec::new();
                for (k, a) in areas.iter().enumerate().take(n) {
                    out.push(scatter_panel(a, s, k)?);
                }
                Ok(out)
            }
        }
    }
}

const Y_DESC: &str = "max ‖z̃‖ after settle (mixed units m, rad, /s)";

fn axis_desc(s: &SweepSummary, k: usize) -> String {
    let name = &s.parameters[k];
    match name.as_str() {
        "control_period" => "control period T [s]".into(),
        "a" => "output point offset a [m]".into(),
        "k1" | "k2" => format!("{name} (entry of the list)"),
        _ => name.clone(),
    }
}

fn line_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, s: &SweepSummary) -> R<PanelInfo> {
    let stat = |f: fn(&formation_scenario::montecarlo::Stats) -> f64| -> Vec<(f64, f64)> {
        s.points
            .iter()
            .filter_map(|p| {
                p.max_error_norm_after_settle
                    .as_ref()
                    .map(|st| (p.coordinates[0], f(st)))
            })
            .collect()
    };
    let lines = [
        ("median", stat(|s| s.median)),
        ("95th percentile", stat(|s| s.p95)),
        ("max", stat(|s| s.max)),
    ];
    let x = pad(
        extent(s.points.iter().map(|p| p.coordinates[0])).ok_or("no grid point")?,
        0.05,
    );
    let y = extent(lines.iter().flat_map(|(_, l)| l.iter().map(|p| p.1))).unwrap_or((0.0, 1.0));
    let y = pad((y.0.min(0.0), y.1), 0.08);
    let title = format!("max ‖z̃‖ after settle against {}", s.parameters[0]);
    let mut chart = ChartBuilder::on(area)
        .caption(&title, (FONT, 18))
        .margin(MARGIN)
        .x_label_area_size(X_LABEL)
        .y_label_area_size(Y_LABEL)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc(axis_desc(s, 0))
        .y_desc(Y_DESC)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(242, 242, 242))
        .draw()
        .map_err(de)?;
    let mut series = Vec::new();
    let mut pts = Vec::new();
    for (i, (label, l)) in lines.iter().enumerate() {
        let c = color(i);
        chart
            .draw_series(LineSeries::new(l.iter().copied(), c.stroke_width(2)))
            .map_err(de)?
            .label(*label)
            .legend(move |(px, py)| {
                PathElement::new(vec![(px, py), (px + 22, py)], c.stroke_width(2))
            });
        chart
            .draw_series(l.iter().map(|&p| Circle::new(p, 4, c.filled())))
            .map_err(de)?;
        series.push(series_info((*label).to_string(), c, l));
        pts.extend(l.iter().copied());
    }
    draw_legend(&mut chart, legend_corner(x, y, &pts))?;
    Ok(panel_info(&chart, &title, x, y, series))
}

fn scatter_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    s: &SweepSummary,
    k: usize,
) -> R<PanelInfo> {
    let pts: Vec<(f64, f64)> = s
        .points
        .iter()
        .filter_map(|p| {
            p.max_error_norm_after_settle
                .map(|st| (p.coordinates[k], st.median))
        })
        .collect();
    let x = pad(
        extent(s.points.iter().map(|p| p.coordinates[k])).ok_or("no grid point")?,
        0.05,
    );
    let y = extent(pts.iter().map(|p| p.1)).unwrap_or((0.0, 1.0));
    let y = pad((y.0.min(0.0), y.1), 0.08);
    let title = format!("median against {}", s.parameters[k]);
    let mut chart = ChartBuilder::on(area)
        .caption(&title, (FONT, 16))
        .margin(MARGIN)
        .x_label_area_size(X_LABEL)
        .y_label_area_size(Y_LABEL)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc(axis_desc(s, k))
        .y_desc("median max ‖z̃‖ after settle")
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .light_line_style(RGBColor(242, 242, 242))
        .draw()
        .map_err(de)?;
    let c = color(0);
    chart
        .draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.mix(0.6).filled())))
        .map_err(de)?;
    let label = "grid points (median)".to_string();
    Ok(panel_info(
        &chart,
        &title,
        x,
        y,
        vec![series_info(label, c, &pts)],
    ))
}

/// The colour of `t` in [0, 1]: a viridis-like ramp (dark blue, teal, yellow).
fn ramp(t: f64) -> RGBColor {
    let stops = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (stops.len() - 1) as f64;
    let i = (x.floor() as usize).min(stops.len() - 2);
    let f = x - i as f64;
    let mix = |a: f64, b: f64| (a + (b - a) * f).round() as u8;
    let (a, b) = (stops[i], stops[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn heat_map<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, s: &SweepSummary) -> R<PanelInfo> {
    // distinct values of each axis, in grid order
    let distinct = |k: usize| -> Vec<(f64, String)> {
        let mut v: Vec<(f64, String)> = Vec::new();
        for p in &s.points {
            let e = (p.coordinates[k], p.texts[k].clone());
            if !v.iter().any(|(c, _)| *c == e.0) {
                v.push(e);
            }
        }
        v
    };
    let (xs, ys) = (distinct(0), distinct(1));
    let (nx, ny) = (xs.len(), ys.len());
    let index = |vals: &[(f64, String)], c: f64| vals.iter().position(|v| v.0 == c).unwrap_or(0);
    let medians: Vec<Option<f64>> = s
        .points
        .iter()
        .map(|p| p.max_error_norm_after_settle.map(|st| st.median))
        .collect();
    let (lo, hi) = extent(medians.iter().flatten().copied()).unwrap_or((0.0, 1.0));
    let log = lo > 0.0 && hi / lo > 20.0;
    let scale = |v: f64| {
        if hi <= lo {
            0.5
        } else if log {
            (v.ln() - lo.ln()) / (hi.ln() - lo.ln())
        } else {
            (v - lo) / (hi - lo)
        }
    };
    let (main, bar) = area.split_horizontally(area.dim_in_pixel().0 - 130);
    let x = (-0.5, nx as f64 - 0.5);
    let y = (-0.5, ny as f64 - 0.5);
    let title = format!(
        "median of max ‖z̃‖ after settle{} (cell: median; fraction inside bound (37))",
        if log { ", log colour scale" } else { "" }
    );
    let mut chart = ChartBuilder::on(&main)
        .caption(&title, (FONT, 16))
        .margin(MARGIN)
        .x_label_area_size(X_LABEL)
        .y_label_area_size(Y_LABEL + 20)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(de)?;
    let label_of = |vals: &[(f64, String)], v: f64| -> String {
        let i = v.round();
        if (v - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < vals.len() {
            vals[i as usize].1.clone()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(nx.max(2) * 2 + 1)
        .y_labels(ny.max(2) * 2 + 1)
        .x_label_formatter(&|v| label_of(&xs, *v))
        .y_label_formatter(&|v| label_of(&ys, *v))
        .x_desc(axis_desc(s, 0))
        .y_desc(axis_desc(s, 1))
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .draw()
        .map_err(de)?;
    let mut cells = Vec::new();
    for (p, m) in s.points.iter().zip(&medians) {
        let (i, j) = (
            index(&xs, p.coordinates[0]) as f64,
            index(&ys, p.coordinates[1]) as f64,
        );
        let fill = match m {
            Some(v) => ramp(scale(*v)),
            None => RGBColor(200, 200, 200),
        };
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(i - 0.5, j - 0.5), (i + 0.5, j + 0.5)],
                fill.filled(),
            )))
            .map_err(de)?;
        let text = match (m, p.fraction_inside_bound) {
            (Some(v), Some(f)) => format!("{v:.2e}; {:.0} %", 100.0 * f),
            (Some(v), None) => format!("{v:.2e}"),
            (None, _) => "no completed run".into(),
        };
        let dark = m.is_some_and(|v| scale(v) < 0.55);
        let style = TextStyle::from((FONT, 13).into_font())
            .color(if dark { &WHITE } else { &BLACK })
            .pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Center,
            ));
        chart
            .draw_series(std::iter::once(Text::new(text, (i, j), style)))
            .map_err(de)?;
        cells.push((i, j));
    }
    // the colour bar
    let (bw, bh) = bar.dim_in_pixel();
    let (top, bottom) = (40i32, bh as i32 - 70);
    let at = |t: f64| bottom - ((bottom - top) as f64 * t).round() as i32;
    for k in 0..100 {
        let (t0, t1) = (f64::from(k) / 100.0, f64::from(k + 1) / 100.0);
        bar.draw(&Rectangle::new(
            [(20, at(t1)), (45, at(t0))],
            ramp(0.5 * (t0 + t1)).filled(),
        ))
        .map_err(de)?;
    }
    let val = |t: f64| {
        if log {
            (lo.ln() + t * (hi.ln() - lo.ln())).exp()
        } else {
            lo + t * (hi - lo)
        }
    };
    for t in [0.0, 0.5, 1.0] {
        let yy = bottom - ((bottom - top) as f64 * t) as i32;
        bar.draw(&Text::new(
            format!("{:.2e}", val(t)),
            (50, yy - 7),
            (FONT, 12),
        ))
        .map_err(de)?;
    }
    let _ = bw;
    let info = series_info("grid cells".into(), ramp(0.5), &cells);
    Ok(panel_info(&chart, &title, x, y, vec![info]))
}
