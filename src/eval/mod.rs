//! Evaluation of a saved policy against the classical planners, the way the paper's Table I
//! compares them: every method drives the same robot in the same simulator from the same start
//! pose, and the same metrics are taken from each drive.
//!
//! Methods (see [`Method`]): PRM-DDPG (the policy follows PRM waypoints, [`crate::nav`]), PRM
//! and RRT followed by pure pursuit, and the policy alone given the final goal. PRM and
//! PRM-DDPG share the roadmap of each run, so their difference is only the local controller.
//!
//! A *case* is one start pose and goal, possibly with unseen obstacles (present in the world
//! driven and sensed, absent from the map the planners and line-of-sight checks use). The
//! paper's query is one case run over several planner seeds; `--scenarios N` is N seeded cases
//! run once each. Everything is seeded, so the same inputs give the same [`Report`]; only the
//! planners' wall-clock times, kept apart in [`Timing`], differ run to run.

pub mod figures;
pub mod report;
pub mod unseen;

use std::sync::Arc;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::config::ExperimentConfig;
use crate::drive::dwa::Dwa;
use crate::env::ScenarioConfig;
use crate::error::{Error, Result};
use crate::geometry::{Point, Real};
use crate::nav::{drive_waypoints, drive_waypoints_with};
use crate::planning::{Drive, DriveOutcome, Path, PlanStatus, Planned, PlannerKind, plan_once, pursue, reference_path};
use crate::rl::Agent;
use crate::rng;
use crate::robot::{DiffDrive, Pose};
use crate::world::{Obstacle, World};

pub use report::{MethodSummary, Report, Stat, Timing, wilson_interval};

/// Most planner seeds per case and most scenarios accepted.
pub const MAX_RUNS: usize = 10_000;

/// Scenario draws per requested scenario before giving up on a map whose free space is split
/// into parts that cannot reach each other.
const SCENARIO_TRIES_PER_CASE: usize = 100;

/// An evaluated navigation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Method {
    /// PRM waypoints driven by the policy (the paper's method).
    #[serde(rename = "prm-ddpg")]
    PrmDdpg,
    /// PRM path driven by pure pursuit.
    #[serde(rename = "prm")]
    Prm,
    /// RRT path driven by pure pursuit.
    #[serde(rename = "rrt")]
    Rrt,
    /// The policy alone, given the final goal.
    #[serde(rename = "ddpg")]
    Ddpg,
    /// PRM waypoints driven by the Dynamic Window Approach, with the follower's rules of
    /// PRM-DDPG ([`crate::drive::dwa`]).
    #[serde(rename = "prm-dwa")]
    PrmDwa,
    /// The Dynamic Window Approach following the exact shortest path on the known map.
    #[serde(rename = "dwa")]
    Dwa,
}

impl Method {
    /// All methods, in the order tables list them (the paper's Table I order, then DDPG, then
    /// the classical local planner).
    pub const ALL: [Method; 6] = [Method::PrmDdpg, Method::Prm, Method::Rrt, Method::Ddpg, Method::PrmDwa, Method::Dwa];

