//! Sweeps: a grid of settings times seeds, each an ordinary `train` run in its own directory
//! (`DIR/<setting>/seed-<n>`), run a few at a time on this machine or emitted as a Slurm job
//! array (or a GNU parallel list) for a cluster; no scheduler of our own.
//!
//! A sweep directory keeps its manifest (`sweep.json`: the base config, its fingerprint, the
//! grid and the seeds). Running the same sweep again skips finished runs (those with a
//! `result.json`), resumes interrupted ones from their checkpoint and starts the rest, so a
//! sweep stopped at any moment loses no finished run. A directory that holds a sweep of
//! another base config is refused.
//!
//! Every run is a child `prm-ddpg train` process, so a run of a sweep is exactly the run
//! `train` gives with the same `--config`, `--set` and `--seed`.

pub mod report;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

use crate::config::{ExperimentConfig, Override, apply_overrides};
use crate::error::{Error, Result};
use crate::experiment::EnsembleFile;
use crate::io::write_atomic;
use crate::rl::Combine;
use crate::run_dir::{BEST_FILE, CHECKPOINT_FILE, ENSEMBLE_FILE};

/// The manifest of a sweep directory.
pub const MANIFEST_FILE: &str = "sweep.json";
/// What a finished run writes (`train --result-json`): its presence marks the run done.
pub const RESULT_FILE: &str = "result.json";
/// A run's standard output and error.
pub const LOG_FILE: &str = "train.log";
/// The run list of `--emit`: one `prm-ddpg train` command a line.
pub const RUNS_FILE: &str = "runs.txt";
/// The Slurm job-array script of `--emit slurm`.
pub const SLURM_FILE: &str = "sweep.sbatch";
/// Most runs in one sweep: settings times seeds.
pub const MAX_RUNS: usize = 10_000;
/// Most seeds in one range.
const MAX_SEEDS: u64 = 1_000;

/// One `--set key=v1,v2,...` axis of the grid.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Axis {
    /// Dotted config key.
    pub key: String,
    /// Its values, as written (TOML).
    pub values: Vec<String>,
}

impl std::str::FromStr for Axis {
    type Err = Error;

    /// `key=v1,v2`: commas inside `[...]`, `{...}` or quotes belong to a value, so
    /// `agent.actor_hidden=[64,64],[128,128]` is two values.
    fn from_str(s: &str) -> Result<Self> {
        let Some((key, text)) = s.split_once('=') else {
            return Err(Error::Usage(format!(
                "--set {s:?}: write KEY=V1,V2,..., for example --set agent.actor_lr=1e-4,3e-4"
            )));
        };
        let values = split_values(text);
        if values.is_empty() || values.iter().any(String::is_empty) {
            return Err(Error::Usage(format!("--set {s:?}: give one or more values separated by commas")));
        }
        // Checked here so a misspelt key fails before any run starts.
        for v in &values {
            format!("{}={v}", key.trim()).parse::<Override>()?;
        }
        Ok(Self { key: key.trim().to_string(), values })
    }
}

/// Splits `text` at top-level commas.
fn split_values(text: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None::<char>);
    for c in text.chars() {
        match (quote, c) {
            (Some(q), _) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(cur.trim().to_string());
                cur.clear();
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur.trim().to_string());
    out
}

/// Parses `--seeds`: `1-5`, `1,2,7` or a mix (`1-3,10`), in order, without repeats.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>> {
    let bad =
        |why: &str| Error::Usage(format!("--seeds {text:?}: {why}: write a range such as 1-5 or a list such as 1,2,7"));
    let mut seeds = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (a.trim().parse::<u64>(), b.trim().parse::<u64>()),
            None => (part.parse::<u64>(), part.parse::<u64>()),
        };
        let (Ok(lo), Ok(hi)) = (lo, hi) else { return Err(bad("not a number")) };
        if hi < lo || hi - lo >= MAX_SEEDS {
            return Err(bad(&format!("a range must go up and hold at most {MAX_SEEDS} seeds")));
        }
        for s in lo..=hi {
            if !seeds.contains(&s) {
                seeds.push(s);
            }
        }
    }
    if seeds.is_empty() {
        return Err(bad("no seeds"));
    }
    Ok(seeds)
}

