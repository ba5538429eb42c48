//! The training loop, top to bottom: collect, store, update, log, evaluate, checkpoint.
//!
//! A run lives in one directory:
//!
//! | file | content |
//! |---|---|
//! | `config.toml` | the resolved experiment config |
//! | `checkpoint.bin` | everything an exact resume needs (see below), written atomically |
//! | `episodes.csv` | one row per finished training episode |
//! | `train.csv` | one row per logging interval: losses, mean Q, noise scale, speed |
//! | `eval.csv` | one row per periodic deterministic evaluation |
//!
//! The checkpoint is one [`Bundle`]: the agent's parts (actor, critics, targets, both Adam
//! states), `train.state` (counters, every RNG, the exploration noise, the environments'
//! episodes in progress, the episode window), `train.config` (the config it was trained with)
//! and, unless `train.save_replay = false`, `train.replay` (the replay buffer). Resuming from it
//! continues bit for bit: N steps then a resume to N + M gives the same weights as N + M in
//! one go.

use std::collections::VecDeque;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::config::{self, ExperimentConfig, Validate};
use crate::env::{
    EpisodeSummary, NavEnv, Outcome, Scenario, StepResult, VecEnv, VecEnvState, outcome_rates, rollout_scenarios,
};
use crate::error::{Error, FieldError, Result};
use crate::escape::{Escape, EscapeConfig, EscapeSlot};
use crate::lidar::Lidar;
use crate::maps::load_map;
use crate::rl::checkpoint::Bundle;
use crate::rl::ddpg::Agent;
use crate::rl::noise::{ActionNoise, NoiseState};
use crate::rl::replay::{Batch, ReplayBuffer, Transition};
use crate::rng::{self, StreamRng};
use crate::robot::DiffDrive;
use crate::world::World;

/// Version of the trainer's own checkpoint parts (`train.state`).
pub const TRAIN_STATE_VERSION: u32 = 1;
/// Name of the checkpoint file in a run directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";
/// Name of the best policy so far (by periodic evaluation) in a run directory: the agent's
/// parts and the config, no replay buffer or trainer state.
pub const BEST_FILE: &str = "best.bin";
/// Name of the end-of-run evaluation in a run directory.
pub const FINAL_EVAL_FILE: &str = "final_eval.json";
/// Name of the resolved config in a run directory.
pub const CONFIG_FILE: &str = "config.toml";
/// Action dimension: (v, w).
const ACTION_DIM: usize = 2;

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
    /// Environment steps between checkpoints (one is always written at the end).
    pub checkpoint_interval: u64,
    /// Store the replay buffer in checkpoints (needed for an exact resume; large).
    pub save_replay: bool,
    /// Episodes in the moving window for mean reward and success rate.
    pub window: usize,
    /// Stop once the window's mean episode reward reaches this (MATLAB's AverageReward).
    pub stop_mean_reward: Option<f64>,
    /// Stop once a periodic evaluation's success rate reaches this fraction.
    pub stop_success_rate: Option<f64>,
    /// Escape exploration for robots that stay in place (`[train.escape]`, off by default).
    pub escape: EscapeConfig,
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
            checkpoint_interval: 50_000,
            save_replay: true,
            window: 50,
            stop_mean_reward: None,
            stop_success_rate: None,
            escape: EscapeConfig::default(),
        }
    }
}

impl Validate for TrainConfig {
    fn validate(&self) -> Result<(), FieldError> {
        config::count_in_range("train.n_envs", self.n_envs, 1, 4096)?;
        if self.max_steps == 0 {
            return Err(FieldError::new("train.max_steps", 0, "must be at least 1"));
        }
        config::in_range("train.updates_per_step", self.updates_per_step, 0.0, 64.0)?;
        for (key, v) in
            [("train.log_interval", self.log_interval), ("train.checkpoint_interval", self.checkpoint_interval)]
        {
            if v == 0 {
                return Err(FieldError::new(key, v, "must be at least 1"));
            }
        }
        config::count_in_range("train.eval_scenarios", self.eval_scenarios, 1, 100_000)?;
        config::count_in_range("train.window", self.window, 1, 1_000_000)?;
        self.escape.validate()?;
        if let Some(s) = self.stop_success_rate {
            config::in_range("train.stop_success_rate", s, 0.0, 1.0)?;
        }
        if let Some(r) = self.stop_mean_reward
            && !r.is_finite()
        {
            return Err(FieldError::new("train.stop_mean_reward", r, "must be a finite number"));
        }
        Ok(())
    }
}

/// Why a run stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// `train.max_steps` reached.
    MaxSteps,
    /// `train.max_episodes` reached.
    MaxEpisodes,
    /// `train.stop_mean_reward` reached.
    MeanReward,
    /// `train.stop_success_rate` reached.
    SuccessRate,
}

/// Result of one evaluation on the fixed scenario set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalPoint {
    /// Environment steps when it ran.
    pub step: u64,
    /// Fraction of scenarios that reached the goal.
    pub success: f64,
    /// Fraction that collided.
    pub collision: f64,
    /// Fraction that ran out of time.
    pub timeout: f64,
    /// Mean episode reward.
    pub mean_reward: f64,
}

