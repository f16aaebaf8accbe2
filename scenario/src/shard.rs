//! A Monte Carlo study split into shares for a cluster's scheduler, and their merge.
//!
//! The study's runs have a global index over grid points × runs (`g · N + r`, see
//! [`Plan`]). Shard `I` of `K` (0-based, [`Shard`]) does the runs of
//! [`Shard::range`]: `⌊I·T/K⌋ .. ⌊(I+1)·T/K⌋` of the `T` runs, so the shares differ by one
//! run at most. A shard writes into its folder, under names of its own (several shards
//! may share a folder):
//!
//! - `shard-IIII-of-KKKK.csv`: its rows of `runs.csv`, with the header, exactly as a
//!   one-process run writes them;
//! - `shard-IIII-of-KKKK.paths.json`: the decimated paths of its runs among the first
//!   [`PATH_RUNS`] (only the shards holding some), for the merged `paths.svg`;
//! - `shard-IIII-of-KKKK.json` last: the [`Manifest`], naming the study (the scenario's
//!   text and its FNV-1a hash, the seed, the runs, the grid) and the share, with the
//!   hashes of the two other files.
//!
//! Each file is written under a temporary name and renamed when complete, so a retried
//! or pre-empted task leaves no half file, and a shard without its manifest does not
//! count. Running the same shard twice gives identical files: rows depend on `(seed, g,
//! r)` only. A shard keeps no statistics, only the reorder window of
//! [`stream_plan`](crate::montecarlo::stream_plan): its memory does not grow with the runs.
//!
//! [`merge`] checks the shards (one study, every share exactly once, files as their
//! manifest says) before it writes anything, then streams the rows, in index order, into
//! `runs.csv` and the statistics, and writes `summary.json` (and `sweep.csv`): the same
//! bytes as the one-process study, for any `K` and any order of the folders.

use crate::montecarlo::{
    self as mc, MonteCarloError, PATH_RUNS, Plan, Progress, RowStats, RunColumns, RunPath, RunsCsv,
    Study, SweepTally, Tally,
};
use crate::scenario::{FilterSource, FormationSource, LoadOptions, RobotSource, Scenario};
use formation_core::io::AtomicFile;
use serde::{Deserialize, Serialize};
use std::hash::Hasher as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The `format` of a shard manifest.
pub const FORMAT: &str = "formation-montecarlo-shard 1";

/// Why a shard could not be run or shards could not be merged.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ShardError {
    /// A bad `--shard`, `--shards` or scheduler variable.
    #[error("{what} = {value:?}: {reason}")]
    Option {
        /// The option or variable.
        what: String,
        /// Its value.
        value: String,
        /// What is required.
        reason: String,
    },
    /// The shards given to `merge` are not one whole study.
    #[error("{0}")]
    Shards(String),
    /// The study itself failed (bad scenario or options, a write failing).
    #[error(transparent)]
    Study(#[from] MonteCarloError),
    /// The study was interrupted: no shard file was left.
    #[error("{}: no shard file was written", crate::interrupt::MESSAGE)]
    Interrupted,
}

impl ShardError {
    /// Whether the error is bad input (exit status 2), rather than a failed write.
    pub fn is_bad_input(&self) -> bool {
        !matches!(
            self,
            ShardError::Study(MonteCarloError::Io { .. } | MonteCarloError::Threads { .. })
                | ShardError::Interrupted
        )
    }
}

fn option(what: &str, value: impl ToString, reason: impl Into<String>) -> ShardError {
    ShardError::Option {
        what: what.into(),
        value: value.to_string(),
        reason: reason.into(),
    }
}

/// Share `index` (0-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Shard {
    /// I, in `0..count`.
    pub index: usize,
    /// K ≥ 1.
    pub count: usize,
}

impl Shard {
    /// Shard `index` of `count`, checked; `what` names the source in the error.
    ///
    /// # Errors
    /// `count` of 0 or `index ≥ count`.
    pub fn new(index: usize, count: usize, what: &str) -> Result<Self, ShardError> {
        let value = format!("{index}/{count}");
        if count == 0 {
            return Err(option(what, value, "the shard count K must be >= 1"));
        }
        if index >= count {
            return Err(option(
                what,
                value,
                format!("the shard index I must be below K = {count} (shards are 0..K-1)"),
            ));
        }
        Ok(Self { index, count })
    }