/// One run of the sweep.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SweepRun {
    /// The setting's directory name (`base` when the grid is empty).
    pub setting: String,
    /// Its overrides, `key=value`, in grid order.
    pub overrides: Vec<String>,
    /// The master seed.
    pub seed: u64,
}

impl SweepRun {
    /// The run's directory inside the sweep directory `dir`.
    pub fn dir(&self, dir: &Path) -> PathBuf {
        dir.join(&self.setting).join(format!("seed-{}", self.seed))
    }
}

/// Where a run stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunState {
    /// `result.json` is there: nothing to do.
    Finished,
    /// A checkpoint is there: resume it.
    Interrupted,
    /// Nothing yet.
    New,
}

/// The state of `run` in the sweep directory `dir`.
pub fn run_state(run: &SweepRun, dir: &Path) -> RunState {
    let d = run.dir(dir);
    if d.join(RESULT_FILE).is_file() {
        RunState::Finished
    } else if d.join(CHECKPOINT_FILE).is_file() {
        RunState::Interrupted
    } else {
        RunState::New
    }
}

/// A sweep directory's manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The base experiment file, as given.
    pub base_config: PathBuf,
    /// Fingerprint (CRC-32) of the base config as resolved, defaults included: two files that
    /// say the same experiment have the same one.
    pub base_fingerprint: u32,
    /// The grid of the latest invocation.
    pub grid: Vec<Axis>,
    /// Its seeds.
    pub seeds: Vec<u64>,
    /// Every run the directory holds, of this and earlier invocations, in order.
    pub runs: Vec<SweepRun>,
}

/// The runs of `grid` times `seeds`, settings in grid order (the last axis fastest), each
/// setting's seeds in order.
pub fn grid_runs(grid: &[Axis], seeds: &[u64]) -> Result<Vec<SweepRun>> {
    let settings = grid.iter().try_fold(1usize, |n, a| n.checked_mul(a.values.len()));
    match settings.and_then(|n| n.checked_mul(seeds.len())) {
        Some(n) if n <= MAX_RUNS => {}
        _ => return Err(Error::Usage(format!("the sweep has more than {MAX_RUNS} runs: use fewer values or seeds"))),
    }
    let mut combos: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for axis in grid {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                axis.values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push((axis.key.clone(), v.clone()));
                    c
                })
            })
            .collect();
    }
    let mut runs = Vec::new();
    for combo in combos {
        let setting = setting_name(&combo);
        let overrides: Vec<String> = combo.iter().map(|(k, v)| format!("{k}={v}")).collect();
        for &seed in seeds {
            runs.push(SweepRun { setting: setting.clone(), overrides: overrides.clone(), seed });
        }
    }
    Ok(runs)
}

/// A setting's directory name: `key-value` pairs joined by `+`, reduced to letters, digits and
/// `._-`, so any value makes one safe path component.
fn setting_name(combo: &[(String, String)]) -> String {
    if combo.is_empty() {
        return "base".to_string();
    }
    let clean = |s: &str| -> String {
        let t: String =
            s.chars().map(|c| if c.is_ascii_alphanumeric() || "._-".contains(c) { c } else { '-' }).collect();
        t.trim_matches('-').trim_start_matches('.').to_string()
    };
    combo.iter().map(|(k, v)| format!("{}-{}", clean(k), clean(v))).collect::<Vec<_>>().join("+")
}

/// Checks every setting against the base config (unknown keys, wrong types, values out of
/// range) before anything runs, naming the setting.
fn check_settings(base: &ExperimentConfig, base_path: &Path, runs: &[SweepRun]) -> Result<()> {
    let mut seen = BTreeSet::new();
    for run in runs {
        if !seen.insert(&run.setting) {
            continue;
        }
        let overrides: Vec<Override> = run.overrides.iter().map(|s| s.parse()).collect::<Result<_>>()?;
        apply_overrides(base, &overrides, base_path)
            .map_err(|e| Error::Usage(format!("sweep setting {}: {e}", run.setting)))?;
    }
    Ok(())
}