/// Summary of a finished (or stopped) run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainSummary {
    /// Environment steps done.
    pub steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Gradient updates done.
    pub updates: u64,
    /// Why it stopped.
    pub reason: StopReason,
    /// The evaluation at the end of the run.
    pub last_eval: Option<EvalPoint>,
    /// Wall-clock seconds of this invocation.
    pub seconds: f64,
}

/// Counters and random streams: everything of the trainer, besides agent, buffer, noise
/// and environments, that an exact resume needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct TrainState {
    version: u32,
    steps: u64,
    episodes: u64,
    update_credit: f64,
    explore_rng: StreamRng,
    replay_rng: StreamRng,
    noise: NoiseState,
    envs: VecEnvState,
    /// Escape exploration per environment (absent in checkpoints of older builds).
    #[serde(default)]
    escape: Vec<EscapeSlot>,
    window: VecDeque<(f64, bool)>,
    last_eval: Option<EvalPoint>,
    best_eval: Option<EvalPoint>,
    /// Loss sums of the logging interval in progress.
    interval: Interval,
    /// A fingerprint of each training map, so a resume on edited maps is refused.
    maps: Vec<u32>,
}

/// Options of one invocation that are not part of the experiment.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Run directory.
    pub out: PathBuf,
    /// Continue the run in `out` from its checkpoint.
    pub resume: bool,
    /// No progress bar.
    pub quiet: bool,
}

/// The fixed evaluation set: scenarios spread over the training maps, seeded by the config,
/// drawn without the training curriculum.
pub fn eval_scenarios(cfg: &ExperimentConfig, worlds: &[Arc<World>]) -> Result<Vec<(usize, Scenario)>> {
    let mut out = Vec::with_capacity(cfg.train.eval_scenarios);
    let n_maps = worlds.len();
    for (m, world) in worlds.iter().enumerate() {
        let n = cfg.train.eval_scenarios / n_maps + usize::from(m < cfg.train.eval_scenarios % n_maps);
        let mut rng = rng::stream(cfg.seed, "eval-scenarios", m as u64);
        for s in cfg.scenario.uniform().sample_many(world, cfg.robot.radius, n, &mut rng)? {
            out.push((m, s));
        }
    }
    Ok(out)
}

/// A navigation environment with the experiment's robot, lidar, episode and reward settings.
pub fn make_env(cfg: &ExperimentConfig, world: Arc<World>) -> Result<NavEnv> {
    NavEnv::new(
        world,
        DiffDrive::new(cfg.robot.clone()),
        Lidar::new(cfg.lidar.clone()),
        cfg.env.clone(),
        cfg.reward.clone(),
        rng::stream(cfg.lidar.noise_seed, "lidar-noise-eval", 0),
    )
}

/// Runs the agent deterministically (no noise) on `scenarios`.
pub fn evaluate(
    agent: &Agent,
    cfg: &ExperimentConfig,
    worlds: &[Arc<World>],
    scenarios: &[(usize, Scenario)],
    step: u64,
) -> Result<EvalPoint> {
    let mut all = Vec::with_capacity(scenarios.len());
    for (m, world) in worlds.iter().enumerate() {
        let mine: Vec<Scenario> = scenarios.iter().filter(|(k, _)| *k == m).map(|(_, s)| *s).collect();
        let template = make_env(cfg, world.clone())?;
        all.extend(rollout_scenarios(&template, &mine, cfg.env.max_steps, false, |obs, n| agent.act(obs, n))?);
    }
    let (success, collision, timeout) = outcome_rates(&all);
    let mean_reward = all.iter().map(|r| r.reward).sum::<f64>() / all.len().max(1) as f64;
    Ok(EvalPoint { step, success, collision, timeout, mean_reward })
}

/// Loads the experiment's training maps.
pub fn load_train_worlds(cfg: &ExperimentConfig, config_path: &Path) -> Result<Vec<Arc<World>>> {
    cfg.train_map_paths(config_path).iter().map(|p| load_map(p).map(|m| Arc::new(m.world))).collect()
}

/// The first key whose value differs between two configs (dotted), ignoring the keys a
/// resume may change: the stopping criteria.
fn first_difference(a: &toml::Value, b: &toml::Value, prefix: &str) -> Option<String> {
    const RESUMABLE: [&str; 4] =
        ["train.max_steps", "train.max_episodes", "train.stop_mean_reward", "train.stop_success_rate"];
    if RESUMABLE.contains(&prefix) {
        return None;
    }
    match (a, b) {
        (toml::Value::Table(x), toml::Value::Table(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => first_difference(p, q, &key),
                    _ if RESUMABLE.contains(&key.as_str()) => None,
                    _ => Some(key),
                }
            })
        }
        _ if a == b => None,
        _ => Some(prefix.to_string()),
    }
}

fn to_toml(cfg: &ExperimentConfig) -> Result<String> {
    toml::to_string(cfg).map_err(|e| Error::Usage(format!("cannot serialise the config: {e}")))
}

/// Everything the loop mutates.
struct Trainer {
    cfg: ExperimentConfig,
    worlds: Vec<Arc<World>>,
    agent: Agent,
    replay: ReplayBuffer,
    noise: ActionNoise,
    escape: Escape,
    envs: VecEnv,
    state: TrainState,
    eval_set: Vec<(usize, Scenario)>,
    out: PathBuf,
    /// Test builds only: a fault to inject and the step from which it is due.
    #[cfg(test)]
    fault: Option<(Fault, u64)>,
}

