//! Benchmark suites (`eval --suite DIR|FILE`): every map of a folder or a list file through
//! the same [`Evaluator`], with the same methods, seed and options, and one table over all of
//! them.
//!
//! One map's result is a whole [`Report`], exactly what `eval --map` would give for it, so a
//! suite adds nothing to what a run measures; it only sums runs over maps (rates with Wilson
//! intervals, the median length ratio, the worst maps by name) and, for BARN worlds under
//! `--barn`, scores each run with the benchmark's metric.
//!
//! Maps run on several threads, one map at a time per thread, taken from a shared counter;
//! each map's evaluation is seeded by the plan alone (not by thread or order), and results are
//! put back in map order, so the files are byte-identical for any number of threads.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

use super::report::squeeze_note;
use super::{Case, EvalPlan, Evaluator, Method, Report, Run, RunOutcome};
use crate::config::ExperimentConfig;
use crate::error::{Error, Result};
use crate::sim::barn;
use crate::sim::geometry::Real;
use crate::sim::maps::load_map;
use crate::sim::world::World;
use crate::stats::{median, wilson_interval};

/// File endings a suite folder's maps have (TOML maps, ROS `.yaml` maps, Gazebo worlds);
/// everything else in the folder (READMEs, licences, `.npy` paths, images) is skipped.
pub use crate::sim::maps::MAP_EXTENSIONS;

/// Largest list file read, bytes: a million map paths is far past any suite, and the bound
/// keeps a wrong argument (a disk image) from filling memory.
const MAX_LIST_FILE_BYTES: u64 = 64 * 1024 * 1024;

/// Most maps in one suite: BARN has 300, a generated suite a few hundred per kind.
pub const MAX_SUITE_MAPS: usize = 100_000;

/// How many worst maps the table names per method.
pub const WORST_MAPS: usize = 5;

/// The maps of `arg`: a folder's files ending in [`MAP_EXTENSIONS`], sorted by name, or the
/// paths of a list file (one a line, relative to the list file, `#` starts a comment).
///
/// Fails naming the folder when it holds no map, and naming the list file and line when a
/// listed map does not exist, so a typo is found before minutes of evaluation.
pub fn suite_maps(arg: &Path) -> Result<Vec<PathBuf>> {
    let maps = if arg.is_dir() {
        let maps = crate::sim::maps::maps_in_folder(arg)?;
        if maps.is_empty() {
            return Err(Error::Usage(format!(
                "--suite {}: the folder holds no map (files ending in .{}): pass a folder of maps or a list file",
                arg.display(),
                MAP_EXTENSIONS.join(", .")
            )));
        }
        maps
    } else if arg.is_file() {
        let text = crate::io::read_text_limited(arg, MAX_LIST_FILE_BYTES, "suite list file")?;
        let base = arg.parent().unwrap_or(Path::new(""));
        let mut maps = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let entry = line.split('#').next().unwrap_or("").trim();
            if entry.is_empty() {
                continue;
            }
            let path = base.join(entry);
            if !path.is_file() {
                return Err(Error::Usage(format!(
                    "{} line {}: map {} does not exist (paths are relative to the list file): fix or remove the line",
                    arg.display(),
                    i + 1,
                    path.display()
                )));
            }
            maps.push(path);
        }
        if maps.is_empty() {
            return Err(Error::Usage(format!(
                "--suite {}: the list file names no map: write one map path per line",
                arg.display()
            )));
        }
        maps
    } else {
        return Err(Error::Usage(format!(
            "--suite {}: no such folder or list file: pass a folder of maps or a file listing them",
            arg.display()
        )));
    };
    if maps.len() > MAX_SUITE_MAPS {
        return Err(Error::Usage(format!(
            "--suite {}: {} maps, more than {MAX_SUITE_MAPS}: split the suite",
            arg.display(),
            maps.len()
        )));
    }
    Ok(maps)
}