    /// Command-line and file name.
    pub fn name(self) -> &'static str {
        match self {
            Method::PrmDdpg => "prm-ddpg",
            Method::Prm => "prm",
            Method::Rrt => "rrt",
            Method::Ddpg => "ddpg",
            Method::PrmDwa => "prm-dwa",
            Method::Dwa => "dwa",
        }
    }

    /// Name in tables and figures.
    pub fn label(self) -> &'static str {
        match self {
            Method::PrmDdpg => "PRM-DDPG",
            Method::Prm => "PRM",
            Method::Rrt => "RRT",
            Method::Ddpg => "DDPG",
            Method::PrmDwa => "PRM-DWA",
            Method::Dwa => "DWA",
        }
    }

    /// Whether the method drives with the learned policy.
    pub fn uses_policy(self) -> bool {
        matches!(self, Method::PrmDdpg | Method::Ddpg)
    }

    /// The global planner the method starts with, if any.
    pub fn planner(self) -> Option<PlannerKind> {
        match self {
            Method::PrmDdpg | Method::Prm | Method::PrmDwa => Some(PlannerKind::Prm),
            Method::Rrt => Some(PlannerKind::Rrt),
            Method::Dwa => Some(PlannerKind::Reference),
            Method::Ddpg => None,
        }
    }

    /// Whether the method draws nothing at random, so the query runs it once, not once per
    /// planner seed.
    pub fn deterministic(self) -> bool {
        matches!(self, Method::Ddpg | Method::Dwa)
    }

    /// Parses a comma-separated list (`prm,rrt,prm-ddpg,ddpg`), keeping table order and
    /// dropping repeats.
    pub fn parse_list(text: &str) -> Result<Vec<Method>> {
        let mut wanted = Vec::new();
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            wanted.push(part.parse::<Method>().map_err(Error::Usage)?);
        }
        if wanted.is_empty() {
            return Err(Error::Usage(format!("--methods {text:?}: name at least one of {}", Self::names())));
        }
        Ok(Method::ALL.into_iter().filter(|m| wanted.contains(m)).collect())
    }

    fn names() -> String {
        Method::ALL.iter().map(|m| m.name()).collect::<Vec<_>>().join(", ")
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Method {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Method::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| format!("unknown method {s:?}: use one of {}", Method::names()))
    }
}

/// How one run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunOutcome {
    /// Arrived within the goal tolerance without touching anything.
    Success,
    /// The robot's disc touched an obstacle or the border.
    Collision,
    /// The time limit passed first.
    Timeout,
    /// The global planner found no path, so nothing was driven.
    NoPlan,
}

impl RunOutcome {
    /// Lower-case name, as in the JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            RunOutcome::Success => "success",
            RunOutcome::Collision => "collision",
            RunOutcome::Timeout => "timeout",
            RunOutcome::NoPlan => "no_plan",
        }
    }

    fn of(drive: &Drive) -> Self {
        match drive.outcome {
            DriveOutcome::Arrived => RunOutcome::Success,
            DriveOutcome::Collided => RunOutcome::Collision,
            DriveOutcome::TimedOut => RunOutcome::Timeout,
        }
    }
}

/// The metrics of one run: what a row of the paper's Table I reports, and more.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The method.
    pub method: Method,
    /// Index of the case (start, goal, unseen obstacles) in the report.
    pub case: usize,
    /// Index of the planner seed within the case.
    pub run: usize,
    /// How it ended.
    pub outcome: RunOutcome,
    /// Distance driven, metres.
    pub driven_length: Real,
    /// Simulated time driven, seconds (the arrival time when the outcome is success).
    pub time_s: Real,
    /// Corners of the driven trajectory (the shared definition, `[planner.corners]`).
    pub corners: usize,
    /// Smallest gap between the robot's disc and any obstacle or wall along the trajectory,
    /// metres (0 when it collided).
    pub min_clearance: Real,
    /// Driven length over the case's shortest collision-free path, on success.
    pub length_ratio: Option<Real>,
    /// The global planner's outcome, for planned methods.
    pub plan_status: Option<PlanStatus>,
    /// The planned path's length, metres.
    pub planned_length: Option<Real>,
    /// Waypoints handed to the policy (PRM-DDPG) or path vertices (pure pursuit).
    pub waypoints: Option<usize>,
    /// Waypoint switches made by PRM-DDPG.
    pub switches: Option<usize>,
    /// Steps the follower turned in place instead of asking the policy (`nav.turn_in_place_deg`).
    pub turn_steps: Option<usize>,
    /// Stuck recoveries DWA started (`dwa.stuck_window_s`), for the DWA methods.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub escapes: Option<usize>,
    /// Planner wall-clock time, seconds (roadmap build included). Not part of the
    /// deterministic report: written to `timing.json`.
    #[serde(skip)]
    pub planning_time_s: Option<Real>,
}

/// One run with what a figure of it needs.
#[derive(Debug, Clone)]
pub struct Run {
    /// Its metrics.
    pub record: RunRecord,
    /// The global plan, with the roadmap or tree.
    pub planned: Option<Arc<Planned>>,
    /// Poses driven, from the start.
    pub trajectory: Vec<Pose>,
}

