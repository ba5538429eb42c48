//! The training loop of the grid path-planning task (`task = "grid"`, [`crate::env::grid_task`]):
//! the DQN family moving between grid cells, with the navigation loop's run directory, logs,
//! checkpoints and guarantees (exact resume, the same bytes for the same seed, the last good
//! checkpoint kept on a numerical fault).
//!
//! The checkpoint holds the agent's parts, `train.replay` (and `train.priorities` with
//! prioritized replay), `train.config` and `grid.state` (counters, random streams, every
//! environment's episode, the episode window, the evaluations). Every `train.eval_interval`
//! steps the greedy policy runs the fixed validation cases (start and goal cells on the
//! validation worlds, or the training worlds when none are configured); `best.bin` keeps the
//! best.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::logs::{Interval, Logs, truncate_logs};
use super::state::{add_replay, check_resumable, read_replay, record_evaluation, stopped_at};
use super::{StopReason, TrainSummary, crossed, progress_bar};
use crate::config::ExperimentConfig;
use crate::env::grid_task::{GRID_ACTIONS, GridEnv, GridEpisode, GridMap};
use crate::env::{EpisodeSummary, Outcome};
use crate::error::{Error, Result};
use crate::experiment::{EvalPoint, config_to_toml, map_fingerprints, write_policy};
use crate::io::{Bundle, DirLock, remove_stale_temp_files, write_atomic};
use crate::rl::dqn::{epsilon_greedy, sample_batch};
use crate::rl::replay::{ReplayBuffer, Transition};
use crate::rl::{DqnAgent, DqnBatch, Learner, Priorities};
use crate::rng::{self, StreamRng};
use crate::run_dir::{BEST_FILE, CHECKPOINT_FILE, CONFIG_FILE, FINAL_EVAL_FILE, LOGS};
use crate::sim::world::World;

/// Version of the `grid.state` part.
pub const GRID_STATE_VERSION: u32 = 1;

/// Everything of the grid trainer besides agent and buffer that an exact resume needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct GridState {
    version: u32,
    steps: u64,
    episodes: u64,
    update_credit: f64,
    explore_rng: StreamRng,
    replay_rng: StreamRng,
    scenario_rng: StreamRng,
    envs: Vec<GridEpisode>,
    window: VecDeque<(f64, bool)>,
    last_eval: Option<EvalPoint>,
    best_eval: Option<EvalPoint>,
    interval: Interval,
    maps: Vec<u32>,
}

/// One validation case: a world, a start cell and a goal cell.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Case {
    map: usize,
    start: usize,
    goal: usize,
}

/// The grid trainer.
struct GridTrainer {
    cfg: ExperimentConfig,
    grids: Vec<GridMap>,
    val_grids: Vec<GridMap>,
    /// Each training grid's goal cell with `grid.goals`.
    goals: Vec<Option<usize>>,
    agent: Learner,
    replay: ReplayBuffer,
    priorities: Option<Priorities>,
    envs: Vec<GridEnv>,
    state: GridState,
    cases: Vec<Case>,
    out: PathBuf,
    repairs: Vec<String>,
    _lock: DirLock,
}

/// The grids of `worlds` for the task's resolution and the planners' disc (robot radius plus
/// `planner.margin`, as A*, GA and ACO plan for).
fn grids(cfg: &ExperimentConfig, worlds: &[Arc<World>]) -> Result<Vec<GridMap>> {
    let radius = cfg.robot.radius + cfg.planner.margin;
    worlds.iter().map(|w| GridMap::new(w, radius, cfg.grid.resolution)).collect()
}

/// The goal cell of each grid with `grid.goals`, or `None` each (random goals).
fn goal_cells(cfg: &ExperimentConfig, grids: &[GridMap]) -> Result<Vec<Option<usize>>> {
    let goals = &cfg.grid.goals;
    if goals.is_empty() {
        return Ok(vec![None; grids.len()]);
    }
    if goals.len() != grids.len() {
        return Err(Error::Usage(format!(
            "grid.goals holds {} goals for {} maps: give one [x, y] per map of map.train (and of map.validation), \
             or none for random goals",
            goals.len(),
            grids.len()
        )));
    }
    grids
        .iter()
        .zip(goals)
        .enumerate()
        .map(|(m, (g, &[x, y]))| {
            g.cell_near(&crate::sim::geometry::Point::new(x, y)).map(Some).ok_or_else(|| {
                Error::Usage(format!(
                    "grid.goals[{m}] = [{x}, {y}] is not next to a free cell of map {m}'s grid: move it away from \
                     obstacles and walls"
                ))
            })
        })
        .collect()
}