/// A fault a test injects into a run to exercise the numerical guards. Only test builds can
/// set one ([`Trainer::fault`]); in other builds [`Trainer::fault_due`] is a constant `false`,
/// so no input, config or flag can reach it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fault {
    /// The first observation value becomes infinite.
    Observation,
    /// A reward of the sampled mini-batch becomes NaN, so the critic loss is NaN.
    Loss,
    /// The actor's weights become NaN just before the actor acts.
    WeightsBeforeAct,
    /// The actor's weights become NaN just before a checkpoint is written.
    WeightsBeforeCheckpoint,
}

/// Trains as configured, writing into `opts.out`; see the module docs.
pub fn train(cfg: ExperimentConfig, config_path: &Path, opts: &RunOptions) -> Result<TrainSummary> {
    cfg.validate().map_err(|e| e.in_file(config_path))?;
    let worlds = load_train_worlds(&cfg, config_path)?;
    let mut trainer =
        if opts.resume { Trainer::resume(cfg, worlds, &opts.out)? } else { Trainer::fresh(cfg, worlds, &opts.out)? };
    trainer.run(opts.quiet)
}

impl Trainer {
    fn fresh(cfg: ExperimentConfig, worlds: Vec<Arc<World>>, out: &Path) -> Result<Self> {
        if out.join(CHECKPOINT_FILE).exists() {
            return Err(Error::Usage(format!(
                "{} already holds a run: pass --resume {} to continue it, or choose another --out",
                out.display(),
                out.display()
            )));
        }
        let seed = cfg.seed;
        let obs_dim = crate::env::obs_dim(cfg.lidar.beams);
        let agent = Agent::new(obs_dim, &cfg.agent, rng::derive_seed(seed, "agent", 0))?;
        let replay = ReplayBuffer::new(cfg.agent.buffer_capacity, obs_dim, ACTION_DIM)?;
        let noise = ActionNoise::new(&cfg.agent.noise, cfg.train.n_envs, ACTION_DIM);
        let envs = Self::make_envs(&cfg, &worlds)?;
        let escape = Escape::new(&cfg.train.escape, &envs.positions());
        let eval_set = eval_scenarios(&cfg, &worlds)?;
        // Created (with its parents) only after everything that can fail on the config and the
        // maps has succeeded, so a refused run leaves no empty directory behind.
        std::fs::create_dir_all(out).map_err(|e| Error::io(out, "cannot create run directory", e))?;
        crate::rl::checkpoint::remove_stale_temp_files(out);
        let state = TrainState {
            version: TRAIN_STATE_VERSION,
            steps: 0,
            episodes: 0,
            update_credit: 0.0,
            explore_rng: rng::stream(seed, "exploration", 0),
            replay_rng: rng::stream(seed, "replay", 0),
            noise: noise.state().clone(),
            envs: envs.state(),
            escape: escape.slots().to_vec(),
            window: VecDeque::new(),
            last_eval: None,
            best_eval: None,
            interval: Interval::default(),
            maps: map_fingerprints(&worlds),
        };
        crate::rl::checkpoint::write_atomic(&out.join(CONFIG_FILE), to_toml(&cfg)?.as_bytes())?;
        for (file, header) in [
            ("episodes.csv", "episode,step,reward,mean_reward,length,outcome,map"),
            ("train.csv", "step,updates,critic_loss,actor_loss,mean_q,noise_std,steps_per_sec"),
            ("eval.csv", "step,success,collision,timeout,mean_reward"),
        ] {
            crate::rl::checkpoint::write_atomic(&out.join(file), format!("{header}\n").as_bytes())?;
        }
        Ok(Self {
            cfg,
            worlds,
            agent,
            replay,
            noise,
            escape,
            envs,
            state,
            eval_set,
            out: out.to_path_buf(),
            #[cfg(test)]
            fault: None,
        })
    }

    fn make_envs(cfg: &ExperimentConfig, worlds: &[Arc<World>]) -> Result<VecEnv> {
        VecEnv::new(
            worlds.to_vec(),
            DiffDrive::new(cfg.robot.clone()),
            Lidar::new(cfg.lidar.clone()),
            cfg.env.clone(),
            cfg.reward.clone(),
            cfg.scenario.clone(),
            cfg.train.n_envs,
            rng::derive_seed(cfg.seed, "env", 0),
        )
    }

