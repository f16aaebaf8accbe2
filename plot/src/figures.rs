//! The three figures, drawn once per backend (SVG and PNG) by the same code.

use super::data::{RunData, RunInfo};
use super::{FONT, Figure, PanelInfo, PlotError, SeriesInfo};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

/// Size of `trajectory.svg/.png` \[px\].
pub const TRAJECTORY_SIZE: (u32, u32) = (1000, 720);
/// Size of `errors.svg/.png` \[px\].
pub const ERRORS_SIZE: (u32, u32) = (1200, 820);
/// Size of `commands.svg/.png` \[px\].
pub const COMMANDS_SIZE: (u32, u32) = (1100, 760);

pub(super) const MARGIN: u32 = 12;
pub(super) const X_LABEL: u32 = 48;
pub(super) const Y_LABEL: u32 = 72;

pub(super) type R<T> = Result<T, String>;
pub(super) type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Series colours (no red: red marks bounds and limits).
pub(super) const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];
pub(super) const BOUND: RGBColor = RGBColor(214, 39, 40);
const LINK: RGBColor = RGBColor(90, 90, 90);

pub(super) fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// The darker tone of a colour (desired paths, drawn dashed over the actual ones).
pub(super) fn dark(c: RGBColor) -> RGBColor {
    let f = |v: u8| (u16::from(v) * 11 / 20) as u8;
    RGBColor(f(c.0), f(c.1), f(c.2))
}

pub(super) fn hex(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

pub(super) fn de<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Which figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Trajectory,
    Errors,
    Commands,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Trajectory => "trajectory",
            Kind::Errors => "errors",
            Kind::Commands => "commands",
        }
    }
    fn size(self) -> (u32, u32) {
        match self {
            Kind::Trajectory => TRAJECTORY_SIZE,
            Kind::Errors => ERRORS_SIZE,
            Kind::Commands => COMMANDS_SIZE,
        }
    }
    fn draw<DB: DrawingBackend>(
        self,
        root: &DrawingArea<DB, Shift>,
        data: &RunData,
        info: &RunInfo,
    ) -> R<Vec<PanelInfo>> {
        match self {
            Kind::Trajectory => trajectory(root, data, info),
            Kind::Errors => errors(root, data, info),
            Kind::Commands => commands(root, data, info),
        }
    }
}

/// A figure that can draw itself on any backend (it is drawn once as SVG, once as PNG).
pub(super) trait Draw {
    /// Draws on `root`, returning what each panel shows.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> R<Vec<PanelInfo>>;
}

impl Draw for (Kind, &RunData, &RunInfo) {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> R<Vec<PanelInfo>> {
        self.0.draw(root, self.1, self.2)
    }
}

/// Draws `kind` into `dir/{name}.svg` and `dir/{name}.png`.
pub(crate) fn render(
    dir: &Path,
    kind: Kind,
    data: &RunData,
    info: &RunInfo,
) -> Result<Figure, PlotError> {
    render_svg_png(dir, kind.name(), kind.size(), &(kind, data, info))
}

