//! `prm-ddpg plan`: run one classical planner on a map, optionally drive the path with pure
//! pursuit, print a summary, draw it and write it as JSON; `--runs N` repeats over seeds.

use std::path::PathBuf;

use clap::Args;
use rand::SeedableRng;
use serde::Serialize;

use crate::config::Task;
use crate::drive::{Drive, DriveLimits, PursuitConfig, pursue};
use crate::env::GridTaskConfig;
use crate::env::grid_task::plan_with_policy;
use crate::error::{Error, Result};
use crate::eval::MAX_RUNS;
use crate::experiment::{load_policy, resolve_policy};
use crate::planning::{PathMetrics, PlanStatus, Planned, PlannerConfig, PlannerKind, plan_once, plan_relaxing};
use crate::plot::{Layer, Rgb, Scene, render};
use crate::rl::Learner;
use crate::sim::geometry::{Point, Real};
use crate::sim::maps::load_map;
use crate::sim::robot::{DiffDrive, Pose, RobotConfig};
use crate::stats::median;

/// Arguments of `plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Experiment file whose `[planner]` section sets the planners, corner counting and pure
    /// pursuit (default: the built-in defaults).
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Map file (.toml, ROS .yaml or Gazebo .world) or built-in name (fe, se).
    #[arg(long)]
    pub map: String,
    /// Planner: prm, rrt, astar, reference, ga (genetic algorithm), aco (ant colony), or dqn
    /// (a trained grid policy, with --checkpoint).
    #[arg(long)]
    pub planner: PlannerKind,
    /// With --planner dqn: the run directory or policy file of `train` with task = "grid".
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Start x,y in metres (default: the map's start).
    #[arg(long)]
    pub start: Option<String>,
    /// Goal x,y in metres (default: the map's goal).
    #[arg(long)]
    pub goal: Option<String>,
    /// Seed of the planner's random numbers (run k of --runs uses seed + k).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Shortcut the path greedily after planning.
    #[arg(long)]
    pub smooth: bool,
    /// Drive the path with pure pursuit and report driven length and arrival time.
    #[arg(long)]
    pub drive: bool,
    /// Draw the map, roadmap or tree, path and trajectory (.svg or .png).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the path (and the drive) as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Repeat with seeds seed, seed + 1, ... and print success rate and medians.
    #[arg(long, default_value_t = 1)]
    pub runs: usize,
    /// Robot radius, metres.
    #[arg(long, default_value_t = RobotConfig::default().radius)]
    pub radius: Real,
}

/// One run: the planner's answer, its metrics and the drive.
struct Run {
    planned: Planned,
    metrics: Option<PathMetrics>,
    drive: Option<Drive>,
}

/// The JSON written by `--json`.
#[derive(Serialize)]
struct PathJson<'a> {
    map: String,
    planner: &'a str,
    seed: u64,
    robot_radius: Real,
    start: Point,
    goal: Point,
    status: PlanStatus,
    metrics: Option<PathMetrics>,
    /// Total time including the roadmap build or grid, seconds.
    total_time_s: Real,
    raw_length: Option<Real>,
    points: Vec<Point>,
    drive: Option<&'a Drive>,
}

/// Resolves `--start`/`--goal` or the map's default, and checks it is usable for a robot of
/// `radius` and for a planner that keeps `margin` more.
fn query_point(
    option: &str,
    text: Option<&str>,
    default: Option<Point>,
    world: &crate::sim::world::World,
    radius: Real,
    margin: Real,
) -> Result<Point> {
    let p = super::query_arg(option, text, default)?;
    match crate::planning::config::placement_problem(world, &p, radius, margin) {
        Some(problem) => Err(Error::Usage(format!("{option}: ({}, {}) {problem}", p.x, p.y))),
        None => Ok(p),
    }
}

fn ms(s: Real) -> String {
    format!("{:.3} ms", s * 1e3)
}

/// The one-line summary of a run.
fn summary(run: &Run) -> String {
    let p = &run.planned;
    let mut line = format!("{} {}", p.kind, p.plan.status);
    if let Some(m) = &run.metrics {
        line += &format!(
            ": length {:.3} m, corners {}, clearance {:.3} m, planning {}",
            m.length,
            m.corners,
            m.min_clearance,
            ms(p.total_time_s())
        );
    } else {
        line += &format!(": planning {}", ms(p.total_time_s()));
    }
    if p.setup_time_s > 0.0 {
        let what = if p.kind == PlannerKind::Prm { "build" } else { "grid" };
        line += &format!(" ({what} {} + query {})", ms(p.setup_time_s), ms(p.plan.planning_time_s));
    }
    line += &format!(", nodes {}", p.plan.nodes);
    if let (Some(raw), Some(m)) = (p.raw_length, &run.metrics)
        && (raw - m.length).abs() > 1e-12
    {
        line += &format!(", raw length {raw:.3} m");
    }
    if let Some(d) = &run.drive {
        line += &format!("; drive {}: driven {:.3} m", d.outcome, d.length);
        match d.arrival_time() {
            Some(t) => line += &format!(", arrival {t:.1} s"),
            None => line += &format!(" in {:.1} s", d.time_s),
        }
    }
    line
}