/// Sets BARN's protocol on `cfg`: success within [`barn::SUCCESS_RADIUS`] of the goal and a
/// [`barn::TIME_LIMIT_S`] limit, whatever the settings file said, so suite results compare
/// with the benchmark's.
pub fn apply_barn_protocol(cfg: &mut ExperimentConfig) {
    cfg.drive.goal_tolerance = barn::SUCCESS_RADIUS;
    cfg.drive.time_limit_s = barn::TIME_LIMIT_S;
    cfg.drive.time_per_metre_s = 0.0;
}

/// How every map of a suite is run.
#[derive(Debug, Clone)]
pub struct SuiteOptions {
    /// Random start-goal pairs per map, or `None` for each map's own query over `plan.runs`
    /// planner seeds.
    pub scenarios: Option<usize>,
    /// Smallest start-goal distance of the scenarios, metres.
    pub min_distance: Real,
    /// BARN's protocol: the map's query (BARN's start and goal), facing +y, and the metric.
    /// Every map must be a BARN `world_N.world` with its `path_N.npy` beside it. The drive
    /// limits are the evaluator's: set them with [`apply_barn_protocol`].
    pub barn: bool,
    /// Threads (at least 1).
    pub jobs: usize,
    /// The policy's own robot radius when the radius driven differs from it (`--radius` with
    /// a policy method), metres: stated in the table header.
    pub policy_radius: Option<Real>,
    /// Show a progress bar over maps on standard error.
    pub progress: bool,
}

/// BARN's scores of one map's runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BarnScores {
    /// The reference length from `path_N.npy`, metres.
    pub reference_length: Real,
    /// The metric of every run, in the order of the report's records.
    pub metric: Vec<Real>,
}

/// One map's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapResult {
    /// The map's file name, as tables show it.
    pub name: String,
    /// The map file.
    pub file: PathBuf,
    /// What `eval --map` gives for it.
    pub report: Report,
    /// BARN's scores, under `--barn`.
    pub barn: Option<BarnScores>,
}

impl MapResult {
    /// The success fraction of `method` on this map (0 when it did not run).
    pub fn success_rate(&self, method: Method) -> Real {
        self.report.methods.iter().find(|m| m.method == method).map_or(0.0, |m| m.success_rate)
    }
}

/// A failed run kept for the contact sheet: the map it ran on, its case and the run itself.
#[derive(Debug, Clone)]
pub struct FailedRun {
    /// The map's file name, as tables show it.
    pub map: String,
    /// The map the planners used.
    pub known: Arc<World>,
    /// The case (start, goal, unseen obstacles).
    pub case: Case,
    /// The run: record, plan and poses.
    pub run: Run,
}

/// A finished suite: the deterministic report and the failed runs kept whole for
/// `failures.png` (the first [`Evaluator::keep_failures`] of them in map order, then record
/// order, so the same for any number of threads).
#[derive(Debug, Clone)]
pub struct SuiteRun {
    /// Tables and every map's report.
    pub report: SuiteReport,
    /// The failed runs the contact sheet draws.
    pub failures: Vec<FailedRun>,
}

/// A rate with its Wilson 95% interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    /// Runs counted.
    pub count: usize,
    /// Fraction of all runs.
    pub rate: Real,
    /// Wilson 95% interval.
    pub ci95: (Real, Real),
}

impl Rate {
    fn of(count: usize, runs: usize) -> Self {
        let rate = if runs > 0 { count as Real / runs as Real } else { 0.0 };
        Self { count, rate, ci95: wilson_interval(count, runs) }
    }

    fn show(&self) -> String {
        format!("{:.1} [{:.1}, {:.1}]", 100.0 * self.rate, 100.0 * self.ci95.0, 100.0 * self.ci95.1)
    }
}