/// Draws `fig` into `dir/{name}.svg` and `dir/{name}.png`, `size` pixels; the panels'
/// description comes from the SVG pass.
pub(super) fn render_svg_png(
    dir: &Path,
    name: &str,
    size: (u32, u32),
    fig: &impl Draw,
) -> Result<Figure, PlotError> {
    let svg = dir.join(format!("{name}.svg"));
    let png = dir.join(format!("{name}.png"));
    let fail = |file: &Path| {
        let file = file.display().to_string();
        move |message: String| PlotError::Draw { file, message }
    };
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source: std::io::Error| PlotError::Io { path, source }
    };
    // Both pictures are drawn in memory, then written whole under a temporary name and
    // renamed into place: a failed write leaves the previous picture, never a part.
    let mut text = String::new();
    let panels = {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        let panels = fig.draw(&root).map_err(fail(&svg))?;
        root.present().map_err(de).map_err(fail(&svg))?;
        panels
    };
    let mut pixels = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, size).into_drawing_area();
        fig.draw(&root).map_err(fail(&png))?;
        root.present().map_err(de).map_err(fail(&png))?;
    }
    let mut encoded = Vec::new();
    {
        use image::ImageEncoder as _;
        image::codecs::png::PngEncoder::new(&mut encoded)
            .write_image(&pixels, size.0, size.1, image::ColorType::Rgb8)
            .map_err(de)
            .map_err(fail(&png))?;
    }
    formation_core::io::write_atomic(&svg, text.as_bytes()).map_err(io(&svg))?;
    formation_core::io::write_atomic(&png, &encoded).map_err(io(&png))?;
    Ok(Figure {
        svg,
        png,
        size,
        panels,
    })
}

/// Smallest and largest finite value.
pub(super) fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

pub(super) fn merge(a: Option<(f64, f64)>, b: Option<(f64, f64)>) -> Option<(f64, f64)> {
    match (a, b) {
        (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
        (a, None) => a,
        (None, b) => b,
    }
}

/// `range` widened by `frac` of its span on each side (and made non-empty).
pub(super) fn pad((lo, hi): (f64, f64), frac: f64) -> (f64, f64) {
    let span = hi - lo;
    let p = if span > 0.0 {
        span * frac
    } else {
        lo.abs().max(1.0) * 0.1
    };
    (lo - p, hi + p)
}

pub(super) fn series_info(label: String, c: RGBColor, pts: &[(f64, f64)]) -> SeriesInfo {
    SeriesInfo {
        label,
        color: hex(c),
        points: pts.len(),
        x: extent(pts.iter().map(|p| p.0)).unwrap_or((f64::NAN, f64::NAN)),
        y: extent(pts.iter().map(|p| p.1)).unwrap_or((f64::NAN, f64::NAN)),
    }
}

/// A solid line of `width` px in colour `c` with its legend entry; returns what it shows.
fn draw_line<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    label: String,
    c: RGBColor,
    width: u32,
    pts: &[(f64, f64)],
) -> R<SeriesInfo> {
    chart
        .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(width)))
        .map_err(de)?
        .label(label.clone())
        .legend(line_legend(c, width));
    Ok(series_info(label, c, pts))
}

pub(super) fn panel_info<DB: DrawingBackend>(
    chart: &Chart<'_, DB>,
    title: &str,
    x: (f64, f64),
    y: (f64, f64),
    series: Vec<SeriesInfo>,
) -> PanelInfo {
    PanelInfo {
        title: title.to_string(),
        x_range: x,
        y_range: y,
        pixel_min: chart.backend_coord(&(x.0, y.0)),
        pixel_max: chart.backend_coord(&(x.1, y.1)),
        series,
        links: Vec::new(),
    }
}

/// The legend corner with the fewest data points near it.
pub(super) fn legend_corner(
    x: (f64, f64),
    y: (f64, f64),
    pts: &[(f64, f64)],
) -> SeriesLabelPosition {
    let fx = |v: f64| (v - x.0) / (x.1 - x.0);
    let fy = |v: f64| (v - y.0) / (y.1 - y.0);
    let count = |right: bool, upper: bool| {
        pts.iter()
            .filter(|p| {
                let (u, v) = (fx(p.0), fy(p.1));
                (if right { u > 0.55 } else { u < 0.45 })
                    && (if upper { v > 0.55 } else { v < 0.45 })
            })
            .count()
    };
    [
        (SeriesLabelPosition::UpperRight, count(true, true)),
        (SeriesLabelPosition::UpperLeft, count(false, true)),
        (SeriesLabelPosition::LowerRight, count(true, false)),
        (SeriesLabelPosition::LowerLeft, count(false, false)),
    ]
    .into_iter()
    .min_by_key(|(_, c)| *c)
    .map(|(p, _)| p)
    .unwrap_or(SeriesLabelPosition::UpperRight)
}

