//! `[train]`, `[train.escape]` and `[train.shield]`: the training loop's sections.
//!
//! They live here, not beside the loop in [`crate::train`], because the loop sits above this
//! module (it reads the whole experiment) while every other section sits below it; a section
//! in `train` would make `config` and `train` import each other.

use serde::{Deserialize, Serialize};

use crate::config::{ExperimentConfig, apply_eval_overrides};
use crate::error::FieldError;
use crate::sim::geometry::Real;
use crate::validate::{self, Validate};

/// `[train]`: the loop's length, rhythm and outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Environments stepped together (one batched actor forward per step).
    pub n_envs: usize,
    /// Stop after this many environment steps (transitions, over all environments).
    pub max_steps: u64,
    /// Stop after this many finished episodes (0 = no limit).
    pub max_episodes: u64,
    /// Gradient updates per environment step (fractions accumulate: 0.5 = one every two).
    pub updates_per_step: f64,
    /// Environment steps before the first update (at least the batch size).
    pub learning_starts: u64,
    /// Environment steps between rows of `train.csv`.
    pub log_interval: u64,
    /// Environment steps between deterministic evaluations (0 = only at the end).
    pub eval_interval: u64,
    /// Scenarios of the fixed, seeded evaluation set (spread over the training maps).
    pub eval_scenarios: usize,
    /// Share of the evaluation set that follows a PRM route on the known map, the follower's
    /// waypoints handed over as `eval`'s PRM-DDPG does (0 = every case point to point), so
    /// `best.bin` can be picked on the task route training trains for.
    pub eval_route_share: Real,
    /// Environment steps between checkpoints (one is always written at the end).
    pub checkpoint_interval: u64,
    /// Store the replay buffer in checkpoints (needed for an exact resume; large).
    pub save_replay: bool,
    /// Also keep the policy of every periodic evaluation, as `policies/step-NNNNNNNNNN.bin`
    /// (default false): `best.bin` is picked by the run's own validation, and a policy for
    /// another use (PRM-DDPG with replanning and unseen obstacles) may be better picked among
    /// these with `eval` on that use's validation cases.
    pub keep_policies: bool,
    /// Episodes in the moving window for mean reward and success rate.
    pub window: usize,
    /// Stop once the window's mean episode reward reaches this (MATLAB's AverageReward).
    pub stop_mean_reward: Option<f64>,
    /// Stop once a periodic evaluation's success rate reaches this fraction.
    pub stop_success_rate: Option<f64>,
    /// Escape exploration for robots that stay in place (`[train.escape]`, off by default).
    pub escape: EscapeConfig,
    /// A safety filter on the commands of some environments (`[train.shield]`, off by default).
    pub shield: TrainShieldConfig,
    /// `best.bin` picked by a method of `eval` on cases of its own (`[train.pick]`, off by
    /// default: picked by the training validation).
    pub pick: PickConfig,
    /// Also write TensorBoard event files into the run directory (default true): the scalars
    /// of `train.csv`, `eval.csv` and `episodes.csv`. The CSVs stay what a resume reads.
    pub tensorboard: bool,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            n_envs: 8,
            max_steps: 300_000,
            max_episodes: 0,
            updates_per_step: 1.0,
            learning_starts: 2_000,
            log_interval: 5_000,
            eval_interval: 25_000,
            eval_scenarios: 100,
            eval_route_share: 0.0,
            checkpoint_interval: 50_000,
            save_replay: true,
            keep_policies: false,
            window: 50,
            stop_mean_reward: None,
            stop_success_rate: None,
            escape: EscapeConfig::default(),
            shield: TrainShieldConfig::default(),
            pick: PickConfig::default(),
            tensorboard: true,
        }
    }
}

impl Validate for TrainConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::count_in_range("train.n_envs", self.n_envs, 1, 4096)?;
        if self.max_steps == 0 {
            return Err(FieldError::new("train.max_steps", 0, "must be at least 1"));
        }
        validate::in_range("train.updates_per_step", self.updates_per_step, 0.0, 64.0)?;
        for (key, v) in
            [("train.log_interval", self.log_interval), ("train.checkpoint_interval", self.checkpoint_interval)]
        {
            if v == 0 {
                return Err(FieldError::new(key, v, "must be at least 1"));
            }
        }
        validate::count_in_range("train.eval_scenarios", self.eval_scenarios, 1, 100_000)?;
        validate::in_range("train.eval_route_share", self.eval_route_share, 0.0, 1.0)?;
        validate::count_in_range("train.window", self.window, 1, 1_000_000)?;
        self.escape.validate()?;
        self.shield.validate()?;
        self.pick.validate()?;
        if self.pick.enabled() && self.eval_interval == 0 {
            return Err(FieldError::new(
                "train.eval_interval",
                0,
                "must be at least 1 with [train.pick]: the pick judges the policy of each periodic evaluation; set \
                 train.eval_interval or remove train.pick.maps",
            ));
        }
        if self.shield.envs > self.n_envs {
            return Err(FieldError::new(
                "train.shield.envs",
                self.shield.envs,
                format!("must be at most train.n_envs ({}): it counts environments", self.n_envs),
            ));
        }
        if let Some(s) = self.stop_success_rate {
            validate::in_range("train.stop_success_rate", s, 0.0, 1.0)?;
        }
        if let Some(r) = self.stop_mean_reward
            && !r.is_finite()
        {
            return Err(FieldError::new("train.stop_mean_reward", r, "must be a finite number"));
        }
        Ok(())
    }
}

