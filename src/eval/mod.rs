//! Evaluation of a saved policy against the classical planners, the way the paper's Table I
//! compares them: every method drives the same robot in the same simulator from the same start
//! pose, and the same metrics are taken from each drive.
//!
//! Methods (see [`Method`]): PRM-DDPG (the policy follows PRM waypoints, [`crate::drive::follower`]), PRM
//! and RRT followed by pure pursuit, and the policy alone given the final goal. PRM and
//! PRM-DDPG share the roadmap of each run, so their difference is only the local controller.
//!
//! A *case* is one start pose and goal, possibly with unseen obstacles (present in the world
//! driven and sensed, absent from the map the planners and line-of-sight checks use). The
//! paper's query is one case run over several planner seeds; `--scenarios N` is N seeded cases
//! run once each. Everything is seeded, so the same inputs give the same [`Report`]; only the
//! planners' wall-clock times, kept apart in [`Timing`], differ run to run.

pub mod figures;
mod output;
pub mod report;
pub mod suite;
mod types;
pub use crate::env::unseen;

use std::sync::Arc;

use rand::Rng;

use crate::config::ExperimentConfig;
use crate::drive::{
    DriveLimits, Dwa, LocalController, NavConfig, PolicyController, Replanner, Shielded, drive_waypoints_replanning,
    pursue,
};
use crate::env::{ProgressMetric, ScenarioConfig};
use crate::error::{Error, Result};
use crate::experiment::make_env;
use crate::planning::{
    Path, Planned, PlannerKind, plan_once, plan_prm_drivable, plan_relaxing, reference_path, widen_way,
};
use crate::rl::{Learner, Policy};
use crate::rng;
use crate::sim::geometry::{Point, Real};
use crate::sim::outcome::Outcome;
use crate::sim::robot::{DiffDrive, Pose};
use crate::sim::world::World;

pub use output::{Outputs, write_outputs};
pub use report::{MethodSummary, Report, Stat, Timing, wilson_interval};
pub use suite::{FailedRun, SuiteOptions, SuiteReport, SuiteRun, run_suite, suite_maps, write_suite};
pub use types::{Case, EvalPlan, Evaluation, Method, Run, RunOutcome, RunRecord, Trajectory, WAY_SPARE_SPAN};

/// Most planner seeds per case and most scenarios accepted.
pub const MAX_RUNS: usize = 10_000;

/// Scenario draws per requested scenario before giving up on a map whose free space is split
/// into parts that cannot reach each other.
const SCENARIO_TRIES_PER_CASE: usize = 100;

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

/// Most bytes of poses an evaluation that keeps every trajectory may hold (2 GiB), checked
/// before it runs against the worst case: every run driving to the time limit.
pub const MAX_TRAJECTORY_BYTES: u64 = 2 << 30;

/// Refuses a number of random cases outside 1 to [`MAX_RUNS`].
fn check_scenario_count(n: usize) -> Result<()> {
    match (1..=MAX_RUNS).contains(&n) {
        true => Ok(()),
        false => Err(Error::Usage(format!("--scenarios {n}: must be between 1 and {MAX_RUNS}"))),
    }
}

/// Runs methods on cases of one map with one policy, which it borrows: `train` judges the
/// policy it is training (`[train.pick]`) without copying it.
pub struct Evaluator<'a> {
    cfg: ExperimentConfig,
    agent: Option<Policy<'a>>,
    robot: DiffDrive,
    /// Keep every run's poses in [`Evaluation::trajectories`] (for `trajectories.json`).
    keep_trajectories: bool,
    /// Failed runs kept whole in [`Evaluation::failures`].
    keep_failures: usize,
}

impl<'a> Evaluator<'a> {
    /// An evaluator for the robot, lidar, planners and `[drive]` limits of `cfg`, driving with
    /// `agent` where a method needs the policy.
    pub fn new(cfg: ExperimentConfig, agent: Option<&'a Learner>) -> Self {
        Self::with_policy(cfg, agent.map(Policy::single))
    }