pub(super) fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    pos: SeriesLabelPosition,
) -> R<()> {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font((FONT, 15))
        .draw()
        .map_err(de)
}

pub(super) fn line_legend(
    c: RGBColor,
    width: u32,
) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(width))
}

/// A step every 1, 2, 2.5 or 5 × 10^k seconds giving at most `max` snapshots.
fn snapshot_step(duration: f64, max: usize) -> f64 {
    let mut scale = 0.01;
    loop {
        for m in [1.0, 2.0, 2.5, 5.0] {
            let step = m * scale;
            if duration / step <= max as f64 {
                return step;
            }
        }
        scale *= 10.0;
    }
}

/// Row indices nearest to `0, step, 2·step, …` up to the last time.
fn snapshot_rows(t: &[f64], step: f64) -> Vec<usize> {
    let mut rows = Vec::new();
    let (t0, t1) = (t[0], t[t.len() - 1]);
    let mut k = 0usize;
    loop {
        let target = t0 + k as f64 * step;
        if target > t1 + 1e-9 {
            break;
        }
        let i = t.partition_point(|&v| v < target).min(t.len() - 1);
        let i = if i > 0 && (t[i] - target).abs() > (t[i - 1] - target).abs() {
            i - 1
        } else {
            i
        };
        if rows.last() != Some(&i) {
            rows.push(i);
        }
        k += 1;
    }
    rows
}

/// Each robot's desired path φ₁⁻¹(z¹_d(t)) (28), from the CSV's `x{i}_des, y{i}_des`
/// columns (rows outside the map's domain, `NaN`, are left out); None when the CSV has
/// none (runs written before them), an empty path for a robot without them.
fn desired_paths(data: &RunData) -> Option<Vec<Vec<(f64, f64)>>> {
    if data.robots.iter().all(|r| r.desired.is_none()) {
        return None;
    }
    Some(
        data.robots
            .iter()
            .map(|r| {
                r.desired
                    .iter()
                    .flatten()
                    .copied()
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .collect()
            })
            .collect(),
    )
}

/// The links drawn: the run's `setup.links` (the map's `FormationMap::links`), else a
/// chain `1–2, …, (n−1)–n`; only pairs of two different robots that exist.
fn links_drawn(info: &RunInfo, n: usize) -> Vec<[usize; 2]> {
    let valid = |[a, b]: &[usize; 2]| a != b && (1..=n).contains(a) && (1..=n).contains(b);
    match &info.setup {
        Some(s) => s.links.iter().copied().filter(valid).collect(),
        None => (1..n).map(|i| [i, i + 1]).collect(),
    }
}

fn title_suffix(info: &RunInfo) -> String {
    let mut s = String::new();
    if !info.scenario.is_empty() {
        s = format!(" — scenario \"{}\"", info.scenario);
    }
    if info.error.is_some() {
        s.push_str(" (run stopped early)");
    }
    s
}