/// One method over every map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteSummary {
    /// The method.
    pub method: Method,
    /// Runs over all maps.
    pub runs: usize,
    /// Arrivals.
    pub success: Rate,
    /// Collisions.
    pub collision: Rate,
    /// Time-outs.
    pub timeout: Rate,
    /// Runs whose planner found no path.
    pub no_plan: Rate,
    /// Median driven length over the shortest path's, successful runs of all maps.
    pub length_ratio_median: Option<Real>,
    /// Mean BARN metric over all runs, under `--barn`.
    pub barn_metric_mean: Option<Real>,
    /// The maps with the lowest success rate, worst first (ties in map order), at most
    /// [`WORST_MAPS`], only maps below 100%.
    pub worst_maps: Vec<String>,
}

/// A suite's result: every map and the summary over them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteReport {
    /// What `--suite` named.
    pub suite: String,
    /// Master seed.
    pub seed: u64,
    /// `query` (each map's query over planner seeds) or `scenarios`.
    pub mode: String,
    /// Whether BARN's protocol was used.
    pub barn: bool,
    /// Robot radius driven, metres.
    pub robot_radius: Real,
    /// The policy's own radius when it differs from the one driven, metres.
    pub policy_radius: Option<Real>,
    /// Goal tolerance, metres.
    pub goal_tolerance: Real,
    /// Time limit, seconds.
    pub time_limit_s: Real,
    /// Seconds a metre of a case's shortest path where that allows more (`drive.time_per_metre_s`).
    #[serde(default)]
    pub time_per_metre_s: Real,
    /// One summary per method, in table order.
    pub methods: Vec<SuiteSummary>,
    /// Every map, in suite order.
    pub maps: Vec<MapResult>,
}

/// Runs every map of `maps` with `plan` (its `runs` apply to the query mode; scenarios run
/// once each), on `opts.jobs` threads.
///
/// Fails with the first failing map's error (in map order), prefixed with its file.
pub fn run_suite(
    evaluator: &Evaluator<'_>,
    suite: &str,
    maps: &[PathBuf],
    plan: &EvalPlan,
    opts: &SuiteOptions,
) -> Result<SuiteRun> {
    if maps.is_empty() {
        return Err(Error::Usage(format!("--suite {suite}: no maps")));
    }
    let jobs = opts.jobs.clamp(1, maps.len());
    let bar = if opts.progress {
        let bar = indicatif::ProgressBar::new(maps.len() as u64);
        let style = indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} maps | {elapsed} | ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
        bar.set_style(style);
        bar
    } else {
        indicatif::ProgressBar::hidden()
    };
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let slots: Vec<Mutex<Option<MapOutcome>>> = maps.iter().map(|_| Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                loop {
                    // After a failure the others stop taking maps; the error is reported.
                    if failed.load(Ordering::Relaxed) {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(file) = maps.get(i) else { break };
                    let result = run_map(evaluator, file, plan, opts);
                    if result.is_err() {
                        failed.store(true, Ordering::Relaxed);
                    }
                    if let Ok(mut slot) = slots[i].lock() {
                        *slot = Some(result);
                    }
                    bar.inc(1);
                }
            });
        }
    });
    bar.finish_and_clear();
    let mut results = Vec::with_capacity(maps.len());
    let mut failures = Vec::new();
    for slot in slots {
        match slot.into_inner() {
            Ok(Some(Ok((r, failed)))) => {
                results.push(r);
                let room = evaluator.kept_failures().saturating_sub(failures.len());
                failures.extend(failed.into_iter().take(room));
            }
            Ok(Some(Err(e))) => return Err(e),
            // Not run because an earlier-taken map failed: that failure comes later in order.
            Ok(None) => {}
            Err(_) => return Err(Error::internal("a suite thread panicked while storing its result")),
        }
    }
    if results.len() != maps.len() {
        return Err(Error::internal("a suite map failed but its error was lost"));
    }
    let cfg = evaluator.config();
    let methods = plan.methods.iter().map(|&m| summarise(m, &results)).collect();
    let report = SuiteReport {
        suite: suite.to_string(),
        seed: plan.seed,
        mode: if opts.scenarios.is_some() { "scenarios" } else { "query" }.to_string(),
        barn: opts.barn,
        robot_radius: cfg.robot.radius,
        policy_radius: opts.policy_radius,
        goal_tolerance: cfg.drive.goal_tolerance,
        time_limit_s: cfg.drive.time_limit_s,
        time_per_metre_s: cfg.drive.time_per_metre_s,
        methods,
        maps: results,
    };
    Ok(SuiteRun { report, failures })
}