    /// [`Evaluator::new`] driving with `policy`, one learner or an ensemble of several.
    pub fn with_policy(cfg: ExperimentConfig, policy: Option<Policy<'a>>) -> Self {
        let robot = DiffDrive::new(cfg.robot.clone());
        Self { cfg, agent: policy, robot, keep_trajectories: true, keep_failures: 0 }
    }

    /// Whether to keep every run's poses (default true). Without them an evaluation holds only
    /// the shown runs' poses, so memory no longer grows with runs times steps.
    pub fn keep_trajectories(mut self, keep: bool) -> Self {
        self.keep_trajectories = keep;
        self
    }

    /// How many failed runs to keep whole (record, plan and poses) in [`Evaluation::failures`]
    /// (default 0). Bounded so that a suite of thousands of failures holds only what its
    /// contact sheet draws.
    pub fn keep_failures(mut self, n: usize) -> Self {
        self.keep_failures = n;
        self
    }

    /// How many failed runs an evaluation keeps whole ([`Evaluator::keep_failures`]).
    pub fn kept_failures(&self) -> usize {
        self.keep_failures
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
        self.query_facing(known, start, None, goal, plan)
    }

    /// [`Evaluator::query`] with the start facing `heading` (radians), or along the shortest
    /// path's first segment when `None`. A benchmark that fixes the start pose (BARN: facing
    /// +y) needs the first.
    pub fn query_facing(
        &self,
        known: Arc<World>,
        start: Point,
        heading: Option<Real>,
        goal: Point,
        plan: &EvalPlan,
    ) -> Result<Evaluation> {
        self.check_plan(plan, None)?;
        // The planners keep their margin; the policy alone needs only the robot's radius.
        let planned = plan.methods.iter().any(|m| m.planner().is_some());
        let margin = if planned { self.cfg.planner.smallest_margin() } else { 0.0 };
        for (what, p) in [("start", start), ("goal", goal)] {
            if let Some(problem) = crate::planning::config::placement_problem(&known, &p, self.radius(), margin) {
                return Err(Error::Usage(format!("{what} ({}, {}) on map {}: {problem}", p.x, p.y, known.name())));
            }
        }
        let route = self.shortest(&known, start, goal)?;
        let case = self.make_case(&known, route, heading, plan, 0)?;
        self.evaluate(known, vec![case], plan, false)
    }

    /// `n` seeded random start-goal pairs at least `min_distance` apart (the paper's queries
    /// are 15 m and 13.6 m), each run once per method.
    pub fn scenarios(&self, known: Arc<World>, n: usize, min_distance: Real, plan: &EvalPlan) -> Result<Evaluation> {
        check_scenario_count(n)?;
        self.check_plan(plan, Some(n))?;
        let cases = self.scenario_cases(&known, n, min_distance, plan)?;
        self.evaluate(known, cases, plan, true)
    }

    /// [`Evaluator::scenarios`] on cases drawn before by [`Evaluator::scenario_cases`] (with
    /// the same settings, map and plan): the same evaluation, without drawing the cases and
    /// solving their shortest paths again, for a caller that runs them many times.
    pub fn scenarios_on(&self, known: Arc<World>, cases: Vec<Case>, plan: &EvalPlan) -> Result<Evaluation> {
        self.check_plan(plan, Some(cases.len()))?;
        self.evaluate(known, cases, plan, true)
    }

