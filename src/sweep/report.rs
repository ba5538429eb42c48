//! `sweep report DIR`: per setting, success and collisions over seeds on scenarios common to
//! every run, training time, and the learning curves with their spread, as rliable and the RL
//! zoo report them: mean, interquartile mean, a bootstrap 95% interval of the mean, and the
//! worst seed, never the best alone.
//!
//! Success is measured anew for every finished run: its `best.bin` drives the same scenarios
//! (the run's validation worlds, drawn from one report seed for every run), so two seeds are
//! compared on the same cases rather than on the cases each drew with its own seed. These are
//! validation scenarios, which picked `best.bin`: quote test figures from `eval`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Manifest, RESULT_FILE, SweepRun, read_manifest};
use crate::error::{Error, Result};
use crate::experiment::{eval_scenarios, evaluate, load_policy, load_train_worlds, load_validation_worlds};
use crate::plot::curves::{comparison_chart, log_points};
use crate::plot::{Chart, render_charts};
use crate::run_dir::{BEST_FILE, CONFIG_FILE, EVAL_LOG, TRAIN_LOG};
use crate::stats::{bootstrap_mean_interval, interquartile_mean};

/// Bootstrap resamples of the interval of the mean.
const RESAMPLES: usize = 10_000;

/// One finished run, measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunScore {
    /// The seed.
    pub seed: u64,
    /// Success on the common scenarios.
    pub success: f64,
    /// Collisions on them.
    pub collision: f64,
    /// Training wall-clock seconds over every invocation (from `train.csv`'s speeds; none
    /// before its first log row).
    pub train_seconds: Option<f64>,
}

/// A statistic over seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OverSeeds {
    /// Mean.
    pub mean: f64,
    /// Interquartile mean.
    pub iqm: f64,
    /// Bootstrap 95% interval of the mean.
    pub ci95: (f64, f64),
}

impl OverSeeds {
    fn of(values: &[f64], seed: u64) -> Option<Self> {
        let mean = values.iter().sum::<f64>() / values.len().max(1) as f64;
        Some(Self {
            mean,
            iqm: interquartile_mean(values.to_vec())?,
            ci95: bootstrap_mean_interval(values, RESAMPLES, seed)?,
        })
    }
}

/// One setting over its seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SettingReport {
    /// The setting's directory name.
    pub setting: String,
    /// Its overrides.
    pub overrides: Vec<String>,
    /// Finished runs, by seed.
    pub runs: Vec<RunScore>,
    /// Seeds of the sweep not finished yet.
    pub missing: Vec<u64>,
    /// Success over seeds.
    pub success: Option<OverSeeds>,
    /// Collisions over seeds.
    pub collision: Option<OverSeeds>,
    /// Mean training time, seconds.
    pub train_seconds_mean: Option<f64>,
    /// The seed with the lowest success, and that success.
    pub worst: Option<(u64, f64)>,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepReport {
    /// The seed the common scenarios were drawn from.
    pub scenario_seed: u64,
    /// Per setting, in the manifest's order.
    pub settings: Vec<SettingReport>,
}

/// Measures every finished run of the sweep in `dir` (its `manifest`) on scenarios drawn from
/// `scenario_seed`.
/// Unfinished runs are listed as missing, not guessed.
pub fn build(dir: &Path, manifest: &Manifest, scenario_seed: u64) -> Result<SweepReport> {
    let mut settings: Vec<SettingReport> = Vec::new();
    for run in &manifest.runs {
        let at = match settings.iter().position(|s| s.setting == run.setting) {
            Some(i) => i,
            None => {
                settings.push(SettingReport {
                    setting: run.setting.clone(),
                    overrides: run.overrides.clone(),
                    runs: Vec::new(),
                    missing: Vec::new(),
                    success: None,
                    collision: None,
                    train_seconds_mean: None,
                    worst: None,
                });
                settings.len() - 1
            }
        };
        let s = &mut settings[at];
        if run.dir(dir).join(RESULT_FILE).is_file() {
            s.runs.push(score(run, dir, scenario_seed)?);
        } else {
            s.missing.push(run.seed);
        }
    }
    for s in &mut settings {
        s.runs.sort_by_key(|r| r.seed);
        let success: Vec<f64> = s.runs.iter().map(|r| r.success).collect();
        let collision: Vec<f64> = s.runs.iter().map(|r| r.collision).collect();
        s.success = OverSeeds::of(&success, scenario_seed);
        s.collision = OverSeeds::of(&collision, scenario_seed);
        let times: Vec<f64> = s.runs.iter().filter_map(|r| r.train_seconds).collect();
        s.train_seconds_mean = (!times.is_empty()).then(|| times.iter().sum::<f64>() / times.len() as f64);
        s.worst = s.runs.iter().min_by(|a, b| a.success.total_cmp(&b.success)).map(|r| (r.seed, r.success));
    }
    Ok(SweepReport { scenario_seed, settings })
}