/// The poses one run drove (`trajectories.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// The method.
    pub method: Method,
    /// The case.
    pub case: usize,
    /// The planner seed within the case.
    pub run: usize,
    /// Poses from the start, one per control period.
    pub poses: Vec<Pose>,
}

/// One start-goal pair and the world driven there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Case {
    /// Start pose (for the paper's query: heading along the shortest path's first segment).
    pub start: Pose,
    /// Goal position.
    pub goal: Point,
    /// Obstacles in the driven world that the planners' map lacks.
    pub unseen: Vec<Obstacle>,
    /// Length of the shortest collision-free path in the driven world, metres.
    pub reference_length: Real,
    /// That path's vertices.
    pub reference_path: Vec<Point>,
}

/// What an evaluation runs.
#[derive(Debug, Clone)]
pub struct EvalPlan {
    /// Methods, in table order.
    pub methods: Vec<Method>,
    /// Master seed of the planners, scenarios and unseen obstacles.
    pub seed: u64,
    /// Planner seeds per case (the policy alone is deterministic and runs once).
    pub runs: usize,
    /// Unseen obstacles per case.
    pub unseen: usize,
    /// What the figure and `paths.json` show: this case of the scenarios, or this run (planner
    /// seed) of the query.
    pub show: usize,
}

/// A finished evaluation: the deterministic report, the wall-clock timings, and one run of
/// each method (see [`EvalPlan::show`]), for the figure.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Tables and per-run records.
    pub report: Report,
    /// Planner wall-clock times.
    pub timing: Vec<Timing>,
    /// The shown run of each method.
    pub shown: Vec<Run>,
    /// Index of the case they ran on.
    pub shown_case: usize,
    /// Every run's trajectory, in the order of `report.records`.
    pub trajectories: Vec<Trajectory>,
    /// The map the planners used.
    pub known: Arc<World>,
}

/// Where a run happens: the map planned on, the world driven, the case and its indices.
#[derive(Clone, Copy)]
struct Slot<'a> {
    known: &'a Arc<World>,
    actual: &'a Arc<World>,
    case: &'a Case,
    /// Index of the case.
    c: usize,
    /// Index of the planner seed within the case.
    run: usize,
}

/// Runs methods on cases of one map with one policy.
pub struct Evaluator {
    cfg: ExperimentConfig,
    agent: Option<Agent>,
    robot: DiffDrive,
}

impl Evaluator {
    /// An evaluator for the robot, lidar, planners and `[nav]` limits of `cfg`, driving with
    /// `agent` where a method needs the policy.
    pub fn new(cfg: ExperimentConfig, agent: Option<Agent>) -> Self {
        let robot = DiffDrive::new(cfg.robot.clone());
        Self { cfg, agent, robot }
    }

    /// The experiment settings in use.
    pub fn config(&self) -> &ExperimentConfig {
        &self.cfg
    }

    fn radius(&self) -> Real {
        self.cfg.robot.radius
    }

    /// The paper's evaluation: one query, every method over `plan.runs` planner seeds.
    ///
    /// Fails with a message when the start or goal is not free or no collision-free path joins
    /// them, or when a policy method is asked for without a policy.
    pub fn query(&self, known: Arc<World>, start: Point, goal: Point, plan: &EvalPlan) -> Result<Evaluation> {
        self.check_plan(plan, None)?;
        // The planners keep their margin; the policy alone needs only the robot's radius.
        let planned = plan.methods.iter().any(|m| m.planner().is_some());
        let margin = if planned { self.cfg.planner.margin } else { 0.0 };
        for (what, p) in [("start", start), ("goal", goal)] {
            if let Some(problem) = crate::planning::config::placement_problem(&known, &p, self.radius(), margin) {
                return Err(Error::Usage(format!("{what} ({}, {}) on map {}: {problem}", p.x, p.y, known.name())));
            }
        }
        let route = self.shortest(&known, start, goal)?;
        let case = self.make_case(&known, route, None, plan, 0)?;
        self.evaluate(known, vec![case], plan, false)
    }