/// Why a failed plan failed, in words, for the error message.
fn failure(status: PlanStatus) -> &'static str {
    match status {
        PlanStatus::Solved => "solved",
        PlanStatus::StartInvalid => "the start is not free for the robot",
        PlanStatus::GoalInvalid => "the goal is not free for the robot",
        PlanStatus::NoPath => "no collision-free path exists (is the goal walled in?)",
        PlanStatus::BudgetExhausted => {
            "no path found within the planner's budget (the goal may be walled in, or raise the planner's limits)"
        }
    }
}

/// The grid policy that `--planner dqn --checkpoint` names, with its task settings and the
/// disc its grid was inflated for in training (its robot radius plus its planner margin), or
/// `None` for the other planners.
fn grid_policy(args: &PlanArgs) -> Result<Option<(crate::rl::DqnAgent, GridTaskConfig, Real)>> {
    match (args.planner, &args.checkpoint) {
        (PlannerKind::Dqn, Some(path)) => {
            let file = resolve_policy(path)?;
            let (learner, cfg) = load_policy(&file)?;
            match (learner, cfg.task) {
                (Learner::Dqn(agent), Task::Grid) => {
                    let radius = cfg.robot.radius + cfg.planner.margin;
                    Ok(Some((agent, cfg.grid, radius)))
                }
                _ => Err(Error::Usage(format!(
                    "--checkpoint {}: holds a policy of the navigation task; --planner dqn needs one trained with \
                     task = \"grid\" (configs/dqn-grid.toml); drive navigation policies with `eval`",
                    file.display()
                ))),
            }
        }
        (PlannerKind::Dqn, None) => Err(Error::Usage(
            "--planner dqn plans with a trained grid policy: pass --checkpoint DIR (a run of configs/dqn-grid.toml)"
                .into(),
        )),
        (_, Some(_)) => {
            Err(Error::Usage(format!("--checkpoint is for --planner dqn; {} needs no policy", args.planner)))
        }
        (_, None) => Ok(None),
    }
}

