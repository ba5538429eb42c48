//! `prm-ddpg eval`: run PRM-DDPG, PRM and RRT with pure pursuit, and the policy alone on a
//! map's query (or on random scenarios), print the table and write it with the figures.

use std::path::PathBuf;
use std::sync::Arc;

use clap::Args;

use crate::config::{ExperimentConfig, apply_eval_overrides, take_eval_sections};
use crate::error::{Error, Result};
use crate::eval::{
    EvalPlan, Evaluator, Method, Outputs, SuiteOptions, run_suite as run_suite_on, suite_maps, write_outputs,
    write_suite,
};
use crate::experiment::{LoadedPolicies, LoadedPolicy, load_policies, policy_of};
use crate::rl::{Combine, Policy};
use crate::sim::maps::load_map;
use crate::validate::Validate;

/// Arguments of `eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Policy to evaluate: a run directory of `train`, a checkpoint directory such as
    /// checkpoints/ddpg-fe, or a policy file. Needed for prm-ddpg and ddpg. Repeat it to
    /// drive several policies (seeds of one config) as one ensemble (see --ensemble).
    #[arg(long)]
    pub checkpoint: Vec<PathBuf>,
    /// How an ensemble of several --checkpoint policies acts: `mean` (the mean of their
    /// actions) or `critic` (the action their critics value most). Default: the rule a
    /// checkpoint directory's ensemble.toml names, else `critic`.
    #[arg(long)]
    pub ensemble: Option<Combine>,
    /// Map file (.toml, ROS .yaml, Gazebo .world) or built-in name (fe, se).
    #[arg(long, required_unless_present = "suite")]
    pub map: Option<String>,
    /// Run every map of a folder (files ending .toml, .yaml, .world, by name) or of a list
    /// file (one path a line, relative to the list file, `#` comments) and write one table.
    #[arg(long, conflicts_with_all = ["map", "start", "goal", "show"])]
    pub suite: Option<PathBuf>,
    /// Threads for --suite, one map at a time each (default: the number of cores). The
    /// results do not depend on it.
    #[arg(long, requires = "suite")]
    pub jobs: Option<usize>,
    /// BARN's protocol for every map of --suite (BARN worlds): BARN's start (facing +y) and
    /// goal, success within 1 m, a 100 s limit, and the benchmark's metric per run.
    #[arg(long, requires = "suite", conflicts_with = "scenarios")]
    pub barn: bool,
    /// Failed runs drawn in --suite's contact sheet failures.png, the first in map order
    /// (0: no sheet; --no-figures also skips it).
    #[arg(long, requires = "suite", default_value_t = DEFAULT_FAILURE_PANELS)]
    pub failure_panels: usize,
    /// Robot radius for --suite, metres (BARN's Jackal: 0.3336). A policy keeps the radius
    /// it was trained at in its observation; the table says when the two differ.
    #[arg(long, requires = "suite")]
    pub radius: Option<f64>,
    /// Start x,y in metres (default: the map's start).
    #[arg(long)]
    pub start: Option<String>,
    /// Goal x,y in metres (default: the map's goal).
    #[arg(long)]
    pub goal: Option<String>,
    /// Methods, comma-separated: prm-ddpg, prm, rrt, ddpg, prm-dwa, dwa, prm-ddpg-shield, prm-dqn,
    /// dqn. With a DQN-family checkpoint, prm-ddpg and ddpg run as prm-dqn and dqn.
    #[arg(long, default_value = "prm-ddpg,prm,rrt,ddpg,prm-dwa,dwa")]
    pub methods: String,
    /// Master seed of the planners, scenarios and unseen obstacles.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Planner seeds for the query (sampling planners are reported as median and range;
    /// default 10). Scenarios run once each.
    #[arg(long, conflicts_with = "scenarios")]
    pub runs: Option<usize>,
    /// Evaluate on this many seeded random start-goal pairs instead of the query.
    #[arg(long, conflicts_with_all = ["start", "goal"])]
    pub scenarios: Option<usize>,
    /// Smallest start-goal distance of --scenarios, metres (default 5).
    #[arg(long, requires = "scenarios")]
    pub min_distance: Option<f64>,
    /// Unseen obstacles per case: in the driven world, not in the planners' map.
    #[arg(long, default_value_t = 0)]
    pub unseen: usize,
    /// Experiment file whose [scenario] (how random cases are drawn), [planner], [nav],
    /// [drive], [pursuit] and [dwa] sections to use (default: the built-in defaults, which
    /// configs/ddpg.toml repeats). The robot, lidar and observation settings always come from
    /// the policy.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override one key of those sections of --config (or of the defaults), repeatable:
    /// `--set drive.turn_in_place_exit_deg=45`. Values are TOML; checked like the file.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Output directory (default: eval/<map name>, reduced to letters, digits, - and _).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// What the figure and paths.json show: the case (from 0) with --scenarios, else the run.
    #[arg(long, default_value_t = 0)]
    pub show: usize,
    /// Skip the PNG and SVG figures.
    #[arg(long)]
    pub no_figures: bool,
    /// Also write every run's poses to trajectories.json.
    #[arg(long)]
    pub trajectories: bool,
}