    /// `n` seeded random start-goal pairs at least `min_distance` apart (the paper's queries
    /// are 15 m and 13.6 m), each run once per method.
    pub fn scenarios(&self, known: Arc<World>, n: usize, min_distance: Real, plan: &EvalPlan) -> Result<Evaluation> {
        if !(1..=MAX_RUNS).contains(&n) {
            return Err(Error::Usage(format!("--scenarios {n}: must be between 1 and {MAX_RUNS}")));
        }
        let diagonal = known.width().hypot(known.height());
        if !(min_distance.is_finite() && min_distance >= 0.0 && min_distance < diagonal) {
            return Err(Error::Usage(format!(
                "--min-distance {min_distance}: must be at least 0 and below the map's diagonal ({diagonal:.2} m)"
            )));
        }
        self.check_plan(plan, Some(n))?;
        let sampler = ScenarioConfig { min_distance, max_distance: diagonal, ..self.cfg.scenario.uniform() };
        let mut rng = rng::stream(plan.seed, "eval-scenarios", 0);
        let mut cases = Vec::with_capacity(n);
        let mut tries = 0;
        while cases.len() < n {
            tries += 1;
            if tries > SCENARIO_TRIES_PER_CASE * n {
                return Err(Error::Usage(format!(
                    "map {}: only {} of {n} random start-goal pairs {min_distance} m apart are joined by a \
                     collision-free path after {} draws: lower --min-distance or check the map",
                    known.name(),
                    cases.len(),
                    tries - 1
                )));
            }
            // The sampler keeps both ends free; a pair no path joins is drawn again.
            let s = sampler
                .sample(&known, self.radius(), &mut rng)
                .map_err(|e| Error::Usage(format!("{e} (for eval: lower --min-distance, now {min_distance} m)")))?;
            let Ok(route) = self.shortest(&known, s.start.position(), s.goal) else { continue };
            cases.push(self.make_case(&known, route, Some(s.start.theta), plan, cases.len())?);
        }
        self.evaluate(known, cases, plan, true)
    }

    /// Checks the plan for `scenarios` random cases, or for the query when `None`.
    fn check_plan(&self, plan: &EvalPlan, scenarios: Option<usize>) -> Result<()> {
        if !(1..=MAX_RUNS).contains(&plan.runs) {
            return Err(Error::Usage(format!("--runs {}: must be between 1 and {MAX_RUNS}", plan.runs)));
        }
        let (count, what) = match scenarios {
            Some(n) => (n, "scenarios"),
            None => (plan.runs, "runs"),
        };
        if plan.show >= count {
            return Err(Error::Usage(format!(
                "--show {}: there are {count} {what}, numbered from 0: pass a smaller one",
                plan.show
            )));
        }
        if plan.methods.is_empty() {
            return Err(Error::Usage(format!("no methods to evaluate: name some of {}", Method::names())));
        }
        if self.agent.is_none()
            && let Some(m) = plan.methods.iter().find(|m| m.uses_policy())
        {
            return Err(Error::Usage(format!(
                "method {m} drives with a policy: pass --checkpoint DIR, or evaluate only the planners with \
                 --methods prm,rrt"
            )));
        }
        Ok(())
    }

    /// The case of a start-goal pair joined by `route` (its shortest path on `known`): places
    /// its unseen obstacles and measures the shortest path in the world driven. The start
    /// faces `heading`, or along the route's first segment.
    fn make_case(
        &self,
        known: &World,
        route: Path,
        heading: Option<Real>,
        plan: &EvalPlan,
        index: usize,
    ) -> Result<Case> {
        let (Some(start), Some(goal)) = (route.start(), route.end()) else {
            return Err(Error::Usage("an empty route has no start or goal".into()));
        };
        let unseen = if plan.unseen > 0 {
            let mut rng = rng::stream(plan.seed, "eval-unseen", index as u64);
            unseen::place(known, self.radius(), &route, plan.unseen, &self.cfg.planner.reference, &mut rng)?
        } else {
            Vec::new()
        };
        let heading =
            heading.unwrap_or_else(|| route.start_pose().map(|p| p.theta).unwrap_or_else(|| angle_to(&start, &goal)));
        let reference = if unseen.is_empty() {
            route
        } else {
            let actual = unseen::driven_world(known, &unseen)?;
            self.shortest(&actual, start, goal)?
        };
        Ok(Case {
            start: Pose::new(start.x, start.y, heading),
            goal,
            unseen,
            reference_length: reference.length(),
            reference_path: reference.points,
        })
    }