/// Fig. 4: paths of h, desired paths, robots and links at intervals. Equal aspect.
pub(crate) fn trajectory<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &RunData,
    info: &RunInfo,
) -> R<Vec<PanelInfo>> {
    root.fill(&WHITE).map_err(de)?;
    let title = format!("Paths of the robots' points h{}", title_suffix(info));
    let area = root.titled(&title, (FONT, 22)).map_err(de)?;
    let paths: Vec<Vec<(f64, f64)>> = data
        .robots
        .iter()
        .map(|r| r.x.iter().copied().zip(r.y.iter().copied()).collect())
        .collect();
    let desired = desired_paths(data);
    let obstacle_points = info
        .safety
        .as_ref()
        .map(|s| obstacle_extent(&s.obstacles))
        .unwrap_or_default();
    let all: Vec<(f64, f64)> = paths
        .iter()
        .chain(desired.iter().flatten())
        .flatten()
        .chain(&obstacle_points)
        .copied()
        .collect();
    let x = pad(
        extent(all.iter().map(|p| p.0)).ok_or("no finite positions")?,
        0.08,
    );
    let y = pad(
        extent(all.iter().map(|p| p.1)).ok_or("no finite positions")?,
        0.08,
    );
    let (mut chart, scale) = equal_aspect_chart(&area, x, y)?;

    let mut series = Vec::new();
    if let Some(s) = &info.safety {
        draw_obstacles(&mut chart, &s.obstacles, 0.0)?;
    }
    for (i, p) in paths.iter().enumerate() {
        let label = format!("robot {} path of h", i + 1);
        series.push(draw_line(&mut chart, label, color(i), 3, p)?);
    }
    if let Some(desired) = &desired {
        series.extend(draw_desired_paths(&mut chart, desired, (7, 7), 1)?);
    }

    // Robots at regular intervals: links, circles with heading, time labels.
    let duration = data.t[data.t.len() - 1] - data.t[0];
    let step = snapshot_step(duration.max(1e-9), 8);
    let rows = snapshot_rows(&data.t, step);
    let heading = 18.0 * scale; // 18 px long heading marks
    let links = links_drawn(info, data.robots.len());
    let pos = |i: usize, row: usize| (data.robots[i].x[row], data.robots[i].y[row]);
    let mut link_legend = false;
    for &row in &rows {
        for &l in &links {
            let s = chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![pos(l[0] - 1, row), pos(l[1] - 1, row)],
                    LINK.stroke_width(1),
                )))
                .map_err(de)?;
            if !link_legend {
                s.label("formation link").legend(line_legend(LINK, 1));
                link_legend = true;
            }
        }
    }
    for &row in &rows {
        for (i, r) in data.robots.iter().enumerate() {
            let c = color(i);
            let (px, py, psi) = (r.x[row], r.y[row], r.psi[row]);
            if let Some((centre, radius)) =
                info.safety.as_ref().and_then(|s| s.body(i, px, py, psi))
            {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        disc(centre, radius),
                        c.stroke_width(1),
                    )))
                    .map_err(de)?;
            }
            chart
                .draw_series([
                    Circle::new((px, py), 7, WHITE.filled()),
                    Circle::new((px, py), 7, c.stroke_width(2)),
                ])
                .map_err(de)?;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![
                        (px, py),
                        (px + heading * psi.cos(), py + heading * psi.sin()),
                    ],
                    BLACK.stroke_width(2),
                )))
                .map_err(de)?;
        }
        let t = data.t[row];
        let label = if step < 1.0 {
            format!("{t:.1} s")
        } else {
            format!("{t:.0} s")
        };
        let (lx, ly) = pos(0, row);
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((lx, ly)) + Text::new(label, (9, 9), (FONT, 14)),
            ))
            .map_err(de)?;
    }
    draw_legend(&mut chart, legend_corner(x, y, &all))?;
    let mut panel = panel_info(&chart, &title, x, y, series);
    panel.links = links;
    Ok(vec![panel])
}

/// Components grouped by unit: (unit, axis description, component indices).
fn groups(info: &RunInfo, m: usize) -> Vec<(String, String, Vec<usize>)> {
    let mut out: Vec<(String, String, Vec<usize>)> = Vec::new();
    for k in 0..m {
        let unit = info
            .states
            .get(k)
            .map_or("-".to_string(), |s| s.unit.clone());
        match out.iter_mut().find(|g| g.0 == unit) {
            Some(g) => g.2.push(k),
            None => {
                let what = match unit.as_str() {
                    "m" => "distance and position errors",
                    "rad" => "angle errors",
                    _ => "errors",
                };
                out.push((unit, what.to_string(), vec![k]));
            }
        }
    }
    out
}

