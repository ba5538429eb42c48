//! The trainer's state: what a checkpoint holds besides the agent, a fresh start, an exact
//! resume, and the bookkeeping of evaluations and stopping.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::logs::{Interval, truncate_logs};
use super::pick::Pick;
use super::{
    StopReason,
    escape::{Escape, EscapeSlot},
    shield::TrainShield,
};
use crate::config::ExperimentConfig;
use crate::env::{VecEnv, VecEnvState};
use crate::error::{Error, Result};
use crate::experiment::{
    EvalCase, EvalPoint, config_from_bundle, config_to_toml, eval_scenarios, map_fingerprints, route_training,
    write_policy,
};
use crate::io::{Bundle, DirLock, remove_stale_temp_files, write_atomic};
use crate::rl::noise::{ActionNoise, NoiseState};
use crate::rl::replay::ReplayBuffer;
use crate::rl::{ACTION_DIM, AgentConfig, Algorithm, Learner, Priorities};
use crate::rng::{self, StreamRng};
use crate::run_dir::{BEST_FILE, CHECKPOINT_FILE, CONFIG_FILE, POLICIES_DIR, kept_policy_file, run_logs};
use crate::sim::lidar::Lidar;
use crate::sim::robot::DiffDrive;
use crate::sim::world::World;

/// Version of the trainer's own checkpoint parts (`train.state`).
pub const TRAIN_STATE_VERSION: u32 = 1;

/// Counters and random streams: everything of the trainer, besides agent, buffer, noise
/// and environments, that an exact resume needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct TrainState {
    pub(super) version: u32,
    pub(super) steps: u64,
    pub(super) episodes: u64,
    pub(super) update_credit: f64,
    pub(super) explore_rng: StreamRng,
    pub(super) replay_rng: StreamRng,
    pub(super) noise: NoiseState,
    pub(super) envs: VecEnvState,
    /// Escape exploration per environment (absent in checkpoints of older builds).
    #[serde(default)]
    pub(super) escape: Vec<EscapeSlot>,
    pub(super) window: VecDeque<(f64, bool)>,
    pub(super) last_eval: Option<EvalPoint>,
    pub(super) best_eval: Option<EvalPoint>,
    /// Loss sums of the logging interval in progress.
    pub(super) interval: Interval,
    /// A fingerprint of each training map, so a resume on edited maps is refused.
    pub(super) maps: Vec<u32>,
}

/// Keys a resume may change although they change later episodes: how scenarios are drawn. What
/// was already trained stays as it was; a map that turns out to supply scenarios too rarely can
/// be given easier ones and the run continued (no longer the exact continuation of its first
/// config, which the resume says).
const ADJUSTABLE_ON_RESUME: [&str; 4] =
    ["scenario.start_clearance", "scenario.goal_clearance", "scenario.min_distance", "scenario.max_distance"];

/// A note for each [`ADJUSTABLE_ON_RESUME`] key whose value differs between `saved` and `now`.
fn adjusted_keys(saved: &toml::Value, now: &toml::Value) -> Vec<String> {
    fn at<'a>(config: &'a toml::Value, key: &str) -> Option<&'a toml::Value> {
        config.as_table().and_then(|t| crate::config::value_at(t, key))
    }
    ADJUSTABLE_ON_RESUME
        .iter()
        .filter_map(|key| match (at(saved, key), at(now, key)) {
            (Some(a), Some(b)) if a != b => Some(format!(
                "{key} changed from {a} to {b}: later episodes are drawn with the new value, so the run is no \
                 longer the exact continuation of its first config"
            )),
            _ => None,
        })
        .collect()
}