/// `[train.escape]`: when a robot counts as stuck and how long it escapes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EscapeConfig {
    /// Steps the robot must stay within `distance` of one point to count as stuck (0 = off).
    pub window: usize,
    /// Radius of "in place", m.
    pub distance: Real,
    /// Steps the random action is held.
    pub steps: usize,
}

impl Default for EscapeConfig {
    fn default() -> Self {
        Self { window: 0, distance: 0.1, steps: 30 }
    }
}

impl Validate for EscapeConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::count_in_range("train.escape.window", self.window, 0, 1_000_000)?;
        validate::in_range("train.escape.distance", self.distance, 1e-6, 1e3)?;
        validate::count_in_range("train.escape.steps", self.steps, 1, 1_000_000)
    }
}

/// `[train.shield]`: training behind a safety filter ([`crate::train`]'s shield).
///
/// In the first `envs` environments every command (noise and warm-up included) is checked the
/// way `prm-ddpg-shield` checks it, against the hits of the scan the policy reads: held for
/// `horizon_s`, may the disc come within `inflation` of one? If so the nearest command that
/// keeps clear is driven instead, and the transition is stored with the command the policy
/// proposed and the reward less `penalty`: the filter is part of those environments, and
/// proposing what it vetoes costs. The policy learns near obstacles without ending its
/// episodes on them, and learns which commands the filter would refuse.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainShieldConfig {
    /// Environments, the first of `train.n_envs`, whose commands pass the filter (default 0:
    /// off).
    pub envs: usize,
    /// How long a command is held when checked, seconds (default 1, as `shield.horizon_s`).
    /// Range 0.2 to 10.
    pub horizon_s: Real,
    /// How close to a lidar hit the disc may come, metres (default 0.05, as
    /// `shield.inflation`). Range 0 to 1.
    pub inflation: Real,
    /// Subtracted from the reward of a step whose command was vetoed (default 1; the paper's
    /// terms reach at most 0.315 a step). Range 0 to 1,000.
    pub penalty: Real,
    /// Weight of an imitation term in the actor's loss (default 0: off): the squared distance
    /// from the actor's action to the filter's replacement, over a batch of vetoed states, so
    /// the policy learns to do alone what the filter did for it. Range 0 to 100.
    pub imitation: Real,
}

/// Vetoed states kept for `train.shield.imitation` (the newest; about 68 MB at 40 inputs): a
/// run of 700k steps with half its environments shielded vetoes some tens of thousands.
pub const GUIDE_CAPACITY: usize = 200_000;

impl Default for TrainShieldConfig {
    fn default() -> Self {
        Self { envs: 0, horizon_s: 1.0, inflation: 0.05, penalty: 1.0, imitation: 0.0 }
    }
}

impl Validate for TrainShieldConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::count_in_range("train.shield.envs", self.envs, 0, 4096)?;
        validate::in_range("train.shield.horizon_s", self.horizon_s, 0.2, 10.0)?;
        validate::in_range("train.shield.inflation", self.inflation, 0.0, 1.0)?;
        validate::in_range("train.shield.penalty", self.penalty, 0.0, 1000.0)?;
        validate::in_range("train.shield.imitation", self.imitation, 0.0, 100.0)?;
        if self.imitation > 0.0 && self.envs == 0 {
            return Err(FieldError::new(
                "train.shield.imitation",
                self.imitation,
                "needs train.shield.envs of at least 1: it imitates the filter's replacements",
            ));
        }
        Ok(())
    }
}

/// How `[train.pick]` drives the policy on its cases: a policy method of `eval`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PickMethod {
    /// PRM waypoints on the known map, followed by the policy (`eval`'s `prm-ddpg`).
    #[default]
    PrmDdpg,
    /// PRM-DDPG behind DWA's safety check (`prm-ddpg-shield`).
    PrmDdpgShield,
    /// The policy alone, given the final goal (`ddpg`).
    Ddpg,
}

