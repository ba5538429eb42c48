//! Global planners and the paths they return: PRM, RRT (and RRT*), grid A*, a genetic
//! algorithm and ant colony optimisation on the same grid, the shortest-path reference,
//! shortcut smoothing and path metrics.
//!
//! Every planner reads the [`World`] with the robot's radius, checks
//! every edge exactly with `World::segment_free` (never by sampling along it), takes its RNG
//! from the caller, bounds every loop (iterations, nodes, cells or time) and returns a
//! [`Plan`] whose [`PlanStatus`] tells solved, invalid start, invalid goal, no path and budget
//! exhausted apart. A solved path starts at the query's start and ends at its goal.

pub mod aco;
pub mod astar;
pub mod config;
pub mod ga;
mod graph;
pub(crate) mod grid_graph;
pub mod path;
pub mod plan;
pub mod prm;
pub mod reference;
pub mod rrt;
pub mod shortcut;
mod spatial;
mod tangent;

use std::time::Instant;

use rand::Rng;

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::sim::geometry::{Point, Real};
use crate::sim::world::World;

pub use aco::{Aco, AcoConfig};
pub use astar::{AstarConfig, GridAstar, OccupancyGrid};
pub use config::{PlannerConfig, SmoothingConfig};
pub use ga::{Ga, GaConfig};
pub use path::{CornerConfig, Path, PathMetrics, count_corners, simplify_rdp};
pub use plan::{Plan, PlanStatus, check_query};
pub use prm::{DrivableChecks, Prm, PrmConfig};
pub use reference::{ReferenceConfig, reference_path, reference_path_outlines, widen_way, widest_radius};
pub use rrt::{RrtConfig, RrtPlan, Tree, rrt};
pub use shortcut::shortcut;

/// The planners, by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlannerKind {
    /// Probabilistic roadmap, built for the query (see [`Prm`]).
    Prm,
    /// Rapidly-exploring random tree (see [`rrt()`]).
    Rrt,
    /// Grid A* (see [`GridAstar`]).
    Astar,
    /// The shortest-path reference (see [`reference_path`]).
    Reference,
    /// Genetic algorithm on the grid (see [`Ga`]).
    Ga,
    /// Ant colony optimisation on the grid (see [`Aco`]).
    Aco,
    /// A trained grid policy of the DQN family (`train` with `task = "grid"`): planned by
    /// `crate::env::grid_task::plan_with_policy`, not by [`plan_once`], since it needs the
    /// policy.
    Dqn,
}

impl PlannerKind {
    /// The planners that need nothing but the map, in the order summaries list them (all but
    /// [`PlannerKind::Dqn`]).
    pub const ALL: [PlannerKind; 6] = [
        PlannerKind::Prm,
        PlannerKind::Rrt,
        PlannerKind::Astar,
        PlannerKind::Reference,
        PlannerKind::Ga,
        PlannerKind::Aco,
    ];

    /// The lower-case name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::Prm => "prm",
            PlannerKind::Rrt => "rrt",
            PlannerKind::Astar => "astar",
            PlannerKind::Reference => "reference",
            PlannerKind::Ga => "ga",
            PlannerKind::Aco => "aco",
            PlannerKind::Dqn => "dqn",
        }
    }

    /// Whether the planner draws random numbers (the others ignore the RNG and `--runs`
    /// repeats them identically).
    pub fn is_random(self) -> bool {
        matches!(self, PlannerKind::Prm | PlannerKind::Rrt | PlannerKind::Ga | PlannerKind::Aco)
    }

    /// Whether a query without a path ends in [`PlanStatus::NoPath`], a proof at the planner's
    /// resolution (the grid searches, the visibility graph), rather than in
    /// [`PlanStatus::BudgetExhausted`] (the sampling planners).
    pub fn proves_no_path(self) -> bool {
        matches!(self, PlannerKind::Astar | PlannerKind::Reference | PlannerKind::Ga | PlannerKind::Aco)
    }
}