fn state_name(info: &RunInfo, k: usize) -> String {
    info.states
        .get(k)
        .map_or(format!("z{}", k + 1), |s| s.name.clone())
}

/// Fig. 5: formation errors against time, by unit, with the settle time and bounds.
pub(crate) fn errors<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &RunData,
    info: &RunInfo,
) -> R<Vec<PanelInfo>> {
    root.fill(&WHITE).map_err(de)?;
    let title = format!("Formation errors z¹_d − z¹{}", title_suffix(info));
    let area = root.titled(&title, (FONT, 22)).map_err(de)?;
    let m = data.states.len();
    if m == 0 {
        return Err("the CSV has no formation states (z1, z1_des, …)".into());
    }
    let errs: Vec<Vec<f64>> = (0..m).map(|k| info.errors(data, k)).collect();
    let t = &data.t;
    let t_end = t[t.len() - 1];
    let settle = info.settle_time.filter(|s| *s < t_end && *s >= t[0]);
    let groups = groups(info, m);
    let cols = if settle.is_some() { 2 } else { 1 };
    let cells = area.split_evenly((groups.len(), cols));
    let mut panels = Vec::new();
    for (g, (unit, what, ks)) in groups.iter().enumerate() {
        let bound = ks
            .iter()
            .filter_map(|&k| info.states.get(k).and_then(|s| s.bound))
            .fold(None, |acc: Option<f64>, b| {
                Some(acc.map_or(b, |a| a.max(b)))
            });
        for col in 0..cols {
            let zoom = col == 1;
            let start = if zoom { settle.unwrap_or(t[0]) } else { t[0] };
            let first = t.partition_point(|&v| v < start - 1e-9);
            let pts: Vec<Vec<(f64, f64)>> = ks
                .iter()
                .map(|&k| {
                    t[first..]
                        .iter()
                        .copied()
                        .zip(errs[k][first..].iter().copied())
                        .collect()
                })
                .collect();
            let data_y = extent(pts.iter().flatten().map(|p| p.1)).unwrap_or((-1.0, 1.0));
            let y = if zoom {
                let a = data_y.0.abs().max(data_y.1.abs()) * 1.15;
                let a = bound.map_or(a, |b| a.max(1.6 * b));
                let a = if a > 0.0 { a } else { 1.0 };
                (-a, a)
            } else {
                let with_bound =
                    bound.map_or(data_y, |b| merge(Some(data_y), Some((-b, b))).unwrap());
                pad(with_bound, 0.06)
            };
            let x = (start, t_end);
            let caption = if zoom {
                format!("{what} after the settle time [{unit}]")
            } else {
                format!("{what} [{unit}]")
            };
            let mut chart = time_chart(
                &cells[g * cols + col],
                &caption,
                x,
                y,
                &format!("z_des − z [{unit}]"),
            )?;
            if let Some(b) = bound {
                let style = BOUND.stroke_width(2);
                for (j, v) in [b, -b].into_iter().enumerate() {
                    let s = chart
                        .draw_series(DashedLineSeries::new([(x.0, v), (x.1, v)], 8, 5, style))
                        .map_err(de)?;
                    if j == 0 {
                        s.label(format!("bound ±{} {unit}", formation_core::io::Num(b)))
                            .legend(line_legend(BOUND, 2));
                    }
                }
            }
            if let (Some(s), false) = (settle, zoom) {
                chart
                    .draw_series(DashedLineSeries::new(
                        [(s, y.0), (s, y.1)],
                        8,
                        5,
                        BLACK.stroke_width(1),
                    ))
                    .map_err(de)?
                    .label(format!("settle time {} s", formation_core::io::Num(s)))
                    .legend(line_legend(BLACK, 1));
            }
            let mut infos = Vec::new();
            for (&k, p) in ks.iter().zip(&pts) {
                infos.push(draw_line(&mut chart, state_name(info, k), color(k), 2, p)?);
            }
            let all: Vec<(f64, f64)> = pts.iter().flatten().copied().collect();
            draw_legend(&mut chart, legend_corner(x, y, &all))?;
            panels.push(panel_info(&chart, &caption, x, y, infos));
        }
    }
    Ok(panels)
}