/// A fresh episode on a world drawn from `rng`.
fn new_episode(
    cfg: &ExperimentConfig,
    grids: &[GridMap],
    goals: &[Option<usize>],
    rng: &mut StreamRng,
) -> Result<GridEnv> {
    use rand::Rng;
    let m = rng.random_range(0..grids.len());
    GridEnv::reset(&grids[m], m, goals[m], cfg.scenario.min_distance, cfg.scenario.max_distance, rng)
}

/// The fixed validation cases, `train.eval_scenarios` spread over the validation grids.
fn validation_cases(cfg: &ExperimentConfig, grids: &[GridMap]) -> Result<Vec<Case>> {
    let mut out = Vec::new();
    let n = grids.len();
    let goals = goal_cells(cfg, grids)?;
    for (m, grid) in grids.iter().enumerate() {
        let mut rng = rng::stream(cfg.seed, "grid-eval-cases", m as u64);
        let k = cfg.train.eval_scenarios / n + usize::from(m < cfg.train.eval_scenarios % n);
        for _ in 0..k {
            let env =
                GridEnv::reset(grid, m, goals[m], cfg.scenario.min_distance, cfg.scenario.max_distance, &mut rng)?;
            out.push(Case { map: m, start: env.episode.cell, goal: env.episode.goal });
        }
    }
    Ok(out)
}