/// Runs `plan`.
pub fn run(args: PlanArgs) -> Result<()> {
    if !(args.radius.is_finite() && args.radius > 0.0) {
        return Err(Error::Usage(format!("--radius {}: must be a finite number of metres above 0", args.radius)));
    }
    if !(1..=MAX_RUNS).contains(&args.runs) {
        return Err(Error::Usage(format!("--runs {}: must be between 1 and {MAX_RUNS}", args.runs)));
    }
    let map = load_map(&super::map_arg(&args.map))?;
    let world = &map.world;
    let (mut config, pursuit, limits) = match &args.config {
        Some(path) => {
            let cfg = super::load_config(path)?;
            (cfg.planner, cfg.pursuit, cfg.drive)
        }
        None => (PlannerConfig::default(), PursuitConfig::default(), DriveLimits::default()),
    };
    // Smoothing is the only setting the command line adds; the file was validated on load.
    config.smoothing.enabled |= args.smooth;
    // A start or goal needs the room of the smallest margin a plan may fall back to.
    let margin =
        if config.planning_radius(args.planner, args.radius) > args.radius { config.smallest_margin() } else { 0.0 };
    let start = query_point("--start", args.start.as_deref(), map.start, world, args.radius, margin)?;
    let goal = query_point("--goal", args.goal.as_deref(), map.goal, world, args.radius, margin)?;
    let robot = DiffDrive::new(RobotConfig { radius: args.radius, ..RobotConfig::default() });
    let policy = grid_policy(&args)?;

    let mut runs = Vec::with_capacity(args.runs);
    for k in 0..args.runs {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed.wrapping_add(k as u64));
        let planned = match &policy {
            // On the grid it learnt on: its own disc, whatever --radius and the margin say.
            Some((agent, grid, trained_radius)) => {
                let mut plan = plan_with_policy(agent, world, *trained_radius, grid, &start, &goal)?;
                let raw_length = plan.path.as_ref().map(crate::planning::Path::length);
                if config.smoothing.enabled
                    && let Some(path) = &plan.path
                {
                    let t = std::time::Instant::now();
                    plan.path =
                        Some(crate::planning::shortcut(world, *trained_radius, path, config.smoothing.max_checks));
                    plan.planning_time_s += t.elapsed().as_secs_f64();
                }
                Planned {
                    kind: PlannerKind::Dqn,
                    plan,
                    raw_length,
                    setup_time_s: 0.0,
                    graph: Vec::new(),
                    nodes: Vec::new(),
                    drivable: None,
                    margin: None,
                }
            }
            None => plan_relaxing(args.planner, &config, args.radius, |radius| {
                plan_once(args.planner, world, radius, &config, &start, &goal, &mut rng)
            })?,
        };
        let metrics =
            planned.plan.path.as_ref().map(|p| p.metrics(world, &config.corners, Some(planned.total_time_s())));
        let drive = match (&planned.plan.path, args.drive) {
            (Some(path), true) => {
                let pose = path.start_pose().unwrap_or(Pose::new(start.x, start.y, 0.0));
                Some(pursue(world, &robot, path, pose, &pursuit, &limits))
            }
            _ => None,
        };
        runs.push(Run { planned, metrics, drive });
    }

    let first = &runs[0];
    if args.runs == 1 {
        super::say!("{}", summary(first))?;
    } else {
        let solved: Vec<&Run> = runs.iter().filter(|r| r.planned.plan.status.is_solved()).collect();
        let rate = 100.0 * solved.len() as Real / runs.len() as Real;
        let len = median(solved.iter().filter_map(|r| r.metrics.map(|m| m.length)).collect());
        let time = median(runs.iter().map(|r| r.planned.total_time_s()).collect());
        let corners = median(solved.iter().filter_map(|r| r.metrics.map(|m| m.corners as Real)).collect());
        let mut line = format!(
            "{} over {} runs (seeds {}..={}): success {:.1}%, median length {}, median corners {}, median time {}",
            args.planner,
            runs.len(),
            args.seed,
            args.seed.wrapping_add(runs.len() as u64 - 1),
            rate,
            len.map_or("-".to_string(), |l| format!("{l:.3} m")),
            corners.map_or("-".to_string(), |c| format!("{c}")),
            time.map_or("-".to_string(), ms),
        );
        if args.drive {
            let arrived: Vec<Real> = runs.iter().filter_map(|r| r.drive.as_ref()?.arrival_time()).collect();
            let driven = median(
                runs.iter()
                    .filter_map(|r| r.drive.as_ref().filter(|d| d.arrival_time().is_some()).map(|d| d.length))
                    .collect(),
            );
            line += &format!(
                "; arrived {}/{}, median driven {}, median arrival {}",
                arrived.len(),
                solved.len(),
                driven.map_or("-".to_string(), |l| format!("{l:.3} m")),
                median(arrived).map_or("-".to_string(), |t| format!("{t:.1} s")),
            );
        }
        super::say!("{line}")?;
    }

    if let Some(out) = &args.out {
        let mut scene =
            Scene::new(world, format!("{} on {}: {}", args.planner, world.name(), first.planned.plan.status));
        scene.start = Some(start);
        scene.goal = Some(goal);
        if !first.planned.graph.is_empty() {
            scene.layers.push(Layer::Segments { segments: first.planned.graph.clone(), color: Rgb::GRAPH });
        }
        if !first.planned.nodes.is_empty() {
            scene.layers.push(Layer::Points {
                points: first.planned.nodes.clone(),
                color: Rgb::GRAPH,
                size: 2,
                label: Some("roadmap".into()),
            });
        }
        if let Some(path) = &first.planned.plan.path {
            scene.layers.push(Layer::Polyline {
                points: path.points.clone(),
                color: Rgb::PALETTE[0],
                width: 2,
                label: Some(format!("{} path", args.planner)),
            });
        }
        if let Some(d) = &first.drive {
            scene.layers.push(Layer::Polyline {
                points: d.path().points,
                color: Rgb::PALETTE[1],
                width: 2,
                label: Some(format!("driven ({})", d.outcome)),
            });
        }
        render(&scene, out)?;
        super::say!("wrote {}", out.display())?;
    }

    if let Some(json) = &args.json {
        let doc = PathJson {
            map: world.name().to_string(),
            planner: args.planner.name(),
            seed: args.seed,
            robot_radius: args.radius,
            start,
            goal,
            status: first.planned.plan.status,
            metrics: first.metrics,
            total_time_s: first.planned.total_time_s(),
            raw_length: first.planned.raw_length,
            points: first.planned.plan.path.as_ref().map(|p| p.points.clone()).unwrap_or_default(),
            drive: first.drive.as_ref(),
        };
        let text =
            serde_json::to_string_pretty(&doc).map_err(|e| Error::internal(format!("cannot encode JSON: {e}")))?;
        std::fs::write(json, text + "\n").map_err(|e| Error::io(json, "cannot write", e))?;
        super::say!("wrote {}", json.display())?;
    }

    if runs.iter().all(|r| !r.planned.plan.status.is_solved()) {
        let status = first.planned.plan.status;
        return Err(Error::Usage(format!(
            "{} from ({}, {}) to ({}, {}) on {}: {status}: {}",
            args.planner,
            start.x,
            start.y,
            goal.x,
            goal.y,
            map.source.display(),
            failure(status)
        )));
    }
    Ok(())
}