/// Intervals `[t_k, t_{k+1})` where `flag(k)`, merged.
fn intervals(t: &[f64], flag: impl Fn(usize) -> bool) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for k in 0..t.len() {
        if !flag(k) {
            continue;
        }
        let end = if k + 1 < t.len() { t[k + 1] } else { t[k] };
        match out.last_mut() {
            Some(last) if (last.1 - t[k]).abs() < 1e-12 => last.1 = end,
            _ => out.push((t[k], end)),
        }
    }
    out
}

/// Commands u_ref, ω_ref per robot (held over each period), limits, saturated intervals.
pub(crate) fn commands<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &RunData,
    info: &RunInfo,
) -> R<Vec<PanelInfo>> {
    root.fill(&WHITE).map_err(de)?;
    let title = format!("Velocity commands{}", title_suffix(info));
    let area = root.titled(&title, (FONT, 22)).map_err(de)?;
    let cells = area.split_evenly((2, 1));
    let t = &data.t;
    let x = (t[0], t[t.len() - 1]);
    let mut panels = Vec::new();
    for (p, (name, unit, desc)) in [("u_ref", "m/s", "forward"), ("w_ref", "rad/s", "angular")]
        .into_iter()
        .enumerate()
    {
        let values = |i: usize| {
            let r = &data.robots[i];
            if p == 0 { &r.u_ref } else { &r.w_ref }
        };
        let limit = |i: usize| {
            info.setup
                .as_ref()
                .and_then(|s| s.robots.get(i))
                .and_then(|r| if p == 0 { r.u_max } else { r.w_max })
        };
        let n = data.robots.len();
        // held commands: a step per period (zero-order hold)
        let steps: Vec<Vec<(f64, f64)>> = (0..n)
            .map(|i| {
                let v = values(i);
                let mut pts = Vec::with_capacity(2 * t.len());
                for k in 0..t.len() {
                    pts.push((t[k], v[k]));
                    if k + 1 < t.len() {
                        pts.push((t[k + 1], v[k]));
                    }
                }
                pts
            })
            .collect();
        let limits: Vec<f64> = (0..n).filter_map(limit).collect();
        let data_y = extent(steps.iter().flatten().map(|q| q.1)).unwrap_or((-1.0, 1.0));
        let lim_y = extent(limits.iter().flat_map(|l| [-l, *l]));
        let y = pad(merge(Some(data_y), lim_y).unwrap(), 0.08);
        let caption = format!("{desc} velocity command {name} [{unit}]");
        let mut chart = time_chart(&cells[p], &caption, x, y, &format!("{name} [{unit}]"))?;
        // saturated intervals: the CSV's flags if it has them, else command at its limit
        for i in 0..n {
            let r = &data.robots[i];
            let lim = limit(i);
            let v = values(i);
            let spans = match &r.saturated {
                Some(flags) => intervals(t, |k| flags[k]),
                None => match lim {
                    Some(l) => intervals(t, |k| v[k].abs() >= l * (1.0 - 1e-9)),
                    None => Vec::new(),
                },
            };
            if spans.is_empty() {
                continue;
            }
            let c = color(i);
            chart
                .draw_series(
                    spans
                        .iter()
                        .map(|&(a, b)| Rectangle::new([(a, y.0), (b, y.1)], c.mix(0.18).filled())),
                )
                .map_err(de)?
                .label(format!("robot {} saturated", i + 1))
                .legend(move |(lx, ly)| {
                    Rectangle::new([(lx, ly - 6), (lx + 22, ly + 6)], c.mix(0.25).filled())
                });
        }
        let mut drawn: Vec<f64> = Vec::new();
        for l in limits {
            if drawn.iter().any(|d| (d - l).abs() < 1e-12) {
                continue;
            }
            drawn.push(l);
            let style = BOUND.stroke_width(2);
            for (j, v) in [l, -l].into_iter().enumerate() {
                let s = chart
                    .draw_series(DashedLineSeries::new([(x.0, v), (x.1, v)], 8, 5, style))
                    .map_err(de)?;
                if j == 0 {
                    s.label(format!("limit ±{} {unit}", formation_core::io::Num(l)))
                        .legend(line_legend(BOUND, 2));
                }
            }
        }
        let mut infos = Vec::new();
        for (i, pts) in steps.iter().enumerate() {
            let label = format!("robot {} {name}", i + 1);
            infos.push(draw_line(&mut chart, label, color(i), 2, pts)?);
        }
        let all: Vec<(f64, f64)> = steps.iter().flatten().copied().collect();
        draw_legend(&mut chart, legend_corner(x, y, &all))?;
        panels.push(panel_info(&chart, &caption, x, y, infos));
    }
    Ok(panels)
}

