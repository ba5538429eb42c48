//! The training loop, top to bottom: collect, store, update, log, evaluate, checkpoint.
//!
//! A run lives in one directory:
//!
//! | file | content |
//! |---|---|
//! | `config.toml` | the resolved experiment config |
//! | `checkpoint.bin` | everything an exact resume needs (see below), written atomically |
//! | `best.bin` | the best policy by periodic evaluation |
//! | `episodes.csv`, `train.csv`, `eval.csv` | the logs ([`crate::run_dir`] names their columns) |
//! | `pick.csv` | with `[train.pick]`: how each evaluated policy drove as `eval` runs it |
//!
//! The checkpoint is one [`Bundle`]: the agent's parts (actor, critics, targets, both Adam
//! states), `train.state` (counters, every RNG, the exploration noise, the environments'
//! episodes in progress, the episode window), `train.config` (the config it was trained with)
//! and, unless `train.save_replay = false`, `train.replay` (the replay buffer). Resuming from it
//! continues bit for bit: N steps then a resume to N + M gives the same weights as N + M in
//! one go.
//!
//! The module's files follow the loop's seams: this file holds [`train`] and the loop itself,
//! read top to bottom; `state` the trainer's state, a fresh start and a resume; `logs` the CSV
//! logs; `faults` the test-only fault injection, kept out of the loop's reading path; `escape`
//! the escape exploration; `shield` the safety filter of `[train.shield]`; `pick` the
//! `[train.pick]` judge of `best.bin`; `grid` the loop of the grid path-planning task
//! (`task = "grid"`).

pub mod escape;
mod faults;
mod grid;
mod logs;
mod pick;
pub mod shield;
mod state;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::config::ExperimentConfig;
use crate::env::{EpisodeSummary, Outcome, StepResult};
use crate::error::{Error, Result};
use crate::experiment::{EvalPoint, evaluate, load_train_worlds, load_validation_worlds, write_policy};
use crate::io::write_atomic;
use crate::rl::dqn::{epsilon_greedy, sample_batch};
use crate::rl::replay::{Batch, Transition};
use crate::rl::{ACTION_DIM, DqnBatch, Learner};
use crate::run_dir::{BEST_FILE, FINAL_EVAL_FILE};
use crate::validate::Validate;
use faults::Fault;
use logs::{Interval, Logs};
use state::Trainer;

pub use escape::EscapeConfig;
pub use grid::evaluate_grid_policy;
pub use state::TRAIN_STATE_VERSION;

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
    /// Stopped on request ([`RunOptions::stop`]: Ctrl-C, SIGTERM, SIGHUP) after a checkpoint.
    Interrupted,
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
    /// The best periodic evaluation, the one `best.bin` holds (none when no periodic
    /// evaluation ran: then `best.bin` is the final policy). With `[train.pick]` it is the
    /// pick's point: its pooled rates over the pick's cases, `mean_reward` 0.
    #[serde(default)]
    pub best_eval: Option<EvalPoint>,
    /// Wall-clock seconds of this invocation.
    pub seconds: f64,
    /// What a resume repaired in the run's logs (a missing log started again, damaged rows
    /// dropped), for the user to read.
    #[serde(default)]
    pub repairs: Vec<String>,
}

/// What `train --result-json` writes: the summary and where the run is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// The run directory.
    pub run_dir: PathBuf,
    /// The summary of this invocation.
    #[serde(flatten)]
    pub summary: TrainSummary,
}

/// Writes `summary` of the run in `out` as JSON to `path` (atomically, so a tuner polling for
/// the file never reads half of it).
pub fn write_result_json(summary: &TrainSummary, out: &Path, path: &Path) -> Result<()> {
    let result = RunResult { run_dir: out.to_path_buf(), summary: summary.clone() };
    let json = serde_json::to_vec_pretty(&result)
        .map_err(|e| Error::internal(format!("cannot serialise the run's result: {e}")))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "cannot create directory", e))?;
    }
    write_atomic(path, &json)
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
    /// Set (by a signal handler, say) to stop cleanly: the loop finishes its step, writes a
    /// checkpoint and returns with [`StopReason::Interrupted`].
    pub stop: Option<Arc<AtomicBool>>,
}