    /// The cases of [`Evaluator::scenarios`]: `n` seeded start-goal pairs joined by a
    /// collision-free path, with `plan.unseen` unseen obstacles each (drawn from `plan.seed`;
    /// the plan's methods play no part). Fails with what to change when the map cannot supply
    /// them.
    pub fn scenario_cases(
        &self,
        known: &Arc<World>,
        n: usize,
        min_distance: Real,
        plan: &EvalPlan,
    ) -> Result<Vec<Case>> {
        check_scenario_count(n)?;
        let diagonal = known.width().hypot(known.height());
        if !(min_distance.is_finite() && min_distance >= 0.0 && min_distance < diagonal) {
            return Err(Error::Usage(format!(
                "--min-distance {min_distance}: must be at least 0 and below the map's diagonal ({diagonal:.2} m)"
            )));
        }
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
            let s = sampler.sample(known, self.radius(), &mut rng).map_err(|e| {
                // Suggest a shorter distance only where one would fit: if not even pairs at any
                // distance fit, the map or the clearances are the limit.
                let nearer = ScenarioConfig { min_distance: 0.0, ..sampler.clone() };
                let mut probe = rng::stream(plan.seed, "eval-scenarios-probe", 0);
                if min_distance > 0.0 && nearer.sample(known, self.radius(), &mut probe).is_ok() {
                    Error::Usage(format!("{e} (for eval: lower --min-distance, now {min_distance} m)"))
                } else {
                    e
                }
            })?;
            let Ok(route) = self.shortest(known, s.start.position(), s.goal) else { continue };
            cases.push(self.make_case(known, route, Some(s.start.theta), plan, cases.len())?);
        }
        Ok(cases)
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
        if self.keep_trajectories {
            // A lower bound when the limit grows with the route (`drive.time_per_metre_s`):
            // `evaluate` checks again with every case's own limit once the routes are known.
            let steps = self.cfg.drive.max_steps(self.cfg.robot.dt) as u64;
            self.check_trajectory_bytes(scenarios.unwrap_or(1) as u64 * (steps + 1), plan)?;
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
            return Err(Error::internal("an empty route has no start or goal"));
        };
        let unseen = if plan.unseen > 0 {
            let mut rng = rng::stream(plan.seed, "eval-unseen", index as u64);
            unseen::place(known, self.radius(), &route, plan.unseen, &self.cfg.planner.reference, &mut rng)?
        } else {
            Vec::new()
        };
        let heading =
            heading.unwrap_or_else(|| route.start_pose().map(|p| p.theta).unwrap_or_else(|| angle_to(&start, &goal)));
        let (reference, way_spare) = if unseen.is_empty() {
            (route, None)
        } else {
            let actual = unseen::driven_world(known, &unseen)?;
            let reference = self.shortest(&actual, start, goal)?;
            // A diagnostic: where the reference cannot answer for a wider disc the case is
            // left unmeasured (and out of the squeeze count) rather than failing the run. The
            // robot's own disc has just been solved above.
            let widest = widen_way(&actual, self.radius(), &start, &goal, &self.cfg.planner.reference, WAY_SPARE_SPAN);
            (reference, widest.ok().map(|w| w - self.radius()))
        };
        Ok(Case {
            start: Pose::new(start.x, start.y, heading),
            goal,
            unseen,
            reference_length: reference.length(),
            reference_path: reference.points,
            way_spare,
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

    /// Refuses `--trajectories` when every method's runs of cases holding `poses_per_run` poses
    /// in all (summed over the cases, one run each) would take more than
    /// [`MAX_TRAJECTORY_BYTES`].
    fn check_trajectory_bytes(&self, poses_per_run: u64, plan: &EvalPlan) -> Result<()> {
        let runs = plan.runs as u64 * plan.methods.len() as u64;
        let bytes = poses_per_run.saturating_mul(runs).saturating_mul(std::mem::size_of::<Pose>() as u64);
        if bytes <= MAX_TRAJECTORY_BYTES {
            return Ok(());
        }
        let drive = &self.cfg.drive;
        Err(Error::Usage(format!(
            "--trajectories would hold up to {:.1} GiB of poses ({} methods x {} runs a case, drive.time_limit_s = {} s, \
             drive.time_per_metre_s = {} s), more than the {} GiB allowed: lower --scenarios or --runs, lower \
             drive.time_limit_s or drive.time_per_metre_s, or leave out --trajectories",
            bytes as f64 / (1u64 << 30) as f64,
            plan.methods.len(),
            plan.runs,
            drive.time_limit_s,
            drive.time_per_metre_s,
            MAX_TRAJECTORY_BYTES >> 30
        )))
    }

    /// Runs every case; `scenarios` says whether cases are random pairs run once each (and
    /// seeded by case) or the query run over planner seeds (seeded by run).
    fn evaluate(&self, known: Arc<World>, cases: Vec<Case>, plan: &EvalPlan, scenarios: bool) -> Result<Evaluation> {
        if self.keep_trajectories && self.cfg.drive.time_per_metre_s > 0.0 {
            let dt = self.cfg.robot.dt;
            let poses: u64 =
                cases.iter().map(|c| self.cfg.drive.for_shortest(c.reference_length).max_steps(dt) as u64 + 1).sum();
            self.check_trajectory_bytes(poses, plan)?;
        }
        let mut records = Vec::new();
        let mut shown = Vec::new();
        let mut trajectories = Vec::new();
        let mut failures = Vec::new();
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
                    if self.keep_trajectories {
                        trajectories.push(Trajectory {
                            method: r.record.method,
                            case: c,
                            run,
                            poses: r.trajectory.clone(),
                        });
                    }
                    // Scenarios show a case's only run; the query shows one seed, and the
                    // policy alone (which runs only once) beside it.
                    if r.record.outcome != RunOutcome::Success && failures.len() < self.keep_failures {
                        failures.push(r.clone());
                    }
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
        Ok(Evaluation { report, timing, shown, shown_case, trajectories, failures, known })
    }

    /// Runs every method once on a case with planner seed number `seed_index`. The policy
    /// alone is deterministic, so it runs only for run 0.
    fn run_case(&self, slot: Slot, seed_index: u64, plan: &EvalPlan) -> Result<Vec<Run>> {
        let Slot { known, case, run, .. } = slot;
        let (mut prm, mut drivable_prm): (Option<Arc<Planned>>, Option<Arc<Planned>>) = (None, None);
        let mut out = Vec::with_capacity(plan.methods.len());
        for &method in &plan.methods {
            if method.deterministic() && run > 0 {
                continue;
            }
            // With `nav.drivable_roadmap` the policy's methods plan on the same roadmap (the
            // same stream) with the edges the policy fails dropped; the others keep it whole.
            let checked = self.cfg.nav.drivable_roadmap && method.uses_policy();
            let planned = match method.planner() {
                Some(PlannerKind::Prm) if checked && drivable_prm.is_some() => drivable_prm.clone(),
                Some(PlannerKind::Prm) if !checked && prm.is_some() => prm.clone(),
                Some(kind) => {
                    // The reference draws nothing; its stream name does not matter.
                    let stream = if kind == PlannerKind::Prm { "eval-prm" } else { "eval-rrt" };
                    let mut rng = rng::stream(plan.seed, stream, seed_index);
                    let p = Arc::new(if checked && kind == PlannerKind::Prm {
                        self.plan_drivable(known, case, &mut rng)?
                    } else {
                        self.plan(kind, known, case, &mut rng)?
                    });
                    match (kind, checked) {
                        (PlannerKind::Prm, true) => drivable_prm = Some(p.clone()),
                        (PlannerKind::Prm, false) => prm = Some(p.clone()),
                        _ => {}
                    }
                    Some(p)
                }
                None => None,
            };
            out.push(self.drive(method, slot, planned, rng::derive_seed(plan.seed, "eval-replan", seed_index))?);
        }
        Ok(out)
    }

    /// The planner a stuck waypoint follower asks again (`nav.replan`): PRM on the map with
    /// what the lidar has seen, from a stream of `seed` and the replan's count.
    fn replanner(&self, seed: u64) -> impl FnMut(&World, &Point, &Point, usize) -> Result<Option<Vec<Point>>> + '_ {
        let config = &self.cfg.planner;
        let robot_radius = self.radius();
        move |map: &World, from: &Point, goal: &Point, n: usize| {
            let mut rng = rng::stream(seed, "replan", n as u64);
            let planned = plan_relaxing(PlannerKind::Prm, config, robot_radius, |radius| {
                plan_once(PlannerKind::Prm, map, radius, config, from, goal, &mut rng)
            })?;
            Ok(planned.plan.path.map(|p| p.points))
        }
    }

    /// The radius PRM plans with: the robot's plus the planners' margin.
    fn planning_radius(&self) -> Real {
        self.cfg.planner.planning_radius(PlannerKind::Prm, self.radius())
    }

    fn plan<R: Rng + ?Sized>(&self, kind: PlannerKind, known: &World, case: &Case, rng: &mut R) -> Result<Planned> {
        plan_relaxing(kind, &self.cfg.planner, self.radius(), |radius| {
            plan_once(kind, known, radius, &self.cfg.planner, &case.start.position(), &case.goal, rng)
        })
    }

    /// PRM for the policy's methods with `nav.drivable_roadmap`: a path whose every edge the
    /// policy drives on the known map ([`crate::planning::plan_prm_drivable`]).
    fn plan_drivable<R: Rng + ?Sized>(&self, known: &Arc<World>, case: &Case, rng: &mut R) -> Result<Planned> {
        let Some(agent) = self.agent else {
            return Err(Error::Usage(
                "nav.drivable_roadmap checks roadmap edges with the policy: pass --checkpoint DIR".into(),
            ));
        };
        // The rollouts read no reward: with Euclidean progress no environment rasterises the
        // geodesic grid of the map (one per rollout otherwise); what the policy senses and
        // how it drives are the same.
        let mut rollout_cfg = self.cfg.clone();
        rollout_cfg.reward.progress_metric = ProgressMetric::Euclidean;
        plan_relaxing(PlannerKind::Prm, &self.cfg.planner, self.radius(), |radius| {
            let mut failure = None;
            let planned = plan_prm_drivable(
                known,
                radius,
                &self.cfg.planner,
                &case.start.position(),
                &case.goal,
                rng,
                self.cfg.nav.drivable_max_checks,
                |a, b| match self.edge_drivable(&rollout_cfg, agent, known, a, b) {
                    Ok(ok) => ok,
                    Err(e) => {
                        failure.get_or_insert(e);
                        false
                    }
                },
            );
            match failure {
                Some(e) => Err(e),
                None => Ok(planned),
            }
        })
    }

    /// Whether the policy alone, on the known map, drives from `a` to `b` from every one of
    /// `nav.drivable_rollouts` headings spread over `nav.drivable_heading_deg` either side of
    /// the edge's direction, within three times the edge's driving time plus 5 s. It must come
    /// as close to `b` as the follower needs to switch to the next waypoint (or as the goal
    /// tolerance, if tighter): BARN's 1 m success radius is for the goal, not for every node.
    fn edge_drivable(
        &self,
        cfg: &ExperimentConfig,
        agent: Policy<'_>,
        known: &Arc<World>,
        a: &Point,
        b: &Point,
    ) -> Result<bool> {
        let nav = NavConfig { replan: false, ..cfg.nav.clone() };
        let time_limit_s = 3.0 * (b - a).norm() / self.robot.config.v_max + 5.0;
        let goal_tolerance = cfg.drive.goal_tolerance.min(nav.switch_radius);
        let limits = DriveLimits { time_limit_s, goal_tolerance, ..cfg.drive.clone() };
        let n = nav.drivable_rollouts;
        let spread = nav.drivable_heading_deg.to_radians();
        for k in 0..n {
            let turn = if n == 1 { 0.0 } else { -spread + 2.0 * spread * k as Real / (n - 1) as Real };
            let start = Pose::new(a.x, a.y, angle_to(a, b) + turn);
            let mut env = make_env(cfg, known.clone())?;
            let mut policy = policy_controller(agent, env.obs_dim());
            let wd = drive_waypoints_replanning(&mut env, known, &[*b], start, &nav, &limits, &mut policy, None)?;
            if wd.drive.outcome != Outcome::Arrived {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// Drives one method on a case and measures the drive; `replan_seed` seeds the planner a
    /// stuck waypoint follower asks again (`nav.replan`).
    fn drive(&self, method: Method, slot: Slot, planned: Option<Arc<Planned>>, replan_seed: u64) -> Result<Run> {
        let Slot { known, actual, case, c, run } = slot;
        // Every method drives under the same limits and turns in place the same way.
        let (nav, limits) = (&self.cfg.nav, &self.cfg.drive.for_shortest(case.reference_length));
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
            overrides: None,
            handed_over: None,
            replans: None,
            edges_checked: planned.as_ref().and_then(|p| p.drivable).map(|c| c.checked),
            edges_dropped: planned.as_ref().and_then(|p| p.drivable).map(|c| c.dropped),
            plan_margin: planned.as_ref().and_then(|p| p.margin),
            planning_time_s: planned.as_ref().map(|p| p.total_time_s()),
        };
        if method.planner().is_some() && path.is_none() {
            return Ok(Run { record, planned, trajectory: vec![case.start] });
        }
        let drive = match (method, self.agent) {
            (Method::Prm | Method::Rrt, _) => {
                let path = path.as_ref().map(|p| p.points.clone()).unwrap_or_default();
                pursue(actual, &self.robot, &Path::new(path), case.start, &self.cfg.pursuit, limits)
            }
            (Method::PrmDwa | Method::Dwa, _) => {
                let mut env = make_env(&self.cfg, actual.clone())?;
                let dwa = Dwa::new(&self.cfg.dwa, &self.robot, &self.cfg.lidar);
                let path = path.as_ref().map(|p| p.points.clone()).unwrap_or_default();
                // prm-dwa aims at the follower's waypoints; dwa at a carrot on its route, the
                // shortest path on the known map, with the goal as the only waypoint.
                let (mut dwa, waypoints) = match method {
                    Method::PrmDwa => (dwa, path),
                    _ => (dwa.with_route(&path), vec![case.goal]),
                };
                let mut replan = self.replanner(replan_seed);
                let replanner = (method == Method::PrmDwa && nav.replan)
                    .then(|| Replanner { plan: &mut replan, start_clearance: self.planning_radius() });
                let wd = drive_waypoints_replanning(
                    &mut env, known, &waypoints, case.start, nav, limits, &mut dwa, replanner,
                )?;
                if method == Method::PrmDwa {
                    record.switches = Some(wd.switches.len());
                    record.replans = nav.replan.then_some(wd.replans);
                }
                record.escapes = Some(dwa.escapes());
                wd.drive
            }
            (Method::PrmDdpg | Method::Ddpg | Method::PrmDdpgShield | Method::PrmDqn | Method::Dqn, Some(agent)) => {
                let waypoints = match method {
                    Method::Ddpg | Method::Dqn => vec![case.goal],
                    _ => path.as_ref().map(|p| p.points.clone()).unwrap_or_default(),
                };
                let mut env = make_env(&self.cfg, actual.clone())?;
                let policy = policy_controller(agent, env.obs_dim());
                let mut replan = self.replanner(replan_seed);
                let replanner = (!method.policy_alone() && nav.replan)
                    .then(|| Replanner { plan: &mut replan, start_clearance: self.planning_radius() });
                // The policy drives, alone or behind DWA's collision check.
                let (mut plain, mut shielded) = (None, None);
                let controller: &mut dyn LocalController = if method == Method::PrmDdpgShield {
                    let dwa = Dwa::new(&self.cfg.dwa, &self.robot, &self.cfg.lidar);
                    shielded.insert(Shielded::new(policy, dwa, &self.cfg.shield))
                } else {
                    plain.insert(policy)
                };
                let wd = drive_waypoints_replanning(
                    &mut env, known, &waypoints, case.start, nav, limits, controller, replanner,
                )?;
                if let Some(s) = &shielded {
                    record.overrides = Some(s.overrides());
                    record.escapes = Some(s.escapes());
                    record.handed_over = (self.cfg.shield.handover_after_escapes > 0).then(|| s.handed_over());
                }
                if !method.policy_alone() {
                    record.switches = Some(wd.switches.len());
                    record.replans = nav.replan.then_some(wd.replans);
                }
                record.turn_steps = Some(wd.turn_steps);
                wd.drive
            }
            (_, None) => {
                return Err(Error::Usage(format!("method {method} drives with a policy: pass --checkpoint DIR")));
            }
        };
        record.outcome = drive.outcome.into();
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

/// The policy as a local controller: one deterministic action per observation.
fn policy_controller(
    agent: Policy<'_>,
    obs_dim: usize,
) -> PolicyController<impl FnMut(&[f32]) -> Result<[f32; 2]> + '_> {
    PolicyController::new(obs_dim, move |obs: &[f32]| agent.act(obs))
}

fn angle_to(a: &Point, b: &Point) -> Real {
    (b.y - a.y).atan2(b.x - a.x)
}