/// What one map of a suite gives: its result and its failed runs, or why it could not run.
type MapOutcome = Result<(MapResult, Vec<FailedRun>)>;

/// One map: loaded, evaluated, and scored under BARN's protocol when asked; with the failed
/// runs the evaluator kept.
fn run_map(evaluator: &Evaluator<'_>, file: &Path, plan: &EvalPlan, opts: &SuiteOptions) -> MapOutcome {
    let name = file.file_name().map_or_else(|| file.display().to_string(), |n| n.to_string_lossy().into_owned());
    let in_map = |e: Error| match e {
        // Errors that already name a file keep it; the rest gain the map's.
        Error::Usage(m) => Error::Usage(format!("suite map {}: {m}", file.display())),
        other => other,
    };
    let is_world = file.extension().and_then(|e| e.to_str()) == Some("world");
    if opts.barn && !is_world {
        return Err(Error::Usage(format!(
            "suite map {}: --barn needs BARN worlds (world_N.world with path_N.npy beside it): drop --barn or \
             remove the map from the suite",
            file.display()
        )));
    }
    let map = load_map(file)?;
    let known = Arc::new(map.world);
    let evaluation = match opts.scenarios {
        Some(n) => evaluator.scenarios(known, n, opts.min_distance, &EvalPlan { runs: 1, show: 0, ..plan.clone() }),
        None => {
            let (Some(start), Some(goal)) = (map.start, map.goal) else {
                return Err(Error::Usage(format!(
                    "suite map {}: the map gives no start and goal: add them to the map, or pass --scenarios N",
                    file.display()
                )));
            };
            let heading = opts.barn.then_some(barn::START_YAW);
            evaluator.query_facing(known, start, heading, goal, &EvalPlan { show: 0, ..plan.clone() })
        }
    }
    .map_err(in_map)?;
    let failures = evaluation
        .failures
        .into_iter()
        .filter_map(|run| {
            let case = evaluation.report.cases.get(run.record.case)?.clone();
            Some(FailedRun { map: name.clone(), known: evaluation.known.clone(), case, run })
        })
        .collect();
    let report = evaluation.report;
    let barn = if opts.barn {
        let reference_length = barn::world_reference_length(file)?;
        let metric = report
            .records
            .iter()
            .map(|r| barn::metric(r.outcome == RunOutcome::Success, r.time_s, reference_length))
            .collect();
        Some(BarnScores { reference_length, metric })
    } else {
        None
    };
    Ok((MapResult { name, file: file.to_path_buf(), report, barn }, failures))
}