/// Planner seeds of the query unless `--runs` says otherwise.
const DEFAULT_RUNS: usize = 10;
/// Smallest start-goal distance of `--scenarios` unless `--min-distance` says otherwise, metres.
const DEFAULT_MIN_DISTANCE: f64 = 5.0;

/// Panels of `failures.png` unless `--failure-panels` says otherwise.
const DEFAULT_FAILURE_PANELS: usize = 48;
/// Most panels of `failures.png`: 6 columns of 300-pixel maps, 50 rows.
const MAX_FAILURE_PANELS: usize = 300;

/// Range of `--radius`, metres (the robot config's own range).
const MIN_RADIUS: f64 = 1e-3;
const MAX_RADIUS: f64 = 10.0;

/// `eval --suite`: every map of the suite, one table, files first, then the table.
fn run_suite(
    args: &EvalArgs,
    suite: &std::path::Path,
    methods: Vec<Method>,
    cfg: ExperimentConfig,
    agent: Option<Policy<'_>>,
    policy_radius: Option<f64>,
    policy_line: Option<String>,
) -> Result<()> {
    use std::io::IsTerminal;
    let maps = suite_maps(suite)?;
    let name = suite.file_name().map_or_else(|| "suite".to_string(), |n| n.to_string_lossy().into_owned());
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("eval").join(format!("suite-{}", slug(&name))));
    check_out_dir(&out)?;
    let jobs = match args.jobs {
        Some(0) => return Err(Error::Usage("--jobs 0: pass at least 1 thread".to_string())),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let plan =
        EvalPlan { methods, seed: args.seed, runs: args.runs.unwrap_or(DEFAULT_RUNS), unseen: args.unseen, show: 0 };
    let opts = SuiteOptions {
        scenarios: args.scenarios,
        min_distance: args.min_distance.unwrap_or(DEFAULT_MIN_DISTANCE),
        barn: args.barn,
        jobs,
        policy_radius,
        progress: std::io::stderr().is_terminal(),
    };
    if args.failure_panels > MAX_FAILURE_PANELS {
        return Err(Error::Usage(format!(
            "--failure-panels {}: at most {MAX_FAILURE_PANELS} panels fit one picture: pass a smaller number",
            args.failure_panels
        )));
    }
    let panels = if args.no_figures { 0 } else { args.failure_panels };
    // A suite writes no trajectories.json: keep only the shown runs' poses and the failed runs
    // its contact sheet draws.
    let evaluator = Evaluator::with_policy(cfg, agent).keep_trajectories(false).keep_failures(panels);
    let suite_run = run_suite_on(&evaluator, &suite.display().to_string(), &maps, &plan, &opts)?;
    let written = write_suite(&suite_run, &out)?;
    let report = &suite_run.report;
    if let Some(line) = policy_line {
        super::say!("{line}")?;
    }
    super::write_stdout(format_args!("{}", report.markdown()))?;
    for f in written {
        super::say!("wrote {}", f.display())?;
    }
    Ok(())
}

/// Refuses an output path that exists and is not a directory, before the evaluation rather
/// than after it.
fn check_out_dir(out: &std::path::Path) -> Result<()> {
    if out.exists() && !out.is_dir() {
        return Err(Error::Usage(format!(
            "--out {}: exists and is not a directory: pass a directory for the tables and figures",
            out.display()
        )));
    }
    Ok(())
}

/// A map name as one safe path component (`eval/<slug>`): lower-case letters, digits, `-` and
/// `_`, everything else `-`, so a map named `../x` cannot write outside `eval/`.
fn slug(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' { c.to_ascii_lowercase() } else { '-' })
        .collect();
    if s.trim_matches('-').is_empty() { "map".to_string() } else { s }
}

/// The policies of `--checkpoint` (none without it; then the default config).
fn load_members(args: &EvalArgs) -> Result<LoadedPolicies> {
    if args.checkpoint.is_empty() {
        return Ok(LoadedPolicies {
            learners: Vec::new(),
            cfg: ExperimentConfig::default(),
            files: Vec::new(),
            combine: None,
        });
    }
    load_policies(&args.checkpoint).map_err(|e| match e {
        Error::Checkpoint { path, message } => Error::Checkpoint {
            path,
            message: format!(
                "{message}; this policy cannot be used: restore the file from a copy, or train again and pass the \
                 new run directory"
            ),
        },
        other => other,
    })
}

/// The line that names the policies in the output: their files and steps, and for an
/// ensemble the rule `policy` drives by.
fn policy_line(files: &[LoadedPolicy], policy: Option<&Policy<'_>>) -> Option<String> {
    let named: Vec<String> = files
        .iter()
        .map(|l| {
            let at = l.step.map(|s| format!(", saved at training step {s}")).unwrap_or_default();
            format!("{}{at}", l.file.display())
        })
        .collect();
    match (named.as_slice(), policy) {
        (_, None) => None,
        ([one], _) => Some(format!("policy {one}")),
        (many, Some(p)) => Some(format!("ensemble ({}) of {} policies: {}", p.combine(), many.len(), many.join("; "))),
    }
}