impl std::fmt::Display for PlannerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PlannerKind {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        PlannerKind::ALL.into_iter().chain([PlannerKind::Dqn]).find(|k| k.name().eq_ignore_ascii_case(s)).ok_or_else(
            || {
                let names: Vec<&str> = PlannerKind::ALL.iter().map(|k| k.name()).collect();
                format!("unknown planner {s:?}: use one of {}, or dqn with --checkpoint", names.join(", "))
            },
        )
    }
}

/// One planner run from scratch, with what a picture of it needs.
#[derive(Debug, Clone)]
pub struct Planned {
    /// Which planner ran.
    pub kind: PlannerKind,
    /// The plan; its path is smoothed when smoothing is enabled, and its time includes the
    /// smoothing but not `setup_time_s`.
    pub plan: Plan,
    /// Length before smoothing, metres, when a path was found.
    pub raw_length: Option<Real>,
    /// Time spent before the query, seconds: the PRM roadmap build or the grid (A*, GA, ACO).
    pub setup_time_s: Real,
    /// Roadmap or tree edges (empty for A* and the reference).
    pub graph: Vec<(Point, Point)>,
    /// Roadmap nodes (empty for the others).
    pub nodes: Vec<Point>,
    /// What the local planner's edge checks did ([`plan_prm_drivable`] only).
    pub drivable: Option<DrivableChecks>,
    /// The margin beyond the robot's radius the plan kept, metres, when [`plan_relaxing`]
    /// chose it (`None` from the planners themselves, which see only a planning radius).
    pub margin: Option<Real>,
}

impl Planned {
    /// Setup plus query time, seconds: what one run from scratch costs.
    pub fn total_time_s(&self) -> Real {
        self.setup_time_s + self.plan.planning_time_s
    }
}

/// Runs planner `kind` once from scratch (building its roadmap or grid) for a disc of
/// `radius`, then smooths the path if `config.smoothing.enabled`.
///
/// Errors only when the planner cannot be set up on this map (a grid or visibility graph too
/// large); a failed query is a [`Plan`] with its status.
pub fn plan_once<R: Rng + ?Sized>(
    kind: PlannerKind,
    world: &World,
    radius: Real,
    config: &PlannerConfig,
    start: &Point,
    goal: &Point,
    rng: &mut R,
) -> Result<Planned> {
    let (plan, setup_time_s, graph, nodes) = match kind {
        PlannerKind::Prm => {
            let mut prm = Prm::build(world, radius, &config.prm, rng);
            let plan = prm.query(start, goal, rng);
            (plan, prm.build_time_s(), prm.edges(), prm.nodes().to_vec())
        }
        PlannerKind::Rrt => {
            let out = rrt(world, radius, start, goal, &config.rrt, rng);
            (out.plan, 0.0, out.tree.edges(), Vec::new())
        }
        PlannerKind::Astar => {
            let t = Instant::now();
            let astar = GridAstar::new(world, radius, &config.astar)?;
            let setup = t.elapsed().as_secs_f64();
            (astar.plan(start, goal), setup, Vec::new(), Vec::new())
        }
        PlannerKind::Reference => {
            (reference_path(world, radius, start, goal, &config.reference)?, 0.0, Vec::new(), Vec::new())
        }
        PlannerKind::Ga => {
            let t = Instant::now();
            let ga = Ga::new(world, radius, &config.ga)?;
            let setup = t.elapsed().as_secs_f64();
            (ga.plan(start, goal, rng), setup, Vec::new(), Vec::new())
        }
        PlannerKind::Aco => {
            let t = Instant::now();
            let aco = Aco::new(world, radius, &config.aco)?;
            let setup = t.elapsed().as_secs_f64();
            (aco.plan(start, goal, rng), setup, Vec::new(), Vec::new())
        }
        PlannerKind::Dqn => {
            return Err(crate::error::Error::Usage(
                "the dqn planner is a trained grid policy: pass --checkpoint DIR (a run of `train` with task = \"grid\")"
                    .into(),
            ));
        }
    };
    Ok(finish(kind, plan, world, radius, config, setup_time_s, graph, nodes))
}