/// `method` over every map.
fn summarise(method: Method, maps: &[MapResult]) -> SuiteSummary {
    let (mut runs, mut success, mut collision, mut timeout, mut no_plan) = (0, 0, 0, 0, 0);
    let mut ratios = Vec::new();
    let mut metrics = Vec::new();
    for map in maps {
        for (i, r) in map.report.records.iter().enumerate() {
            if r.method != method {
                continue;
            }
            runs += 1;
            match r.outcome {
                RunOutcome::Success => success += 1,
                RunOutcome::Collision => collision += 1,
                RunOutcome::Timeout => timeout += 1,
                RunOutcome::NoPlan => no_plan += 1,
            }
            ratios.extend(r.length_ratio);
            if let Some(m) = map.barn.as_ref().and_then(|b| b.metric.get(i)) {
                metrics.push(*m);
            }
        }
    }
    let mut order: Vec<(Real, &str)> =
        maps.iter().map(|m| (m.success_rate(method), m.name.as_str())).filter(|(rate, _)| *rate < 1.0).collect();
    // A stable sort keeps maps of equal success in suite order.
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    let barn = maps.iter().any(|m| m.barn.is_some());
    SuiteSummary {
        method,
        runs,
        success: Rate::of(success, runs),
        collision: Rate::of(collision, runs),
        timeout: Rate::of(timeout, runs),
        no_plan: Rate::of(no_plan, runs),
        length_ratio_median: median(ratios),
        barn_metric_mean: (barn && !metrics.is_empty()).then(|| metrics.iter().sum::<Real>() / metrics.len() as Real),
        worst_maps: order.into_iter().take(WORST_MAPS).map(|(_, n)| n.to_string()).collect(),
    }
}

impl SuiteReport {
    /// The header line: what ran, on which robot, under which limits.
    fn header(&self) -> String {
        let per_map = match self.maps.first() {
            Some(m) if self.mode == "scenarios" => format!("{} random start-goal pairs per map", m.report.cases.len()),
            Some(m) => {
                let n = m.report.runs_per_case;
                format!("each map's query over {n} planner seed{}", if n == 1 { "" } else { "s" })
            }
            None => String::new(),
        };
        let unseen = self.maps.first().map_or(0, |m| m.report.unseen_per_case);
        let unseen = if unseen > 0 { format!(", {unseen} unseen obstacles per case") } else { String::new() };
        let barn = if self.barn { "; BARN protocol (start and goal, metric)" } else { "" };
        let policy = match self.policy_radius {
            Some(r) => format!(" (set with --radius; the policy was trained at {r} m)"),
            None => String::new(),
        };
        let per_metre = if self.time_per_metre_s > 0.0 {
            format!(" or {} s a metre of the shortest path, whichever is longer", self.time_per_metre_s)
        } else {
            String::new()
        };
        format!(
            "Suite {}: {} maps, {per_map}{unseen}, seed {}{barn}; robot radius {} m{policy}, goal tolerance {} m, \
             time limit {} s{per_metre}.\n",
            self.suite,
            self.maps.len(),
            self.seed,
            self.robot_radius,
            self.goal_tolerance,
            self.time_limit_s
        )
    }

    /// The tables as Markdown: the summary per method, then success per map.
    pub fn markdown(&self) -> String {
        let mut s = self.header();
        s += "\n| Method | Runs | Success % [95% CI] | Collision % [95% CI] | Timeout % [95% CI] | No plan % | Length / shortest |";
        if self.barn {
            s += " BARN metric |";
        }
        s += " Worst maps |\n|---|---|---|---|---|---|---|";
        if self.barn {
            s += "---|";
        }
        s += "---|\n";
        for m in &self.methods {
            s += &format!(
                "| {} | {} | {} | {} | {} | {:.1} | {} |",
                m.method.label(),
                m.runs,
                m.success.show(),
                m.collision.show(),
                m.timeout.show(),
                100.0 * m.no_plan.rate,
                m.length_ratio_median.map_or("-".to_string(), |r| format!("{r:.3}"))
            );
            if self.barn {
                s += &format!(" {} |", m.barn_metric_mean.map_or("-".to_string(), |v| format!("{v:.4}")));
            }
            let worst = if m.worst_maps.is_empty() { "-".to_string() } else { m.worst_maps.join(", ") };
            s += &format!(" {worst} |\n");
        }
        s += "\nLength / shortest: median over successful runs of all maps. Worst maps: lowest success first, \
              maps below 100% only.\n";
        let methods: Vec<Method> = self.methods.iter().map(|m| m.method).collect();
        if let Some(note) = squeeze_note(self.maps.iter().map(|m| &m.report), &methods) {
            s += &note;
        }
        s += "\n";
        s += "| Map |";
        for m in &self.methods {
            s += &format!(" {} |", m.method.label());
        }
        s += "\n|---|";
        s += &"---|".repeat(self.methods.len());
        s += "\n";
        for map in &self.maps {
            s += &format!("| {} |", map.name);
            for m in &self.methods {
                let cell = map
                    .report
                    .methods
                    .iter()
                    .find(|x| x.method == m.method)
                    .map_or("-".to_string(), |x| format!("{}/{}", x.successes, x.runs));
                s += &format!(" {cell} |");
            }
            s += "\n";
        }
        s += "\nPer map: successful runs / runs.\n";
        s
    }