    fn resume(cfg: ExperimentConfig, worlds: Vec<Arc<World>>, out: &Path) -> Result<Self> {
        let path = out.join(CHECKPOINT_FILE);
        // Partial files of a run killed while writing; the rename never happened, so the
        // checkpoint they would have replaced is intact.
        crate::rl::checkpoint::remove_stale_temp_files(out);
        let bundle = Bundle::read(&path)?;
        let saved = config_from_bundle(&bundle, &path)?;
        let (a, b) = (toml::Value::try_from(&saved), toml::Value::try_from(&cfg));
        if let (Ok(a), Ok(b)) = (a, b)
            && let Some(key) = first_difference(&a, &b, "")
        {
            return Err(Error::checkpoint(
                &path,
                format!(
                    "was trained with a different `{key}` than the config given now; an exact resume needs the same config (only train.max_steps, train.max_episodes and the stop thresholds may change)"
                ),
            ));
        }
        let obs_dim = crate::env::obs_dim(cfg.lidar.beams);
        let agent = Agent::load_parts(obs_dim, &cfg.agent, &bundle, &path)?;
        let state: TrainState = serde_json::from_slice(bundle.require("train.state", &path)?)
            .map_err(|e| Error::checkpoint(&path, format!("part train.state does not parse: {e}")))?;
        if state.maps != map_fingerprints(&worlds) {
            return Err(Error::checkpoint(
                &path,
                "the training maps differ from the ones this run was trained on (a map file was edited or a path now points elsewhere); an exact resume needs the same maps",
            ));
        }
        if state.version != TRAIN_STATE_VERSION {
            return Err(Error::checkpoint(
                &path,
                format!("train.state has format version {}, this build reads {TRAIN_STATE_VERSION}", state.version),
            ));
        }
        let replay = match bundle.get("train.replay") {
            Some(bytes) => {
                let replay = ReplayBuffer::from_bytes(bytes, &path)?;
                let want = (cfg.agent.buffer_capacity, obs_dim, ACTION_DIM);
                let got = (replay.capacity(), replay.obs_dim(), replay.action_dim());
                if got != want {
                    return Err(Error::checkpoint(
                        &path,
                        format!(
                            "its replay buffer (capacity {}, obs_dim {}, action_dim {}) does not fit the config (capacity {}, obs_dim {}, action_dim {}): the parts come from different runs",
                            got.0, got.1, got.2, want.0, want.1, want.2
                        ),
                    ));
                }
                replay
            }
            None => {
                return Err(Error::checkpoint(
                    &path,
                    "holds no replay buffer (saved with train.save_replay = false), so training cannot resume exactly; start a new run, or evaluate this checkpoint",
                ));
            }
        };
        let noise = ActionNoise::from_state(&cfg.agent.noise, state.noise.clone(), cfg.train.n_envs, ACTION_DIM)
            .ok_or_else(|| Error::checkpoint(&path, "the saved exploration noise does not match train.n_envs"))?;
        let mut envs = Self::make_envs(&cfg, &worlds)?;
        envs.restore(state.envs.clone()).map_err(|e| Error::checkpoint(&path, e.to_string()))?;
        let escape = if state.escape.is_empty() {
            Escape::new(&cfg.train.escape, &envs.positions())
        } else {
            Escape::from_slots(&cfg.train.escape, state.escape.clone(), cfg.train.n_envs).ok_or_else(|| {
                Error::checkpoint(&path, "the saved escape exploration state does not match train.n_envs")
            })?
        };
        let eval_set = eval_scenarios(&cfg, &worlds)?;
        truncate_logs(out, state.steps)?;
        Ok(Self {
            cfg,
            worlds,
            agent,
            replay,
            noise,
            escape,
            envs,
            state,
            eval_set,
            out: out.to_path_buf(),
            #[cfg(test)]
            fault: None,
        })
    }

    /// Writes the checkpoint atomically; the previous one stays intact until the rename.
    fn checkpoint(&mut self) -> Result<()> {
        let mut bundle = Bundle::new();
        self.agent.save_parts(&mut bundle)?;
        self.state.noise = self.noise.state().clone();
        self.state.envs = self.envs.state();
        self.state.escape = self.escape.slots().to_vec();
        let state = serde_json::to_vec(&self.state)
            .map_err(|e| Error::Usage(format!("cannot serialise the training state: {e}")))?;
        bundle.insert("train.state", state);
        bundle.insert("train.config", to_toml(&self.cfg)?.into_bytes());
        if self.cfg.train.save_replay {
            bundle.insert("train.replay", self.replay.to_bytes());
        }
        bundle.write(&self.out.join(CHECKPOINT_FILE))
    }