/// Each robot's desired path `φ₁⁻¹(z¹_d)` (28), dashed (`dash` = drawn, gap in px) in the
/// dark shade of its colour, `width` px, with its legend entry; returns what each shows
/// (robots without a desired path are skipped).
pub(super) fn draw_desired_paths<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    desired: &[Vec<(f64, f64)>],
    dash: (u32, u32),
    width: u32,
) -> R<Vec<SeriesInfo>> {
    let mut infos = Vec::new();
    for (i, p) in desired.iter().enumerate() {
        if p.is_empty() {
            continue;
        }
        let c = dark(color(i));
        let label = format!("robot {} desired, φ₁⁻¹(z¹_d)", i + 1);
        chart
            .draw_series(DashedLineSeries::new(
                p.iter().copied(),
                dash.0,
                dash.1,
                c.stroke_width(width),
            ))
            .map_err(de)?
            .label(label.clone())
            .legend(line_legend(c, width));
        infos.push(series_info(label, c, p));
    }
    Ok(infos)
}

/// Fill of the obstacles.
pub(super) const OBSTACLE: RGBColor = RGBColor(160, 160, 160);

/// The outline of a disc of `radius` about `centre` (48 points, closed), in data units.
pub(super) fn disc(centre: (f64, f64), radius: f64) -> Vec<(f64, f64)> {
    (0..=48)
        .map(|k| {
            let a = std::f64::consts::TAU * f64::from(k) / 48.0;
            (centre.0 + radius * a.cos(), centre.1 + radius * a.sin())
        })
        .collect()
}

/// Points that the obstacles' drawing covers (for the chart's extent).
pub(super) fn obstacle_extent(obstacles: &[formation_core::safety::Obstacle]) -> Vec<(f64, f64)> {
    use formation_core::safety::Obstacle;
    let mut out = Vec::new();
    for o in obstacles {
        match *o {
            Obstacle::Circle { center, radius, .. } => {
                out.push((center[0] - radius, center[1] - radius));
                out.push((center[0] + radius, center[1] + radius));
            }
            Obstacle::Segment { start, end } => {
                out.push((start[0], start[1]));
                out.push((end[0], end[1]));
            }
            _ => {}
        }
    }
    out
}

