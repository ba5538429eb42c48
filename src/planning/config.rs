//! `[planner]`: every planner's and the pure pursuit controller's settings in one section,
//! so an evaluation config can embed it as a whole.

use serde::{Deserialize, Serialize};

use crate::config::{self, Validate};
use crate::error::FieldError;

use super::astar::AstarConfig;
use super::path::CornerConfig;
use super::prm::PrmConfig;
use super::pursuit::PursuitConfig;
use super::reference::ReferenceConfig;
use super::rrt::RrtConfig;
use super::shortcut::DEFAULT_MAX_CHECKS;

/// Settings of all planners, the path metrics and the path follower.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Probabilistic roadmap.
    pub prm: PrmConfig,
    /// Rapidly-exploring random tree.
    pub rrt: RrtConfig,
    /// Grid A*.
    pub astar: AstarConfig,
    /// Shortest-path reference.
    pub reference: ReferenceConfig,
    /// Shortcut smoothing of planned paths.
    pub smoothing: SmoothingConfig,
    /// How corners are counted.
    pub corners: CornerConfig,
    /// Pure pursuit path following.
    pub pursuit: PursuitConfig,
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
        config::count_in_range("planner.smoothing.max_checks", self.max_checks, 1, 100_000_000)
    }
}

impl Validate for PlannerConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.prm.validate()?;
        self.rrt.validate()?;
        self.astar.validate()?;
        self.reference.validate()?;
        self.smoothing.validate()?;
        self.corners.validate()?;
        self.pursuit.validate()?;
        Ok(())
    }
}