    fn run(&mut self, quiet: bool) -> Result<TrainSummary> {
        let started = Instant::now();
        let tc = self.cfg.train.clone();
        let n = tc.n_envs;
        let d = self.envs.obs_dim();
        let bar = progress_bar(quiet, tc.max_steps, self.state.steps);
        let mut logs = Logs::open(&self.out)?;
        let mut obs = vec![0.0f32; n * d];
        let mut actions = vec![0.0f32; n * ACTION_DIM];
        let mut noise_buf = [0.0f32; ACTION_DIM];
        let mut results: Vec<StepResult> = Vec::with_capacity(n);
        let mut finished: Vec<EpisodeSummary> = Vec::with_capacity(n);
        let mut batch = Batch::default();
        let mut interval = std::mem::take(&mut self.state.interval);
        let mut last_log = (Instant::now(), self.state.steps);
        let reason = loop {
            // Stop?
            if let Some(r) = self.stop_reason() {
                break r;
            }
            // Collect: one batched actor forward for all environments, plus exploration.
            obs.copy_from_slice(self.envs.observations());
            if self.fault_due(Fault::Observation) {
                obs[0] = f32::INFINITY;
            }
            if let Some(k) = obs.iter().position(|v| !v.is_finite()) {
                let e = Error::Numerical(format!("observation value {} of environment {} is {}", k % d, k / d, obs[k]));
                return Err(self.stopped(e));
            }
            if self.state.steps < self.cfg.agent.warmup_steps as u64 {
                for a in actions.iter_mut() {
                    *a = self.state.explore_rng.random_range(-1.0f32..=1.0);
                }
            } else {
                if self.fault_due(Fault::WeightsBeforeAct) {
                    self.poison_weights();
                }
                actions.copy_from_slice(&self.agent.act(&obs, n)?);
                if actions.iter().any(|a| !a.is_finite()) {
                    let e = Error::Numerical(
                        "the actor's output is not finite (its weights hold NaN or infinity)".to_string(),
                    );
                    return Err(self.stopped(e));
                }
                for i in 0..n {
                    self.noise.sample(i, &mut self.state.explore_rng, &mut noise_buf);
                    for k in 0..ACTION_DIM {
                        let a = &mut actions[i * ACTION_DIM + k];
                        *a = (*a + noise_buf[k]).clamp(-1.0, 1.0);
                    }
                    if let Some(held) = self.escape.action(i) {
                        actions[i * ACTION_DIM..(i + 1) * ACTION_DIM].copy_from_slice(&held);
                    }
                }
            }
            self.envs.step(&actions, &mut results, &mut finished)?;
            if self.escape.enabled() {
                for (i, env) in self.envs.envs().iter().enumerate() {
                    let new_episode = finished.iter().any(|f| f.env == i);
                    self.escape.after_step(i, env.pose().position(), new_episode, &mut self.state.explore_rng);
                }
            }
            // Store.
            let next = self.envs.next_observations();
            for (i, r) in results.iter().enumerate() {
                self.replay.push(&Transition {
                    obs: &obs[i * d..(i + 1) * d],
                    action: &actions[i * ACTION_DIM..(i + 1) * ACTION_DIM],
                    reward: r.reward as f32,
                    next_obs: &next[i * d..(i + 1) * d],
                    terminated: r.terminated,
                    truncated: r.truncated,
                })?;
            }
            self.state.steps += n as u64;
            for ep in &finished {
                self.noise.reset(ep.env);
                self.state.episodes += 1;
                self.state.window.push_back((ep.reward, ep.outcome == Outcome::Goal));
                while self.state.window.len() > tc.window {
                    self.state.window.pop_front();
                }
                logs.episode(self.state.episodes, self.state.steps, ep, self.window_mean())?;
            }
            // Update.
            if self.state.steps >= tc.learning_starts {
                self.state.update_credit += n as f64 * tc.updates_per_step;
                while self.state.update_credit >= 1.0 {
                    self.state.update_credit -= 1.0;
                    self.replay.sample_into(&mut self.state.replay_rng, self.cfg.agent.batch_size, &mut batch)?;
                    if self.fault_due(Fault::Loss) {
                        batch.reward[0] = f32::NAN;
                    }
                    let s = self.agent.update(&batch).map_err(|e| self.stopped(e))?;
                    interval.add(s.critic_loss, s.actor_loss, s.mean_q);
                }
            }
            // Log.
            let steps = self.state.steps;
            if crossed(steps, n as u64, tc.log_interval) {
                let now = Instant::now();
                let rate = (steps - last_log.1) as f64 / now.duration_since(last_log.0).as_secs_f64().max(1e-9);
                last_log = (now, steps);
                logs.interval(steps, self.agent.updates(), &interval, self.noise.std(), rate)?;
                interval = Interval::default();
            }
            // Evaluate.
            if tc.eval_interval > 0 && crossed(steps, n as u64, tc.eval_interval) {
                let e = evaluate(&self.agent, &self.cfg, &self.worlds, &self.eval_set, steps)?;
                logs.eval(&e)?;
                self.record_eval(e).map_err(|e| self.stopped(e))?;
            }
            // Checkpoint.
            if crossed(steps, n as u64, tc.checkpoint_interval) {
                logs.flush()?;
                self.state.interval = interval.clone();
                if self.fault_due(Fault::WeightsBeforeCheckpoint) {
                    self.poison_weights();
                }
                self.checkpoint().map_err(|e| self.stopped(e))?;
            }
            bar.set_position(steps.min(tc.max_steps));
            bar.set_message(self.bar_message());
        };
        logs.flush()?;
        self.state.interval = interval;
        self.checkpoint().map_err(|e| self.stopped(e))?;
        // The final evaluation, where the loop did not just run one, stays out of the
        // resumable state and of eval.csv, so that stopping here and resuming later gives the
        // same run as never stopping. It goes to final_eval.json, and to best.bin when the run
        // has none yet.
        let final_eval = match self.state.last_eval {
            Some(e) if e.step == self.state.steps => e,
            _ => {
                let e = evaluate(&self.agent, &self.cfg, &self.worlds, &self.eval_set, self.state.steps)?;
                if !self.out.join(BEST_FILE).exists() {
                    write_policy(&self.agent, &self.cfg, &e, &self.out.join(BEST_FILE)).map_err(|e| self.stopped(e))?;
                }
                e
            }
        };
        let json = serde_json::to_vec_pretty(&final_eval)
            .map_err(|e| Error::Usage(format!("cannot serialise the evaluation: {e}")))?;
        crate::rl::checkpoint::write_atomic(&self.out.join(FINAL_EVAL_FILE), &json)?;
        bar.finish_and_clear();
        Ok(TrainSummary {
            steps: self.state.steps,
            episodes: self.state.episodes,
            updates: self.agent.updates(),
            reason,
            last_eval: Some(final_eval),
            seconds: started.elapsed().as_secs_f64(),
        })
    }

