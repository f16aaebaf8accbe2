//! `replay.gif`: an animated replay of a run (robots, their bodies and headings, the
//! formation's links, the obstacles, the paths so far), small enough for a README:
//! [`REPLAY_SIZE`] pixels, at most [`REPLAY_FRAMES`] frames of [`FRAME_DELAY_MS`] each,
//! looping. Drawn from the run's files like the other pictures.

use super::data::{RunData, RunInfo};
use super::figures::{
    color, de, disc, draw_obstacles, equal_aspect_chart, extent, obstacle_extent, pad,
};
use super::{FONT, PlotError};
use plotters::prelude::*;
use std::path::Path;

/// Size of `replay.gif` \[px\].
pub const REPLAY_SIZE: (u32, u32) = (400, 320);
/// The most frames of `replay.gif` (evenly spaced over the run, the last row included).
pub const REPLAY_FRAMES: usize = 45;
/// Time each frame is shown \[ms\].
pub const FRAME_DELAY_MS: u32 = 120;

/// `c` blended with white (`share` of `c`), opaque: few distinct colours keep the GIF's
/// palette exact and the file small.
fn light(c: RGBColor, share: f64) -> RGBColor {
    let m = |v: u8| (255.0 - share * (255.0 - f64::from(v))).round() as u8;
    RGBColor(m(c.0), m(c.1), m(c.2))
}

/// The rows shown: at most `frames`, evenly spaced, first and last included.
fn frame_rows(rows: usize, frames: usize) -> Vec<usize> {
    if rows <= frames {
        return (0..rows).collect();
    }
    (0..frames)
        .map(|k| (k * (rows - 1) + (frames - 1) / 2) / (frames - 1))
        .collect()
}

/// One frame at `row` into `root`.
fn frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    data: &RunData,
    info: &RunInfo,
    x: (f64, f64),
    y: (f64, f64),
    row: usize,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(de)?;
    let (mut chart, scale) = equal_aspect_chart(root, x, y)?;
    let t = data.t[row];
    if let Some(s) = &info.safety {
        draw_obstacles(&mut chart, &s.obstacles, t)?;
    }
    let n = data.robots.len();
    let pos = |i: usize| (data.robots[i].x[row], data.robots[i].y[row]);
    let links: Vec<[usize; 2]> = match &info.setup {
        Some(s) => s.links.clone(),
        None => (1..n).map(|i| [i, i + 1]).collect(),
    };
    for [a, b] in links {
        if a != b && (1..=n).contains(&a) && (1..=n).contains(&b) {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![pos(a - 1), pos(b - 1)],
                    RGBColor(150, 150, 150).stroke_width(1),
                )))
                .map_err(de)?;
        }
    }
    for (i, r) in data.robots.iter().enumerate() {
        let c = color(i);
        let trail: Vec<(f64, f64)> = (0..=row).map(|k| (r.x[k], r.y[k])).collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                trail,
                light(c, 0.5).stroke_width(1),
            )))
            .map_err(de)?;
        let (px, py, psi) = (r.x[row], r.y[row], r.psi[row]);
        let (centre, radius) = info
            .safety
            .as_ref()
            .and_then(|s| s.body(i, px, py, psi))
            .unwrap_or(((px, py), 5.0 * scale));
        chart
            .draw_series(std::iter::once(Polygon::new(
                disc(centre, radius),
                light(c, 0.3).filled(),
            )))
            .map_err(de)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                disc(centre, radius),
                c.stroke_width(1),
            )))
            .map_err(de)?;
        let heading = radius.max(8.0 * scale);
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![
                    centre,
                    (
                        centre.0 + heading * psi.cos(),
                        centre.1 + heading * psi.sin(),
                    ),
                ],
                BLACK.stroke_width(1),
            )))
            .map_err(de)?;
    }
    root.draw_text(
        &format!("t = {t:.1} s"),
        &(FONT, 15).into_text_style(root),
        (90, 16),
    )
    .map_err(de)?;
    Ok(())
}

/// Writes `replay.gif` of `data` to `path` (drawn in memory, written whole under a
/// temporary name and renamed into place).
///
/// # Errors
/// Drawing, encoding or writing failed.
pub fn replay(data: &RunData, info: &RunInfo, path: &Path) -> Result<(), PlotError> {
    use image::codecs::gif::{GifEncoder, Repeat};
    use image::{Delay, Frame, RgbaImage};
    let fail = |message: String| PlotError::Draw {
        file: path.display().to_string(),
        message,
    };
    let mut points: Vec<(f64, f64)> = data
        .robots
        .iter()
        .flat_map(|r| r.x.iter().copied().zip(r.y.iter().copied()))
        .collect();
    if let Some(s) = &info.safety {
        points.extend(obstacle_extent(&s.obstacles));
        let reach = s
            .body_radii
            .iter()
            .zip(s.body_offsets.iter().chain(std::iter::repeat(&0.0)))
            .map(|(r, a)| r + a.abs())
            .fold(0.0, f64::max);
        let (lo, hi) = (
            extent(points.iter().map(|p| p.0)),
            extent(points.iter().map(|p| p.1)),
        );
        if let (Some(lo), Some(hi)) = (lo, hi) {
            points.push((lo.0 - reach, hi.0 - reach));
            points.push((lo.1 + reach, hi.1 + reach));
        }
    }
    let x = pad(
        extent(points.iter().map(|p| p.0)).ok_or_else(|| fail("no finite positions".into()))?,
        0.05,
    );
    let y = pad(
        extent(points.iter().map(|p| p.1)).ok_or_else(|| fail("no finite positions".into()))?,
        0.05,
    );
    let (w, h) = REPLAY_SIZE;
    let mut encoded = Vec::new();
    {
        let mut encoder = GifEncoder::new_with_speed(&mut encoded, 30);
        encoder
            .set_repeat(Repeat::Infinite)
            .map_err(de)
            .map_err(fail)?;
        let mut pixels = vec![0u8; w as usize * h as usize * 3];
        for row in frame_rows(data.t.len(), REPLAY_FRAMES) {
            {
                let root = BitMapBackend::with_buffer(&mut pixels, REPLAY_SIZE).into_drawing_area();
                frame(&root, data, info, x, y, row).map_err(fail)?;
                root.present().map_err(de).map_err(fail)?;
            }
            let rgba = RgbaImage::from_fn(w, h, |px, py| {
                let k = 3 * (py as usize * w as usize + px as usize);
                image::Rgba([pixels[k], pixels[k + 1], pixels[k + 2], 255])
            });
            let delay = Delay::from_numer_denom_ms(FRAME_DELAY_MS, 1);
            encoder
                .encode_frame(Frame::from_parts(rgba, 0, 0, delay))
                .map_err(de)
                .map_err(fail)?;
        }
    }
    formation_core::io::write_atomic(path, &encoded).map_err(|source| PlotError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::frame_rows;

    #[test]
    fn frames_are_evenly_spaced_with_both_ends() {
        assert_eq!(frame_rows(3, 60), vec![0, 1, 2]);
        let r = frame_rows(901, 60);
        assert_eq!(r.len(), 60);
        assert_eq!((r[0], r[59]), (0, 900));
        assert!(r.windows(2).all(|w| w[1] > w[0]));
        assert_eq!(frame_rows(901, 45).len(), 45);
    }
}