    /// The reference planner's shortest path, or an error saying why there is none.
    fn shortest(&self, world: &World, start: Point, goal: Point) -> Result<Path> {
        let plan = reference_path(world, self.radius(), &start, &goal, &self.cfg.planner.reference)?;
        match plan.path {
            Some(path) if plan.status.is_solved() => Ok(path),
            _ => Err(Error::Usage(format!(
                "no collision-free path for a robot of radius {} m from ({}, {}) to ({}, {}) on map {} ({}): \
                 pick another start or goal, or check that the goal is not walled in",
                self.radius(),
                start.x,
                start.y,
                goal.x,
                goal.y,
                world.name(),
                plan.status
            ))),
        }
    }

    /// Runs every case; `scenarios` says whether cases are random pairs run once each (and
    /// seeded by case) or the query run over planner seeds (seeded by run).
    fn evaluate(&self, known: Arc<World>, cases: Vec<Case>, plan: &EvalPlan, scenarios: bool) -> Result<Evaluation> {
        let mut records = Vec::new();
        let mut shown = Vec::new();
        let mut trajectories = Vec::new();
        for (c, case) in cases.iter().enumerate() {
            let actual = if case.unseen.is_empty() {
                known.clone()
            } else {
                Arc::new(unseen::driven_world(&known, &case.unseen)?)
            };
            for run in 0..plan.runs {
                let seed_index = if scenarios { c } else { run };
                let slot = Slot { known: &known, actual: &actual, case, c, run };
                for r in self.run_case(slot, seed_index as u64, plan)? {
                    records.push(r.record.clone());
                    trajectories.push(Trajectory {
                        method: r.record.method,
                        case: c,
                        run,
                        poses: r.trajectory.clone(),
                    });
                    // Scenarios show a case's only run; the query shows one seed, and the
                    // policy alone (which runs only once) beside it.
                    let show =
                        if scenarios { c == plan.show } else { run == plan.show || r.record.method.deterministic() };
                    if show {
                        shown.push(r);
                    }
                }
            }
        }
        let report = Report::new(known.name(), plan, scenarios, cases, records.clone());
        let timing = report::timings(&plan.methods, &records);
        let shown_case = if scenarios { plan.show } else { 0 };
        Ok(Evaluation { report, timing, shown, shown_case, trajectories, known })
    }

    /// Runs every method once on a case with planner seed number `seed_index`. The policy
    /// alone is deterministic, so it runs only for run 0.
    fn run_case(&self, slot: Slot, seed_index: u64, plan: &EvalPlan) -> Result<Vec<Run>> {
        let Slot { known, case, run, .. } = slot;
        let mut prm: Option<Arc<Planned>> = None;
        let mut out = Vec::with_capacity(plan.methods.len());
        for &method in &plan.methods {
            if method.deterministic() && run > 0 {
                continue;
            }
            let planned = match method.planner() {
                Some(PlannerKind::Prm) if prm.is_some() => prm.clone(),
                Some(kind) => {
                    // The reference draws nothing; its stream name does not matter.
                    let stream = if kind == PlannerKind::Prm { "eval-prm" } else { "eval-rrt" };
                    let mut rng = rng::stream(plan.seed, stream, seed_index);
                    let p = Arc::new(self.plan(kind, known, case, &mut rng)?);
                    if kind == PlannerKind::Prm {
                        prm = Some(p.clone());
                    }
                    Some(p)
                }
                None => None,
            };
            out.push(self.drive(method, slot, planned)?);
        }
        Ok(out)
    }