    /// Adds where the run stopped to a numerical fault's message; other errors pass unchanged.
    /// Called before anything is written, so the last checkpoint on disk is the last good one.
    fn stopped(&self, e: Error) -> Error {
        let Error::Numerical(m) = e else { return e };
        let path = self.out.join(CHECKPOINT_FILE);
        let kept = if path.exists() {
            format!("the last checkpoint, {}, is kept", path.display())
        } else {
            "it had not written a checkpoint yet".to_string()
        };
        Error::Numerical(format!("{m}; training stopped at step {} without saving; {kept}", self.state.steps))
    }

    /// Test builds: whether the injected fault `kind` is due at this step.
    #[cfg(test)]
    fn fault_due(&self, kind: Fault) -> bool {
        self.fault.is_some_and(|(k, at)| k == kind && self.state.steps >= at)
    }

    /// Other builds: no fault is ever due.
    #[cfg(not(test))]
    #[inline(always)]
    fn fault_due(&self, _kind: Fault) -> bool {
        false
    }

    /// Test builds: makes the actor's weights NaN.
    #[cfg(test)]
    fn poison_weights(&mut self) {
        self.agent.poison_actor();
    }

    /// Other builds: never called ([`Trainer::fault_due`] is `false`).
    #[cfg(not(test))]
    fn poison_weights(&mut self) {}

    /// Remembers an evaluation and writes [`BEST_FILE`] when it beats the best so far (more
    /// successes, then fewer collisions).
    fn record_eval(&mut self, e: EvalPoint) -> Result<()> {
        self.state.last_eval = Some(e);
        let better = self.state.best_eval.is_none_or(|b| (e.success, -e.collision) > (b.success, -b.collision));
        if better {
            self.state.best_eval = Some(e);
            write_policy(&self.agent, &self.cfg, &e, &self.out.join(BEST_FILE))?;
        }
        Ok(())
    }

    fn window_mean(&self) -> (f64, f64) {
        let w = &self.state.window;
        if w.is_empty() {
            return (0.0, 0.0);
        }
        let n = w.len() as f64;
        (w.iter().map(|e| e.0).sum::<f64>() / n, w.iter().filter(|e| e.1).count() as f64 / n)
    }

    fn stop_reason(&self) -> Option<StopReason> {
        let tc = &self.cfg.train;
        if self.state.steps >= tc.max_steps {
            return Some(StopReason::MaxSteps);
        }
        if tc.max_episodes > 0 && self.state.episodes >= tc.max_episodes {
            return Some(StopReason::MaxEpisodes);
        }
        if let Some(r) = tc.stop_mean_reward
            && self.state.window.len() >= tc.window
            && self.window_mean().0 >= r
        {
            return Some(StopReason::MeanReward);
        }
        if let (Some(s), Some(e)) = (tc.stop_success_rate, self.state.last_eval)
            && e.success >= s
        {
            return Some(StopReason::SuccessRate);
        }
        None
    }

    fn bar_message(&self) -> String {
        let (r, s) = self.window_mean();
        let eval = self.state.last_eval.map(|e| format!(" | eval {:.0}%", 100.0 * e.success)).unwrap_or_default();
        format!("ep {} | R{} {:.1} | succ {:.0}%{}", self.state.episodes, self.cfg.train.window, r, 100.0 * s, eval)
    }
}

/// Writes a policy file: the agent's parts, the config and the evaluation that chose it.
pub fn write_policy(agent: &Agent, cfg: &ExperimentConfig, eval: &EvalPoint, path: &Path) -> Result<()> {
    let mut bundle = Bundle::new();
    agent.save_parts(&mut bundle)?;
    bundle.insert("train.config", to_toml(cfg)?.into_bytes());
    let e = serde_json::to_vec(eval).map_err(|e| Error::Usage(format!("cannot serialise the evaluation: {e}")))?;
    bundle.insert("policy.eval", e);
    bundle.write(path)
}

/// The config a checkpoint or policy file (read from `path`) was trained with, validated.
fn config_from_bundle(bundle: &Bundle, path: &Path) -> Result<ExperimentConfig> {
    let text = std::str::from_utf8(bundle.require("train.config", path)?)
        .map_err(|_| Error::checkpoint(path, "part train.config is not UTF-8 text"))?;
    let cfg: ExperimentConfig =
        toml::from_str(text).map_err(|e| Error::checkpoint(path, format!("part train.config does not parse: {e}")))?;
    cfg.validate().map_err(|e| Error::checkpoint(path, format!("part train.config: {e}")))?;
    Ok(cfg)
}

/// Loads the agent and its config from a policy or checkpoint file.
pub fn load_policy(path: &Path) -> Result<(Agent, ExperimentConfig)> {
    let bundle = Bundle::read(path)?;
    let cfg = config_from_bundle(&bundle, path)?;
    let agent = Agent::load_parts(crate::env::obs_dim(cfg.lidar.beams), &cfg.agent, &bundle, path)?;
    Ok((agent, cfg))
}

