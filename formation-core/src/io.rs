//! Bounded reads and all-or-nothing writes for every file the project reads or writes.
//!
//! - [`read_text`] reads a text file of at most [`MAX_TEXT_BYTES`] bytes: a scenario, a
//!   robot file or a log can never grow memory without bound (`/dev/zero` given as a
//!   scenario is an error naming the limit, not an out-of-memory abort).
//! - [`AtomicFile`] writes an output under a temporary name in the same folder and renames
//!   it into place only when [`AtomicFile::commit`] is called, so a disk-full error, an
//!   interrupt or a crash never leaves a truncated file where a good one stood: either the
//!   previous file is intact, or the new one is complete. Dropping it uncommitted removes
//!   the temporary file.

use std::fs::File;
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// A number as messages and text files print it: the shortest decimal that reads back
/// to the same `f64`, in exponent form when it is very large or very small (`1e308`, not
/// 309 digits; `2.5e-9`), and `NaN`, `inf`, `-inf` as Rust spells them.
///
/// ```
/// use formation_core::io::Num;
/// assert_eq!(Num(1e308).to_string(), "1e308");
/// assert_eq!(Num(0.1).to_string(), "0.1");
/// assert_eq!(Num(-2.5e-9).to_string(), "-2.5e-9");
/// assert_eq!(Num(1234.5).to_string(), "1234.5");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && a != 0.0 && !(1e-5..1e16).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// A number as data files (`trajectory.csv`, the floats of `summary.json`) write it: the
/// shortest decimal digits that read back to the same `f64` (Rust's shortest round-trip
/// digits), in plain decimal or in exponent form, whichever is shorter (plain decimal on a
/// tie). So `0.1` stays `0.1`, `30` stays `30`, `1e-7` and `1e308` are written with an
/// exponent, and a subnormal such as `5e-324` is never a 326-character decimal. `NaN`,
/// `inf` and `-inf` as Rust spells them. Every output parses back (`str::parse::<f64>`) to
/// the same bits (`-0` for −0). Formatting does not allocate.
///
/// ```
/// use formation_core::io::Short;
/// assert_eq!(Short(0.1).to_string(), "0.1");
/// assert_eq!(Short(30.0).to_string(), "30");
/// assert_eq!(Short(1e-7).to_string(), "1e-7");
/// assert_eq!(Short(5e-324).to_string(), "5e-324");
/// assert_eq!(Short(1e308).to_string(), "1e308");
/// assert_eq!(Short(-2.5e-9).to_string(), "-2.5e-9");
/// assert_eq!(Short(0.001).to_string(), "1e-3");
/// assert_eq!(Short(0.01).to_string(), "0.01");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Short(pub f64);

/// The laid-out text of a [`Short`] (and Rust's exponent form it is laid out from): at most
/// 1 (sign) + 17 (digits) + 1 (`.`) + 5 (`e-324`) bytes in exponent form, or a plain
/// decimal no longer than that, plus a two-byte suffix.
struct ShortBuf {
    bytes: [u8; 32],
    len: usize,
}