/// Trains as configured, writing into `opts.out`; see the module docs.
pub fn train(mut cfg: ExperimentConfig, config_path: &Path, opts: &RunOptions) -> Result<TrainSummary> {
    cfg.validate().map_err(|e| e.in_file(config_path))?;
    // The run directory's config.toml must resume the run from anywhere: it names the maps as
    // they resolve now (absolute paths), and the checkpoint keeps their fingerprints.
    cfg.resolve_map_lists(config_path)?;
    let worlds = load_train_worlds(&cfg, config_path)?;
    let val_worlds = load_validation_worlds(&cfg, config_path, &worlds)?;
    if cfg.task == crate::config::Task::Grid {
        return grid::train_grid(cfg, worlds, val_worlds, &opts.out, opts.resume, opts.quiet, opts.stop.as_deref());
    }
    // Refuse at once a map that cannot supply scenarios, instead of stopping mid-run. The
    // validation maps' streams follow the training maps' so a run without them checks as before.
    for (m, world) in worlds.iter().chain(if cfg.map.has_validation() { &val_worlds[..] } else { &[] }).enumerate() {
        let mut rng = crate::rng::stream(cfg.seed, "scenario-supply-check", m as u64);
        cfg.scenario.check_supply(world, cfg.robot.radius, &mut rng).map_err(|e| match e {
            Error::Usage(message) => Error::Usage(format!("{}: {message}", config_path.display())),
            other => other,
        })?;
    }
    // The pick's maps load before anything is written, so a wrong one costs no run directory.
    let pick = pick::Pick::new(&cfg, config_path)?;
    let mut trainer = if opts.resume {
        Trainer::resume(cfg, worlds, val_worlds, pick, &opts.out)?
    } else {
        Trainer::fresh(cfg, worlds, val_worlds, pick, &opts.out)?
    };
    trainer.run(opts.quiet, opts.stop.as_deref())
}

