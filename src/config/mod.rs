//! The experiment file (`configs/ddpg.toml`): serde structs with defaults, and their validation.
//!
//! Every section is a struct with `#[serde(default, deny_unknown_fields)]`, so a key left out
//! takes its documented default and a misspelt key is an error rather than silently ignored.
//! [`ExperimentConfig::load`] parses and validates once; errors name the file and the dotted
//! key (`configs/ddpg.toml: lidar.beams = 0: must be at least 1`).
//!
//! Paths inside the file are relative to the directory of the file itself, so a config works
//! from any working directory. The names `fe` and `se` refer to the built-in maps of the paper.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::drive::{DriveLimits, DwaConfig, NavConfig, PursuitConfig, ShieldConfig};
use crate::env::{EnvConfig, GridTaskConfig, RewardConfig, ScenarioConfig};
use crate::error::{Error, FieldError, Result};
use crate::io::{MAX_CONFIG_FILE_BYTES, parse_toml_str, read_text_limited};
use crate::planning::PlannerConfig;
use crate::rl::config::{AgentConfig, MAX_UPDATE_BYTES};
use crate::rl::replay::{MAX_REPLAY_BYTES, replay_bytes};
use crate::sim::lidar::LidarConfig;
use crate::sim::robot::{ACTION_DIM, RobotConfig};
use crate::validate::Validate;

mod eval_settings;
mod map;
mod overrides;
mod renamed;
mod train;

pub use eval_settings::{EVAL_SECTIONS, apply_eval_overrides, take_eval_sections};
pub use map::{GenerateSpec, MAX_GENERATED_WORLDS, MapSection};
pub use overrides::{Override, apply_overrides};
pub use renamed::{RENAMED_KEYS, get as value_at};
pub use train::{EscapeConfig, GUIDE_CAPACITY, MAX_PICK_CASES, PickConfig, PickMethod, TrainConfig, TrainShieldConfig};

/// Resolves a path written inside a file relative to that file's directory.
///
/// Absolute paths and the built-in map names (`fe`, `se`) are returned unchanged.
pub fn resolve_relative(base_file: &Path, written: &str) -> PathBuf {
    let p = Path::new(written);
    if p.is_absolute() || crate::sim::maps::builtin_map(written).is_some() {
        return p.to_path_buf();
    }
    match base_file.parent() {
        Some(dir) => dir.join(p),
        None => p.to_path_buf(),
    }
}

/// What `train` trains the agent for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// Driving the robot with its lidar (the paper's task; every section but `[grid]`).
    #[default]
    Navigation,
    /// Moving between the cells of the map's occupancy grid (`[grid]`, DQN family only): the
    /// grid path planning of the DQN planners the paper compares with.
    Grid,
}

/// The whole experiment file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Master seed: every random stream of a run (scenarios, noise, network init, replay
    /// sampling) is derived from it, so one seed fixes the whole run.
    pub seed: u64,
    /// `"navigation"` (default) or `"grid"`.
    pub task: Task,
    /// The grid path-planning task (read when `task = "grid"`).
    pub grid: GridTaskConfig,
    /// Maps to train on.
    pub map: MapSection,
    /// Robot geometry, limits and time step.
    pub robot: RobotConfig,
    /// The 2D lidar.
    pub lidar: LidarConfig,
    /// Episode length and observation scaling.
    pub env: EnvConfig,
    /// Reward weights.
    pub reward: RewardConfig,
    /// How training and evaluation scenarios are drawn.
    pub scenario: ScenarioConfig,
    /// The DDPG agent.
    pub agent: AgentConfig,
    /// The training loop.
    pub train: TrainConfig,
    /// The classical planners and path metrics (`plan`, evaluation).
    pub planner: PlannerConfig,
    /// Waypoint following by the policy (`eval`'s PRM-DDPG).
    pub nav: NavConfig,
    /// The limits every drive runs under, whatever its controller (`plan --drive`, `eval`).
    pub drive: DriveLimits,
    /// Pure pursuit, the controller of the PRM and RRT baselines.
    pub pursuit: PursuitConfig,
    /// The Dynamic Window Approach, the classical local planner of `eval`'s `prm-dwa` and
    /// `dwa`.
    pub dwa: DwaConfig,
    /// When DWA's collision check overrides the policy (`eval`'s `prm-ddpg-shield`).
    pub shield: ShieldConfig,
}

impl ExperimentConfig {
    /// Actions of a DQN-family agent: `agent.dqn.actions` for the navigation task, the 8
    /// moves of the grid task.
    pub fn discrete_actions(&self) -> usize {
        match self.task {
            Task::Navigation => self.agent.dqn.actions.len(),
            Task::Grid => crate::env::grid_task::GRID_ACTIONS,
        }
    }

    /// Length of the agent's observation: the lidar observation of the navigation task, or
    /// the grid task's patch and goal.
    pub fn obs_dim(&self) -> usize {
        match self.task {
            Task::Navigation => crate::env::obs_dim(self.lidar.beams, &self.env),
            Task::Grid => self.grid.obs_dim(),
        }
    }

