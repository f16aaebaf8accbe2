//! Velocity logs: the data of an identification experiment.
//!
//! A log is a CSV file with the header `t,u_ref,w_ref,u,w` (in any order; more columns
//! are allowed and ignored). Each row is one sample at time `t` \[s\]: the commands
//! `u_ref` [m/s], `w_ref` [rad/s] sent at `t` and held until the next sample (as a real
//! robot's velocity controller holds them), and the measured velocities `u` [m/s],
//! `w` [rad/s] at `t`. Samples are taken at a constant period `T`.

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

/// Why a log could not be read. Lines are 1-based lines of the file (the header is 1).
#[derive(Debug, Error)]
pub enum LogError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The I/O error.
        source: std::io::Error,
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
        "{file}:1: missing column `{column}` (the header must contain t,u_ref,w_ref,u,w; found {found})"
    )]
    MissingColumn {
        /// The file.
        file: String,
        /// The missing column.
        column: &'static str,
        /// The header as found.
        found: String,
    },
    /// A value is not a number, or is NaN or infinite.
    #[error("{file}:{line}: column `{column}`: {value:?} is not a finite number")]
    BadValue {
        /// The file.
        file: String,
        /// 1-based line.
        line: u64,
        /// The column.
        column: &'static str,
        /// The text found.
        value: String,
    },
    /// Time does not increase.
    #[error("{file}:{line}: time t = {t} does not increase (previous sample t = {previous})")]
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
    /// The sampling period is not constant.
    #[error(
        "{file}:{line}: sampling interval {interval} s differs from the log's period {period} s (the median interval) by more than {}% (the filters need a constant period)",
        PERIOD_TOLERANCE * 100.0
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
}

/// A velocity log sampled at a constant period (see the module docs).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VelocityLog {
    /// Sample times \[s\], increasing at a constant period.
    pub t: Vec<f64>,
    /// Forward velocity command held from `t[k]` to `t[k+1]` [m/s].
    pub u_ref: Vec<f64>,
    /// Angular velocity command held from `t[k]` to `t[k+1]` [rad/s].
    pub w_ref: Vec<f64>,
    /// Measured forward velocity at `t[k]` [m/s].
    pub u: Vec<f64>,
    /// Measured angular velocity at `t[k]` [rad/s].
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

    /// Reads a log from CSV text; `file` names it in messages.
    ///
    /// # Errors
    /// A missing column, a value that is not a finite number, time not increasing, a
    /// non-constant period or fewer than [`MIN_SAMPLES`] samples, each with its line.
    pub fn from_csv<R: Read>(reader: R, file: &str) -> Result<Self, LogError> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .from_reader(reader);
        let csv_err = |e: csv::Error| match e.kind() {
            csv::ErrorKind::Io(_) => LogError::Io {
                file: file.to_string(),
                source: std::io::Error::other(e.to_string()),
            },
            _ => LogError::Csv {
                file: file.to_string(),
                line: e.position().map_or(1, |p| p.line()),
                message: e.to_string(),
            },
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
                        found: header.iter().collect::<Vec<_>>().join(","),
                    })?;
        }
        let mut log = VelocityLog::default();
        let mut record = csv::StringRecord::new();
        let mut lines = Vec::new();
        let mut last_line = 1;
        while rdr.read_record(&mut record).map_err(csv_err)? {
            let line = record.position().map_or(0, |p| p.line());
            last_line = line;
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
                        column: name,
                        value: text.to_string(),
                    })?;
            }
            if let Some(&prev) = log.t.last()
                && v[0] <= prev
            {
                return Err(LogError::TimeNotIncreasing {
                    file: file.to_string(),
                    line,
                    t: v[0],
                    previous: prev,
                });
            }
            log.t.push(v[0]);
            log.u_ref.push(v[1]);
            log.w_ref.push(v[2]);
            log.u.push(v[3]);
            log.w.push(v[4]);
            lines.push(line);
        }
        if log.len() < MIN_SAMPLES {
            return Err(LogError::TooFewSamples {
                file: file.to_string(),
                line: last_line,
                samples: log.len(),
                needed: MIN_SAMPLES,
            });
        }
        // the median interval is the reference, so that one gap is reported where it is
        let mut intervals: Vec<f64> = log.t.windows(2).map(|w| w[1] - w[0]).collect();
        intervals.sort_by(f64::total_cmp);
        let period = intervals[intervals.len() / 2];
        for (k, &line) in lines.iter().enumerate().skip(1) {
            let dt = log.t[k] - log.t[k - 1];
            if (dt - period).abs() > PERIOD_TOLERANCE * period {
                return Err(LogError::NonConstantPeriod {
                    file: file.to_string(),
                    line,
                    interval: dt,
                    period,
                });
            }
        }
        Ok(log)
    }

    /// Reads a log file.
    ///
    /// # Errors
    /// See [`from_csv`](Self::from_csv); an unreadable file.
    pub fn load(path: &std::path::Path) -> Result<Self, LogError> {
        let file = path.display().to_string();
        let f = std::fs::File::open(path).map_err(|source| LogError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_csv(std::io::BufReader::new(f), &file)
    }

    /// Writes the log as CSV: `t,u_ref,w_ref,u,w` and then the extra columns.
    ///
    /// # Errors
    /// The writer's I/O errors.
    pub fn write_csv<W: Write>(&self, w: W) -> std::io::Result<()> {
        let mut out = csv::Writer::from_writer(w);
        let mut header: Vec<&str> = REQUIRED_COLUMNS.to_vec();
        header.extend(self.extra.iter().map(|(n, _)| n.as_str()));
        out.write_record(&header)?;
        let mut row = Vec::with_capacity(header.len());
        for k in 0..self.len() {
            row.clear();
            for v in [
                self.t[k],
                self.u_ref[k],
                self.w_ref[k],
                self.u[k],
                self.w[k],
            ] {
                row.push(format!("{v}"));
            }
            for (_, col) in &self.extra {
                row.push(format!("{}", col[k]));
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