/// Loads the base config and writes (or checks) the manifest of the sweep in `dir`. Returns
/// the manifest with this invocation's runs merged in.
pub fn prepare(base_path: &Path, grid: &[Axis], seeds: &[u64], dir: &Path) -> Result<Manifest> {
    let base = ExperimentConfig::load(base_path)?;
    let runs = grid_runs(grid, seeds)?;
    check_settings(&base, base_path, &runs)?;
    let toml = crate::experiment::config_to_toml(&base)?;
    let fingerprint = crate::io::crc32(toml.as_bytes());
    let file = dir.join(MANIFEST_FILE);
    let mut all = Vec::new();
    if file.exists() {
        let old: Manifest = read_manifest(dir)?;
        if old.base_fingerprint != fingerprint {
            return Err(Error::Usage(format!(
                "{} holds a sweep of another base config ({}): pass the same --config, or a new --out",
                dir.display(),
                old.base_config.display()
            )));
        }
        all = old.runs;
    }
    for r in runs {
        if !all.contains(&r) {
            all.push(r);
        }
    }
    let manifest = Manifest {
        base_config: base_path.to_path_buf(),
        base_fingerprint: fingerprint,
        grid: grid.to_vec(),
        seeds: seeds.to_vec(),
        runs: all,
    };
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "cannot create sweep directory", e))?;
    let json = serde_json::to_vec_pretty(&manifest).map_err(|e| Error::internal(format!("cannot write JSON: {e}")))?;
    write_atomic(&file, &json)?;
    Ok(manifest)
}

/// Reads the manifest of the sweep directory `dir`.
pub fn read_manifest(dir: &Path) -> Result<Manifest> {
    let file = dir.join(MANIFEST_FILE);
    let text = crate::io::read_text_limited(&file, 64 << 20, "sweep manifest").map_err(|e| match e {
        Error::Io { .. } if !file.exists() => {
            Error::Usage(format!("{}: no {MANIFEST_FILE}: pass a directory written by `prm-ddpg sweep`", dir.display()))
        }
        other => other,
    })?;
    serde_json::from_str(&text)
        .map_err(|e| Error::parse(&file, format!("{e}: the manifest is damaged; run the sweep again to rewrite it")))
}

/// This invocation's runs: the manifest's runs of `grid` times `seeds`.
pub fn selected(manifest: &Manifest) -> Result<Vec<SweepRun>> {
    grid_runs(&manifest.grid, &manifest.seeds)
}

/// The `train` arguments of `run` (without the program name): a fresh start, or a resume when
/// its checkpoint is there.
pub fn train_args(manifest: &Manifest, run: &SweepRun, dir: &Path) -> Vec<String> {
    let d = run.dir(dir);
    let into = if run_state(run, dir) == RunState::Interrupted { "--resume" } else { "--out" };
    let mut args = vec!["train".to_string(), "--config".to_string(), manifest.base_config.display().to_string()];
    args.extend([into.to_string(), d.display().to_string()]);
    for o in &run.overrides {
        args.extend(["--set".to_string(), o.clone()]);
    }
    args.extend(["--seed".to_string(), run.seed.to_string(), "--quiet".to_string()]);
    args.extend(["--result-json".to_string(), d.join(RESULT_FILE).display().to_string()]);
    args
}

