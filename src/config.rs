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

use crate::drive::dwa::DwaConfig;
use crate::env::{EnvConfig, RewardConfig, ScenarioConfig};
use crate::error::{Error, FieldError, Result};
use crate::lidar::LidarConfig;
use crate::nav::NavConfig;
use crate::planning::PlannerConfig;
use crate::rl::config::AgentConfig;
use crate::robot::RobotConfig;
use crate::train::TrainConfig;

/// Largest replay buffer a config may ask for, bytes: it is allocated up front, and an
/// allocation beyond the machine's memory would abort instead of failing with a message.
pub const MAX_REPLAY_BYTES: u64 = 8 << 30;

/// Largest experiment (or other TOML settings) file accepted, bytes (1 MiB; `configs/ddpg.toml`
/// is about 6 KB). Checked before parsing, so a huge file or a device is refused without being
/// loaded.
pub const MAX_CONFIG_FILE_BYTES: u64 = 1 << 20;

/// A configuration section that can check its own ranges and cross-field rules.
pub trait Validate {
    /// Returns the first problem found, with its full dotted key.
    fn validate(&self) -> Result<(), FieldError>;
}

/// Fails unless `value` is finite and strictly positive.
pub fn positive(key: &str, value: f64) -> Result<(), FieldError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(key, value, "must be a finite number greater than 0"))
    }
}

/// Fails unless `value` is finite and at least 0.
pub fn non_negative(key: &str, value: f64) -> Result<(), FieldError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(key, value, "must be a finite number of at least 0"))
    }
}

/// Fails unless `lo <= value <= hi`.
pub fn in_range(key: &str, value: f64, lo: f64, hi: f64) -> Result<(), FieldError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(FieldError::new(key, value, format!("must be between {lo} and {hi}")))
    }
}

/// Fails unless the integer `value` is within `lo..=hi`.
pub fn count_in_range(key: &str, value: usize, lo: usize, hi: usize) -> Result<(), FieldError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else if value < lo {
        Err(FieldError::new(key, value, format!("must be at least {lo}")))
    } else {
        Err(FieldError::new(key, value, format!("must be at most {hi}")))
    }
}

/// Parses a TOML file into `T`, naming the file (and the line, from the TOML parser) on error.
pub fn parse_toml_file<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = crate::error::read_text_limited(path, MAX_CONFIG_FILE_BYTES, "settings file")?;
    parse_toml_str(&text, path)
}

/// Parses TOML text that came from `path` (used for messages only).
pub fn parse_toml_str<T: for<'de> Deserialize<'de>>(text: &str, path: &Path) -> Result<T> {
    toml::from_str(text).map_err(|e| Error::parse(path, e.to_string().trim_end().to_string()))
}

/// Resolves a path written inside a file relative to that file's directory.
///
/// Absolute paths and the built-in map names (`fe`, `se`) are returned unchanged.
pub fn resolve_relative(base_file: &Path, written: &str) -> PathBuf {
    let p = Path::new(written);
    if p.is_absolute() || crate::maps::builtin_map(written).is_some() {
        return p.to_path_buf();
    }
    match base_file.parent() {
        Some(dir) => dir.join(p),
        None => p.to_path_buf(),
    }
}

/// `[map]`: which maps the experiment trains on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapSection {
    /// Map files (TOML or ROS YAML) or built-in names (`fe`, `se`), relative to the config file.
    /// Training scenarios are drawn from these maps in turn.
    pub train: Vec<String>,
}

impl Default for MapSection {
    fn default() -> Self {
        Self { train: vec!["fe".to_string()] }
    }
}

impl Validate for MapSection {
    fn validate(&self) -> Result<(), FieldError> {
        if self.train.is_empty() {
            return Err(FieldError::new("map.train", "[]", "must name at least one map (for example [\"fe\"])"));
        }
        Ok(())
    }
}

/// The whole experiment file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Master seed: every random stream of a run (scenarios, noise, network init, replay
    /// sampling) is derived from it, so one seed fixes the whole run.
    pub seed: u64,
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
    /// The classical planners, path metrics and pure pursuit (`plan`, evaluation).
    pub planner: PlannerConfig,
    /// Waypoint following by the policy and the limits of every evaluated drive (`eval`).
    pub nav: NavConfig,
    /// The Dynamic Window Approach, the classical local planner of `eval`'s `prm-dwa` and
    /// `dwa`.
    pub dwa: DwaConfig,
}

impl Validate for ExperimentConfig {
    fn validate(&self) -> Result<(), FieldError> {
        self.map.validate()?;
        self.robot.validate()?;
        self.lidar.validate()?;
        self.env.validate()?;
        self.reward.validate()?;
        self.scenario.validate()?;
        self.agent.validate()?;
        self.train.validate()?;
        self.planner.validate()?;
        self.nav.validate()?;
        self.dwa.validate()?;
        let obs_dim = crate::env::obs_dim(self.lidar.beams) as u64;
        let replay_bytes = self.agent.buffer_capacity as u64 * (2 * obs_dim + 5) * 4;
        if replay_bytes > MAX_REPLAY_BYTES {
            return Err(FieldError::new(
                "agent.buffer_capacity",
                self.agent.buffer_capacity,
                format!(
                    "with {} lidar beams the replay buffer would take {:.1} GiB, more than the {} GiB allowed: lower agent.buffer_capacity or lidar.beams",
                    self.lidar.beams,
                    replay_bytes as f64 / (1u64 << 30) as f64,
                    MAX_REPLAY_BYTES >> 30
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
    /// Reads, parses and validates an experiment file.
    pub fn load(path: &Path) -> Result<Self> {
        let cfg: Self = parse_toml_file(path)?;
        cfg.validate().map_err(|e| e.in_file(path))?;
        Ok(cfg)
    }

    /// The train map paths, resolved relative to the config file `path`.
    pub fn train_map_paths(&self, path: &Path) -> Vec<PathBuf> {
        self.map.train.iter().map(|m| resolve_relative(path, m)).collect()
    }
}
