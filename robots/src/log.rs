//! Velocity logs: the data of an identification experiment.
//!
//! A log is a CSV file with the header `t,u_ref,w_ref,u,w` (in any order; more columns
//! are allowed and ignored). Each row is one sample at time `t` \[s\]: the commands
//! `u_ref` \[m/s\], `w_ref` \[rad/s\] sent at `t` and held until the next sample (as a real
//! robot's velocity controller holds them), and the measured velocities `u` \[m/s\],
//! `w` \[rad/s\] at `t`. Samples are taken at a constant period `T`.
//!
//! # Rules a log must satisfy
//! Each is checked when a log is read, and a failure names the file, the line (the header
//! is line 1) and, for a value, the field (1-based) and the column:
//! - at most [`MAX_LOG_BYTES`] bytes of UTF-8 text (an invalid byte is reported by
//!   line and column);
//! - every row has as many fields as the header; the required columns are present;
//! - every required value is a finite number, `|t| ≤` [`MAX_ABS_TIME`] and
//!   `|u_ref|, |w_ref|, |u|, |w| ≤` [`MAX_ABS_VALUE`] (no robot is that fast; the bound
//!   keeps every product the identification forms finite);
//! - time strictly increases (no duplicated or swapped rows);
//! - the sampling period `T` (the median interval) lies in
//!   \[[`MIN_PERIOD`], [`MAX_PERIOD`]\] and every interval is within
//!   [`PERIOD_TOLERANCE`] of it;
//! - between [`MIN_SAMPLES`] and [`MAX_SAMPLES`] samples.

use formation_core::io::Num;
use std::io::{Read, Write};
use thiserror::Error;

/// The columns a log must have.
pub const REQUIRED_COLUMNS: [&str; 5] = ["t", "u_ref", "w_ref", "u", "w"];

/// Relative jitter of the sampling period that a log may have: every interval must lie
/// within `PERIOD_TOLERANCE · T` of the median interval `T` (covers times written with few
/// decimals; a real gap is an error, because the filters assume a constant period).
pub const PERIOD_TOLERANCE: f64 = 0.01;

/// Fewest samples a log may have (fit and hold-out together).
pub const MIN_SAMPLES: usize = 40;

/// Most samples a log may have (one million: 28 hours at 0.1 s). Bounds the memory and
/// the time of an identification.
pub const MAX_SAMPLES: usize = 1_000_000;

/// Largest log file read \[bytes\] (the project's limit for text files, 256 MiB): an
/// endless file such as `/dev/zero` is refused after that many bytes.
pub const MAX_LOG_BYTES: u64 = formation_core::io::MAX_TEXT_BYTES;

/// Largest `|u_ref|`, `|w_ref|`, `|u|`, `|w|` a log may hold \[m/s, rad/s\].
pub const MAX_ABS_VALUE: f64 = 1e6;

/// Largest `|t|` a log may hold \[s\] (about 32 years).
pub const MAX_ABS_TIME: f64 = 1e9;

/// Shortest sampling period \[s\] (1 µs).
pub const MIN_PERIOD: f64 = 1e-6;

/// Longest sampling period \[s\].
pub const MAX_PERIOD: f64 = 60.0;