    fn plan<R: Rng + ?Sized>(&self, kind: PlannerKind, known: &World, case: &Case, rng: &mut R) -> Result<Planned> {
        let radius = self.cfg.planner.planning_radius(kind, self.radius());
        plan_once(kind, known, radius, &self.cfg.planner, &case.start.position(), &case.goal, rng)
    }

    /// Drives one method on a case and measures the drive.
    fn drive(&self, method: Method, slot: Slot, planned: Option<Arc<Planned>>) -> Result<Run> {
        let Slot { known, actual, case, c, run } = slot;
        let nav = &self.cfg.nav;
        let path = planned.as_ref().and_then(|p| p.plan.path.clone());
        let mut record = RunRecord {
            method,
            case: c,
            run,
            outcome: RunOutcome::NoPlan,
            driven_length: 0.0,
            time_s: 0.0,
            corners: 0,
            min_clearance: 0.0,
            length_ratio: None,
            plan_status: planned.as_ref().map(|p| p.plan.status),
            planned_length: path.as_ref().map(Path::length),
            waypoints: path.as_ref().map(|p| p.points.len()),
            switches: None,
            turn_steps: None,
            escapes: None,
            planning_time_s: planned.as_ref().map(|p| p.total_time_s()),
        };
        if method.planner().is_some() && path.is_none() {
            return Ok(Run { record, planned, trajectory: vec![case.start] });
        }
        let drive = match (method, &self.agent) {
            (Method::Prm | Method::Rrt, _) => {
                // Every method drives under the same limits and turns in place the same way.
                let pursuit = crate::planning::PursuitConfig {
                    goal_tolerance: nav.goal_tolerance,
                    time_limit_s: nav.time_limit_s,
                    turn_in_place_deg: nav.turn_in_place_deg,
                    ..self.cfg.planner.pursuit.clone()
                };
                let path = path.as_ref().map(|p| p.points.clone()).unwrap_or_default();
                pursue(actual, &self.robot, &Path::new(path), case.start, &pursuit)
            }
            (Method::PrmDwa | Method::Dwa, _) => {
                let mut env = crate::train::make_env(&self.cfg, actual.clone())?;
                let dwa = Dwa::new(&self.cfg.dwa, &self.robot, &self.cfg.lidar);
                let path = path.as_ref().map(|p| p.points.clone()).unwrap_or_default();
                // prm-dwa aims at the follower's waypoints; dwa at a carrot on its route, the
                // shortest path on the known map, with the goal as the only waypoint.
                let (mut dwa, waypoints) = match method {
                    Method::PrmDwa => (dwa, path),
                    _ => (dwa.with_route(&path), vec![case.goal]),
                };
                let wd = drive_waypoints_with(&mut env, known, &waypoints, case.start, nav, &mut dwa)?;
                if method == Method::PrmDwa {
                    record.switches = Some(wd.switches.len());
                }
                record.escapes = Some(dwa.escapes());
                wd.drive
            }
            (Method::PrmDdpg | Method::Ddpg, Some(agent)) => {
                let waypoints = match method {
                    Method::PrmDdpg => path.as_ref().map(|p| p.points.clone()).unwrap_or_default(),
                    _ => vec![case.goal],
                };
                let mut env = crate::train::make_env(&self.cfg, actual.clone())?;
                let wd = drive_waypoints(&mut env, known, &waypoints, case.start, nav, |obs| {
                    let a = agent.act(obs, 1)?;
                    Ok([a[0], a[1]])
                })?;
                if method == Method::PrmDdpg {
                    record.switches = Some(wd.switches.len());
                }
                record.turn_steps = Some(wd.turn_steps);
                wd.drive
            }
            (_, None) => {
                return Err(Error::Usage(format!("method {method} drives with a policy: pass --checkpoint DIR")));
            }
        };
        record.outcome = RunOutcome::of(&drive);
        record.driven_length = drive.length;
        // Steps times dt, without the float noise of the product (63.300000000000004).
        record.time_s = (drive.time_s * 1e9).round() / 1e9;
        let driven = drive.path();
        record.corners = driven.corners(&self.cfg.planner.corners);
        record.min_clearance = if record.outcome == RunOutcome::Collision {
            0.0
        } else {
            (driven.min_clearance(actual) - self.radius()).max(0.0)
        };
        if record.outcome == RunOutcome::Success && case.reference_length > 0.0 {
            record.length_ratio = Some(drive.length / case.reference_length);
        }
        Ok(Run { record, planned, trajectory: drive.trajectory })
    }
}