/// The first key whose value differs between two configs (dotted), ignoring the keys a
/// resume may change: the stopping criteria, and the map paths (a run directory moved with its
/// maps resolves them elsewhere; the maps' fingerprints check that they are the same maps).
fn first_difference(a: &toml::Value, b: &toml::Value, prefix: &str) -> Option<String> {
    const RESUMABLE: [&str; 6] = [
        "train.max_steps",
        "train.max_episodes",
        "train.stop_mean_reward",
        "train.stop_success_rate",
        "train.tensorboard",
        "map.train",
    ];
    if RESUMABLE.contains(&prefix) || ADJUSTABLE_ON_RESUME.contains(&prefix) {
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

/// Refuses to resume the checkpoint `bundle` (read from `path`) with `cfg` unless it was
/// trained with the same config, up to the keys a resume may change; returns the notes on the
/// adjusted ones.
pub(super) fn check_resumable(bundle: &Bundle, cfg: &ExperimentConfig, path: &Path) -> Result<Vec<String>> {
    let saved = config_from_bundle(bundle, path)?;
    // Never skipped: a config that cannot be compared is a fault, not a match.
    let as_value = |c: &ExperimentConfig| {
        toml::Value::try_from(c).map_err(|e| Error::internal(format!("cannot compare configs for resume: {e}")))
    };
    let (saved_value, now_value) = (as_value(&saved)?, as_value(cfg)?);
    if let Some(key) = first_difference(&saved_value, &now_value, "") {
        return Err(Error::checkpoint(
            path,
            format!(
                "was trained with a different `{key}` than the config given now; an exact resume needs the same config (only train.max_steps, train.max_episodes, the stop thresholds and, with a note, the scenario clearances and distances may change)"
            ),
        ));
    }
    Ok(adjusted_keys(&saved_value, &now_value))
}

/// Adds where a run in `out` stopped to a numerical fault's message (the step, and whether a
/// checkpoint is kept); other errors pass unchanged. Both training loops call it before
/// anything is written, so the last checkpoint on disk is the last good one.
pub(super) fn stopped_at(out: &Path, steps: u64, e: Error) -> Error {
    let Error::Numerical(m) = e else { return e };
    let path = out.join(CHECKPOINT_FILE);
    let kept = if path.exists() {
        format!("the last checkpoint, {}, is kept", path.display())
    } else {
        "it had not written a checkpoint yet".to_string()
    };
    Error::Numerical(format!("{m}; training stopped at step {steps} without saving; {kept}"))
}

/// The replay buffer of the checkpoint `bundle` (read from `path`), checked against the
/// config's capacity, `obs_dim` and the agent's action width, and with prioritized replay its
/// priorities: what both training loops resume from.
pub(super) fn read_replay(
    bundle: &Bundle,
    path: &Path,
    agent: &AgentConfig,
    obs_dim: usize,
) -> Result<(ReplayBuffer, Option<Priorities>)> {
    let Some(bytes) = bundle.get("train.replay") else {
        return Err(Error::checkpoint(
            path,
            "holds no replay buffer (saved with train.save_replay = false), so training cannot resume exactly; start a new run, or evaluate this checkpoint",
        ));
    };
    let replay =
        buffer_of_shape(bytes, path, "replay buffer", (agent.buffer_capacity, obs_dim, replay_action_dim(agent)))?;
    let priorities = match (uses_priorities(agent), bundle.get("train.priorities")) {
        (false, _) => None,
        (true, Some(bytes)) => Some(Priorities::from_bytes(bytes, agent.buffer_capacity, path)?),
        (true, None) => {
            return Err(Error::checkpoint(
                path,
                "holds no `train.priorities` part for its prioritized replay, so training cannot resume exactly; start a new run",
            ));
        }
    };
    Ok((replay, priorities))
}

/// Remembers evaluation `e` as the last (`last_eval`) and, when it beats `best_eval` (more
/// successes, then fewer collisions), as the best, and writes its policy: to [`BEST_FILE`]
/// when it is the best so far, and with `train.keep_policies` to [`POLICIES_DIR`] as well,
/// whatever it scored. With `[train.pick]`, `picked` (the pick's point of the same policy)
/// competes for best instead of `e`, and `best_eval` holds pick points. Both trainers (navigation and grid) record through this. A resumed
/// run evaluates again at the same steps past its checkpoint and writes the same policies
/// (only the config copy in each file carries the resumed run's stopping keys).
pub(super) fn record_evaluation(
    last_eval: &mut Option<EvalPoint>,
    best_eval: &mut Option<EvalPoint>,
    agent: &Learner,
    cfg: &ExperimentConfig,
    out: &Path,
    e: EvalPoint,
    picked: Option<EvalPoint>,
) -> Result<()> {
    *last_eval = Some(e);
    let c = picked.unwrap_or(e);
    let best = best_eval.is_none_or(|b| (c.success, -c.collision) > (b.success, -b.collision));
    if best {
        *best_eval = Some(c);
        write_policy(agent, cfg, &c, &out.join(BEST_FILE))?;
    }
    if cfg.train.keep_policies {
        let dir = out.join(POLICIES_DIR);
        std::fs::create_dir_all(&dir).map_err(|err| Error::io(&dir, "cannot create the kept policies' folder", err))?;
        write_policy(agent, cfg, &e, &dir.join(kept_policy_file(e.step)))?;
    }
    Ok(())
}

/// Adds the replay buffer (and any priorities) to a checkpoint, unless `save_replay` is off.
pub(super) fn add_replay(
    bundle: &mut Bundle,
    save_replay: bool,
    replay: &ReplayBuffer,
    priorities: Option<&Priorities>,
) {
    if save_replay {
        bundle.insert("train.replay", replay.to_bytes());
        if let Some(p) = priorities {
            bundle.insert("train.priorities", p.to_bytes());
        }
    }
}

/// The saved buffer `bytes` (the checkpoint's `what`, read from `path`), refused unless its
/// capacity, `obs_dim` and action width are `want`: the one shape check of every buffer a
/// resume reads.
fn buffer_of_shape(bytes: &[u8], path: &Path, what: &str, want: (usize, usize, usize)) -> Result<ReplayBuffer> {
    let buffer = ReplayBuffer::from_bytes(bytes, path)?;
    let got = (buffer.capacity(), buffer.obs_dim(), buffer.action_dim());
    if got != want {
        return Err(Error::checkpoint(
            path,
            format!(
                "its {what} (capacity {}, obs_dim {}, action_dim {}) does not fit the config (capacity {}, obs_dim {}, action_dim {}): the parts come from different runs",
                got.0, got.1, got.2, want.0, want.1, want.2
            ),
        ));
    }
    Ok(buffer)
}

/// The record of the training shield's replacements that `train.shield.imitation` learns
/// from, when it is on: its states and the actions the filter drove there.
fn new_guide(cfg: &ExperimentConfig, obs_dim: usize) -> Result<Option<ReplayBuffer>> {
    cfg.guide_capacity().map(|capacity| ReplayBuffer::new(capacity, obs_dim, ACTION_DIM)).transpose()
}

/// The checkpoint's record of the shield's replacements (`train.guide`), when the config
/// imitates them; checked against the config like the replay buffer.
fn read_guide(bundle: &Bundle, path: &Path, cfg: &ExperimentConfig, obs_dim: usize) -> Result<Option<ReplayBuffer>> {
    let Some(capacity) = cfg.guide_capacity() else {
        return Ok(None);
    };
    let Some(bytes) = bundle.get("train.guide") else {
        return Err(Error::checkpoint(
            path,
            "holds no `train.guide` part (the shield's replacements that train.shield.imitation learns from), so training cannot resume exactly; resume with the imitation it was trained with, or start a new run",
        ));
    };
    buffer_of_shape(bytes, path, "`train.guide` part", (capacity, obs_dim, ACTION_DIM)).map(Some)
}

/// The maps' fingerprints a checkpoint keeps: the training maps', then the validation maps'
/// when they are configured apart (so runs without them keep their old fingerprints).
/// The fingerprints a checkpoint keeps of the maps a run reads: training, validation (when
/// configured) and `[train.pick]`'s (when on), so a resume on edited maps is refused. A run
/// without validation maps or pick keeps the training maps' alone, as before either existed.
fn fingerprints(
    cfg: &ExperimentConfig,
    worlds: &[Arc<World>],
    val_worlds: &[Arc<World>],
    pick: Option<&Pick>,
) -> Vec<u32> {
    let mut f = map_fingerprints(worlds);
    if cfg.map.has_validation() {
        f.extend(map_fingerprints(val_worlds));
    }
    if let Some(p) = pick {
        f.extend(map_fingerprints(p.maps()));
    }
    f
}

/// Values a replay row's action takes: the actor's two, or the DQN's action index.
fn replay_action_dim(agent: &AgentConfig) -> usize {
    match agent.algorithm {
        Algorithm::Ddpg => ACTION_DIM,
        Algorithm::Dqn => 1,
    }
}

/// Whether the run keeps replay priorities.
fn uses_priorities(agent: &AgentConfig) -> bool {
    agent.algorithm == Algorithm::Dqn && agent.dqn.prioritized
}

/// What a fresh and a resumed trainer are made of: the learner, its environments and state,
/// and the fixed evaluation set.
struct Parts {
    agent: Learner,
    replay: ReplayBuffer,
    priorities: Option<Priorities>,
    guide: Option<ReplayBuffer>,
    noise: ActionNoise,
    escape: Escape,
    envs: VecEnv,
    state: TrainState,
    eval_set: Vec<EvalCase>,
    pick: Option<Pick>,
}

/// Everything the loop mutates.
pub(super) struct Trainer {
    pub(super) cfg: ExperimentConfig,
    /// The worlds `best.bin` is picked on (the training maps when none are configured).
    pub(super) val_worlds: Vec<Arc<World>>,
    pub(super) agent: Learner,
    pub(super) replay: ReplayBuffer,
    /// Prioritized replay's priorities (DQN with `agent.dqn.prioritized`), one per replay row.
    pub(super) priorities: Option<Priorities>,
    /// The shield's replacements the actor imitates (`train.shield.imitation` > 0).
    pub(super) guide: Option<ReplayBuffer>,
    pub(super) noise: ActionNoise,
    pub(super) escape: Escape,
    /// The safety filter of `[train.shield]` (no environment when off).
    pub(super) shield: TrainShield,
    pub(super) envs: VecEnv,
    pub(super) state: TrainState,
    pub(super) eval_set: Vec<EvalCase>,
    pub(super) out: PathBuf,
    /// What a resume repaired in the logs, for the summary.
    pub(super) repairs: Vec<String>,
    /// `[train.pick]`, when on: what picks `best.bin` instead of the evaluation set.
    pub(super) pick: Option<Pick>,
    /// The exclusive lock on `out`, held for the trainer's lifetime.
    pub(super) _lock: DirLock,
    /// Test builds only: a fault to inject and the step from which it is due.
    #[cfg(test)]
    pub(super) fault: Option<(super::faults::Fault, u64)>,
}

impl Trainer {
    pub(super) fn fresh(
        cfg: ExperimentConfig,
        worlds: Vec<Arc<World>>,
        val_worlds: Vec<Arc<World>>,
        pick: Option<Pick>,
        out: &Path,
    ) -> Result<Self> {
        if out.join(CHECKPOINT_FILE).exists() {
            return Err(Error::Usage(format!(
                "{} already holds a run: pass --resume {} to continue it, or choose another --out",
                out.display(),
                out.display()
            )));
        }
        let seed = cfg.seed;
        let obs_dim = cfg.obs_dim();
        let agent = Learner::new(obs_dim, cfg.discrete_actions(), &cfg.agent, rng::derive_seed(seed, "agent", 0))?;
        let replay = ReplayBuffer::new(cfg.agent.buffer_capacity, obs_dim, replay_action_dim(&cfg.agent))?;
        let priorities = uses_priorities(&cfg.agent).then(|| Priorities::new(cfg.agent.buffer_capacity));
        let guide = new_guide(&cfg, obs_dim)?;
        let noise = ActionNoise::new(&cfg.agent.noise, cfg.train.n_envs, ACTION_DIM);
        let envs = Self::make_envs(&cfg, &worlds)?;
        let escape = Escape::new(&cfg.train.escape, &envs.positions());
        let eval_set = eval_scenarios(&cfg, &val_worlds)?;
        // Created (with its parents) only after everything that can fail on the config and the
        // maps has succeeded, so a refused run leaves no empty directory behind.
        std::fs::create_dir_all(out).map_err(|e| Error::io(out, "cannot create run directory", e))?;
        let lock = DirLock::acquire(out, "train")?;
        if out.join(CHECKPOINT_FILE).exists() {
            // Another process started a run here between the check above and the lock.
            return Err(Error::Usage(format!("{} already holds a run: choose another --out", out.display())));
        }
        remove_stale_temp_files(out);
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
            maps: fingerprints(&cfg, &worlds, &val_worlds, pick.as_ref()),
        };
        write_atomic(&out.join(CONFIG_FILE), config_to_toml(&cfg)?.as_bytes())?;
        for log in run_logs(cfg.train.pick.enabled()) {
            write_atomic(&out.join(log.name), format!("{}\n", log.header()).as_bytes())?;
        }
        let parts = Parts { agent, replay, priorities, guide, noise, escape, envs, state, eval_set, pick };
        Ok(Self::assemble(cfg, val_worlds, parts, out, Vec::new(), lock))
    }

    /// The trainer of `parts`, made fresh or read from a checkpoint, holding `lock` on `out`.
    fn assemble(
        cfg: ExperimentConfig,
        val_worlds: Vec<Arc<World>>,
        parts: Parts,
        out: &Path,
        repairs: Vec<String>,
        lock: DirLock,
    ) -> Self {
        let Parts { agent, replay, priorities, guide, noise, escape, envs, state, eval_set, pick } = parts;
        let robot = DiffDrive::new(cfg.robot.clone());
        let shield = TrainShield::new(&cfg.train.shield, &cfg.dwa, &robot, &cfg.lidar);
        Self {
            shield,
            cfg,
            val_worlds,
            agent,
            replay,
            priorities,
            guide,
            noise,
            escape,
            envs,
            state,
            eval_set,
            out: out.to_path_buf(),
            repairs,
            pick,
            _lock: lock,
            #[cfg(test)]
            fault: None,
        }
    }

    fn make_envs(cfg: &ExperimentConfig, worlds: &[Arc<World>]) -> Result<VecEnv> {
        let envs = VecEnv::new(
            worlds.to_vec(),
            DiffDrive::new(cfg.robot.clone()),
            Lidar::new(cfg.lidar.clone()),
            cfg.env.clone(),
            cfg.reward.clone(),
            cfg.scenario.clone(),
            cfg.train.n_envs,
            rng::derive_seed(cfg.seed, "env", 0),
        )?
        .with_reference(cfg.planner.reference.clone())?;
        let envs = match cfg.map.files_share {
            Some(share) => envs.with_files_share(worlds.len().saturating_sub(cfg.map.generated_count()), share)?,
            None => envs,
        };
        if cfg.scenario.route_share > 0.0 {
            return envs.with_routes(route_training(cfg, cfg.scenario.route_share));
        }
        Ok(envs)
    }

    pub(super) fn resume(
        cfg: ExperimentConfig,
        worlds: Vec<Arc<World>>,
        val_worlds: Vec<Arc<World>>,
        pick: Option<Pick>,
        out: &Path,
    ) -> Result<Self> {
        let lock = DirLock::acquire(out, "train")?;
        let path = out.join(CHECKPOINT_FILE);
        // Partial files of a run killed while writing; the rename never happened, so the
        // checkpoint they would have replaced is intact.
        remove_stale_temp_files(out);
        let bundle = Bundle::read(&path)?;
        let adjusted = check_resumable(&bundle, &cfg, &path)?;
        let obs_dim = cfg.obs_dim();
        let agent = Learner::load_parts(obs_dim, cfg.discrete_actions(), &cfg.agent, &bundle, &path)?;
        let state_bytes = bundle.require("train.state", &path)?;
        if let Some(v) = crate::io::json_u64(state_bytes, "version")
            && v != u64::from(TRAIN_STATE_VERSION)
        {
            return Err(Error::checkpoint(
                &path,
                crate::io::version_problem("train.state format", v, TRAIN_STATE_VERSION),
            ));
        }
        let state: TrainState = serde_json::from_slice(state_bytes)
            .map_err(|e| Error::checkpoint(&path, format!("part train.state does not parse: {e}")))?;
        if state.maps != fingerprints(&cfg, &worlds, &val_worlds, pick.as_ref()) {
            return Err(Error::checkpoint(
                &path,
                "the training, validation or pick maps differ from the ones this run was trained on (a map file was edited, a path now points elsewhere, or a folder holds other maps); an exact resume needs the same maps",
            ));
        }
        let (replay, priorities) = read_replay(&bundle, &path, &cfg.agent, obs_dim)?;
        let guide = read_guide(&bundle, &path, &cfg, obs_dim)?;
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
        let eval_set = eval_scenarios(&cfg, &val_worlds)?;
        let mut repairs = adjusted;
        repairs.extend(truncate_logs(out, state.steps, &run_logs(cfg.train.pick.enabled()))?);
        let parts = Parts { agent, replay, priorities, guide, noise, escape, envs, state, eval_set, pick };
        Ok(Self::assemble(cfg, val_worlds, parts, out, repairs, lock))
    }

    /// Writes the checkpoint atomically; the previous one stays intact until the rename.
    pub(super) fn checkpoint(&mut self) -> Result<()> {
        let mut bundle = Bundle::new();
        self.agent.save_parts(&mut bundle)?;
        self.state.noise = self.noise.state().clone();
        self.state.envs = self.envs.state();
        self.state.escape = self.escape.slots().to_vec();
        let state = serde_json::to_vec(&self.state)
            .map_err(|e| Error::internal(format!("cannot serialise the training state: {e}")))?;
        bundle.insert("train.state", state);
        bundle.insert("train.config", config_to_toml(&self.cfg)?.into_bytes());
        add_replay(&mut bundle, self.cfg.train.save_replay, &self.replay, self.priorities.as_ref());
        if let (true, Some(guide)) = (self.cfg.train.save_replay, &self.guide) {
            bundle.insert("train.guide", guide.to_bytes());
        }
        bundle.write(&self.out.join(CHECKPOINT_FILE))
    }

    /// Adds where the run stopped to a numerical fault's message; other errors pass unchanged.
    /// Called before anything is written, so the last checkpoint on disk is the last good one.
    pub(super) fn stopped(&self, e: Error) -> Error {
        stopped_at(&self.out, self.state.steps, e)
    }

    /// Remembers an evaluation and writes its policy ([`record_evaluation`]); `picked` is the
    /// pick's point of the same policy, with `[train.pick]`.
    pub(super) fn record_eval(&mut self, e: EvalPoint, picked: Option<EvalPoint>) -> Result<()> {
        let s = &mut self.state;
        record_evaluation(&mut s.last_eval, &mut s.best_eval, &self.agent, &self.cfg, &self.out, e, picked)
    }

    pub(super) fn window_mean(&self) -> (f64, f64) {
        let w = &self.state.window;
        if w.is_empty() {
            return (0.0, 0.0);
        }
        let n = w.len() as f64;
        (w.iter().map(|e| e.0).sum::<f64>() / n, w.iter().filter(|e| e.1).count() as f64 / n)
    }

    pub(super) fn stop_reason(&self) -> Option<StopReason> {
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

    pub(super) fn bar_message(&self) -> String {
        let (r, s) = self.window_mean();
        let eval = self.state.last_eval.map(|e| format!(" | eval {:.0}%", 100.0 * e.success)).unwrap_or_default();
        format!("ep {} | R{} {:.1} | succ {:.0}%{}", self.state.episodes, self.cfg.train.window, r, 100.0 * s, eval)
    }
}