/// Why a log could not be read. Lines are 1-based lines of the file (the header is 1);
/// fields are 1-based positions in a row.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum LogError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is larger than [`MAX_LOG_BYTES`].
    #[error("{file}: the file is larger than the limit of {limit} bytes for a log")]
    TooLarge {
        /// The file.
        file: String,
        /// The limit \[bytes\].
        limit: u64,
    },
    /// The file is not UTF-8 text.
    #[error("{file}:{line}:{column}: not UTF-8 text (invalid byte 0x{byte:02x})")]
    NotUtf8 {
        /// The file.
        file: String,
        /// 1-based line of the invalid byte.
        line: u64,
        /// 1-based column (characters) of the invalid byte.
        column: u64,
        /// The invalid byte.
        byte: u8,
    },
    /// The CSV itself is malformed (e.g. a row with too few fields).
    #[error("{file}:{line}: malformed CSV: {message}")]
    Csv {
        /// The file.
        file: String,
        /// 1-based line.
        line: u64,
        /// What the CSV reader reported.
        message: String,
    },
    /// A required column is missing from the header.
    #[error(
        "{file}:1: missing column `{column}` (the header must contain t,u_ref,w_ref,u,w; found {found:?})"
    )]
    MissingColumn {
        /// The file.
        file: String,
        /// The missing column.
        column: &'static str,
        /// The header as found (at most 200 characters).
        found: String,
    },
    /// A value is not a number, or is NaN or infinite.
    #[error("{file}:{line}: field {field} (column `{column}`): {value:?} is not a finite number")]
    BadValue {
        /// The file.
        file: String,
        /// 1-based line.
        line: u64,
        /// 1-based field of the row.
        field: usize,
        /// The column.
        column: &'static str,
        /// The text found (at most 40 characters).
        value: String,
    },
    /// A finite value beyond [`MAX_ABS_VALUE`] or [`MAX_ABS_TIME`].
    #[error(
        "{file}:{line}: field {field} (column `{column}`): {} is beyond the limit of ±{} {unit} for a log",
        Num(*value), Num(*limit)
    )]
    OutOfRange {
        /// The file.
        file: String,
        /// 1-based line.
        line: u64,
        /// 1-based field of the row.
        field: usize,
        /// The column.
        column: &'static str,
        /// The value.
        value: f64,
        /// The limit.
        limit: f64,
        /// Unit of the value and limit.
        unit: &'static str,
    },
    /// Time does not increase (a duplicated, swapped or out-of-order row).
    #[error(
        "{file}:{line}: time t = {} s does not increase (previous sample t = {} s)",
        Num(*t), Num(*previous)
    )]
    TimeNotIncreasing {
        /// The file.
        file: String,
        /// 1-based line.
        line: u64,
        /// Time at this line \[s\].
        t: f64,
        /// Time of the previous sample \[s\].
        previous: f64,
    },
    /// The sampling period is outside \[[`MIN_PERIOD`], [`MAX_PERIOD`]\].
    #[error(
        "{file}:{line}: the sampling period {} s (the median interval) is outside the limits [{}, {}] s",
        Num(*period), Num(MIN_PERIOD), Num(MAX_PERIOD)
    )]
    PeriodOutOfRange {
        /// The file.
        file: String,
        /// 1-based line of the second sample.
        line: u64,
        /// The log's period (median interval) \[s\].
        period: f64,
    },
    /// The sampling period is not constant.
    #[error(
        "{file}:{line}: sampling interval {} s differs from the log's period {} s (the median interval) by more than {}% (the filters need a constant period)",
        Num(*interval), Num(*period), PERIOD_TOLERANCE * 100.0
    )]
    NonConstantPeriod {
        /// The file.
        file: String,
        /// 1-based line of the sample ending the interval.
        line: u64,
        /// The interval \[s\].
        interval: f64,
        /// The log's period (median interval) \[s\].
        period: f64,
    },
    /// Too few samples.
    #[error("{file}:{line}: only {samples} samples; identification needs at least {needed}")]
    TooFewSamples {
        /// The file.
        file: String,
        /// Last line read.
        line: u64,
        /// Samples found.
        samples: usize,
        /// Samples needed.
        needed: usize,
    },
    /// More than [`MAX_SAMPLES`] samples.
    #[error("{file}:{line}: more than the limit of {limit} samples for a log")]
    TooManySamples {
        /// The file.
        file: String,
        /// The line of the first sample beyond the limit.
        line: u64,
        /// The limit.
        limit: usize,
    },
    /// A log built in memory whose columns have different lengths.
    #[error("{file}: column `{column}` has {len} values but `t` has {expected}")]
    Ragged {
        /// The name of the log.
        file: String,
        /// The column.
        column: String,
        /// Its length.
        len: usize,
        /// The length of `t`.
        expected: usize,
    },
}

/// At most `n` characters of `s` (for echoing file contents in messages).
fn clip(s: &str, n: usize) -> String {
    let mut out: String = s.chars().take(n).collect();
    if s.chars().nth(n).is_some() {
        out.push('…');
    }
    out
}

/// A velocity log sampled at a constant period (see the module docs).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VelocityLog {
    /// Sample times \[s\], increasing at a constant period.
    pub t: Vec<f64>,
    /// Forward velocity command held from `t[k]` to `t[k+1]` \[m/s\].
    pub u_ref: Vec<f64>,
    /// Angular velocity command held from `t[k]` to `t[k+1]` \[rad/s\].
    pub w_ref: Vec<f64>,
    /// Measured forward velocity at `t[k]` \[m/s\].
    pub u: Vec<f64>,
    /// Measured angular velocity at `t[k]` \[rad/s\].
    pub w: Vec<f64>,
    /// Extra columns written after the required ones (name, values); ignored when read.
    pub extra: Vec<(String, Vec<f64>)>,
}

