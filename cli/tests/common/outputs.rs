//! Readers of what the binary writes, written independently of the library: image
//! headers, SVG documents and polylines, and `trajectory.csv`.

use std::path::Path;

/// Width and height from a PNG's IHDR chunk, after checking the signature.
pub fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert!(b.len() > 33, "{} is too short for a PNG", path.display());
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{}: not a PNG",
        path.display()
    );
    assert_eq!(
        &b[12..16],
        b"IHDR",
        "{}: first chunk is not IHDR",
        path.display()
    );
    let w = u32::from_be_bytes(b[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(b[20..24].try_into().unwrap());
    assert_eq!(
        &b[b.len() - 8..b.len() - 4],
        b"IEND",
        "{}: no IEND",
        path.display()
    );
    (w, h)
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let i = tag.find(&key)? + key.len();
    let j = tag[i..].find('"')?;
    Some(&tag[i..i + j])
}

/// Width and height of an SVG document, after checking that it is one `<svg>` element
/// with balanced tags.
pub fn svg_size(path: &Path) -> (u32, u32) {
    let s = std::fs::read_to_string(path).unwrap();
    let start = s.find("<svg").expect("an <svg> element");
    assert!(
        s.trim_end().ends_with("</svg>"),
        "{}: unterminated",
        path.display()
    );
    let tag = &s[start..start + s[start..].find('>').unwrap()];
    assert!(tag.contains("xmlns=\"http://www.w3.org/2000/svg\""));
    let w = attr(tag, "width").unwrap().parse().unwrap();
    let h = attr(tag, "height").unwrap().parse().unwrap();
    // well-formed nesting: every opening tag is closed by the matching closing tag
    let mut stack: Vec<&str> = Vec::new();
    let mut rest = &s[start..];
    while let Some(i) = rest.find('<') {
        let end = rest[i..].find('>').expect("unterminated tag") + i;
        let tag = &rest[i + 1..end];
        if let Some(name) = tag.strip_prefix('/') {
            assert_eq!(
                stack.pop(),
                Some(name.trim()),
                "{}: mismatched </{name}>",
                path.display()
            );
        } else if !tag.ends_with('/') && !tag.starts_with('?') && !tag.starts_with('!') {
            stack.push(tag.split_whitespace().next().unwrap());
        }
        rest = &rest[end + 1..];
    }
    assert!(stack.is_empty(), "{}: unclosed {stack:?}", path.display());
    (w, h)
}

/// `dir/NAME.svg` and `dir/NAME.png` are well formed and `size` pixels, and the PNG has
/// something drawn (more than 20 kB).
#[track_caller]
pub fn check_image(dir: &Path, name: &str, size: (u32, u32)) {
    assert_eq!(
        svg_size(&dir.join(format!("{name}.svg"))),
        size,
        "{name}.svg"
    );
    assert_eq!(
        png_size(&dir.join(format!("{name}.png"))),
        size,
        "{name}.png"
    );
    let len = std::fs::metadata(dir.join(format!("{name}.png")))
        .unwrap()
        .len();
    assert!(
        len > 20_000,
        "{name}.png is only {len} bytes: nothing drawn?"
    );
}

/// Every `<polyline>` of an SVG: (stroke colour, points in pixels).
pub fn polylines(path: &Path) -> Vec<(String, Vec<(f64, f64)>)> {
    let s = std::fs::read_to_string(path).unwrap();
    s.match_indices("<polyline")
        .map(|(i, _)| {
            let tag = &s[i..i + s[i..].find("/>").unwrap()];
            let stroke = attr(tag, "stroke").unwrap_or("").to_string();
            let pts = attr(tag, "points")
                .unwrap_or("")
                .split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect();
            (stroke, pts)
        })
        .collect()
}

/// `trajectory.csv` read without the library: header and rows of numbers.
pub struct Csv {
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Csv {
    pub fn read(path: &Path) -> Self {
        let text = std::fs::read_to_string(path).unwrap();
        let mut lines = text.lines();
        let header = lines
            .next()
            .unwrap()
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .filter(|l| !l.trim().is_empty())
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        Csv { header, rows }
    }
    pub fn col(&self, name: &str) -> Vec<f64> {
        let i = self
            .header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"));
        self.rows.iter().map(|r| r[i]).collect()
    }
}

/// Smallest and largest value.
pub fn range(v: &[f64]) -> (f64, f64) {
    v.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        })
}

/// Wraps into (−π, π], written independently of the library.
pub fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut r = (a + std::f64::consts::PI) % two_pi;
    if r <= 0.0 {
        r += two_pi;
    }
    r - std::f64::consts::PI
}