/// One run's `best.bin` on the common scenarios, and its training time.
fn score(run: &SweepRun, dir: &Path, scenario_seed: u64) -> Result<RunScore> {
    let d = run.dir(dir);
    let (agent, mut cfg) = load_policy(&d.join(BEST_FILE))?;
    // The run's own config names its maps relative to itself.
    let config_path = d.join(CONFIG_FILE);
    // The training worlds only where they are the validation worlds: a run with worlds of its
    // own to validate on need not generate hundreds of training worlds to be scored.
    let train = if cfg.map.has_validation() { Vec::new() } else { load_train_worlds(&cfg, &config_path)? };
    let worlds = load_validation_worlds(&cfg, &config_path, &train)?;
    cfg.seed = scenario_seed;
    let e = if cfg.task == crate::config::Task::Grid {
        crate::train::evaluate_grid_policy(&agent, &cfg, &worlds)?
    } else {
        evaluate(&agent, &cfg, &worlds, &eval_scenarios(&cfg, &worlds)?, 0)?
    };
    Ok(RunScore { seed: run.seed, success: e.success, collision: e.collision, train_seconds: train_seconds(&d)? })
}

/// Wall-clock training time from `train.csv`: each interval's steps over its speed (none when
/// the log has no row yet).
fn train_seconds(run_dir: &Path) -> Result<Option<f64>> {
    let points = log_points(&run_dir.join(TRAIN_LOG.name), "step", "steps_per_sec")?;
    if points.is_empty() {
        return Ok(None);
    }
    let mut last = 0.0;
    let mut total = 0.0;
    for (step, speed) in points {
        if speed > 0.0 {
            total += (step - last) / speed;
        }
        last = step;
    }
    Ok(Some(total))
}

fn pct(v: f64) -> String {
    format!("{:.1}", 100.0 * v)
}

impl SweepReport {
    /// The table as Markdown.
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "Sweep report: each finished run's best.bin on the same validation scenarios (scenario seed {}); \
             mean, interquartile mean and bootstrap 95% interval of the mean over seeds.\n\n",
            self.scenario_seed
        );
        s += "| Setting | Seeds | Success % mean [95% CI] | Success IQM % | Worst seed (success %) | Collision % mean [95% CI] | Training time (s) | Missing seeds |\n";
        s += "|---|---|---|---|---|---|---|---|\n";
        for r in &self.settings {
            let over = |o: &Option<OverSeeds>| {
                o.map_or("-".to_string(), |o| format!("{} [{}, {}]", pct(o.mean), pct(o.ci95.0), pct(o.ci95.1)))
            };
            let missing = if r.missing.is_empty() {
                "-".to_string()
            } else {
                r.missing.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")
            };
            s += &format!(
                "| {} | {} | {} | {} | {} | {} | {} | {missing} |\n",
                r.setting,
                r.runs.len(),
                over(&r.success),
                r.success.map_or("-".to_string(), |o| pct(o.iqm)),
                r.worst.map_or("-".to_string(), |(seed, v)| format!("{seed} ({})", pct(v))),
                over(&r.collision),
                r.train_seconds_mean.map_or("-".to_string(), |t| format!("{t:.0}")),
            );
        }
        s
    }

    /// One row per run, then nothing else: a tidy table for any plotting tool.
    pub fn csv(&self) -> String {
        let mut s = String::from("setting,seed,success,collision,train_seconds\n");
        for r in &self.settings {
            for run in &r.runs {
                let t = run.train_seconds.map_or(String::new(), |t| format!("{t:.1}"));
                s += &format!("{},{},{:.4},{:.4},{t}\n", r.setting, run.seed, run.success, run.collision);
            }
        }
        s
    }
}

/// The learning curves (`eval.csv` success against step) of every setting: the mean over its
/// finished seeds, and the lowest and highest seed thin beside it.
fn curves(dir: &Path, manifest: &Manifest, report: &SweepReport) -> Result<Vec<Chart>> {
    let groups: Vec<(String, Vec<PathBuf>)> = report
        .settings
        .iter()
        .map(|r| {
            let finished = manifest
                .runs
                .iter()
                .filter(|x| x.setting == r.setting)
                .map(|x| x.dir(dir))
                .filter(|d| d.join(RESULT_FILE).is_file() && d.join(EVAL_LOG.name).is_file())
                .collect();
            (r.setting.clone(), finished)
        })
        .collect();
    Ok(vec![comparison_chart(&groups)?])
}

/// Builds the report of the sweep in `dir` and writes `report.md`, `report.csv`,
/// `report.json` and `curves.png` there. Returns the report and the files.
pub fn write(dir: &Path, scenario_seed: u64) -> Result<(SweepReport, Vec<PathBuf>)> {
    let manifest = read_manifest(dir)?;
    let report = build(dir, &manifest, scenario_seed)?;
    let json = serde_json::to_string_pretty(&report).map_err(|e| Error::internal(format!("cannot write JSON: {e}")))?;
    let mut written = Vec::new();
    for (name, text) in [("report.md", report.markdown()), ("report.csv", report.csv()), ("report.json", json + "\n")] {
        let p = dir.join(name);
        crate::io::write_atomic(&p, text.as_bytes())?;
        written.push(p);
    }
    let charts = curves(dir, &manifest, &report)?;
    if charts.iter().any(|c| !c.series.is_empty()) {
        let p = dir.join("curves.png");
        render_charts(&charts, 1, &p)?;
        written.push(p);
    }
    Ok((report, written))
}