/// Quotes `s` for a POSIX shell when it holds anything but safe characters.
fn shell_quote(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Writes `runs.txt` (one `prm-ddpg train` command a line, every run of the manifest not yet
/// finished) and the Slurm array script `sweep.sbatch` (`%jobs` running at once) into `dir`.
/// Returns the files written and the number of runs listed.
pub fn emit(manifest: &Manifest, dir: &Path, program: &str, jobs: usize) -> Result<(Vec<PathBuf>, usize)> {
    let todo: Vec<&SweepRun> = manifest.runs.iter().filter(|r| run_state(r, dir) != RunState::Finished).collect();
    let mut lines = String::new();
    for run in &todo {
        let mut words = vec![shell_quote(program)];
        words.extend(train_args(manifest, run, dir).iter().map(|a| shell_quote(a)));
        lines += &words.join(" ");
        lines += "\n";
    }
    let runs_file = dir.join(RUNS_FILE);
    write_atomic(&runs_file, lines.as_bytes())?;
    let mut written = vec![runs_file.clone()];
    if !todo.is_empty() {
        let runs_abs = std::path::absolute(&runs_file).unwrap_or(runs_file);
        let logs = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
        let script = format!(
            "#!/bin/bash\n\
             # A Slurm job array over the runs of {runs}: task i runs line i+1, an ordinary\n\
             # `prm-ddpg train`. Submit with: sbatch {script}\n\
             #SBATCH --job-name=prm-ddpg-sweep\n\
             #SBATCH --array=0-{last}%{jobs}\n\
             #SBATCH --cpus-per-task=2\n\
             #SBATCH --output={logs}/slurm-%A_%a.out\n\
             set -euo pipefail\n\
             line=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" {runs})\n\
             eval \"$line\"\n",
            runs = shell_quote(&runs_abs.display().to_string()),
            script = SLURM_FILE,
            last = todo.len() - 1,
            jobs = jobs.max(1),
            logs = logs.display(),
        );
        let p = dir.join(SLURM_FILE);
        write_atomic(&p, script.as_bytes())?;
        written.push(p);
    }
    Ok((written, todo.len()))
}

/// How one run of a local sweep ended.
#[derive(Debug, Clone, PartialEq)]
pub struct RunEnd {
    /// The run.
    pub run: SweepRun,
    /// Skipped (already finished), or the child's exit status (0: finished).
    pub skipped: bool,
    /// Exit code of the child (`None` when skipped or killed by a signal).
    pub code: Option<i32>,
}

/// Runs every run of this invocation not yet finished with `program` (`prm-ddpg`), `jobs` at
/// a time, each child's output in its run's `train.log`; `report` is told when each run ends
/// (from the thread that ran it). A failed run does not stop the others.
pub fn run_local(
    manifest: &Manifest,
    dir: &Path,
    program: &Path,
    jobs: usize,
    report: &(dyn Fn(usize, usize, &RunEnd) + Sync),
) -> Result<Vec<RunEnd>> {
    let runs = selected(manifest)?;
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let ends: Mutex<Vec<(usize, RunEnd)>> = Mutex::new(Vec::new());
    let first_error: Mutex<Option<Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, runs.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(run) = runs.get(i) else { break };
                    let end = match run_one(manifest, run, dir, program) {
                        Ok(end) => end,
                        Err(e) => {
                            if let Ok(mut slot) = first_error.lock() {
                                slot.get_or_insert(e);
                            }
                            break;
                        }
                    };
                    let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                    report(n, runs.len(), &end);
                    if let Ok(mut v) = ends.lock() {
                        v.push((i, end));
                    }
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(e);
    }
    let mut ends = ends.into_inner().map_err(|_| Error::internal("a sweep thread panicked"))?;
    ends.sort_by_key(|(i, _)| *i);
    Ok(ends.into_iter().map(|(_, e)| e).collect())
}