    /// How many of the training shield's replacements `train.shield.imitation` keeps (the
    /// newest [`GUIDE_CAPACITY`], never more than the replay buffer holds), or `None` when it
    /// is off. One rule for the trainer, its resume check and the memory check.
    pub fn guide_capacity(&self) -> Option<usize> {
        (self.train.shield.imitation > 0.0).then(|| GUIDE_CAPACITY.min(self.agent.buffer_capacity))
    }
}

impl Validate for ExperimentConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.map.validate_for(self.robot.radius)?;
        self.robot.validate()?;
        self.lidar.validate()?;
        self.env.validate()?;
        self.reward.validate()?;
        self.scenario.validate()?;
        self.agent.validate()?;
        self.train.validate()?;
        self.planner.validate()?;
        self.nav.validate()?;
        self.drive.validate()?;
        self.pursuit.validate()?;
        self.dwa.validate()?;
        self.shield.validate()?;
        if self.shield.horizon_s > self.dwa.horizon_s {
            return Err(FieldError::new(
                "shield.horizon_s",
                self.shield.horizon_s,
                format!(
                    "must be at most dwa.horizon_s ({} s): DWA gathers the points the shield checks only that far ahead; lower shield.horizon_s or raise dwa.horizon_s",
                    self.dwa.horizon_s
                ),
            ));
        }
        if self.shield.inflation > self.dwa.inflation + self.dwa.clearance_range {
            return Err(FieldError::new(
                "shield.inflation",
                self.shield.inflation,
                format!(
                    "must be at most dwa.inflation + dwa.clearance_range ({} m), the margin DWA gathers points within; lower shield.inflation or raise dwa.clearance_range",
                    self.dwa.inflation + self.dwa.clearance_range
                ),
            ));
        }
        if self.map.files_share.is_some() && self.scenario.map_order != crate::env::MapOrder::Random {
            return Err(FieldError::new(
                "map.files_share",
                self.map.files_share.unwrap_or_default(),
                "draws a map at every reset: set scenario.map_order = \"random\" with it",
            ));
        }
        let step = self.robot.v_max * self.robot.dt;
        let routes = [
            ("scenario.route_share", self.scenario.route_share),
            ("train.eval_route_share", self.train.eval_route_share),
        ];
        if let Some((key, _)) = routes.iter().find(|(_, share)| *share > 0.0)
            && self.nav.switch_radius <= self.reward.goal_tolerance + step
        {
            return Err(FieldError::new(
                "nav.switch_radius",
                self.nav.switch_radius,
                format!(
                    "must exceed reward.goal_tolerance plus one step at v_max ({} m) with {key} > 0, so a route \
                     moves on before the policy could arrive at a waypoint short of its end; raise nav.switch_radius or \
                     set {key} = 0",
                    self.reward.goal_tolerance + step
                ),
            ));
        }
        self.grid.validate()?;
        if self.task == Task::Grid && self.train.pick.enabled() {
            return Err(FieldError::new(
                "train.pick.maps",
                format!("{:?}", self.train.pick.maps),
                "judges a policy that drives the robot; a grid policy moves between cells: remove [train.pick] with \
                 task = \"grid\"",
            ));
        }
        if self.task == Task::Grid && self.agent.algorithm != crate::rl::Algorithm::Dqn {
            return Err(FieldError::new(
                "task",
                "grid",
                "grid path planning has discrete moves: set agent.algorithm = \"dqn\" (the DQN family) with it",
            ));
        }
        if self.agent.algorithm == crate::rl::Algorithm::Dqn && self.train.escape.window > 0 {
            return Err(FieldError::new(
                "train.escape.window",
                self.train.escape.window,
                "escape exploration holds continuous actions, which a DQN's action table does not have: set \
                 train.escape.window = 0 with agent.algorithm = \"dqn\" (epsilon-greedy explores instead)",
            ));
        }
        if self.agent.algorithm == crate::rl::Algorithm::Dqn && self.train.shield.envs > 0 {
            return Err(FieldError::new(
                "train.shield.envs",
                self.train.shield.envs,
                "the training shield replaces continuous commands, which a DQN's action table does not have: set \
                 train.shield.envs = 0 with agent.algorithm = \"dqn\"",
            ));
        }
        let obs_dim = self.obs_dim();
        let replay = replay_bytes(self.agent.buffer_capacity, obs_dim, ACTION_DIM).unwrap_or(u64::MAX);
        if replay > MAX_REPLAY_BYTES {
            return Err(FieldError::new(
                "agent.buffer_capacity",
                self.agent.buffer_capacity,
                format!(
                    "with {} lidar beams and {} stacked scans the replay buffer would take {:.1} GiB, more than the {} GiB allowed: lower agent.buffer_capacity, lidar.beams or env.scan_stack",
                    self.lidar.beams,
                    self.env.scan_stack,
                    replay as f64 / (1u64 << 30) as f64,
                    MAX_REPLAY_BYTES >> 30
                ),
            ));
        }
        // The record of the shield's replacements is a second buffer of the same rows, allocated
        // beside the replay buffer and saved in the same checkpoint: both count.
        let guide = self.guide_capacity().unwrap_or(0);
        let both = replay_bytes(guide, obs_dim, ACTION_DIM).and_then(|g| g.checked_add(replay)).unwrap_or(u64::MAX);
        if both > MAX_REPLAY_BYTES {
            return Err(FieldError::new(
                "train.shield.imitation",
                self.train.shield.imitation,
                format!(
                    "imitation keeps {} of the shield's replacements beside the replay buffer, and the two would take {:.1} GiB, more than the {} GiB allowed: lower agent.buffer_capacity, lidar.beams or env.scan_stack, or set train.shield.imitation = 0",
                    guide,
                    both as f64 / (1u64 << 30) as f64,
                    MAX_REPLAY_BYTES >> 30
                ),
            ));
        }
        let update = self.agent.update_bytes_estimate(obs_dim);
        if update > MAX_UPDATE_BYTES {
            return Err(FieldError::new(
                "agent.batch_size",
                self.agent.batch_size,
                format!(
                    "with these hidden widths (actor {:?}, critic {:?}) an update would take about {:.1} GiB (an \
                     estimate), more than the {} GiB allowed: lower agent.batch_size or the hidden widths",
                    self.agent.actor_hidden,
                    self.agent.critic_hidden,
                    update as f64 / (1u64 << 30) as f64,
                    MAX_UPDATE_BYTES >> 30
                ),
            ));
        }
        if self.train.learning_starts < self.agent.batch_size as u64 {
            return Err(FieldError::new(
                "train.learning_starts",
                self.train.learning_starts,
                format!("must be at least agent.batch_size = {}", self.agent.batch_size),
            ));
        }
        Ok(())
    }
}