impl std::fmt::Write for ShortBuf {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let end = self.len + s.len();
        if end > self.bytes.len() {
            return Err(std::fmt::Error);
        }
        self.bytes[self.len..end].copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

impl ShortBuf {
    #[inline]
    fn push(&mut self, b: u8) {
        self.bytes[self.len] = b;
        self.len += 1;
    }
    #[inline]
    fn extend(&mut self, s: &[u8]) {
        self.bytes[self.len..self.len + s.len()].copy_from_slice(s);
        self.len += s.len();
    }
    #[inline]
    fn zeros(&mut self, n: usize) {
        self.bytes[self.len..self.len + n].fill(b'0');
        self.len += n;
    }
}

impl Short {
    /// Lays out the finite `self.0` into `out`: Rust's shortest round-trip digits
    /// (those of `{:e}` and `{}`, computed once), as a plain decimal or in exponent form,
    /// whichever is shorter (plain on a tie); `integer_suffix` (at most two bytes) after a
    /// plain decimal without a `.`. Text only ASCII.
    fn layout(self, integer_suffix: &str, out: &mut ShortBuf) {
        use std::fmt::Write as _;
        let mut sci = ShortBuf {
            bytes: [0; 32],
            len: 0,
        };
        // Rust's shortest round-trip digits in exponent form, `d.ddde±x`; a finite f64's
        // fits in 24 bytes, so this cannot fail
        let _ = write!(sci, "{:e}", self.0);
        let text = &sci.bytes[..sci.len];
        // `[-]d[.ddd]e[-]x`: the digits (the first nonzero unless the value is 0, and no
        // trailing zeros) and the decimal exponent of the first
        let negative = text[0] == b'-';
        let text = &text[usize::from(negative)..];
        let mut digits = [0u8; 20];
        let mut nd = 0;
        let mut i = 0;
        while i < text.len() && text[i] != b'e' {
            if text[i] != b'.' {
                digits[nd] = text[i];
                nd += 1;
            }
            i += 1;
        }
        let (exp_negative, mut j) = match text.get(i + 1) {
            Some(b'-') => (true, i + 2),
            _ => (false, i + 1),
        };
        let mut e: i32 = 0;
        while j < text.len() {
            e = 10 * e + i32::from(text[j] - b'0');
            j += 1;
        }
        if exp_negative {
            e = -e;
        }
        let digits = &digits[..nd];
        let sign = usize::from(negative);
        let exp_text = itoa_i32(e);
        let exp_len = sign + nd + usize::from(nd > 1) + 1 + exp_text.len();
        let plain_len = sign
            + if e >= 0 {
                let int = e as usize + 1;
                if nd <= int { int } else { nd + 1 }
            } else {
                nd + 1 + e.unsigned_abs() as usize
            };
        if negative {
            out.push(b'-');
        }
        if plain_len <= exp_len {
            if e >= 0 {
                let int = e as usize + 1;
                if nd <= int {
                    out.extend(digits);
                    out.zeros(int - nd);
                    out.extend(integer_suffix.as_bytes());
                } else {
                    out.extend(&digits[..int]);
                    out.push(b'.');
                    out.extend(&digits[int..]);
                }
            } else {
                out.extend(b"0.");
                out.zeros(e.unsigned_abs() as usize - 1);
                out.extend(digits);
            }
        } else {
            out.push(digits[0]);
            if nd > 1 {
                out.push(b'.');
                out.extend(&digits[1..]);
            }
            out.push(b'e');
            out.extend(exp_text.as_bytes());
        }
    }

    /// Writes the number's text (as [`Display`](std::fmt::Display) does) to `w` without
    /// the formatting machinery: what the CSV writers call once per cell.
    ///
    /// # Errors
    /// `w`'s.
    pub fn write_to<W: std::io::Write + ?Sized>(self, w: &mut W) -> std::io::Result<()> {
        let v = self.0;
        if v.is_nan() {
            return w.write_all(b"NaN");
        }
        if v.is_infinite() {
            return w.write_all(if v > 0.0 { b"inf" } else { b"-inf" });
        }
        let mut out = ShortBuf {
            bytes: [0; 32],
            len: 0,
        };
        self.layout("", &mut out);
        w.write_all(&out.bytes[..out.len])
    }