/// Runs `eval`.
pub fn run(args: EvalArgs) -> Result<()> {
    let mut methods = Method::parse_list(&args.methods)?;
    // Printed with the results, after the files are written.
    let loaded = load_members(&args)?;
    let mut cfg = loaded.cfg;
    let agent = policy_of(&loaded.learners, args.ensemble, loaded.combine)?;
    let policy_line = policy_line(&loaded.files, agent.as_ref());
    if cfg.task == crate::config::Task::Grid {
        return Err(Error::Usage(format!(
            "--checkpoint {}: holds a grid path-planning policy (task = \"grid\"), which moves between grid cells \
             and does not drive the robot: plan with it with `plan --planner dqn --checkpoint`",
            args.checkpoint.first().map_or_else(String::new, |p| p.display().to_string())
        )));
    }
    if let Some(policy) = &agent {
        let mapped = methods.iter().map(|m| m.for_policy(policy.algorithm())).collect::<Result<Vec<_>>>()?;
        // prm-ddpg and prm-dqn both named map to one method: keep table order, drop repeats.
        methods = Method::ALL.into_iter().filter(|m| mapped.contains(m)).collect();
    }
    let settings = match &args.config {
        Some(path) => super::load_config(path)?,
        None => ExperimentConfig::default(),
    };
    let settings = apply_eval_overrides(&settings, &args.set, args.config.as_deref(), "--set")?;
    take_eval_sections(&mut cfg, settings);
    let trained_radius = cfg.robot.radius;
    if let Some(r) = args.radius {
        if !(r.is_finite() && (MIN_RADIUS..=MAX_RADIUS).contains(&r)) {
            return Err(Error::Usage(format!(
                "--radius {r}: must be between {MIN_RADIUS} and {MAX_RADIUS} m (BARN's Jackal: {})",
                crate::sim::barn::JACKAL_RADIUS
            )));
        }
        cfg.robot.radius = r;
    }
    if args.barn {
        crate::eval::suite::apply_barn_protocol(&mut cfg);
    }
    if let Err(e) = cfg.validate() {
        // Name the file the offending value came from: the settings file when one was given.
        return Err(match (&args.config, args.checkpoint.first()) {
            (Some(path), _) => e.in_file(path),
            (None, Some(ckpt)) => e.in_file(ckpt),
            (None, None) => Error::Usage(e.to_string()),
        });
    }
    if let Some(suite) = &args.suite {
        // Stated in the table when a policy drives a robot of another size than it learnt on.
        let policy_radius =
            (agent.is_some() && methods.iter().any(|m| m.uses_policy()) && cfg.robot.radius != trained_radius)
                .then_some(trained_radius);
        return run_suite(&args, suite, methods, cfg, agent, policy_radius, policy_line);
    }
    let Some(map_name) = &args.map else {
        return Err(Error::Usage("pass --map FILE or --suite DIR".to_string()));
    };
    let map = load_map(&super::map_arg(map_name))?;
    let known = Arc::new(map.world);
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("eval").join(slug(known.name())));
    check_out_dir(&out)?;
    let runs = args.runs.unwrap_or(DEFAULT_RUNS);
    let plan = EvalPlan { methods, seed: args.seed, runs, unseen: args.unseen, show: args.show };
    let evaluator = Evaluator::with_policy(cfg, agent).keep_trajectories(args.trajectories);
    let eval = match args.scenarios {
        Some(n) => {
            let min_distance = args.min_distance.unwrap_or(DEFAULT_MIN_DISTANCE);
            evaluator.scenarios(known.clone(), n, min_distance, &EvalPlan { runs: 1, ..plan })?
        }
        None => {
            let start = super::query_arg("--start", args.start.as_deref(), map.start)?;
            let goal = super::query_arg("--goal", args.goal.as_deref(), map.goal)?;
            evaluator.query(known.clone(), start, goal, &plan)?
        }
    };
    // The files first: a reader that stops early (`| head`) or a full terminal device must
    // not cost them.
    let outputs = Outputs { figures: !args.no_figures, trajectories: args.trajectories };
    let written = write_outputs(&eval, &out, outputs)?;
    if let Some(line) = policy_line {
        super::say!("{line}")?;
    }
    super::write_stdout(format_args!("{}", eval.report.markdown()))?;
    for t in &eval.timing {
        if let Some(m) = t.planning_time_s.median {
            super::say!(
                "{} planning time (wall clock, median of {}): {:.3} ms",
                t.method.label(),
                t.planning_time_s.n,
                1e3 * m
            )?;
        }
    }
    for f in written {
        super::say!("wrote {}", f.display())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::slug;

    #[test]
    fn map_names_become_one_safe_path_component() {
        assert_eq!(slug("FE"), "fe");
        assert_eq!(slug("ros-example"), "ros-example");
        assert_eq!(slug("../../tmp/x"), "------tmp-x");
        assert_eq!(slug("/"), "map");
        assert_eq!(slug(""), "map");
    }
}