impl ExperimentConfig {
    /// Reads, parses and validates an experiment file (see [`Self::load_with_warnings`]).
    pub fn load(path: &Path) -> Result<Self> {
        Self::load_with_warnings(path).map(|(cfg, _)| cfg)
    }

    /// Reads, parses and validates an experiment file; the warnings say which keys the file
    /// gives under an old name ([`RENAMED_KEYS`]), for the command line to print.
    pub fn load_with_warnings(path: &Path) -> Result<(Self, Vec<String>)> {
        let text = read_text_limited(path, MAX_CONFIG_FILE_BYTES, "settings file")?;
        let (cfg, warnings) = Self::parse(&text, path)?;
        cfg.validate().map_err(|e| e.in_file(path))?;
        Ok((cfg, warnings.into_iter().map(|w| format!("{}: {w}", path.display())).collect()))
    }

    /// Parses experiment TOML that came from `path` (for messages), moving renamed keys to
    /// their new names first; does not validate. Text without old keys is parsed as it is, so
    /// syntax errors keep their line numbers.
    pub fn parse(text: &str, path: &Path) -> Result<(Self, Vec<String>)> {
        let mut table: toml::Table = parse_toml_str(text, path)?;
        let warnings = renamed::move_renamed(&mut table).map_err(|e| e.in_file(path))?;
        if warnings.is_empty() {
            return Ok((parse_toml_str(text, path)?, warnings));
        }
        let cfg = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| Error::parse(path, e.to_string().trim_end().to_string()))?;
        Ok((cfg, warnings))
    }

    /// The train map entries (files, folders, built-in names), resolved relative to the config
    /// file `path`.
    pub fn train_map_paths(&self, path: &Path) -> Vec<PathBuf> {
        self.map.train.iter().map(|m| resolve_relative(path, m)).collect()
    }

    /// The train, validation and `[train.pick]` map lists as absolute paths (built-in names unchanged),
    /// resolved relative to the config file `path`, for a run directory whose config must work
    /// from anywhere.
    pub fn resolve_map_lists(&mut self, path: &Path) -> Result<()> {
        self.map.train = absolute_map_paths(&self.map.train, path)?;
        self.map.validation = absolute_map_paths(&self.map.validation, path)?;
        self.train.pick.maps = absolute_map_paths(&self.train.pick.maps, path)?;
        Ok(())
    }
}

/// `list` (map files, folders or built-in names written in the config file `path`) as
/// absolute paths, built-in names unchanged.
fn absolute_map_paths(list: &[String], path: &Path) -> Result<Vec<String>> {
    list.iter()
        .map(|m| {
            let p = resolve_relative(path, m);
            if crate::sim::maps::builtin_map(&p.to_string_lossy()).is_some() {
                return Ok(p.to_string_lossy().into_owned());
            }
            std::path::absolute(&p)
                .map(|a| a.to_string_lossy().into_owned())
                .map_err(|e| Error::io(&p, "cannot resolve the map path", e))
        })
        .collect()
}