    /// Writes the shorter form into `f`; `integer_suffix` is appended to a plain decimal
    /// without a `.` (JSON's `30.0`).
    fn write(self, f: &mut std::fmt::Formatter<'_>, integer_suffix: &str) -> std::fmt::Result {
        let v = self.0;
        if !v.is_finite() {
            return write!(f, "{v}");
        }
        let mut out = ShortBuf {
            bytes: [0; 32],
            len: 0,
        };
        self.layout(integer_suffix, &mut out);
        // ASCII by construction
        f.write_str(std::str::from_utf8(&out.bytes[..out.len]).map_err(|_| std::fmt::Error)?)
    }
}

/// The decimal text of an exponent (|e| ≤ 324) on the stack.
fn itoa_i32(e: i32) -> SmallText {
    let mut t = SmallText {
        bytes: [0; 8],
        len: 0,
    };
    if e < 0 {
        t.bytes[0] = b'-';
        t.len = 1;
    }
    let mut a = e.unsigned_abs();
    let mut rev = [0u8; 6];
    let mut n = 0;
    loop {
        rev[n] = b'0' + (a % 10) as u8;
        n += 1;
        a /= 10;
        if a == 0 {
            break;
        }
    }
    for i in (0..n).rev() {
        t.bytes[t.len] = rev[i];
        t.len += 1;
    }
    t
}

/// A few ASCII bytes on the stack.
struct SmallText {
    bytes: [u8; 8],
    len: usize,
}

impl SmallText {
    fn len(&self) -> usize {
        self.len
    }
    fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}

impl std::fmt::Display for Short {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.write(f, "")
    }
}

/// A number as a JSON file writes it: [`Short`], with `.0` after a plain integer (`30.0`,
/// as `serde_json` writes an `f64`), and `null` for NaN and ±∞ (JSON has no such numbers;
/// `serde_json` writes `null` too). Parses back to the same `f64`.
///
/// ```
/// use formation_core::io::JsonNum;
/// assert_eq!(JsonNum(30.0).to_string(), "30.0");
/// assert_eq!(JsonNum(0.1).to_string(), "0.1");
/// assert_eq!(JsonNum(5e-324).to_string(), "5e-324");
/// assert_eq!(JsonNum(1e15).to_string(), "1e15");
/// assert_eq!(JsonNum(f64::NAN).to_string(), "null");
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JsonNum(pub f64);

impl std::fmt::Display for JsonNum {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0.is_finite() {
            Short(self.0).write(f, ".0")
        } else {
            f.write_str("null")
        }
    }
}

/// The largest text file (scenario, robot file, log, trajectory) the project reads: 256 MiB.
pub const MAX_TEXT_BYTES: u64 = 256 * 1024 * 1024;

/// Why a bounded read failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("{0}")]
    Io(#[from] io::Error),
    /// The file holds more than the limit.
    #[error("the file is larger than the limit of {limit} bytes")]
    TooLarge {
        /// The limit \[bytes\].
        limit: u64,
    },
    /// The file is not UTF-8 text.
    #[error("not UTF-8 text (invalid byte at offset {offset})")]
    NotUtf8 {
        /// Byte offset of the first invalid byte.
        offset: usize,
    },
}

/// Reads at most `limit` bytes of `path` as UTF-8 text.
///
/// # Errors
/// [`ReadError::TooLarge`] when the file holds more than `limit` bytes (only `limit + 1`
/// bytes are ever read, so an endless file such as `/dev/zero` is refused quickly),
/// [`ReadError::NotUtf8`] and I/O errors.
pub fn read_text_limited(path: &Path, limit: u64) -> Result<String, ReadError> {
    let file = File::open(path)?;
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(ReadError::TooLarge { limit });
    }
    String::from_utf8(bytes).map_err(|e| ReadError::NotUtf8 {
        offset: e.utf8_error().valid_up_to(),
    })
}

/// Reads a text file of at most [`MAX_TEXT_BYTES`] bytes; see [`read_text_limited`].
///
/// # Errors
/// As [`read_text_limited`].
pub fn read_text(path: &Path) -> Result<String, ReadError> {
    read_text_limited(path, MAX_TEXT_BYTES)
}

