//! The navigation environment, kept apart from the agent (and beside it, in [`grid_task`],
//! grid path planning as an RL task for the DQN planners the paper compares with).
//!
//! An episode drives the robot from a start pose toward a goal point (later a PRM waypoint).
//! Observation, in this order, each scaled to about [-1, 1]:
//! the lidar ranges `2 r / r_max - 1` (as MathWorks' example does; with `env.scan_stack` = k,
//! the newest scan and then k - 1 earlier ones, `env.scan_stack_every` steps apart), with
//! `env.arcs` > 0 the arc clearances of [`arcs`], the
//! distance to the goal `2 min(d / distance_scale, 1) - 1`, the angle to the goal relative to
//! the heading `/ pi`, and the previous command `2 v / v_max - 1` and `w / w_max`.
//! Action: the actor's tanh output `a` in [-1, 1]^2, mapped to `v = (a1 + 1) / 2 * v_max` and
//! `w = a2 * w_max`.
//! An episode ends by collision or arrival (terminated) or at the step limit (truncated: the
//! state did not fail, so learning bootstraps through it).

use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::validate::{self, Validate};

pub mod arcs;
mod geodesic;
pub mod grid_task;
mod nav_env;
mod reward;
mod rollout;
pub mod route;
mod scenario;
pub mod unseen;
mod vec_env;

pub use crate::sim::outcome::Outcome;
pub use geodesic::{CostGrid, DistanceField};
pub use grid_task::{GridEnv, GridEpisode, GridMap, GridTaskConfig};
pub use nav_env::{NavEnv, NavState, StepResult, obs_dim};
pub use reward::{ProgressMetric, RewardConfig, StepFacts};
pub use rollout::{Rollout, outcome_rates, rollout_envs, rollout_following, rollout_scenarios};
pub use route::{RouteTraining, WaypointRule};
pub use scenario::{MAX_SCENARIO_TRIES, MAX_TRAINING_UNSEEN, MapOrder, Scenario, ScenarioConfig, UnseenCheck};
pub use vec_env::{EpisodeSummary, VecEnv, VecEnvState};

/// `[env]`: episode length and observation scaling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// Steps before an episode is truncated (600 steps = 60 s at dt 0.1; an 8 m goal needs
    /// about 27 s driven straight, so this leaves room for detours).
    pub max_steps: usize,
    /// Goal distances at or beyond this read as the largest observation value, m.
    pub distance_scale: f64,
    /// Lidar scans the observation holds, newest first (default 1, the paper's): earlier
    /// scans give a memoryless policy how obstacles move relative to it and a short memory of
    /// what fell between beams. Range 1 to 16.
    pub scan_stack: usize,
    /// Control steps between two stacked scans (default 1). Range 1 to 50.
    pub scan_stack_every: usize,
    /// Arcs whose clearance the observation holds after the scans (default 0, none): for
    /// each of this many turn rates spread over [-w_max, w_max], how long the robot could
    /// drive at full speed before its disc meets a point of the scan ([`arcs`]), the check
    /// DWA makes. Range 0 to 64.
    pub arcs: usize,
    /// How far ahead the arcs are checked, seconds (default 1.5). Range 0.1 to 10.
    pub arc_horizon_s: f64,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self { max_steps: 600, distance_scale: 10.0, scan_stack: 1, scan_stack_every: 1, arcs: 0, arc_horizon_s: 1.5 }
    }
}

impl EnvConfig {
    /// Earlier scans an environment keeps to stack them: the oldest stacked one is this many
    /// steps back.
    pub fn scan_history(&self) -> usize {
        (self.scan_stack.max(1) - 1) * self.scan_stack_every.max(1)
    }
}

impl Validate for EnvConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::count_in_range("env.max_steps", self.max_steps, 1, 10_000_000)?;
        validate::in_range("env.distance_scale", self.distance_scale, 1e-3, 1e6)?;
        validate::count_in_range("env.scan_stack", self.scan_stack, 1, 16)?;
        validate::count_in_range("env.scan_stack_every", self.scan_stack_every, 1, 50)?;
        validate::count_in_range("env.arcs", self.arcs, 0, 64)?;
        validate::in_range("env.arc_horizon_s", self.arc_horizon_s, 0.1, 10.0)
    }
}