    /// The summary as CSV, one row per method; worst maps separated by `;`.
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "method,runs,successes,success_rate,success_ci_low,success_ci_high,collisions,collision_rate,\
             collision_ci_low,collision_ci_high,timeouts,timeout_rate,timeout_ci_low,timeout_ci_high,no_plan,\
             length_ratio_median,barn_metric_mean,worst_maps\n",
        );
        for m in &self.methods {
            s += &format!("{},{}", m.method.name(), m.runs);
            for r in [&m.success, &m.collision, &m.timeout] {
                s += &format!(",{},{:.4},{:.4},{:.4}", r.count, r.rate, r.ci95.0, r.ci95.1);
            }
            s += &format!(",{}", m.no_plan.count);
            for v in [m.length_ratio_median, m.barn_metric_mean] {
                s += &v.map_or(",".to_string(), |v| format!(",{v:.4}"));
            }
            // Map file names hold no `,` or `"` in the shipped suites; quote them anyway.
            s += &format!(",\"{}\"\n", m.worst_maps.join(";").replace('"', "\"\""));
        }
        s
    }
}

/// Writes `suite.md`, `suite.csv`, `results.json` (every map's report and the summary) and,
/// when runs failed and were kept, the contact sheet `failures.png` into `dir`, creating it.
/// Returns the files written.
pub fn write_suite(suite: &SuiteRun, dir: &Path) -> Result<Vec<PathBuf>> {
    let report = &suite.report;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "cannot create directory", e))?;
    let json = serde_json::to_string_pretty(report)
        .map(|s| s + "\n")
        .map_err(|e| Error::internal(format!("cannot encode JSON: {e}")))?;
    let mut written = Vec::new();
    for (name, text) in [("suite.md", report.markdown()), ("suite.csv", report.csv()), ("results.json", json)] {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| Error::io(&p, "cannot write", e))?;
        written.push(p);
    }
    if !suite.failures.is_empty() {
        let p = dir.join("failures.png");
        super::figures::draw_failures(&suite.failures, &p)?;
        written.push(p);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_carry_wilson_intervals() {
        let r = Rate::of(95, 100);
        assert!((r.rate - 0.95).abs() < 1e-12);
        assert_eq!(r.ci95, wilson_interval(95, 100));
        assert_eq!(Rate::of(0, 0).rate, 0.0);
    }

    #[test]
    fn an_evaluator_can_be_shared_between_threads() {
        fn shared<T: Sync>() {}
        shared::<Evaluator<'static>>();
    }

    #[test]
    fn a_list_file_is_read_relative_to_itself_with_comments() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.toml"), "").unwrap();
        std::fs::write(dir.path().join("list.txt"), "# maps\na.toml # the first\n\n").unwrap();
        assert_eq!(suite_maps(&dir.path().join("list.txt")).unwrap(), vec![dir.path().join("a.toml")]);
        std::fs::write(dir.path().join("bad.txt"), "a.toml\nmissing.toml\n").unwrap();
        let e = suite_maps(&dir.path().join("bad.txt")).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("missing.toml"), "{e}");
    }
}
