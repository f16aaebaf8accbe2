//! `replay.gif`: an animated replay of a run (robots, their bodies and headings, the
//! formation's links, the obstacles, the paths so far), small enough for a README:
//! [`REPLAY_SIZE`] pixels, at most [`REPLAY_FRAMES`] frames of [`FRAME_DELAY_MS`] each,
//! looping. Drawn from the run's files like the other pictures, and encoded with one
//! global palette of [`PALETTE_SIZE`] colours and, after the first frame, only what
//! changed (see [`replay`]): about 90 KB for `scenarios/swap.ron`.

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

/// Entries of `replay.gif`'s one global palette (a power of two: its pixels are coded with
/// `log2` of it bits): index 0 is transparent (a pixel that the frame leaves as the frame
/// before showed it), the others the colours drawn most often.
pub const PALETTE_SIZE: usize = 128;

/// The frames drawn into one shared palette: every colour counted over all the frames, the
/// `PALETTE_SIZE − 1` most frequent kept exactly (the drawn colours: background, mesh,
/// bodies, trails, links, headings, obstacles), every other one (the font's anti-aliased
/// edges) mapped to its nearest kept colour.
struct Palette {
    colours: Vec<[u8; 3]>,
    index: std::collections::HashMap<[u8; 3], u8>,
}

impl Palette {
    fn of(frames: &[Vec<u8>]) -> Self {
        let mut count: std::collections::HashMap<[u8; 3], usize> = std::collections::HashMap::new();
        for f in frames {
            for p in f.chunks_exact(3) {
                *count.entry([p[0], p[1], p[2]]).or_default() += 1;
            }
        }
        let mut by_use: Vec<([u8; 3], usize)> = count.iter().map(|(c, n)| (*c, *n)).collect();
        // most used first, ties by colour: the same frames give the same file
        by_use.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let colours: Vec<[u8; 3]> = by_use
            .iter()
            .take(PALETTE_SIZE - 1)
            .map(|(c, _)| *c)
            .collect();
        let nearest = |c: [u8; 3]| -> u8 {
            let d = |k: &[u8; 3]| {
                (0..3)
                    .map(|i| (i32::from(c[i]) - i32::from(k[i])).pow(2))
                    .sum::<i32>()
            };
            let k = (0..colours.len())
                .min_by_key(|&k| d(&colours[k]))
                .unwrap_or(0);
            // palette index k + 1 (0 is transparent); at most PALETTE_SIZE - 1 < 256
            (k + 1) as u8
        };
        let index = count.keys().map(|&c| (c, nearest(c))).collect();
        Self { colours, index }
    }

    /// `[r, g, b, …]` of the global palette: transparent (white), then the colours.
    fn rgb(&self) -> Vec<u8> {
        let mut out = vec![255u8; 3 * PALETTE_SIZE];
        for (k, c) in self.colours.iter().enumerate() {
            out[3 * (k + 1)..3 * (k + 2)].copy_from_slice(c);
        }
        out
    }

    /// The palette index of each pixel of an RGB frame.
    fn indices(&self, rgb: &[u8]) -> Vec<u8> {
        rgb.chunks_exact(3)
            .map(|p| self.index.get(&[p[0], p[1], p[2]]).copied().unwrap_or(1))
            .collect()
    }
}

/// The smallest rectangle `(left, top, width, height)` holding every pixel in which
/// `next` differs from `prev` (frames of `w` pixels per row), None when none does.
fn changed_rect(prev: &[u8], next: &[u8], w: usize) -> Option<(usize, usize, usize, usize)> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (k, (a, b)) in prev.iter().zip(next).enumerate() {
        if a != b {
            let (x, y) = (k % w, k / w);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    (x0 != usize::MAX).then(|| (x0, y0, x1 - x0 + 1, y1 - y0 + 1))
}

/// A range `(low, high)` \[m\].
type Range = (f64, f64);

/// The replay's x and y ranges \[m\]: every position, the obstacles and the bodies' reach,
/// padded by 5 %.
fn view(data: &RunData, info: &RunInfo) -> Result<(Range, Range), String> {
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
        extent(points.iter().map(|p| p.0)).ok_or_else(|| "no finite positions".to_string())?,
        0.05,
    );
    let y = pad(
        extent(points.iter().map(|p| p.1)).ok_or_else(|| "no finite positions".to_string())?,
        0.05,
    );
    Ok((x, y))
}