    /// `--shard I/K`.
    ///
    /// # Errors
    /// Not two whole numbers `I/K` with `I < K`.
    pub fn parse(text: &str) -> Result<Self, ShardError> {
        let bad = || {
            option(
                "--shard",
                text,
                "must be I/K: two whole numbers, 0 <= I < K",
            )
        };
        let (i, k) = text.split_once('/').ok_or_else(bad)?;
        let num = |s: &str| s.trim().parse::<usize>().map_err(|_| bad());
        Self::new(num(i)?, num(k)?, "--shard")
    }

    /// The global run indices of this share of `total` runs:
    /// `⌊I·total/K⌋ .. ⌊(I+1)·total/K⌋` (sizes differ by at most one).
    pub fn range(&self, total: usize) -> std::ops::Range<usize> {
        let at = |i: usize| ((i as u128 * total as u128) / self.count as u128) as usize;
        at(self.index)..at(self.index + 1)
    }

    /// `shard-IIII-of-KKKK`: the stem of the shard's files.
    pub fn stem(&self) -> String {
        format!("shard-{:04}-of-{:04}", self.index, self.count)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The shard named by a scheduler's environment (`get` reads a variable), when
/// `--shard` was not given, and a sentence saying where it came from:
///
/// - Slurm job arrays: `SLURM_ARRAY_TASK_ID`, `SLURM_ARRAY_TASK_MIN`,
///   `SLURM_ARRAY_TASK_COUNT` (and `SLURM_ARRAY_TASK_STEP` if set): `I = (ID − MIN) /
///   STEP`, `K = COUNT` (`--shards`, if given, must agree);
/// - Kubernetes Indexed Jobs: `JOB_COMPLETION_INDEX` with `--shards K`;
/// - AWS Batch array jobs: `AWS_BATCH_JOB_ARRAY_INDEX` with `--shards K`.
///
/// None when no such variable is set and `--shards` is not given (a whole study).
///
/// # Errors
/// A missing or non-numeric variable, an index out of range, `--shards` without an
/// index, or an index without `--shards`, each naming the variable and its value.
pub fn shard_from_env(
    shards: Option<usize>,
    get: &dyn Fn(&str) -> Option<String>,
) -> Result<Option<(Shard, String)>, ShardError> {
    let num = |var: &str| -> Result<usize, ShardError> {
        let v = get(var).ok_or_else(|| {
            option(
                var,
                "(not set)",
                "must be set: a Slurm array task sets SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT",
            )
        })?;
        v.trim()
            .parse::<usize>()
            .map_err(|_| option(var, &v, "must be a whole number >= 0"))
    };
    if get("SLURM_ARRAY_TASK_ID").is_some() {
        let (id, min, count) = (
            num("SLURM_ARRAY_TASK_ID")?,
            num("SLURM_ARRAY_TASK_MIN")?,
            num("SLURM_ARRAY_TASK_COUNT")?,
        );
        let step = match get("SLURM_ARRAY_TASK_STEP") {
            Some(_) => num("SLURM_ARRAY_TASK_STEP")?.max(1),
            None => 1,
        };
        if id < min || (id - min) % step != 0 {
            return Err(option(
                "SLURM_ARRAY_TASK_ID",
                id,
                format!("is not MIN + j·STEP for SLURM_ARRAY_TASK_MIN = {min}, STEP = {step}"),
            ));
        }
        if let Some(k) = shards
            && k != count
        {
            return Err(option(
                "--shards",
                k,
                format!("disagrees with SLURM_ARRAY_TASK_COUNT = {count}"),
            ));
        }
        let shard = Shard::new((id - min) / step, count, "SLURM_ARRAY_TASK_ID/COUNT")?;
        let from = format!(
            "SLURM_ARRAY_TASK_ID = {id}, SLURM_ARRAY_TASK_MIN = {min}, SLURM_ARRAY_TASK_COUNT = {count}"
        );
        return Ok(Some((shard, from)));
    }
    for var in ["JOB_COMPLETION_INDEX", "AWS_BATCH_JOB_ARRAY_INDEX"] {
        if get(var).is_some() {
            let i = num(var)?;
            let k = shards.ok_or_else(|| {
                option(
                    var,
                    i,
                    "gives the shard index only: give the shard count with --shards K",
                )
            })?;
            let shard = Shard::new(i, k, var)?;
            return Ok(Some((shard, format!("{var} = {i}, --shards {k}"))));
        }
    }
    match shards {
        Some(k) => Err(option(
            "--shards",
            k,
            "needs a shard index: --shard I/K, or SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX or AWS_BATCH_JOB_ARRAY_INDEX (none is set)",
        )),
        None => Ok(None),
    }
}

/// A shard's manifest (`shard-IIII-of-KKKK.json`), written after its other files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: String,
    /// The scenario's name.
    pub scenario: String,
    /// `fnv1a64:` and the 16 hex digits of the FNV-1a hash of the scenario's text.
    pub scenario_hash: String,
    /// Master seed.
    pub seed: u64,
    /// Runs per grid point (`--runs`).
    pub runs: usize,
    /// Grid points (1 without `sweep`).
    pub points: usize,
    /// Runs of the whole study.
    pub total: usize,
    /// This shard's index I.
    pub shard: usize,
    /// The shard count K.
    pub shards: usize,
    /// First global run index done here.
    pub first: usize,
    /// One past the last.
    pub end: usize,
    /// The ultimate bound (37) of each grid point the runs were judged against.
    pub bounds: Vec<Option<f64>>,
    /// The formation-state components `(name, unit)`.
    pub components: Vec<(String, String)>,
    /// The rows' file (in the same folder) and its hash.
    pub rows_file: String,
    /// `fnv1a64:…` of the rows' file.
    pub rows_hash: String,
    /// The paths' file, when this shard holds some of the first [`PATH_RUNS`] runs.
    pub paths_file: Option<String>,
    /// `fnv1a64:…` of the paths' file.
    pub paths_hash: Option<String>,
    /// The folder the scenario's relative robot files are taken from.
    pub scenario_dir: Option<PathBuf>,
    /// Whether robot files outside that folder were allowed.
    pub allow_outside_files: bool,
    /// The scenario's text, as read.
    pub scenario_text: String,
}

/// `fnv1a64:` and the FNV-1a hash of `bytes`, in hex.
pub fn hash(bytes: &[u8]) -> String {
    let mut h = fnv::FnvHasher::default();
    h.write(bytes);
    format!("fnv1a64:{:016x}", h.finish())
}

/// [`hash`] of a file's content, read in pieces (the memory does not grow with the file).
///
/// # Errors
/// The file cannot be read.
pub fn hash_file(path: &Path) -> std::io::Result<String> {
    struct Sink(fnv::FnvHasher);
    impl std::io::Write for Sink {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.write(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    let mut sink = Sink(fnv::FnvHasher::default());
    std::io::copy(&mut std::fs::File::open(path)?, &mut sink)?;
    Ok(format!("fnv1a64:{:016x}", sink.0.finish()))
}

/// The scenario as a shard got it: its text and where it came from.
#[derive(Debug, Clone)]
pub struct Source {
    /// The text (RON).
    pub text: String,
    /// The file's folder (relative robot files), made absolute.
    pub dir: Option<PathBuf>,
    /// The trust it was loaded with.
    pub options: LoadOptions,
}

impl Source {
    /// Reads `path` (the text is kept for the manifest), returning it with its scenario.
    ///
    /// # Errors
    /// As [`Scenario::read_with`].
    pub fn read<F: FormationSource, R: RobotSource, S: FilterSource>(
        path: &Path,
        options: LoadOptions,
    ) -> Result<(Self, Scenario<F, R, S>), crate::ScenarioError> {
        let text = formation_core::LoadError::read(path)?;
        let sc = Scenario::parse_with(&text, &path.display().to_string(), path.parent(), options)?;
        let dir = path
            .parent()
            .map(|d| {
                std::path::absolute(if d.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    d
                })
            })
            .transpose()
            .ok()
            .flatten();
        Ok((Self { text, dir, options }, sc))
    }
}

fn io(path: &Path, e: &dyn std::fmt::Display) -> MonteCarloError {
    MonteCarloError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Runs shard `shard` of the study of `base` (read from `source`: `runs` runs per grid
/// point, `seed`) and writes its files into `out` (see the module docs); returns the
/// manifest written.
///
/// # Errors
/// Bad options or sweep (nothing written), a failed write (the shard's previous files
/// stay), or an interrupt (no file written).
#[allow(clippy::too_many_arguments)]
pub fn run_shard<F: FormationSource, R: RobotSource, S: FilterSource>(
    base: &Scenario<F, R, S>,
    source: &Source,
    runs: usize,
    threads: Option<usize>,
    seed: u64,
    shard: Shard,
    out: &Path,
    progress: &dyn Progress,
) -> Result<Manifest, ShardError> {
    mc::check_options(runs, threads)?;
    let plan = Plan::new(base, runs, seed)?;
    let range = shard.range(plan.total());
    let (threads, _) = mc::threads_for(threads);
    let stem = shard.stem();
    let rows_file = format!("{stem}.csv");
    let components = mc::components_of(plan.first());
    let mut csv = RunsCsv::create_named(out, &rows_file, RunColumns::of(&plan))?;
    let mut paths: Vec<RunPath> = Vec::new();
    let done = mc::stream_plan(
        &plan,
        range.clone(),
        threads,
        progress,
        true,
        &mut |mut r| {
            csv.row(&r)?;
            if let Some(p) = r.path.take() {
                paths.push(p);
            }
            Ok(())
        },
    )?;
    if done.interrupted {
        return Err(ShardError::Interrupted);
    }
    let rows = csv.finish(&components)?;
    let rows_path = out.join(&rows_file);
    rows.commit().map_err(|e| io(&rows_path, &e))?;
    let rows_hash = hash_file(&rows_path).map_err(|e| io(&rows_path, &e))?;
    let (paths_file, paths_hash) = if range.start < PATH_RUNS && !range.is_empty() {
        let name = format!("{stem}.paths.json");
        let text = serde_json::to_string(&paths).expect("paths serialize") + "\n";
        let path = out.join(&name);
        formation_core::io::write_atomic(&path, text.as_bytes()).map_err(|e| io(&path, &e))?;
        (Some(name), Some(hash(text.as_bytes())))
    } else {
        (None, None)
    };
    let manifest = Manifest {
        format: FORMAT.into(),
        scenario: base.name.clone(),
        scenario_hash: hash(source.text.as_bytes()),
        seed,
        runs,
        points: plan.points.len(),
        total: plan.total(),
        shard: shard.index,
        shards: shard.count,
        first: range.start,
        end: range.end,
        bounds: plan.bounds.clone(),
        components,
        rows_file,
        rows_hash,
        paths_file,
        paths_hash,
        scenario_dir: source.dir.clone(),
        allow_outside_files: source.options.allow_outside_files,
        scenario_text: source.text.clone(),
    };
    let path = out.join(format!("{stem}.json"));
    let text = serde_json::to_string_pretty(&manifest).expect("manifest serializes") + "\n";
    let mut f = AtomicFile::create(&path).map_err(|e| io(&path, &e))?;
    f.write_all(text.as_bytes())
        .and_then(|()| f.commit())
        .map_err(|e| io(&path, &e))?;
    Ok(manifest)
}

/// A shard found by [`merge`]: its manifest and its folder.
#[derive(Debug, Clone)]
struct Found {
    manifest: Manifest,
    file: PathBuf,
    dir: PathBuf,
}

/// The manifests in `dirs` (every `shard-*-of-*.json`), each checked against its files.
fn find(dirs: &[PathBuf]) -> Result<Vec<Found>, ShardError> {
    let bad = ShardError::Shards;
    let mut found = Vec::new();
    for dir in dirs {
        let entries = std::fs::read_dir(dir).map_err(|e| {
            bad(format!(
                "{}: cannot read the shard folder: {e}",
                dir.display()
            ))
        })?;
        let mut names: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| {
                p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                    n.starts_with("shard-")
                        && n.ends_with(".json")
                        && !n.ends_with(".paths.json")
                        && n.contains("-of-")
                })
            })
            .collect();
        names.sort();
        if names.is_empty() {
            return Err(bad(format!(
                "{}: no shard manifest (shard-IIII-of-KKKK.json) in this folder",
                dir.display()
            )));
        }
        for file in names {
            let text = formation_core::io::read_text_limited(&file, 1 << 26).map_err(|e| {
                bad(format!(
                    "{}: cannot read the shard manifest: {e}",
                    file.display()
                ))
            })?;
            let manifest: Manifest = serde_json::from_str(&text)
                .map_err(|e| bad(format!("{}: not a shard manifest: {e}", file.display())))?;
            if manifest.format != FORMAT {
                return Err(bad(format!(
                    "{}: format {:?}, this program reads {FORMAT:?}",
                    file.display(),
                    manifest.format
                )));
            }
            found.push(Found {
                manifest,
                file,
                dir: dir.clone(),
            });
        }
    }
    Ok(found)
}

/// Checks that `found` is one whole study, every shard exactly once, and returns the
/// shards in index order.
fn check(mut found: Vec<Found>) -> Result<Vec<Found>, ShardError> {
    let bad = ShardError::Shards;
    let first = found[0].clone();
    let a = &first.manifest;
    for f in &found[1..] {
        let b = &f.manifest;
        let fields: [(&str, String, String); 7] = [
            (
                "scenario",
                format!("{:?}", a.scenario),
                format!("{:?}", b.scenario),
            ),
            (
                "scenario_hash",
                a.scenario_hash.clone(),
                b.scenario_hash.clone(),
            ),
            ("seed", a.seed.to_string(), b.seed.to_string()),
            ("runs", a.runs.to_string(), b.runs.to_string()),
            ("points", a.points.to_string(), b.points.to_string()),
            ("shards", a.shards.to_string(), b.shards.to_string()),
            (
                "bounds",
                format!("{:?}", a.bounds),
                format!("{:?}", b.bounds),
            ),
        ];
        for (name, va, vb) in fields {
            if va != vb {
                return Err(bad(format!(
                    "shards of different studies: {} has {name} {va}, {} has {name} {vb}",
                    first.file.display(),
                    f.file.display()
                )));
            }
        }
    }
    found.sort_by_key(|f| f.manifest.shard);
    let k = a.shards;
    for w in found.windows(2) {
        if w[0].manifest.shard == w[1].manifest.shard {
            return Err(bad(format!(
                "shard {}/{k} is given twice: {} and {}",
                w[0].manifest.shard,
                w[0].file.display(),
                w[1].file.display()
            )));
        }
    }
    let have: Vec<usize> = found.iter().map(|f| f.manifest.shard).collect();
    let missing: Vec<String> = (0..k)
        .filter(|i| have.binary_search(i).is_err())
        .map(|i| format!("{i}/{k}"))
        .collect();
    if !missing.is_empty() {
        return Err(bad(format!(
            "shard{} {} of the study (scenario {:?}, seed {}, {} runs) {} missing: found {} of {k}",
            if missing.len() > 1 { "s" } else { "" },
            missing.join(", "),
            a.scenario,
            a.seed,
            a.total,
            if missing.len() > 1 { "are" } else { "is" },
            found.len()
        )));
    }
    for f in &found {
        let m = &f.manifest;
        let want = Shard::new(m.shard, m.shards, "shard")?.range(m.total);
        if m.first != want.start || m.end != want.end || m.total != m.runs * m.points {
            return Err(bad(format!(
                "{}: runs {}..{} of {}, but shard {}/{} holds runs {}..{}",
                f.file.display(),
                m.first,
                m.end,
                m.total,
                m.shard,
                m.shards,
                want.start,
                want.end
            )));
        }
        let rows = f.dir.join(&m.rows_file);
        let h = hash_file(&rows).map_err(|e| {
            bad(format!(
                "{}: {e} (named by {})",
                rows.display(),
                f.file.display()
            ))
        })?;
        if h != m.rows_hash {
            return Err(bad(format!(
                "{}: its content is not the one {} was written with (hash {h} ≠ {})",
                rows.display(),
                f.file.display(),
                m.rows_hash
            )));
        }
        if let (Some(p), Some(h)) = (&m.paths_file, &m.paths_hash) {
            let path = f.dir.join(p);
            let bytes = std::fs::read(&path).map_err(|e| {
                bad(format!(
                    "{}: {e} (named by {})",
                    path.display(),
                    f.file.display()
                ))
            })?;
            if &hash(&bytes) != h {
                return Err(bad(format!(
                    "{}: its content is not the one {} was written with",
                    path.display(),
                    f.file.display()
                )));
            }
        }
    }
    Ok(found)
}

/// The merged study: what was written, and the scenario (grid point 0) its pictures are
/// drawn for.
#[derive(Debug, Clone)]
pub struct Merged<F: FormationSource, R: RobotSource, S: FilterSource> {
    /// The summary, the statistics and the paths, as [`crate::montecarlo::study`] gives them.
    pub study: Study,
    /// The study's plan (its scenarios and grid).
    pub plan: Plan<F, R, S>,
    /// How many shards were merged.
    pub shards: usize,
}

/// `formation montecarlo merge OUT SHARD_DIR...`: checks the shards found in `dirs` (see
/// the module docs) and writes `out/runs.csv`, `out/summary.json` (and `out/sweep.csv`
/// for a sweep), byte for byte as the one-process study writes them.
///
/// # Errors
/// No shard, shards of different studies, a missing or duplicated shard, a file not as
/// its manifest says (each named; nothing is written), or a failed write.
pub fn merge<F: FormationSource, R: RobotSource, S: FilterSource>(
    out: &Path,
    dirs: &[PathBuf],
) -> Result<Merged<F, R, S>, ShardError> {
    if dirs.is_empty() {
        return Err(ShardError::Shards(
            "no shard folder given: formation montecarlo merge OUT SHARD_DIR...".into(),
        ));
    }
    let found = check(find(dirs)?)?;
    let m0 = found[0].manifest.clone();
    let options = LoadOptions {
        allow_outside_files: m0.allow_outside_files,
    };
    let name = format!("{} (recorded in {})", m0.scenario, found[0].file.display());
    let base: Scenario<F, R, S> = Scenario::parse_with(
        &m0.scenario_text,
        &name,
        m0.scenario_dir.as_deref(),
        options,
    )
    .map_err(|e| ShardError::Shards(format!("the study's scenario: {e}")))?;
    let mut plan = Plan::new(&base, m0.runs, m0.seed)?;
    if plan.points.len() != m0.points {
        return Err(ShardError::Shards(format!(
            "{}: {} grid points, its scenario makes {}",
            found[0].file.display(),
            m0.points,
            plan.points.len()
        )));
    }
    plan.bounds.clone_from(&m0.bounds);
    let swept = plan.sweep.is_some();
    let mut tally = Tally::with_components(m0.components.clone());
    let mut points = SweepTally::new(plan.points.len());
    let mut paths: Vec<RunPath> = Vec::new();
    let created = !out.exists();
    let result = (|| -> Result<(), ShardError> {
        let mut csv = RunsCsv::create_named(out, "runs.csv", RunColumns::of(&plan))?;
        let mut header: Option<csv::StringRecord> = None;
        for f in &found {
            let m = &f.manifest;
            let rows_path = f.dir.join(&m.rows_file);
            let bad = |msg: String| ShardError::Shards(format!("{}: {msg}", rows_path.display()));
            let mut rd = csv::ReaderBuilder::new()
                .has_headers(false)
                .from_path(&rows_path)
                .map_err(|e| bad(e.to_string()))?;
            let mut records = rd.records();
            let h = records
                .next()
                .ok_or_else(|| bad("empty: no header".into()))?
                .map_err(|e| bad(e.to_string()))?;
            match &header {
                None => {
                    csv.raw(&h)?;
                    header = Some(h);
                }
                Some(h0) if *h0 != h => {
                    return Err(bad(format!(
                        "its columns differ from those of {}",
                        found[0].dir.join(&found[0].manifest.rows_file).display()
                    )));
                }
                Some(_) => {}
            }
            let h = header.as_ref().expect("set above");
            let run_col = h.iter().position(|c| c == "run");
            let mut i = m.first;
            for rec in records {
                let rec = rec.map_err(|e| bad(e.to_string()))?;
                if i >= m.end {
                    return Err(bad(format!(
                        "more rows than its runs {}..{}",
                        m.first, m.end
                    )));
                }
                let r = i % m.runs.max(1);
                if run_col.and_then(|k| rec.get(k)) != Some(r.to_string().as_str()) {
                    return Err(bad(format!("row of global run {i} is not run {r}")));
                }
                let stats = RowStats::parse(h, &rec).map_err(|e| bad(format!("run {i}: {e}")))?;
                tally.add_row(&stats);
                if swept {
                    points.add(i / m.runs.max(1), &stats);
                }
                csv.raw(&rec)?;
                i += 1;
            }
            if i != m.end {
                return Err(bad(format!(
                    "{} rows, its manifest says {}",
                    i - m.first,
                    m.end - m.first
                )));
            }
            if let Some(p) = &m.paths_file
                && paths.len() < PATH_RUNS
            {
                let path = f.dir.join(p);
                let text = formation_core::io::read_text_limited(&path, 1 << 30)
                    .map_err(|e| ShardError::Shards(format!("{}: {e}", path.display())))?;
                let mut more: Vec<RunPath> = serde_json::from_str(&text)
                    .map_err(|e| ShardError::Shards(format!("{}: {e}", path.display())))?;
                more.truncate(PATH_RUNS - paths.len());
                paths.append(&mut more);
            }
        }
        let summary = mc::study_summary(&plan, &tally, &points, false);
        csv.commit(&m0.components, out, &summary)?;
        Ok(())
    })();
    if let Err(e) = result {
        if created {
            let _ = std::fs::remove_dir(out);
        }
        return Err(e);
    }
    let summary = mc::study_summary(&plan, &tally, &points, false);
    Ok(Merged {
        study: Study {
            summary,
            tally,
            paths,
        },
        plan,
        shards: found.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn ranges_cover_every_run_once_and_balance() {
        for total in [0usize, 1, 7, 100, 1001] {
            for k in 1..=9 {
                let mut next = 0;
                for i in 0..k {
                    let r = Shard::new(i, k, "t").unwrap().range(total);
                    assert_eq!(r.start, next);
                    assert!(r.len() == total / k || r.len() == total / k + 1);
                    next = r.end;
                }
                assert_eq!(next, total);
            }
        }
    }

    #[test]
    fn bad_shards_are_named() {
        for bad in ["3/2", "0/0", "a/2", "1", "-1/2", "2/2"] {
            let e = Shard::parse(bad).unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
        assert_eq!(Shard::parse("1/4").unwrap(), Shard { index: 1, count: 4 });
    }

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn scheduler_variables() {
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ]);
        let (s, _) = shard_from_env(None, &slurm).unwrap().unwrap();
        assert_eq!(s, Shard { index: 4, count: 8 });
        assert!(shard_from_env(Some(4), &slurm).is_err());
        let k8s = env(&[("JOB_COMPLETION_INDEX", "3")]);
        assert_eq!(
            shard_from_env(Some(4), &k8s).unwrap().unwrap().0,
            Shard { index: 3, count: 4 }
        );
        let e = shard_from_env(None, &k8s).unwrap_err().to_string();
        assert!(
            e.contains("JOB_COMPLETION_INDEX") && e.contains("--shards"),
            "{e}"
        );
        let e = shard_from_env(Some(2), &k8s).unwrap_err().to_string();
        assert!(e.contains("3/2"), "{e}");
        let aws = env(&[("AWS_BATCH_JOB_ARRAY_INDEX", "x1")]);
        let e = shard_from_env(Some(2), &aws).unwrap_err().to_string();
        assert!(
            e.contains("AWS_BATCH_JOB_ARRAY_INDEX") && e.contains("x1"),
            "{e}"
        );
        let partial = env(&[("SLURM_ARRAY_TASK_ID", "0"), ("SLURM_ARRAY_TASK_MIN", "0")]);
        let e = shard_from_env(None, &partial).unwrap_err().to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_COUNT"), "{e}");
        assert!(shard_from_env(None, &env(&[])).unwrap().is_none());
        assert!(shard_from_env(Some(3), &env(&[])).is_err());
    }
}