impl Trainer {
    pub(super) fn run(&mut self, quiet: bool, stop: Option<&AtomicBool>) -> Result<TrainSummary> {
        let started = Instant::now();
        let tc = self.cfg.train.clone();
        let n = tc.n_envs;
        let d = self.envs.obs_dim();
        let bar = progress_bar(quiet, tc.max_steps, self.state.steps);
        let mut logs = Logs::open(&self.out, tc.tensorboard, self.pick.is_some(), self.state.steps + 1)?;
        let mut obs = vec![0.0f32; n * d];
        let mut actions = vec![0.0f32; n * ACTION_DIM];
        let mut noise_buf = [0.0f32; ACTION_DIM];
        let mut results: Vec<StepResult> = Vec::with_capacity(n);
        let mut finished: Vec<EpisodeSummary> = Vec::with_capacity(n);
        let mut batch = Batch::default();
        let mut dqn_batch = DqnBatch::default();
        // The DQN's action index per environment, as the replay buffer stores it.
        let mut choices = vec![0.0f32; n];
        // What the environments drive when the training shield replaces a proposal.
        let mut executed = vec![0.0f32; n * ACTION_DIM];
        let mut vetoed = vec![false; n];
        // The shield's replacements the actor imitates in an update (`train.shield.imitation`).
        let mut guide_batch = Batch::default();
        let mut interval = std::mem::take(&mut self.state.interval);
        let mut last_log = (Instant::now(), self.state.steps);
        let reason = loop {
            // Stop?
            if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                break StopReason::Interrupted;
            }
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
            let warmup = self.state.steps < self.cfg.agent.warmup_steps as u64;
            if warmup && matches!(self.agent, Learner::Ddpg(_)) {
                for a in actions.iter_mut() {
                    *a = self.state.explore_rng.random_range(-1.0f32..=1.0);
                }
            } else if matches!(self.agent, Learner::Dqn(_)) {
                if self.fault_due(Fault::WeightsBeforeAct) {
                    self.poison_weights();
                }
                self.choose_discrete(warmup, &obs, &mut choices, &mut actions)?;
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
            let driven = if self.shield.enabled() {
                self.shield.filter(self.envs.envs(), &actions, &mut executed, &mut vetoed);
                interval.shielded += self.cfg.train.shield.envs as u64;
                interval.vetoed += vetoed.iter().filter(|v| **v).count() as u64;
                &executed
            } else {
                &actions
            };
            self.envs.set_steps(self.state.steps);
            self.envs.step(driven, &mut results, &mut finished)?;
            if self.escape.enabled() {
                for (i, env) in self.envs.envs().iter().enumerate() {
                    let new_episode = finished.iter().any(|f| f.env == i);
                    self.escape.after_step(i, env.pose().position(), new_episode, &mut self.state.explore_rng);
                }
            }
            // Store.
            let next = self.envs.next_observations();
            let discrete = matches!(self.agent, Learner::Dqn(_));
            for (i, r) in results.iter().enumerate() {
                if let Some(p) = &mut self.priorities {
                    p.push(self.replay.next_row());
                }
                let action = if discrete { &choices[i..i + 1] } else { &actions[i * ACTION_DIM..(i + 1) * ACTION_DIM] };
                self.replay.push(&Transition {
                    obs: &obs[i * d..(i + 1) * d],
                    action,
                    // The proposal is what is learned from; a vetoed one costs the penalty.
                    reward: (r.reward - if vetoed[i] { self.shield.penalty() } else { 0.0 }) as f32,
                    next_obs: &next[i * d..(i + 1) * d],
                    terminated: r.terminated,
                    truncated: r.truncated,
                })?;
                if let (true, Some(guide)) = (vetoed[i], &mut self.guide) {
                    let state = &obs[i * d..(i + 1) * d];
                    let action = &executed[i * ACTION_DIM..(i + 1) * ACTION_DIM];
                    // Only the state and the replacement are read (the actor imitates it).
                    let t = Transition {
                        obs: state,
                        action,
                        reward: 0.0,
                        next_obs: state,
                        terminated: false,
                        truncated: false,
                    };
                    guide.push(&t)?;
                }
            }
            self.state.steps += n as u64;
            for ep in &finished {
                self.noise.reset(ep.env);
                self.state.episodes += 1;
                self.state.window.push_back((ep.reward, ep.outcome == Outcome::Arrived));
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
                    let fault = self.fault_due(Fault::Loss);
                    match &mut self.agent {
                        Learner::Ddpg(agent) => {
                            self.replay.sample_into(
                                &mut self.state.replay_rng,
                                self.cfg.agent.batch_size,
                                &mut batch,
                            )?;
                            if fault {
                                batch.reward[0] = f32::NAN;
                            }
                            let guided = match &self.guide {
                                Some(g) if !g.is_empty() => {
                                    g.sample_into(
                                        &mut self.state.replay_rng,
                                        self.cfg.agent.batch_size,
                                        &mut guide_batch,
                                    )?;
                                    Some((&guide_batch, self.shield.imitation()))
                                }
                                _ => None,
                            };
                            let s = agent.update_imitating(&batch, guided);
                            let s = s.map_err(|e| self.stopped(e))?;
                            interval.add(s.critic_loss, s.actor_loss, s.mean_q);
                        }
                        Learner::Dqn(dqn) => {
                            let c = &self.cfg.agent;
                            sample_batch(
                                &self.replay,
                                self.priorities.as_ref(),
                                &mut self.state.replay_rng,
                                c.batch_size,
                                c.dqn.n_step,
                                c.gamma,
                                n,
                                c.dqn.priority_beta_at(self.state.steps),
                                &mut dqn_batch,
                            )?;
                            if fault {
                                dqn_batch.reward[0] = f32::NAN;
                            }
                            let s = dqn.learn(&dqn_batch, self.priorities.as_mut());
                            let s = s.map_err(|e| self.stopped(e))?;
                            interval.add(s.loss, None, s.mean_q);
                        }
                    }
                }
            }
            // Log.
            let steps = self.state.steps;
            if crossed(steps, n as u64, tc.log_interval) {
                let now = Instant::now();
                let rate = (steps - last_log.1) as f64 / now.duration_since(last_log.0).as_secs_f64().max(1e-9);
                last_log = (now, steps);
                // The exploration column: the noise's std (DDPG) or epsilon (DQN).
                let exploration = match &self.agent {
                    Learner::Ddpg(_) => self.noise.std(),
                    Learner::Dqn(_) => self.cfg.agent.dqn.epsilon(steps),
                };
                logs.interval(steps, self.agent.updates(), &interval, exploration, rate)?;
                // On disk at once, so `tail -f train.csv` follows the run; rows past the last
                // checkpoint are cut on resume, so this costs exactness nothing.
                logs.flush()?;
                interval = Interval::default();
            }
            // Evaluate.
            if tc.eval_interval > 0 && crossed(steps, n as u64, tc.eval_interval) {
                let e = evaluate(&self.agent, &self.cfg, &self.val_worlds, &self.eval_set, steps)?;
                logs.eval(&e)?;
                let picked = match &self.pick {
                    Some(pick) => {
                        let r = pick.judge(&self.agent, steps).map_err(|e| self.stopped(e))?;
                        logs.pick(&r)?;
                        Some(r.point)
                    }
                    None => None,
                };
                logs.flush()?;
                self.record_eval(e, picked).map_err(|e| self.stopped(e))?;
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
        if reason == StopReason::Interrupted {
            // Stopped by the user: the checkpoint is written, and the run resumes from it exactly;
            // the final evaluation waits for the run's real end.
            bar.finish_and_clear();
            return Ok(TrainSummary {
                steps: self.state.steps,
                episodes: self.state.episodes,
                updates: self.agent.updates(),
                reason,
                last_eval: self.state.last_eval,
                best_eval: self.state.best_eval,
                seconds: started.elapsed().as_secs_f64(),
                repairs: std::mem::take(&mut self.repairs),
            });
        }
        // The final evaluation, where the loop did not just run one, stays out of the
        // resumable state and of eval.csv, so that stopping here and resuming later gives the
        // same run as never stopping. It goes to final_eval.json, and to best.bin when no
        // periodic evaluation chose one.
        let final_eval = match self.state.last_eval {
            Some(e) if e.step == self.state.steps => e,
            _ => {
                let e = evaluate(&self.agent, &self.cfg, &self.val_worlds, &self.eval_set, self.state.steps)?;
                // No periodic evaluation chose a policy (train.eval_interval = 0, or none ran
                // yet): best.bin is the final policy, rewritten at every end, so a resumed run
                // never leaves the best.bin of an earlier stop behind.
                if self.state.best_eval.is_none() {
                    write_policy(&self.agent, &self.cfg, &e, &self.out.join(BEST_FILE)).map_err(|e| self.stopped(e))?;
                }
                e
            }
        };
        let json = serde_json::to_vec_pretty(&final_eval)
            .map_err(|e| Error::internal(format!("cannot serialise the evaluation: {e}")))?;
        write_atomic(&self.out.join(FINAL_EVAL_FILE), &json)?;
        bar.finish_and_clear();
        Ok(TrainSummary {
            steps: self.state.steps,
            episodes: self.state.episodes,
            updates: self.agent.updates(),
            reason,
            last_eval: Some(final_eval),
            best_eval: self.state.best_eval,
            seconds: started.elapsed().as_secs_f64(),
            repairs: std::mem::take(&mut self.repairs),
        })
    }
}

impl Trainer {
    /// Epsilon-greedy over the DQN's action table (uniform during warm-up): a random action
    /// with probability epsilon, else the greedy one; writes the indices to `choices` and
    /// their (v, w) pairs to `actions`.
    fn choose_discrete(&mut self, warmup: bool, obs: &[f32], choices: &mut [f32], actions: &mut [f32]) -> Result<()> {
        let Learner::Dqn(dqn) = &self.agent else { return Ok(()) };
        let n = choices.len();
        let greedy = if warmup { vec![0; n] } else { dqn.greedy(obs, n).map_err(|e| self.stopped(e))? };
        let epsilon = if warmup { 1.0 } else { self.cfg.agent.dqn.epsilon(self.state.steps) };
        let k = self.cfg.agent.dqn.actions.len();
        for (i, choice) in epsilon_greedy(&greedy, epsilon, k, &mut self.state.explore_rng).into_iter().enumerate() {
            choices[i] = choice as f32;
            actions[i * ACTION_DIM..(i + 1) * ACTION_DIM].copy_from_slice(&dqn.action_pair(choice));
        }
        Ok(())
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TrainConfig;
    use crate::io::Bundle;
    use crate::rl::ddpg::Agent;
    use crate::run_dir::CHECKPOINT_FILE;

    /// A small experiment on an empty 10 m x 10 m map in `dir`: checkpoints every 400 steps.
    fn small(dir: &Path) -> (ExperimentConfig, PathBuf) {
        std::fs::write(dir.join("open.toml"), "name = \"open\"\nwidth = 10.0\nheight = 10.0\n").unwrap();
        let path = dir.join("exp.toml");
        std::fs::write(&path, include_str!("../../tests/data/small-experiment.toml")).unwrap();
        (ExperimentConfig::load(&path).unwrap(), path)
    }

    fn run_with(cfg: &ExperimentConfig, path: &Path, out: &Path, fault: Option<(Fault, u64)>) -> Result<TrainSummary> {
        let worlds = load_train_worlds(cfg, path)?;
        let mut t = Trainer::fresh(cfg.clone(), worlds.clone(), worlds, None, out)?;
        t.fault = fault;
        t.run(true, None)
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
        let summary =
            Trainer::resume(cfg.clone(), worlds.clone(), worlds, None, &out).unwrap().run(true, None).unwrap();
        assert_eq!(summary.steps, 1200);
        Agent::load(&out.join(BEST_FILE), 11, &cfg.agent).unwrap().check_finite().unwrap();
    }
}