/// Writes `replay.gif` of `data` to `path` (drawn in memory, written whole under a
/// temporary name and renamed into place).
///
/// # Encoding
/// One global palette of [`PALETTE_SIZE`] entries for every frame (the most frequent colours:
/// drawn colours exactly), and after the first frame only the rectangle that changed,
/// with the pixels in it that did not change left transparent (disposal "keep"): the
/// still background, mesh and obstacles are written once, so the file grows with what
/// moves (robots, trails, the time).
///
/// # Errors
/// Drawing, encoding or writing failed.
pub fn replay(data: &RunData, info: &RunInfo, path: &Path) -> Result<(), PlotError> {
    let fail = |message: String| PlotError::Draw {
        file: path.display().to_string(),
        message,
    };
    let (x, y) = view(data, info).map_err(fail)?;
    let (w, h) = REPLAY_SIZE;
    let mut frames: Vec<Vec<u8>> = Vec::new();
    for row in frame_rows(data.t.len(), REPLAY_FRAMES) {
        let mut pixels = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut pixels, REPLAY_SIZE).into_drawing_area();
            frame(&root, data, info, x, y, row).map_err(fail)?;
            root.present().map_err(de).map_err(fail)?;
        }
        frames.push(pixels);
    }
    let encoded = encode(&frames, REPLAY_SIZE).map_err(fail)?;
    formation_core::io::write_atomic(path, &encoded).map_err(|source| PlotError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The GIF of the RGB `frames` of `size` pixels (see [`replay`]'s "Encoding").
fn encode(frames: &[Vec<u8>], size: (u32, u32)) -> Result<Vec<u8>, String> {
    let (w, h) = (size.0 as usize, size.1 as usize);
    let (gw, gh) = (
        u16::try_from(size.0).map_err(de)?,
        u16::try_from(size.1).map_err(de)?,
    );
    let palette = Palette::of(frames);
    let mut encoded = Vec::new();
    {
        let mut encoder = gif::Encoder::new(&mut encoded, gw, gh, &palette.rgb()).map_err(de)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(de)?;
        let delay = u16::try_from(FRAME_DELAY_MS / 10).map_err(de)?;
        let mut prev: Option<Vec<u8>> = None;
        for rgb in frames {
            let next = palette.indices(rgb);
            let (left, top, fw, fh, buffer) = match &prev {
                None => (0, 0, w, h, next.clone()),
                Some(p) => match changed_rect(p, &next, w) {
                    // a frame like the one before: one transparent pixel keeps its time
                    None => (0, 0, 1, 1, vec![0]),
                    Some((x0, y0, fw, fh)) => {
                        let mut buf = Vec::with_capacity(fw * fh);
                        for yy in y0..y0 + fh {
                            for xx in x0..x0 + fw {
                                let k = yy * w + xx;
                                buf.push(if p[k] == next[k] { 0 } else { next[k] });
                            }
                        }
                        (x0, y0, fw, fh, buf)
                    }
                },
            };
            let frame = gif::Frame {
                delay,
                dispose: gif::DisposalMethod::Keep,
                transparent: Some(0),
                left: u16::try_from(left).map_err(de)?,
                top: u16::try_from(top).map_err(de)?,
                width: u16::try_from(fw).map_err(de)?,
                height: u16::try_from(fh).map_err(de)?,
                buffer: std::borrow::Cow::Owned(buffer),
                ..gif::Frame::default()
            };
            encoder.write_frame(&frame).map_err(de)?;
            prev = Some(next);
        }
    }
    Ok(encoded)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::AnimationDecoder;

    #[test]
    fn changed_rect_bounds_every_difference() {
        let prev = vec![0u8; 20];
        let mut next = prev.clone();
        assert_eq!(changed_rect(&prev, &next, 5), None);
        next[5 + 1] = 3; // (1, 1)
        next[3 * 5 + 3] = 2; // (3, 3)
        assert_eq!(changed_rect(&prev, &next, 5), Some((1, 1, 3, 3)));
    }

    /// swap.ron's run, its replay written and decoded by the `image` crate (which composes
    /// each frame over the ones before, as a viewer does).
    fn swap_replay(tag: &str) -> (RunData, RunInfo, Vec<u8>, Vec<image::RgbaImage>) {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/swap.ron");
        let dir =
            std::env::temp_dir().join(format!("formation-replay-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let sc = formation_scenario::Scenario::load(&file).unwrap();
        formation_scenario::run_scenario(&sc, Some(&dir)).unwrap();
        let data = RunData::read(&dir.join("trajectory.csv")).unwrap();
        let info = RunInfo::read(&dir.join("summary.json")).unwrap();
        let gif_path = dir.join("replay.gif");
        crate::register_fonts().unwrap();
        replay(&data, &info, &gif_path).unwrap();
        let bytes = std::fs::read(&gif_path).unwrap();
        let decoder =
            image::codecs::gif::GifDecoder::new(std::io::Cursor::new(bytes.clone())).unwrap();
        let frames = decoder
            .into_frames()
            .map(|f| f.unwrap().into_buffer())
            .collect();
        std::fs::remove_dir_all(&dir).unwrap();
        (data, info, bytes, frames)
    }

    /// The frame of `row` drawn directly, RGB.
    fn drawn(data: &RunData, info: &RunInfo, row: usize) -> Vec<u8> {
        let (x, y) = view(data, info).unwrap();
        let (w, h) = REPLAY_SIZE;
        let mut pixels = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut pixels, REPLAY_SIZE).into_drawing_area();
            frame(&root, data, info, x, y, row).unwrap();
            root.present().unwrap();
        }
        pixels
    }

    #[test]
    fn the_swaps_replay_is_small_and_shows_each_frame_as_drawn() {
        let (data, info, bytes, frames) = swap_replay("frames");
        assert!(bytes.len() < 300_000, "{} bytes", bytes.len());
        let rows = frame_rows(data.t.len(), REPLAY_FRAMES);
        assert_eq!(frames.len(), rows.len());
        let (w, h) = REPLAY_SIZE;
        let all: Vec<Vec<u8>> = rows.iter().map(|&r| drawn(&data, &info, r)).collect();
        let palette = Palette::of(&all);
        for (k, (got, want)) in frames.iter().zip(&all).enumerate() {
            assert_eq!(got.dimensions(), (w, h));
            let (mut exact, mut kept) = (0usize, 0usize);
            for (p, q) in got.pixels().zip(want.chunks_exact(3)) {
                let q = [q[0], q[1], q[2]];
                assert_eq!(p.0[3], 255, "frame {k}: a see-through pixel");
                if palette.colours.contains(&q) {
                    // a colour of the palette comes back exactly, through the differences
                    assert_eq!([p.0[0], p.0[1], p.0[2]], q, "frame {k}");
                    kept += 1;
                }
                exact += usize::from([p.0[0], p.0[1], p.0[2]] == q);
            }
            let n = (w * h) as usize;
            // the rest (the font's and lines' anti-aliased edges) are their nearest palette
            // colour: a few are far from it
            let far = got
                .pixels()
                .zip(want.chunks_exact(3))
                .filter(|(p, q)| (0..3).any(|c| p.0[c].abs_diff(q[c]) > 32))
                .count();
            assert!(
                kept == exact && exact * 100 >= 98 * n && far * 1000 <= n,
                "frame {k}: {exact} of {n} exact, {kept} of the palette, {far} far"
            );
        }
    }

    #[test]
    fn each_body_is_drawn_in_its_colour_where_the_robot_is() {
        let (data, info, _, frames) = swap_replay("bodies");
        let (x, y) = view(&data, &info).unwrap();
        let (w, h) = REPLAY_SIZE;
        let mut scratch = vec![0u8; w as usize * h as usize * 3];
        let root = BitMapBackend::with_buffer(&mut scratch, REPLAY_SIZE).into_drawing_area();
        let (chart, _) = equal_aspect_chart(&root, x, y).unwrap();
        let safety = info.safety.as_ref().unwrap();
        let last = data.t.len() - 1;
        let frame = frames.last().unwrap();
        for (i, r) in data.robots.iter().enumerate() {
            let psi = r.psi[last];
            let (centre, radius) = safety.body(i, r.x[last], r.y[last], psi).unwrap();
            // half a radius behind the centre: inside the disc, off the heading line
            let at = (
                centre.0 - 0.5 * radius * psi.cos(),
                centre.1 - 0.5 * radius * psi.sin(),
            );
            let (px, py) = chart.backend_coord(&at);
            let p = frame.get_pixel(px as u32, py as u32).0;
            let fill = light(color(i), 0.3);
            assert_eq!(
                [p[0], p[1], p[2]],
                [fill.0, fill.1, fill.2],
                "robot {}",
                i + 1
            );
            // and its colour is not there in the first frame (the robots moved)
            let p0 = frames[0].get_pixel(px as u32, py as u32).0;
            assert_ne!(
                [p0[0], p0[1], p0[2]],
                [fill.0, fill.1, fill.2],
                "robot {}",
                i + 1
            );
        }
        // the obstacle-free swap's background is white in a corner
        assert_eq!(frame.get_pixel(w - 2, h - 2).0, [255, 255, 255, 255]);
    }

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