/// The greedy policy on every case, all cases stepped together: success, collision (a blocked
/// move) and timeout rates, mean episode reward.
fn evaluate(
    agent: &DqnAgent,
    cfg: &ExperimentConfig,
    grids: &[GridMap],
    cases: &[Case],
    step: u64,
) -> Result<EvalPoint> {
    let d = cfg.grid.obs_dim();
    let mut envs = cases
        .iter()
        .map(|c| {
            GridEnv::restore(
                &grids[c.map],
                GridEpisode { map: c.map, cell: c.start, goal: c.goal, steps: 0, reward: 0.0 },
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let mut ended: Vec<Option<Outcome>> = vec![None; envs.len()];
    let mut obs = vec![0.0f32; d];
    let mut live: Vec<usize> = (0..envs.len()).collect();
    while !live.is_empty() {
        let mut batch = vec![0.0f32; live.len() * d];
        for (r, &i) in live.iter().enumerate() {
            envs[i].observe(&grids[envs[i].episode.map], &cfg.grid, &mut obs);
            batch[r * d..(r + 1) * d].copy_from_slice(&obs);
        }
        let actions = agent.greedy(&batch, live.len())?;
        for (&i, &k) in live.iter().zip(&actions) {
            let m = envs[i].episode.map;
            let s = envs[i].step(&grids[m], &cfg.grid, k);
            if s.terminated || s.truncated {
                ended[i] = s.outcome;
            }
        }
        live.retain(|&i| ended[i].is_none());
    }
    let n = envs.len().max(1) as f64;
    let rate = |o: Outcome| ended.iter().filter(|e| **e == Some(o)).count() as f64 / n;
    let mean_reward = envs.iter().map(|e| e.episode.reward).sum::<f64>() / n;
    Ok(EvalPoint {
        step,
        success: rate(Outcome::Arrived),
        collision: rate(Outcome::Collided),
        timeout: rate(Outcome::TimedOut),
        mean_reward,
    })
}

/// The grid policy `learner` on `cfg`'s validation cases (drawn from `cfg.seed`) of the grids
/// of `worlds`, as training evaluates it: for `sweep report`, which scores every run of a grid
/// sweep on the same cases.
pub fn evaluate_grid_policy(learner: &Learner, cfg: &ExperimentConfig, worlds: &[Arc<World>]) -> Result<EvalPoint> {
    let Learner::Dqn(agent) = learner else {
        return Err(Error::Usage("a grid policy is a DQN-family policy; this file holds a DDPG one".into()));
    };
    let grids = grids(cfg, worlds)?;
    let cases = validation_cases(cfg, &grids)?;
    evaluate(agent, cfg, &grids, &cases, 0)
}

/// Trains the grid task as configured into `out` (fresh, or resumed from its checkpoint).
pub(super) fn train_grid(
    cfg: ExperimentConfig,
    worlds: Vec<Arc<World>>,
    val_worlds: Vec<Arc<World>>,
    out: &Path,
    resume: bool,
    quiet: bool,
    stop: Option<&AtomicBool>,
) -> Result<TrainSummary> {
    let mut t = if resume {
        GridTrainer::resume(cfg, &worlds, &val_worlds, out)?
    } else {
        GridTrainer::fresh(cfg, &worlds, &val_worlds, out)?
    };
    t.run(quiet, stop)
}

impl GridTrainer {
    fn fresh(cfg: ExperimentConfig, worlds: &[Arc<World>], val_worlds: &[Arc<World>], out: &Path) -> Result<Self> {
        if out.join(CHECKPOINT_FILE).exists() {
            return Err(Error::Usage(format!(
                "{} already holds a run: pass --resume {} to continue it, or choose another --out",
                out.display(),
                out.display()
            )));
        }
        let d = cfg.grid.obs_dim();
        let agent = Learner::new(d, GRID_ACTIONS, &cfg.agent, rng::derive_seed(cfg.seed, "agent", 0))?;
        let replay = ReplayBuffer::new(cfg.agent.buffer_capacity, d, 1)?;
        let priorities = cfg.agent.dqn.prioritized.then(|| Priorities::new(cfg.agent.buffer_capacity));
        let (grids, val_grids) = (grids(&cfg, worlds)?, grids(&cfg, val_worlds)?);
        let mut scenario_rng = rng::stream(cfg.seed, "grid-scenarios", 0);
        let goals = goal_cells(&cfg, &grids)?;
        let envs = (0..cfg.train.n_envs)
            .map(|_| new_episode(&cfg, &grids, &goals, &mut scenario_rng))
            .collect::<Result<Vec<_>>>()?;
        let cases = validation_cases(&cfg, &val_grids)?;
        std::fs::create_dir_all(out).map_err(|e| Error::io(out, "cannot create run directory", e))?;
        let lock = DirLock::acquire(out, "train")?;
        remove_stale_temp_files(out);
        let mut maps = map_fingerprints(worlds);
        maps.extend(map_fingerprints(val_worlds));
        let state = GridState {
            version: GRID_STATE_VERSION,
            steps: 0,
            episodes: 0,
            update_credit: 0.0,
            explore_rng: rng::stream(cfg.seed, "exploration", 0),
            replay_rng: rng::stream(cfg.seed, "replay", 0),
            scenario_rng,
            envs: envs.iter().map(|e| e.episode.clone()).collect(),
            window: VecDeque::new(),
            last_eval: None,
            best_eval: None,
            interval: Interval::default(),
            maps,
        };
        write_atomic(&out.join(CONFIG_FILE), config_to_toml(&cfg)?.as_bytes())?;
        for log in LOGS {
            write_atomic(&out.join(log.name), format!("{}\n", log.header()).as_bytes())?;
        }
        Ok(Self {
            cfg,
            grids,
            val_grids,
            goals,
            agent,
            replay,
            priorities,
            envs,
            state,
            cases,
            out: out.to_path_buf(),
            repairs: Vec::new(),
            _lock: lock,
        })
    }

    fn resume(cfg: ExperimentConfig, worlds: &[Arc<World>], val_worlds: &[Arc<World>], out: &Path) -> Result<Self> {
        let lock = DirLock::acquire(out, "train")?;
        let path = out.join(CHECKPOINT_FILE);
        remove_stale_temp_files(out);
        let bundle = Bundle::read(&path)?;
        let mut repairs = check_resumable(&bundle, &cfg, &path)?;
        let d = cfg.grid.obs_dim();
        let agent = Learner::load_parts(d, GRID_ACTIONS, &cfg.agent, &bundle, &path)?;
        let state_bytes = bundle.require("grid.state", &path)?;
        if let Some(v) = crate::io::json_u64(state_bytes, "version")
            && v != u64::from(GRID_STATE_VERSION)
        {
            return Err(Error::checkpoint(
                &path,
                crate::io::version_problem("grid.state format", v, GRID_STATE_VERSION),
            ));
        }
        let state: GridState = serde_json::from_slice(state_bytes)
            .map_err(|e| Error::checkpoint(&path, format!("part grid.state does not parse: {e}")))?;
        let mut maps = map_fingerprints(worlds);
        maps.extend(map_fingerprints(val_worlds));
        if state.maps != maps || state.envs.len() != cfg.train.n_envs {
            return Err(Error::checkpoint(
                &path,
                "the maps or train.n_envs differ from the ones this run was trained with; an exact resume needs the same",
            ));
        }
        let (replay, priorities) = read_replay(&bundle, &path, &cfg.agent, d)?;
        let (grids, val_grids) = (grids(&cfg, worlds)?, grids(&cfg, val_worlds)?);
        let goals = goal_cells(&cfg, &grids)?;
        let envs = state
            .envs
            .iter()
            .map(|e| {
                let g =
                    grids.get(e.map).ok_or_else(|| Error::checkpoint(&path, "a saved episode names a missing map"))?;
                GridEnv::restore(g, e.clone()).map_err(|e| Error::checkpoint(&path, e.to_string()))
            })
            .collect::<Result<Vec<_>>>()?;
        let cases = validation_cases(&cfg, &val_grids)?;
        repairs.extend(truncate_logs(out, state.steps, &LOGS)?);
        Ok(Self {
            cfg,
            grids,
            val_grids,
            goals,
            agent,
            replay,
            priorities,
            envs,
            state,
            cases,
            out: out.to_path_buf(),
            repairs,
            _lock: lock,
        })
    }

    fn dqn(&self) -> Result<&DqnAgent> {
        match &self.agent {
            Learner::Dqn(d) => Ok(d),
            Learner::Ddpg(_) => Err(Error::internal("the grid task trains a DQN-family agent")),
        }
    }

    fn checkpoint(&mut self) -> Result<()> {
        let mut bundle = Bundle::new();
        self.agent.save_parts(&mut bundle)?;
        self.state.envs = self.envs.iter().map(|e| e.episode.clone()).collect();
        let state = serde_json::to_vec(&self.state)
            .map_err(|e| Error::internal(format!("cannot serialise the grid state: {e}")))?;
        bundle.insert("grid.state", state);
        bundle.insert("train.config", config_to_toml(&self.cfg)?.into_bytes());
        add_replay(&mut bundle, self.cfg.train.save_replay, &self.replay, self.priorities.as_ref());
        bundle.write(&self.out.join(CHECKPOINT_FILE))
    }

    fn stopped(&self, e: Error) -> Error {
        stopped_at(&self.out, self.state.steps, e)
    }

    fn window_mean(&self) -> (f64, f64) {
        let w = &self.state.window;
        let n = w.len().max(1) as f64;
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
        if let (Some(s), Some(e)) = (tc.stop_success_rate, self.state.last_eval)
            && e.success >= s
        {
            return Some(StopReason::SuccessRate);
        }
        if let Some(r) = tc.stop_mean_reward
            && self.state.window.len() >= tc.window
            && self.window_mean().0 >= r
        {
            return Some(StopReason::MeanReward);
        }
        None
    }

    fn record_eval(&mut self, e: EvalPoint) -> Result<()> {
        let s = &mut self.state;
        record_evaluation(&mut s.last_eval, &mut s.best_eval, &self.agent, &self.cfg, &self.out, e, None)
    }

    fn run(&mut self, quiet: bool, stop: Option<&AtomicBool>) -> Result<TrainSummary> {
        let started = Instant::now();
        let tc = self.cfg.train.clone();
        let n = tc.n_envs;
        let d = self.cfg.grid.obs_dim();
        let bar = progress_bar(quiet, tc.max_steps, self.state.steps);
        let mut logs = Logs::open(&self.out, tc.tensorboard, false, self.state.steps + 1)?;
        let (mut obs, mut next) = (vec![0.0f32; n * d], vec![0.0f32; d]);
        let mut batch = DqnBatch::default();
        let mut interval = std::mem::take(&mut self.state.interval);
        let mut last_log = (Instant::now(), self.state.steps);
        let reason = loop {
            if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                break StopReason::Interrupted;
            }
            if let Some(r) = self.stop_reason() {
                break r;
            }
            for (i, env) in self.envs.iter().enumerate() {
                env.observe(&self.grids[env.episode.map], &self.cfg.grid, &mut obs[i * d..(i + 1) * d]);
            }
            let warmup = self.state.steps < self.cfg.agent.warmup_steps as u64;
            let (greedy, epsilon) = if warmup {
                (vec![0; n], 1.0)
            } else {
                let g = self.dqn()?.greedy(&obs, n).map_err(|e| self.stopped(e))?;
                (g, self.cfg.agent.dqn.epsilon(self.state.steps))
            };
            let actions = epsilon_greedy(&greedy, epsilon, GRID_ACTIONS, &mut self.state.explore_rng);
            for (i, &k) in actions.iter().enumerate() {
                let grid = &self.grids[self.envs[i].episode.map];
                let s = self.envs[i].step(grid, &self.cfg.grid, k);
                self.envs[i].observe(grid, &self.cfg.grid, &mut next);
                if let Some(p) = &mut self.priorities {
                    p.push(self.replay.next_row());
                }
                self.replay.push(&Transition {
                    obs: &obs[i * d..(i + 1) * d],
                    action: &[k as f32],
                    reward: s.reward as f32,
                    next_obs: &next,
                    terminated: s.terminated,
                    truncated: s.truncated,
                })?;
                if s.terminated || s.truncated {
                    let e = &self.envs[i].episode;
                    let outcome = s.outcome.unwrap_or(Outcome::TimedOut);
                    let summary = EpisodeSummary { env: i, map: e.map, reward: e.reward, length: e.steps, outcome };
                    self.state.episodes += 1;
                    self.state.window.push_back((e.reward, outcome == Outcome::Arrived));
                    while self.state.window.len() > tc.window {
                        self.state.window.pop_front();
                    }
                    logs.episode(self.state.episodes, self.state.steps + n as u64, &summary, self.window_mean())?;
                    self.envs[i] = new_episode(&self.cfg, &self.grids, &self.goals, &mut self.state.scenario_rng)?;
                }
            }
            self.state.steps += n as u64;
            if self.state.steps >= tc.learning_starts {
                self.state.update_credit += n as f64 * tc.updates_per_step;
                while self.state.update_credit >= 1.0 {
                    self.state.update_credit -= 1.0;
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
                        &mut batch,
                    )?;
                    let Learner::Dqn(dqn) = &mut self.agent else {
                        return Err(Error::internal("the grid task trains a DQN-family agent"));
                    };
                    let s = dqn.learn(&batch, self.priorities.as_mut());
                    let s = s.map_err(|e| self.stopped(e))?;
                    interval.add(s.loss, None, s.mean_q);
                }
            }
            let steps = self.state.steps;
            if crossed(steps, n as u64, tc.log_interval) {
                let now = Instant::now();
                let rate = (steps - last_log.1) as f64 / now.duration_since(last_log.0).as_secs_f64().max(1e-9);
                last_log = (now, steps);
                logs.interval(steps, self.agent.updates(), &interval, self.cfg.agent.dqn.epsilon(steps), rate)?;
                logs.flush()?;
                interval = Interval::default();
            }
            if tc.eval_interval > 0 && crossed(steps, n as u64, tc.eval_interval) {
                let e = evaluate(self.dqn()?, &self.cfg, &self.val_grids, &self.cases, steps)?;
                logs.eval(&e)?;
                logs.flush()?;
                self.record_eval(e).map_err(|e| self.stopped(e))?;
            }
            if crossed(steps, n as u64, tc.checkpoint_interval) {
                logs.flush()?;
                self.state.interval = interval.clone();
                self.checkpoint().map_err(|e| self.stopped(e))?;
            }
            bar.set_position(steps.min(tc.max_steps));
        };
        logs.flush()?;
        self.state.interval = interval;
        self.checkpoint().map_err(|e| self.stopped(e))?;
        let mut summary = TrainSummary {
            steps: self.state.steps,
            episodes: self.state.episodes,
            updates: self.agent.updates(),
            reason,
            last_eval: self.state.last_eval,
            best_eval: self.state.best_eval,
            seconds: 0.0,
            repairs: std::mem::take(&mut self.repairs),
        };
        if reason != StopReason::Interrupted {
            // As the navigation loop: the final evaluation stays out of the resumable state.
            let final_eval = match self.state.last_eval {
                Some(e) if e.step == self.state.steps => e,
                _ => {
                    let e = evaluate(self.dqn()?, &self.cfg, &self.val_grids, &self.cases, self.state.steps)?;
                    if self.state.best_eval.is_none() {
                        write_policy(&self.agent, &self.cfg, &e, &self.out.join(BEST_FILE))
                            .map_err(|e| self.stopped(e))?;
                    }
                    e
                }
            };
            let json = serde_json::to_vec_pretty(&final_eval)
                .map_err(|e| Error::internal(format!("cannot serialise the evaluation: {e}")))?;
            write_atomic(&self.out.join(FINAL_EVAL_FILE), &json)?;
            summary.last_eval = Some(final_eval);
        }
        bar.finish_and_clear();
        summary.seconds = started.elapsed().as_secs_f64();
        Ok(summary)
    }
}