impl VelocityLog {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when the log has no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The sampling period: `(t[N−1] − t[0]) / (N − 1)` \[s\] (0 for fewer than 2 samples).
    pub fn period(&self) -> f64 {
        let n = self.len();
        if n < 2 {
            0.0
        } else {
            (self.t[n - 1] - self.t[0]) / (n - 1) as f64
        }
    }

    /// Reads a log from CSV text; `file` names it in messages. At most
    /// [`MAX_LOG_BYTES`] bytes are read from `reader`.
    ///
    /// # Errors
    /// Any rule of the module docs broken, with the line (and field) where it is.
    pub fn from_csv<R: Read>(reader: R, file: &str) -> Result<Self, LogError> {
        let mut bytes = Vec::new();
        reader
            .take(MAX_LOG_BYTES.saturating_add(1))
            .read_to_end(&mut bytes)
            .map_err(|source| LogError::Io {
                file: file.to_string(),
                source,
            })?;
        if bytes.len() as u64 > MAX_LOG_BYTES {
            return Err(LogError::TooLarge {
                file: file.to_string(),
                limit: MAX_LOG_BYTES,
            });
        }
        Self::from_bytes(&bytes, file)
    }

    /// Reads a log from the bytes of a CSV file; `file` names it in messages.
    ///
    /// # Errors
    /// As [`from_csv`](Self::from_csv).
    pub fn from_bytes(bytes: &[u8], file: &str) -> Result<Self, LogError> {
        if let Err(e) = std::str::from_utf8(bytes) {
            let off = e.valid_up_to();
            let before = &bytes[..off];
            let start = before
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |p| p + 1);
            let line = before.iter().filter(|&&b| b == b'\n').count() as u64 + 1;
            let column = std::str::from_utf8(&bytes[start..off]).map_or(0, |s| s.chars().count());
            return Err(LogError::NotUtf8 {
                file: file.to_string(),
                line,
                column: column as u64 + 1,
                byte: bytes[off],
            });
        }
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .from_reader(bytes);
        let csv_err = |e: csv::Error| LogError::Csv {
            file: file.to_string(),
            line: e.position().map_or(1, |p| p.line()),
            message: e.to_string(),
        };
        let header = rdr.headers().map_err(csv_err)?.clone();
        let mut idx = [0usize; 5];
        for (k, name) in REQUIRED_COLUMNS.iter().enumerate() {
            idx[k] =
                header
                    .iter()
                    .position(|h| h == *name)
                    .ok_or_else(|| LogError::MissingColumn {
                        file: file.to_string(),
                        column: name,
                        found: clip(&header.iter().collect::<Vec<_>>().join(","), 200),
                    })?;
        }
        let mut log = VelocityLog::default();
        let mut record = csv::StringRecord::new();
        let mut lines = Vec::new();
        let mut last_line = 1;
        while rdr.read_record(&mut record).map_err(csv_err)? {
            let line = record.position().map_or(last_line + 1, |p| p.line());
            last_line = line;
            if log.len() == MAX_SAMPLES {
                return Err(LogError::TooManySamples {
                    file: file.to_string(),
                    line,
                    limit: MAX_SAMPLES,
                });
            }
            let mut v = [0.0; 5];
            for (k, name) in REQUIRED_COLUMNS.iter().enumerate() {
                let text = record.get(idx[k]).unwrap_or("");
                v[k] = text
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| LogError::BadValue {
                        file: file.to_string(),
                        line,
                        field: idx[k] + 1,
                        column: name,
                        value: clip(text, 40),
                    })?;
            }
            log.t.push(v[0]);
            log.u_ref.push(v[1]);
            log.w_ref.push(v[2]);
            log.u.push(v[3]);
            log.w.push(v[4]);
            lines.push(line);
        }
        log.check_samples(file, |k| lines[k], |k| idx[k] + 1, last_line)?;
        Ok(log)
    }

    /// Checks a log built in memory against the rules of the module docs; `name` names it
    /// in messages, and sample `k` is reported at line `k + 2` and column `j` at field
    /// `j + 1`, as [`write_csv`](Self::write_csv) would write them.
    ///
    /// # Errors
    /// Columns of different lengths, or any rule of the module docs broken.
    pub fn validate(&self, name: &str) -> Result<(), LogError> {
        let n = self.len();
        for (column, len) in [
            ("u_ref", self.u_ref.len()),
            ("w_ref", self.w_ref.len()),
            ("u", self.u.len()),
            ("w", self.w.len()),
        ] {
            if len != n {
                return Err(LogError::Ragged {
                    file: name.to_string(),
                    column: column.to_string(),
                    len,
                    expected: n,
                });
            }
        }
        if n > MAX_SAMPLES {
            return Err(LogError::TooManySamples {
                file: name.to_string(),
                line: MAX_SAMPLES as u64 + 2,
                limit: MAX_SAMPLES,
            });
        }
        let line = |k: usize| k as u64 + 2;
        for k in 0..n {
            let row = self.row(k);
            for (j, v) in row.iter().enumerate() {
                if !v.is_finite() {
                    return Err(LogError::BadValue {
                        file: name.to_string(),
                        line: line(k),
                        field: j + 1,
                        column: REQUIRED_COLUMNS[j],
                        value: Num(*v).to_string(),
                    });
                }
            }
        }
        self.check_samples(name, line, |j| j + 1, n as u64 + 1)
    }

    /// Sample `k` in the order of [`REQUIRED_COLUMNS`]: `t, u_ref, w_ref, u, w`.
    fn row(&self, k: usize) -> [f64; 5] {
        [
            self.t[k],
            self.u_ref[k],
            self.w_ref[k],
            self.u[k],
            self.w[k],
        ]
    }

    /// The checks on parsed, finite samples: ranges, increasing time, sample count,
    /// sampling period.
    fn check_samples(
        &self,
        file: &str,
        line: impl Fn(usize) -> u64,
        field: impl Fn(usize) -> usize,
        last_line: u64,
    ) -> Result<(), LogError> {
        let n = self.len();
        for k in 0..n {
            let row = self.row(k);
            for (j, &v) in row.iter().enumerate() {
                let (limit, unit) = match j {
                    0 => (MAX_ABS_TIME, "s"),
                    1 | 3 => (MAX_ABS_VALUE, "m/s"),
                    _ => (MAX_ABS_VALUE, "rad/s"),
                };
                if v.abs() > limit {
                    return Err(LogError::OutOfRange {
                        file: file.to_string(),
                        line: line(k),
                        field: field(j),
                        column: REQUIRED_COLUMNS[j],
                        value: v,
                        limit,
                        unit,
                    });
                }
            }
            if k > 0 && self.t[k] <= self.t[k - 1] {
                return Err(LogError::TimeNotIncreasing {
                    file: file.to_string(),
                    line: line(k),
                    t: self.t[k],
                    previous: self.t[k - 1],
                });
            }
        }
        if n < MIN_SAMPLES {
            return Err(LogError::TooFewSamples {
                file: file.to_string(),
                line: last_line,
                samples: n,
                needed: MIN_SAMPLES,
            });
        }
        // the median interval is the reference, so that one gap is reported where it is
        let mut intervals: Vec<f64> = self.t.windows(2).map(|w| w[1] - w[0]).collect();
        intervals.sort_by(f64::total_cmp);
        let period = intervals[intervals.len() / 2];
        if !(MIN_PERIOD..=MAX_PERIOD).contains(&period) {
            return Err(LogError::PeriodOutOfRange {
                file: file.to_string(),
                line: line(1),
                period,
            });
        }
        for k in 1..n {
            let dt = self.t[k] - self.t[k - 1];
            if (dt - period).abs() > PERIOD_TOLERANCE * period {
                return Err(LogError::NonConstantPeriod {
                    file: file.to_string(),
                    line: line(k),
                    interval: dt,
                    period,
                });
            }
        }
        Ok(())
    }

    /// Reads a log file (at most [`MAX_LOG_BYTES`] bytes).
    ///
    /// # Errors
    /// See [`from_csv`](Self::from_csv); an unreadable file.
    pub fn load(path: &std::path::Path) -> Result<Self, LogError> {
        let file = path.display().to_string();
        let f = std::fs::File::open(path).map_err(|source| LogError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_csv(f, &file)
    }

    /// Writes the log as CSV: `t,u_ref,w_ref,u,w` and then the extra columns. Numbers
    /// are written as [`Num`] prints them (shortest form that reads back exactly).
    ///
    /// # Errors
    /// The writer's I/O errors; `InvalidInput` for columns of different lengths or a
    /// value that is not finite (nothing is written then).
    pub fn write_csv<W: Write>(&self, w: W) -> std::io::Result<()> {
        let n = self.len();
        let columns = [&self.u_ref, &self.w_ref, &self.u, &self.w]
            .into_iter()
            .zip(&REQUIRED_COLUMNS[1..])
            .map(|(c, name)| (*name, c.as_slice()))
            .chain(
                self.extra
                    .iter()
                    .map(|(name, c)| (name.as_str(), c.as_slice())),
            );
        for (name, col) in columns.chain([("t", self.t.as_slice())]) {
            if col.len() != n {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    format!("column `{name}` has {} values but `t` has {n}", col.len()),
                ));
            }
            if let Some(k) = col.iter().position(|v| !v.is_finite()) {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    format!(
                        "column `{name}` holds {} at sample {}: a log holds finite numbers only",
                        Num(col[k]),
                        k + 1
                    ),
                ));
            }
        }
        let mut out = csv::Writer::from_writer(w);
        let mut header: Vec<&str> = REQUIRED_COLUMNS.to_vec();
        header.extend(self.extra.iter().map(|(n, _)| n.as_str()));
        out.write_record(&header)?;
        let mut row = Vec::with_capacity(header.len());
        for k in 0..n {
            row.clear();
            for v in [
                self.t[k],
                self.u_ref[k],
                self.w_ref[k],
                self.u[k],
                self.w[k],
            ] {
                row.push(Num(v).to_string());
            }
            for (_, col) in &self.extra {
                row.push(Num(col[k]).to_string());
            }
            out.write_record(&row)?;
        }
        out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(rows: usize) -> String {
        let mut s = String::from("t,u_ref,w_ref,u,w,extra\n");
        for k in 0..rows {
            s.push_str(&format!("{:.1},0.1,0.2,0.05,0.1,7\n", k as f64 * 0.1));
        }
        s
    }

    #[test]
    fn reads_a_good_log_and_round_trips() {
        let log = VelocityLog::from_csv(text(50).as_bytes(), "x.csv").unwrap();
        assert_eq!(log.len(), 50);
        assert!((log.period() - 0.1).abs() < 1e-12);
        let mut buf = Vec::new();
        log.write_csv(&mut buf).unwrap();
        let back = VelocityLog::from_csv(buf.as_slice(), "y.csv").unwrap();
        assert_eq!(back, log);
    }

    #[test]
    fn bad_logs_name_their_line() {
        let e = VelocityLog::from_csv("t,u_ref,u,w\n0,1,2,3\n".as_bytes(), "a.csv").unwrap_err();
        assert!(
            matches!(
                e,
                LogError::MissingColumn {
                    column: "w_ref",
                    ..
                }
            ),
            "{e}"
        );
        let mut s = text(50);
        s = s.replacen("0.3,0.1,0.2,0.05", "0.3,0.1,abc,0.05", 1);
        let e = VelocityLog::from_csv(s.as_bytes(), "a.csv").unwrap_err();
        assert!(e.to_string().starts_with("a.csv:5:"), "{e}");
        let s = text(50).replacen("0.4,0.1,0.2,0.05,0.1", "0.4,0.1,0.2,NaN,0.1", 1);
        let e = VelocityLog::from_csv(s.as_bytes(), "a.csv").unwrap_err();
        assert!(
            matches!(
                e,
                LogError::BadValue {
                    line: 6,
                    column: "u",
                    ..
                }
            ),
            "{e}"
        );
        let s = text(50).replacen("\n0.5,", "\n0.35,", 1);
        let e = VelocityLog::from_csv(s.as_bytes(), "a.csv").unwrap_err();
        assert!(matches!(e, LogError::TimeNotIncreasing { .. }), "{e}");
        let s = text(50).replacen("\n0.5,", "\n0.55,", 1);
        let e = VelocityLog::from_csv(s.as_bytes(), "a.csv").unwrap_err();
        assert!(
            matches!(e, LogError::NonConstantPeriod { line: 7, .. }),
            "{e}"
        );
        let e = VelocityLog::from_csv(text(10).as_bytes(), "a.csv").unwrap_err();
        assert!(
            matches!(e, LogError::TooFewSamples { samples: 10, .. }),
            "{e}"
        );
        let e =
            VelocityLog::from_csv("t,u_ref,w_ref,u,w\n0,1,2\n".as_bytes(), "a.csv").unwrap_err();
        assert!(matches!(e, LogError::Csv { line: 2, .. }), "{e}");
    }
}