/// Writes `DIR/<setting>/ensemble.toml` ([`ENSEMBLE_FILE`]) for every setting of this
/// invocation whose seeds (two or more) have all finished, listing each seed's `best.bin` with
/// the critic rule, so `eval --checkpoint DIR/<setting>` drives the setting's seeds as one
/// policy (docs/generalist.md, "Ensembles of training seeds"). Returns the files written.
pub fn write_ensembles(manifest: &Manifest, dir: &Path) -> Result<Vec<PathBuf>> {
    let runs = selected(manifest)?;
    let settings: BTreeSet<&str> = runs.iter().map(|r| r.setting.as_str()).collect();
    let mut written = Vec::new();
    for setting in settings {
        let seeds: Vec<&SweepRun> = runs.iter().filter(|r| r.setting == setting).collect();
        let finished =
            seeds.iter().all(|r| run_state(r, dir) == RunState::Finished && r.dir(dir).join(BEST_FILE).is_file());
        if seeds.len() < 2 || !finished {
            continue;
        }
        let members: Vec<PathBuf> =
            seeds.iter().map(|r| Path::new(&format!("seed-{}", r.seed)).join(BEST_FILE)).collect();
        let list = EnsembleFile { members, combine: Combine::Critic };
        let body = toml::to_string(&list).map_err(|e| Error::internal(format!("cannot write TOML: {e}")))?;
        let text = format!(
            "# The seeds of setting {setting} of this sweep as one policy: eval --checkpoint {}\n{body}",
            dir.join(setting).display()
        );
        let file = dir.join(setting).join(ENSEMBLE_FILE);
        write_atomic(&file, text.as_bytes())?;
        written.push(file);
    }
    Ok(written)
}

fn run_one(manifest: &Manifest, run: &SweepRun, dir: &Path, program: &Path) -> Result<RunEnd> {
    if run_state(run, dir) == RunState::Finished {
        return Ok(RunEnd { run: run.clone(), skipped: true, code: None });
    }
    let d = run.dir(dir);
    std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, "cannot create run directory", e))?;
    let log_path = d.join(LOG_FILE);
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .map_err(|e| Error::io(&log_path, "cannot open", e))?;
    let err = log.try_clone().map_err(|e| Error::io(&log_path, "cannot open", e))?;
    let status = Command::new(program)
        .args(train_args(manifest, run, dir))
        .stdout(log)
        .stderr(err)
        .status()
        .map_err(|e| Error::io(program, "cannot start", e))?;
    Ok(RunEnd { run: run.clone(), skipped: false, code: status.code() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_split_at_top_level_commas_only() {
        let a: Axis = "agent.actor_hidden=[64,64],[128, 128]".parse().unwrap();
        assert_eq!(a.values, vec!["[64,64]", "[128, 128]"]);
        let a: Axis = "scenario.map_order=turn,\"random\"".parse().unwrap();
        assert_eq!(a.values, vec!["turn", "\"random\""]);
        assert!("agent.actor_lr=".parse::<Axis>().is_err());
        assert!("agent.actor_lr=1,,2".parse::<Axis>().is_err());
        assert!("nokey".parse::<Axis>().is_err());
    }

    #[test]
    fn seeds_take_ranges_and_lists() {
        assert_eq!(parse_seeds("1-3,7,2").unwrap(), vec![1, 2, 3, 7]);
        assert!(parse_seeds("3-1").is_err());
        assert!(parse_seeds("x").is_err());
        assert!(parse_seeds("0-100000").is_err());
    }

    #[test]
    fn the_grid_is_every_combination_times_seeds_in_safe_directories() {
        let grid: Vec<Axis> =
            vec!["agent.actor_lr=1e-4,3e-4".parse().unwrap(), "agent.actor_hidden=[64,64]".parse().unwrap()];
        let runs = grid_runs(&grid, &[1, 2]).unwrap();
        assert_eq!(runs.len(), 4);
        assert_eq!(runs[0].setting, "agent.actor_lr-1e-4+agent.actor_hidden-64-64");
        assert_eq!(runs[0].overrides, vec!["agent.actor_lr=1e-4", "agent.actor_hidden=[64,64]"]);
        assert_eq!((runs[1].seed, runs[2].setting.contains("3e-4")), (2, true));
        assert_eq!(grid_runs(&[], &[5]).unwrap()[0].setting, "base");
        let odd = setting_name(&[("map.train".into(), "\"../../etc\"".into())]);
        assert!(!odd.contains('/') && !odd.starts_with('.'), "{odd}");
    }
}