/// CRC-32 of each world's size and obstacles, as a cheap identity check for resume.
fn map_fingerprints(worlds: &[Arc<World>]) -> Vec<u32> {
    worlds
        .iter()
        .map(|w| {
            let text = format!("{} {} {:?}", w.width(), w.height(), w.obstacles());
            crate::rl::checkpoint::crc32(text.as_bytes())
        })
        .collect()
}

/// Whether the step counter crossed a multiple of `every` in the last increment of `n`.
fn crossed(steps: u64, n: u64, every: u64) -> bool {
    steps / every != (steps - n) / every
}

fn progress_bar(quiet: bool, len: u64, pos: u64) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    let style = indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} steps | {msg} | {per_sec} | ETA {eta}")
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
    bar.set_style(style);
    bar.set_position(pos);
    bar
}

/// Running means over one logging interval.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct Interval {
    n: u64,
    critic: f64,
    actor_n: u64,
    actor: f64,
    q: f64,
}

impl Interval {
    fn add(&mut self, critic: f32, actor: Option<f32>, q: f32) {
        self.n += 1;
        self.critic += f64::from(critic);
        self.q += f64::from(q);
        if let Some(a) = actor {
            self.actor_n += 1;
            self.actor += f64::from(a);
        }
    }
}

/// The CSV logs of a run, appended to.
struct Logs {
    episodes: (PathBuf, std::io::BufWriter<std::fs::File>),
    train: (PathBuf, std::io::BufWriter<std::fs::File>),
    eval: (PathBuf, std::io::BufWriter<std::fs::File>),
}

fn append(path: PathBuf) -> Result<(PathBuf, std::io::BufWriter<std::fs::File>)> {
    let f = std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(&path)
        .map_err(|e| Error::io(&path, "cannot open log", e))?;
    Ok((path, std::io::BufWriter::new(f)))
}

fn write_row(log: &mut (PathBuf, std::io::BufWriter<std::fs::File>), row: std::fmt::Arguments) -> Result<()> {
    log.1.write_fmt(row).and_then(|_| log.1.write_all(b"\n")).map_err(|e| Error::io(&log.0, "cannot write log", e))
}

impl Logs {
    fn open(dir: &Path) -> Result<Self> {
        Ok(Self {
            episodes: append(dir.join("episodes.csv"))?,
            train: append(dir.join("train.csv"))?,
            eval: append(dir.join("eval.csv"))?,
        })
    }

    fn episode(&mut self, episode: u64, step: u64, ep: &EpisodeSummary, (mean, _): (f64, f64)) -> Result<()> {
        write_row(
            &mut self.episodes,
            format_args!(
                "{episode},{step},{:.4},{mean:.4},{},{},{}",
                ep.reward,
                ep.length,
                ep.outcome.as_str(),
                ep.map
            ),
        )
    }

    fn interval(&mut self, step: u64, updates: u64, i: &Interval, noise_std: f64, rate: f64) -> Result<()> {
        let n = i.n.max(1) as f64;
        let actor = if i.actor_n > 0 { format!("{:.6}", i.actor / i.actor_n as f64) } else { String::new() };
        write_row(
            &mut self.train,
            format_args!("{step},{updates},{:.6},{actor},{:.6},{noise_std:.6},{rate:.1}", i.critic / n, i.q / n),
        )
    }

    fn eval(&mut self, e: &EvalPoint) -> Result<()> {
        write_row(
            &mut self.eval,
            format_args!("{},{:.4},{:.4},{:.4},{:.4}", e.step, e.success, e.collision, e.timeout, e.mean_reward),
        )
    }

    /// Writes out and syncs every log. Called before each checkpoint, so that the rows a
    /// checkpoint counts on are on disk before it is, even across a power loss (a resume
    /// drops rows beyond the checkpoint, but cannot bring back missing ones).
    fn flush(&mut self) -> Result<()> {
        for log in [&mut self.episodes, &mut self.train, &mut self.eval] {
            log.1.flush().map_err(|e| Error::io(&log.0, "cannot write log", e))?;
            log.1.get_ref().sync_data().map_err(|e| Error::io(&log.0, "cannot sync log", e))?;
        }
        Ok(())
    }
}