fn angle_to(a: &Point, b: &Point) -> Real {
    (b.y - a.y).atan2(b.x - a.x)
}

/// Policy file names looked for in a checkpoint directory, in order: a shipped policy, the
/// best evaluated policy of a run, a run's latest checkpoint.
pub const POLICY_FILES: [&str; 3] = ["policy.bin", crate::train::BEST_FILE, crate::train::CHECKPOINT_FILE];

/// The policy file `path` names: the file itself, or the first of [`POLICY_FILES`] in the
/// directory.
pub fn resolve_policy(path: &std::path::Path) -> Result<std::path::PathBuf> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    if !path.is_dir() {
        return Err(Error::Checkpoint {
            path: path.to_path_buf(),
            message: "no such file or directory: pass a run directory of `train`, a checkpoint directory \
                      such as checkpoints/ddpg-fe, or a policy file"
                .into(),
        });
    }
    POLICY_FILES.iter().map(|f| path.join(f)).find(|p| p.is_file()).ok_or_else(|| Error::Checkpoint {
        path: path.to_path_buf(),
        message: format!("holds none of {}: pass a run directory of `train` or a policy file", POLICY_FILES.join(", ")),
    })
}

/// The paths of the figure's runs, as data (`paths.json`).
#[derive(Serialize)]
struct ShownPaths<'a> {
    method: Method,
    outcome: RunOutcome,
    planned: Option<&'a [Point]>,
    trajectory: Vec<Point>,
}

/// Which optional files [`write_outputs`] writes.
#[derive(Debug, Clone, Copy, Default)]
pub struct Outputs {
    /// `paths.png` and `paths.svg`.
    pub figures: bool,
    /// `trajectories.json`: every run's poses (large for many scenarios).
    pub trajectories: bool,
}

/// Writes `table.md`, `table.csv`, `results.json` (deterministic), `timing.json` (wall clock),
/// `paths.json` and the optional files of `outputs` into `dir`, creating it. Returns the
/// files written.
pub fn write_outputs(eval: &Evaluation, dir: &std::path::Path, outputs: Outputs) -> Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "cannot create directory", e))?;
    let shown: Vec<ShownPaths> = eval
        .shown
        .iter()
        .map(|r| ShownPaths {
            method: r.record.method,
            outcome: r.record.outcome,
            planned: r.planned.as_ref().and_then(|p| p.plan.path.as_ref()).map(|p| p.points.as_slice()),
            trajectory: r.trajectory.iter().map(Pose::position).collect(),
        })
        .collect();
    let files: [(&str, String); 5] = [
        ("table.md", eval.report.markdown()),
        ("table.csv", eval.report.csv()),
        ("results.json", pretty(&eval.report)?),
        ("timing.json", pretty(&eval.timing)?),
        ("paths.json", pretty(&shown)?),
    ];
    let mut written = Vec::new();
    for (name, text) in files {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| Error::io(&p, "cannot write", e))?;
        written.push(p);
    }
    if outputs.trajectories {
        let p = dir.join("trajectories.json");
        std::fs::write(&p, pretty(&eval.trajectories)?).map_err(|e| Error::io(&p, "cannot write", e))?;
        written.push(p);
    }
    if outputs.figures {
        for ext in ["png", "svg"] {
            let p = dir.join(format!("paths.{ext}"));
            figures::draw_paths(eval, &p)?;
            written.push(p);
        }
    }
    Ok(written)
}

/// Pretty JSON with a final newline.
fn pretty<T: Serialize + ?Sized>(value: &T) -> Result<String> {
    serde_json::to_string_pretty(value).map(|s| s + "\n").map_err(|e| Error::Usage(format!("cannot encode JSON: {e}")))
}
