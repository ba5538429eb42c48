//! What every planner returns: a status that tells the failures apart, the path, the time.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::sim::geometry::{Point, Real};
use crate::sim::world::World;

use super::path::Path;

/// How a planning query ended (after OMPL's `PlannerStatus`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanStatus {
    /// A collision-free path from start to goal was found.
    Solved,
    /// The start is outside the map, not finite, or too close to an obstacle or wall for the
    /// robot's disc.
    StartInvalid,
    /// The goal is outside the map, not finite, or too close to an obstacle or wall.
    GoalInvalid,
    /// An exhaustive search (grid A*, the visibility graph) proved that no path exists at its
    /// resolution: the goal is walled in.
    NoPath,
    /// A sampling planner used up its budget (iterations, nodes or time) without a path; a path
    /// may still exist.
    BudgetExhausted,
}

impl PlanStatus {
    /// Whether a path was found.
    pub fn is_solved(self) -> bool {
        self == PlanStatus::Solved
    }

    /// The name used in summaries and JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            PlanStatus::Solved => "solved",
            PlanStatus::StartInvalid => "start_invalid",
            PlanStatus::GoalInvalid => "goal_invalid",
            PlanStatus::NoPath => "no_path",
            PlanStatus::BudgetExhausted => "budget_exhausted",
        }
    }
}

impl std::fmt::Display for PlanStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The result of one planning query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// How the query ended.
    pub status: PlanStatus,
    /// The path, present exactly when `status` is [`PlanStatus::Solved`]; it starts at the
    /// query's start and ends at its goal.
    pub path: Option<Path>,
    /// Wall-clock time of the query, seconds (for PRM without the roadmap's initial build,
    /// with any growth the query triggered).
    pub planning_time_s: Real,
    /// Size of the search: roadmap nodes (PRM), tree nodes (RRT), expanded cells (A*),
    /// visibility-graph vertices (reference).
    pub nodes: usize,
}

impl Plan {
    /// A solved plan timed from `started`.
    pub fn solved(path: Path, started: Instant, nodes: usize) -> Self {
        Self { status: PlanStatus::Solved, path: Some(path), planning_time_s: started.elapsed().as_secs_f64(), nodes }
    }

    /// A failed plan timed from `started`.
    pub fn failed(status: PlanStatus, started: Instant, nodes: usize) -> Self {
        Self { status, path: None, planning_time_s: started.elapsed().as_secs_f64(), nodes }
    }
}

/// The failure status of a query whose start or goal is unusable, or `None` if both are fine.
pub fn check_query(world: &World, radius: Real, start: &Point, goal: &Point) -> Option<PlanStatus> {
    if world.placement_problem(start, radius).is_some() {
        Some(PlanStatus::StartInvalid)
    } else if world.placement_problem(goal, radius).is_some() {
        Some(PlanStatus::GoalInvalid)
    } else {
        None
    }
}