impl PickMethod {
    /// `eval`'s name of the method (`--methods`).
    pub fn name(self) -> &'static str {
        match self {
            PickMethod::PrmDdpg => "prm-ddpg",
            PickMethod::PrmDdpgShield => "prm-ddpg-shield",
            PickMethod::Ddpg => "ddpg",
        }
    }
}

/// Most cases `[train.pick]` runs at each evaluation (maps x unseen counts x scenarios).
pub const MAX_PICK_CASES: usize = 100_000;

/// `[train.pick]`: which policy `best.bin` keeps, judged as `eval` measures a policy.
///
/// Training's own validation drives the policy alone (or along fixed routes) on the training
/// task. A policy that will be used as PRM-DDPG with replanning, among obstacles the map does
/// not show, is better picked by exactly that: at each periodic evaluation the policy runs as
/// `eval --map M --scenarios N --seed S --unseen U --methods METHOD --set ...` would run it,
/// for every map M and unseen count U listed, and the evaluation with the most arrivals over
/// all those cases (then the fewest collisions) is kept as `best.bin`. Training itself is
/// untouched: the same seed trains the same weights with or without the pick. Each
/// evaluation's figures go to `pick.csv`, one row per map and unseen count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PickConfig {
    /// Maps the cases are drawn on: files relative to the experiment file, folders of them, or
    /// the built-in names `fe` and `se`, as `[map] train` names them (default none: the pick
    /// is off and training's validation picks).
    pub maps: Vec<String>,
    /// The method the policy is judged by (default `prm-ddpg`).
    pub method: PickMethod,
    /// Random start-goal pairs per map and unseen count, as `eval --scenarios` (default 100).
    pub scenarios: usize,
    /// Their seed, as `eval --seed` (default 11). Keep it apart from the seeds the policy is
    /// tested on: the pick tunes to it.
    pub seed: u64,
    /// Unseen obstacles per case, as `eval --unseen`: one set of cases for each entry
    /// (default `[0, 3]`).
    pub unseen: Vec<usize>,
    /// Smallest start-goal distance, metres, as `eval --min-distance` (default 5).
    pub min_distance: Real,
    /// `eval`'s settings, as `eval --set` takes them (`"nav.replan=true"`,
    /// `"drive.turn_in_place_exit_deg=45"`): keys of `[scenario]`, `[planner]`, `[nav]`,
    /// `[drive]`, `[pursuit]`, `[dwa]` and `[shield]`, applied to the built-in defaults, not
    /// to this file's sections, so the pick drives as `eval` without `--config` does.
    pub set: Vec<String>,
}

impl Default for PickConfig {
    fn default() -> Self {
        Self {
            maps: Vec::new(),
            method: PickMethod::PrmDdpg,
            scenarios: 100,
            seed: 11,
            unseen: vec![0, 3],
            min_distance: 5.0,
            set: Vec::new(),
        }
    }
}

impl PickConfig {
    /// Whether the pick is on (it has maps).
    pub fn enabled(&self) -> bool {
        !self.maps.is_empty()
    }

    /// The evaluation settings the pick drives with: the built-in defaults with `set` applied.
    pub fn settings(&self) -> crate::error::Result<ExperimentConfig> {
        apply_eval_overrides(&ExperimentConfig::default(), &self.set, None, "train.pick.set")
    }
}

impl Validate for PickConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::count_in_range("train.pick.scenarios", self.scenarios, 1, 10_000)?;
        if self.enabled() && self.unseen.is_empty() {
            return Err(FieldError::new(
                "train.pick.unseen",
                "[]",
                "needs at least one unseen count (0 for the maps as they are), one set of cases each",
            ));
        }
        for &u in &self.unseen {
            validate::count_in_range("train.pick.unseen", u, 0, crate::env::unseen::MAX_UNSEEN)?;
        }
        let cases = self.maps.len() * self.unseen.len() * self.scenarios;
        if cases > MAX_PICK_CASES {
            return Err(FieldError::new(
                "train.pick.scenarios",
                self.scenarios,
                format!(
                    "makes {cases} cases at every evaluation ({} maps x {} unseen counts); at most {MAX_PICK_CASES}",
                    self.maps.len(),
                    self.unseen.len()
                ),
            ));
        }
        validate::in_range("train.pick.min_distance", self.min_distance, 0.0, 1e4)?;
        if let Err(e) = self.settings() {
            return Err(FieldError::new("train.pick.set", format!("{:?}", self.set), e.to_string()));
        }
        Ok(())
    }
}