/// An output file written under a temporary name and renamed into place on
/// [`commit`](Self::commit). Implements [`Write`] (buffered).
///
/// The temporary file is `.{name}.tmp-{pid}` in the target's folder (same file system,
/// so the rename is atomic on POSIX). Dropped without `commit`, it is removed and the
/// target is left as it was.
#[derive(Debug)]
pub struct AtomicFile {
    target: PathBuf,
    temp: PathBuf,
    writer: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Creates the temporary file for `target`.
    ///
    /// # Errors
    /// The folder does not exist or is not writable.
    pub fn create(target: impl AsRef<Path>) -> io::Result<Self> {
        let target = target.as_ref().to_path_buf();
        let name = target
            .file_name()
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "no file name"))?
            .to_string_lossy()
            .into_owned();
        let temp = target.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
        let file = File::create(&temp)?;
        Ok(Self {
            target,
            temp,
            writer: Some(BufWriter::new(file)),
        })
    }

    /// The final path.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Flushes, syncs and renames the file into place.
    ///
    /// # Errors
    /// Any write, flush, sync or rename failure (for example a full disk); the temporary
    /// file is then removed and the target is left as it was.
    pub fn commit(mut self) -> io::Result<()> {
        let writer = self.writer.take().expect("writer present until commit");
        let result = writer
            .into_inner()
            .map_err(io::IntoInnerError::into_error)
            .and_then(|f| f.sync_all())
            .and_then(|()| std::fs::rename(&self.temp, &self.target));
        if result.is_err() {
            let _ = std::fs::remove_file(&self.temp);
        }
        result
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.writer
            .as_mut()
            .expect("writer present until commit")
            .write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.writer
            .as_mut()
            .expect("writer present until commit")
            .flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.writer.take().is_some() {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// Writes `bytes` to `target` through an [`AtomicFile`].
///
/// # Errors
/// As [`AtomicFile::create`] and [`AtomicFile::commit`].
pub fn write_atomic(target: impl AsRef<Path>, bytes: &[u8]) -> io::Result<()> {
    let mut f = AtomicFile::create(target)?;
    f.write_all(bytes)?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The layout computed independently: Rust's `{:e}` and `{}` (each the shortest
    /// round-trip digits), the shorter one.
    fn reference(v: f64, suffix: &str) -> String {
        let e = format!("{v:e}");
        let (mantissa, exp) = e.split_once('e').unwrap();
        let exp: i32 = exp.parse().unwrap();
        let sign = usize::from(mantissa.starts_with('-'));
        let digits = mantissa.bytes().filter(u8::is_ascii_digit).count();
        let decimal = sign
            + if exp >= 0 {
                let int = exp as usize + 1;
                if digits <= int { int } else { digits + 1 }
            } else {
                digits + 1 + exp.unsigned_abs() as usize
            };
        if decimal <= e.len() {
            let mut p = format!("{v}");
            if exp >= 0 && digits <= exp as usize + 1 {
                p.push_str(suffix);
            }
            p
        } else {
            e
        }
    }

    #[test]
    fn short_is_the_shorter_of_rusts_two_forms_on_every_kind_of_value() {
        let mut cases = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.1,
            30.0,
            1e15,
            1e16,
            1e-5,
            1e-6,
            5e-324,
            f64::MIN_POSITIVE,
            f64::MAX,
            f64::MIN,
            f64::EPSILON,
            123456789012345680.0,
            0.000123,
            1.5e300,
            -2.5e-9,
            100.0,
            1e21,
            1e22,
            9007199254740993.0,
        ];
        // counter-based random bit patterns over every exponent, and short decimals
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..200_000 {
            let v = f64::from_bits(next());
            if v.is_finite() {
                cases.push(v);
            }
        }
        for _ in 0..100_000 {
            let r = next();
            let mantissa = (r % 100_000) as f64;
            let exp = ((r >> 20) % 40) as i32 - 20;
            cases.push(mantissa * 10f64.powi(exp));
            cases.push(-(mantissa / 10f64.powi(exp.abs())));
        }
        cases.extend([f64::NAN, f64::INFINITY, f64::NEG_INFINITY]);
        for v in cases {
            let mut bytes = Vec::new();
            Short(v).write_to(&mut bytes).unwrap();
            assert_eq!(String::from_utf8(bytes).unwrap(), Short(v).to_string());
            if !v.is_finite() {
                continue;
            }
            assert_eq!(Short(v).to_string(), reference(v, ""), "{v:e}");
            assert_eq!(JsonNum(v).to_string(), reference(v, ".0"), "{v:e}");
        }
    }

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("formation-io-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Checks `Short` and `JsonNum` of `v`: they parse back to the same bits and `Short` is
    /// never longer than the shorter of Rust's shortest plain (`{}`) and exponent (`{:e}`)
    /// forms.
    fn check_short(v: f64) {
        let s = Short(v).to_string();
        let plain = format!("{v}");
        let exp = format!("{v:e}");
        if v.is_nan() {
            assert_eq!(s, "NaN");
            assert_eq!(JsonNum(v).to_string(), "null");
            return;
        }
        let back: f64 = s.parse().unwrap();
        assert_eq!(back.to_bits(), v.to_bits(), "{v:e} written as {s}");
        assert!(s.len() <= plain.len().min(exp.len()), "{s} for {v:e}");
        assert!(
            s == plain || s == exp,
            "{s} is one of Rust's forms of {v:e}"
        );
        let j = JsonNum(v).to_string();
        if v.is_finite() {
            let back: f64 = j.parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{v:e} in JSON as {j}");
            assert!(j.contains(['.', 'e']), "{j} reads as a JSON float");
            assert!(j.len() <= s.len() + 2);
        } else {
            assert_eq!(j, "null");
        }
    }

    #[test]
    fn short_numbers_at_the_edges() {
        for v in [
            0.0,
            -0.0,
            0.1,
            30.0,
            100.0,
            1e-7,
            5e-324,
            -5e-324,
            2.2250738585072014e-308,
            f64::MAX,
            f64::MIN_POSITIVE,
            1e15,
            1e16,
            123456.789,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ] {
            check_short(v);
        }
        assert_eq!(Short(5e-324).to_string().len(), 6);
        assert_eq!(Short(-0.0).to_string(), "-0");
        assert_eq!(Short(30.0).to_string(), "30");
        assert_eq!(Short(100.0).to_string(), "100");
        assert_eq!(Short(1000.0).to_string(), "1e3");
        assert_eq!(Short(0.000123).to_string(), "1.23e-4");
        assert_eq!(Short(2.046179122168927).to_string(), "2.046179122168927");
        assert_eq!(JsonNum(-0.0).to_string(), "-0.0");
        assert_eq!(JsonNum(100.0).to_string(), "100.0");
        assert_eq!(JsonNum(1e300).to_string(), "1e300");
    }

    proptest::proptest! {
        #[test]
        fn short_numbers_read_back_bit_exactly(bits in proptest::num::u64::ANY) {
            check_short(f64::from_bits(bits));
        }

        #[test]
        fn short_numbers_of_ordinary_values(v in -1e6f64..1e6) {
            check_short(v);
            check_short(v * 1e-12);
        }
    }

    #[test]
    fn endless_file_is_refused_at_the_limit() {
        let e = read_text_limited(Path::new("/dev/zero"), 1024).unwrap_err();
        assert!(matches!(e, ReadError::TooLarge { limit: 1024 }), "{e}");
    }

    #[test]
    fn non_utf8_is_named_with_its_offset() {
        let d = dir("utf8");
        let p = d.join("bad.txt");
        std::fs::write(&p, b"ab\xffc").unwrap();
        let e = read_text(&p).unwrap_err();
        assert!(matches!(e, ReadError::NotUtf8 { offset: 2 }), "{e}");
    }

    #[test]
    fn uncommitted_write_keeps_the_previous_file() {
        let d = dir("atomic");
        let p = d.join("out.csv");
        std::fs::write(&p, "good\n").unwrap();
        {
            let mut f = AtomicFile::create(&p).unwrap();
            f.write_all(b"partial").unwrap();
            // dropped without commit: an interrupted or failed write
        }
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "good\n");
        assert_eq!(
            std::fs::read_dir(&d).unwrap().count(),
            1,
            "temp file removed"
        );
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"new\n").unwrap();
        f.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new\n");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
    }
}