/// Draws the obstacles at time `t` \[s\] (a moving disc advanced to it): discs filled
/// grey, walls as thick dark lines; one legend entry.
pub(super) fn draw_obstacles<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    obstacles: &[formation_core::safety::Obstacle],
    t: f64,
) -> R<()> {
    use formation_core::safety::Obstacle;
    let mut legend = false;
    for o in obstacles {
        let s = match o.at(t) {
            Obstacle::Circle { center, radius, .. } => chart
                .draw_series(std::iter::once(Polygon::new(
                    disc((center[0], center[1]), radius),
                    OBSTACLE.filled(),
                )))
                .map_err(de)?,
            Obstacle::Segment { start, end } => chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(start[0], start[1]), (end[0], end[1])],
                    RGBColor(60, 60, 60).stroke_width(4),
                )))
                .map_err(de)?,
            _ => continue,
        };
        if !legend {
            s.label("obstacle")
                .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], OBSTACLE.filled()));
            legend = true;
        }
    }
    Ok(())
}

/// A time-series panel over `x` (time [s]) and `y`, with its caption, axis descriptions
/// and light mesh drawn (the error and command panels).
fn time_chart<'a, DB: DrawingBackend + 'a>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x: (f64, f64),
    y: (f64, f64),
    y_desc: &str,
) -> R<Chart<'a, DB>> {
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN)
        .caption(caption, (FONT, 17))
        .x_label_area_size(X_LABEL)
        .y_label_area_size(Y_LABEL)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .light_line_style(RGBColor(242, 242, 242))
        .draw()
        .map_err(de)?;
    Ok(chart)
}

/// An x–y chart in metres with equal aspect (one metre is as many pixels along x as
/// along y) covering at least the ranges `x` and `y`, its mesh drawn; with the scale in
/// metres per pixel.
pub(super) fn equal_aspect_chart<'a, DB: DrawingBackend + 'a>(
    area: &'a DrawingArea<DB, Shift>,
    x: (f64, f64),
    y: (f64, f64),
) -> Result<(Chart<'a, DB>, f64), String> {
    let (w, h) = area.dim_in_pixel();
    let pw = f64::from(w.saturating_sub(2 * MARGIN + Y_LABEL).max(1));
    let ph = f64::from(h.saturating_sub(2 * MARGIN + X_LABEL).max(1));
    let scale = ((x.1 - x.0) / pw).max((y.1 - y.0) / ph);
    let (cx, cy) = (0.5 * (x.0 + x.1), 0.5 * (y.0 + y.1));
    let x = (cx - 0.5 * scale * pw, cx + 0.5 * scale * pw);
    let y = (cy - 0.5 * scale * ph, cy + 0.5 * scale * ph);
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN)
        .x_label_area_size(X_LABEL)
        .y_label_area_size(Y_LABEL)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(RGBColor(242, 242, 242))
        .draw()
        .map_err(de)?;
    Ok((chart, scale))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshots_at_round_intervals() {
        assert_eq!(snapshot_step(30.0, 8), 5.0);
        assert_eq!(snapshot_step(10.0, 8), 2.0);
        assert_eq!(snapshot_step(100.0, 8), 20.0);
        assert_eq!(snapshot_step(3.0, 8), 0.5);
        let t: Vec<f64> = (0..=300).map(|k| k as f64 * 0.1).collect();
        let rows = snapshot_rows(&t, 5.0);
        assert_eq!(rows, vec![0, 50, 100, 150, 200, 250, 300]);
    }

    #[test]
    fn saturated_intervals_merge_and_hold_over_the_period() {
        let t = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5];
        let flags = [false, true, true, false, true, true];
        let spans = intervals(&t, |k| flags[k]);
        assert_eq!(spans, vec![(0.1, 0.3), (0.4, 0.5)]);
    }

    #[test]
    fn equal_aspect_and_padding_helpers() {
        assert_eq!(pad((0.0, 10.0), 0.1), (-1.0, 11.0));
        let (lo, hi) = pad((2.0, 2.0), 0.1);
        assert!(lo < 2.0 && hi > 2.0);
        assert_eq!(extent([3.0, f64::NAN, -1.0, 2.0]), Some((-1.0, 3.0)));
        assert_eq!(hex(RGBColor(31, 119, 180)), "#1F77B4");
        assert_ne!(hex(dark(color(0))), hex(color(0)));
    }
}