/// PRM as [`plan_once`] runs it, keeping a path only where `drivable(a, b)` says the local
/// planner drives each edge ([`Prm::query_drivable`], PRM-RL); at most `max_checks` edges
/// are checked, and [`Planned::drivable`] counts them. The roadmap drawn is the one left after
/// the failed edges were dropped.
#[allow(clippy::too_many_arguments)]
pub fn plan_prm_drivable<R, F>(
    world: &World,
    radius: Real,
    config: &PlannerConfig,
    start: &Point,
    goal: &Point,
    rng: &mut R,
    max_checks: usize,
    drivable: F,
) -> Planned
where
    R: Rng + ?Sized,
    F: FnMut(&Point, &Point) -> bool,
{
    let mut prm = Prm::build(world, radius, &config.prm, rng);
    let (plan, checks) = prm.query_drivable(start, goal, rng, max_checks, drivable);
    let planned =
        finish(PlannerKind::Prm, plan, world, radius, config, prm.build_time_s(), prm.edges(), prm.nodes().to_vec());
    Planned { drivable: Some(checks), ..planned }
}

/// Smooths a found path when `config.smoothing.enabled` and wraps up a planner run.
#[allow(clippy::too_many_arguments)]
fn finish(
    kind: PlannerKind,
    mut plan: Plan,
    world: &World,
    radius: Real,
    config: &PlannerConfig,
    setup_time_s: Real,
    graph: Vec<(Point, Point)>,
    nodes: Vec<Point>,
) -> Planned {
    let raw_length = plan.path.as_ref().map(Path::length);
    if config.smoothing.enabled
        && let Some(path) = &plan.path
    {
        let t = Instant::now();
        let smooth = shortcut(world, radius, path, config.smoothing.max_checks);
        plan.planning_time_s += t.elapsed().as_secs_f64();
        plan.path = Some(smooth);
    }
    Planned { kind, plan, raw_length, setup_time_s, graph, nodes, drivable: None, margin: None }
}

/// Plans for a robot of `robot_radius` keeping `config.margin`, then each of
/// `config.fallback_margins` in turn while no path is found; `plan(radius)` runs planner
/// `kind` once for a planning radius. The result is the first solved attempt (or the last
/// failed one) with [`Planned::margin`] set, and it accounts for every attempt: its times and
/// edge checks are the sums over them, so a relaxed plan is timed as what it cost.
///
/// The reference plans for the robot itself whatever the margin, so it runs once.
pub fn plan_relaxing<F>(kind: PlannerKind, config: &PlannerConfig, robot_radius: Real, mut plan: F) -> Result<Planned>
where
    F: FnMut(Real) -> Result<Planned>,
{
    let margins: Vec<Real> = if kind == PlannerKind::Reference { vec![0.0] } else { config.margins().collect() };
    let (mut setup_s, mut query_s, mut checks) = (0.0, 0.0, None::<DrivableChecks>);
    let mut last = None;
    for margin in margins {
        let mut planned = plan(robot_radius + margin)?;
        setup_s += planned.setup_time_s;
        query_s += planned.plan.planning_time_s;
        if let Some(c) = planned.drivable {
            let sum = checks.get_or_insert_with(DrivableChecks::default);
            sum.checked += c.checked;
            sum.dropped += c.dropped;
        }
        planned.setup_time_s = setup_s;
        planned.plan.planning_time_s = query_s;
        planned.drivable = checks;
        planned.margin = Some(margin);
        let solved = planned.plan.status.is_solved();
        last = Some(planned);
        if solved {
            break;
        }
    }
    // `margins()` always yields the configured margin first, so one attempt ran: no user input
    // reaches this error.
    last.ok_or_else(|| crate::error::Error::internal("plan_relaxing: no margin to plan with"))
}
