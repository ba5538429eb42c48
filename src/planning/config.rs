//! `[planner]`: every global planner's settings in one section, so an evaluation config can
//! embed it as a whole. (Pure pursuit, a controller, is `[pursuit]`: [`crate::drive::pursuit`].)

use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::sim::geometry::{Point, Real};
use crate::sim::world::World;
use crate::validate::{self, Validate};

use super::aco::AcoConfig;
use super::astar::AstarConfig;
use super::ga::GaConfig;
use super::path::CornerConfig;
use super::prm::PrmConfig;
use super::reference::ReferenceConfig;
use super::rrt::RrtConfig;
use super::shortcut::DEFAULT_MAX_CHECKS;

/// Most entries of `planner.fallback_margins`: each one is a whole planning attempt more.
pub const MAX_FALLBACK_MARGINS: usize = 8;

/// Settings of all planners and the path metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Free margin the planners (all but the reference) keep beyond the robot's radius,
    /// metres (default 0.15): a path
    /// that grazes obstacles at exactly the robot's radius leaves a follower (pure pursuit or
    /// the policy) no room for tracking error, and both collided on such paths. Range 0 to 10.
    pub margin: Real,
    /// Smaller margins tried in turn when no path keeps `margin` (default none): the margin
    /// becomes a preference rather than a wall, as a costmap's inflation is, so a gap narrower
    /// than the robot plus the margin but wide enough for the robot still gets a route where
    /// one is needed, and routes elsewhere keep the full margin. Each from 0 to below the one
    /// before (the first below `margin`), at most [`MAX_FALLBACK_MARGINS`] of them.
    pub fallback_margins: Vec<Real>,
    /// Probabilistic roadmap.
    pub prm: PrmConfig,
    /// Rapidly-exploring random tree.
    pub rrt: RrtConfig,
    /// Grid A*.
    pub astar: AstarConfig,
    /// Genetic algorithm on the grid.
    pub ga: GaConfig,
    /// Ant colony optimisation on the grid.
    pub aco: AcoConfig,
    /// Shortest-path reference.
    pub reference: ReferenceConfig,
    /// Shortcut smoothing of planned paths.
    pub smoothing: SmoothingConfig,
    /// How corners are counted.
    pub corners: CornerConfig,
}

/// Why a robot of `radius` cannot start or end a planned path at `p`, or `None` if it can: the
/// world's own placement problem at the robot's radius, or, when the planner keeps `margin`
/// more, a point within that margin. The message says what to change; callers put the point
/// and its name in front.
pub fn placement_problem(world: &World, p: &Point, radius: Real, margin: Real) -> Option<String> {
    if let Some(problem) = world.placement_problem(p, radius) {
        return Some(problem);
    }
    (margin > 0.0 && world.placement_problem(p, radius + margin).is_some()).then(|| {
        format!(
            "is {:.3} m from the nearest obstacle or wall, within the robot radius {radius} m plus \
             planner.margin {margin} m that the planners keep (the last of planner.fallback_margins, when \
             set): move it, or lower planner.margin in an experiment file passed with --config",
            world.clearance(p)
        )
    })
}

impl PlannerConfig {
    /// The disc radius planner `kind` plans for a robot of `robot_radius`: the robot plus the
    /// margin, except for the reference, which stays the exact shortest path for the robot
    /// itself (the yardstick the others are measured against).
    pub fn planning_radius(&self, kind: super::PlannerKind, robot_radius: Real) -> Real {
        match kind {
            super::PlannerKind::Reference => robot_radius,
            _ => robot_radius + self.margin,
        }
    }

    /// The margins a plan tries in order: `margin`, then `fallback_margins`.
    pub fn margins(&self) -> impl Iterator<Item = Real> + '_ {
        std::iter::once(self.margin).chain(self.fallback_margins.iter().copied())
    }

    /// The smallest margin any plan keeps: a start or goal needs no more room than this.
    pub fn smallest_margin(&self) -> Real {
        self.margins().fold(self.margin, Real::min)
    }
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            margin: 0.15,
            fallback_margins: Vec::new(),
            prm: PrmConfig::default(),
            rrt: RrtConfig::default(),
            astar: AstarConfig::default(),
            ga: GaConfig::default(),
            aco: AcoConfig::default(),
            reference: ReferenceConfig::default(),
            smoothing: SmoothingConfig::default(),
            corners: CornerConfig::default(),
        }
    }
}

/// `planner.smoothing`: greedy shortcutting after planning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SmoothingConfig {
    /// Shortcut planned paths (default false: the paper's baselines use raw paths).
    pub enabled: bool,
    /// Budget of straight-line checks per path (default 100,000). Range 1 to 100,000,000.
    pub max_checks: usize,
}

impl Default for SmoothingConfig {
    fn default() -> Self {
        Self { enabled: false, max_checks: DEFAULT_MAX_CHECKS }
    }
}

impl Validate for SmoothingConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::count_in_range("planner.smoothing.max_checks", self.max_checks, 1, 100_000_000)
    }
}

impl Validate for PlannerConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("planner.margin", self.margin, 0.0, 10.0)?;
        self.validate_fallbacks()?;
        self.prm.validate()?;
        self.rrt.validate()?;
        self.astar.validate()?;
        self.ga.validate()?;
        self.aco.validate()?;
        self.reference.validate()?;
        self.smoothing.validate()?;
        self.corners.validate()?;
        Ok(())
    }
}

impl PlannerConfig {
    /// `fallback_margins` must shrink: a fallback no smaller than the margin before it would
    /// plan the same failed query again.
    fn validate_fallbacks(&self) -> Result<(), FieldError> {
        const FIELD: &str = "planner.fallback_margins";
        if self.fallback_margins.len() > MAX_FALLBACK_MARGINS {
            return Err(FieldError::new(
                FIELD,
                format!("{:?}", self.fallback_margins),
                format!("has {} entries: at most {MAX_FALLBACK_MARGINS}", self.fallback_margins.len()),
            ));
        }
        let mut before = self.margin;
        for (i, &m) in self.fallback_margins.iter().enumerate() {
            validate::in_range(FIELD, m, 0.0, 10.0)?;
            if m >= before {
                return Err(FieldError::new(
                    FIELD,
                    format!("{:?}", self.fallback_margins),
                    format!(
                        "entry {i} is {m} m, not below the margin before it ({before} m): list margins smaller \
                         than planner.margin, largest first"
                    ),
                ));
            }
            before = m;
        }
        Ok(())
    }
}