/// Drops log rows written after the checkpoint a resume starts from, so the logs read as if
/// the run had never stopped.
fn truncate_logs(dir: &Path, steps: u64) -> Result<()> {
    for (file, step_column) in [("episodes.csv", 1), ("train.csv", 0), ("eval.csv", 0)] {
        let path = dir.join(file);
        let Ok(text) = std::fs::read_to_string(&path) else { continue };
        let mut kept = String::with_capacity(text.len());
        // Only complete lines: a process killed while appending can leave a partial last row
        // whose cut-off step number would otherwise pass for an early one.
        for (i, line) in text.split_inclusive('\n').filter(|l| l.ends_with('\n')).enumerate() {
            let line = line.trim_end_matches(['\n', '\r']);
            let step = line.split(',').nth(step_column).and_then(|s| s.parse::<u64>().ok());
            if i == 0 || step.is_some_and(|s| s <= steps) {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        crate::rl::checkpoint::write_atomic(&path, kept.as_bytes())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small experiment on an empty 10 m x 10 m map in `dir`: checkpoints every 400 steps.
    fn small(dir: &Path) -> (ExperimentConfig, PathBuf) {
        std::fs::write(dir.join("open.toml"), "name = \"open\"\nwidth = 10.0\nheight = 10.0\n").unwrap();
        let path = dir.join("exp.toml");
        let text = r#"
seed = 7
[map]
train = ["open.toml"]
[scenario]
min_distance = 1.0
max_distance = 4.0
[env]
max_steps = 200
[agent]
batch_size = 32
buffer_capacity = 5000
warmup_steps = 200
[train]
n_envs = 4
max_steps = 1200
learning_starts = 200
log_interval = 400
eval_interval = 0
eval_scenarios = 4
checkpoint_interval = 400
"#;
        std::fs::write(&path, text).unwrap();
        (ExperimentConfig::load(&path).unwrap(), path)
    }

    fn run_with(cfg: &ExperimentConfig, path: &Path, out: &Path, fault: Option<(Fault, u64)>) -> Result<TrainSummary> {
        let worlds = load_train_worlds(cfg, path)?;
        let mut t = Trainer::fresh(cfg.clone(), worlds, out)?;
        t.fault = fault;
        t.run(true)
    }

    /// Every part of the checkpoint in `dir` but the config copy (its max_steps may differ).
    fn parts(dir: &Path) -> Vec<(String, Vec<u8>)> {
        let b = Bundle::read(&dir.join(CHECKPOINT_FILE)).unwrap();
        b.names()
            .into_iter()
            .filter(|n| *n != "train.config")
            .map(|n| (n.to_string(), b.get(n).unwrap().to_vec()))
            .collect()
    }

    #[test]
    fn numerical_faults_stop_training_and_keep_the_last_good_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let (cfg, path) = small(dir.path());
        // The good state at step 400, where every faulty run below wrote its last checkpoint.
        let good = dir.path().join("good");
        run_with(
            &ExperimentConfig { train: TrainConfig { max_steps: 400, ..cfg.train.clone() }, ..cfg.clone() },
            &path,
            &good,
            None,
        )
        .unwrap();
        let cases = [
            (Fault::Observation, 500, "observation value 0 of environment 0 is inf"),
            (Fault::Loss, 500, "critic loss is NaN"),
            (Fault::WeightsBeforeAct, 500, "the actor's output is not finite"),
            (Fault::WeightsBeforeCheckpoint, 500, "`agent.actor` holds a weight that is NaN"),
        ];
        for (fault, at, needle) in cases {
            let out = dir.path().join(format!("{fault:?}"));
            let err = run_with(&cfg, &path, &out, Some((fault, at))).unwrap_err();
            let msg = err.to_string();
            assert!(matches!(err, Error::Numerical(_)), "{fault:?}: {msg}");
            let kept = format!("the last checkpoint, {}, is kept", out.join(CHECKPOINT_FILE).display());
            assert!(msg.contains(needle) && msg.contains(&kept), "{fault:?}: {msg}");
            let stopped_at = if fault == Fault::WeightsBeforeCheckpoint { 800 } else { 500 };
            assert!(msg.contains(&format!("training stopped at step {stopped_at} without saving")), "{fault:?}: {msg}");
            // The checkpoint on disk is the step-400 one, byte for byte, and no partial file is left.
            assert!(parts(&out) == parts(&good), "{fault:?}: the checkpoint changed");
            let names: Vec<String> = std::fs::read_dir(&out)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            assert!(names.iter().all(|n| !n.contains(".tmp-")), "{fault:?}: {names:?}");
            assert!(!names.iter().any(|n| n == BEST_FILE), "{fault:?}: a policy was written: {names:?}");
        }
        // Before the first checkpoint the message says that nothing was saved.
        let out = dir.path().join("early");
        let msg = run_with(&cfg, &path, &out, Some((Fault::Loss, 0))).unwrap_err().to_string();
        assert!(msg.contains("critic loss is NaN") && msg.contains("had not written a checkpoint yet"), "{msg}");
        // The kept checkpoint resumes (no fault now) to the end of the run.
        let out = dir.path().join("WeightsBeforeCheckpoint");
        let worlds = load_train_worlds(&cfg, &path).unwrap();
        let summary = Trainer::resume(cfg.clone(), worlds, &out).unwrap().run(true).unwrap();
        assert_eq!(summary.steps, 1200);
        Agent::load(&out.join(BEST_FILE), 11, &cfg.agent).unwrap().check_finite().unwrap();
    }

    /// Regression: a partial last row (the process was killed while appending) whose cut-off
    /// step number was small was kept by a resume as if it were an early row.
    #[test]
    fn truncate_logs_drops_later_rows_and_a_partial_last_row() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("train.csv");
        std::fs::write(&p, "step,updates\n400,10\n800,20\n1200,30\n1").unwrap();
        truncate_logs(dir.path(), 800).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "step,updates\n400,10\n800,20\n");
        std::fs::write(dir.path().join("episodes.csv"), "episode,step\n1,100\n2,900\n3,9").unwrap();
        truncate_logs(dir.path(), 800).unwrap();
        assert_eq!(std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap(), "episode,step\n1,100\n");
    }
}
