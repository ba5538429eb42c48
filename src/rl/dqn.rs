//! The DQN family on discrete actions, beside DDPG: DQN (Mnih et al. 2015), Double DQN (van
//! Hasselt et al. 2016), Dueling networks (Wang et al. 2016) and their combination D3QN, with
//! prioritized experience replay (Schaul et al. 2016) and n-step returns as options
//! (`[agent.dqn]`).
//!
//! One [`DqnAgent::update`] on a mini-batch of `M` (n-step) transitions:
//!
//! 1. Target, from the target network without gradients:
//!    `y = R + (1 - terminated) * gamma^k * Q'(s_k, a*)`, `R` the discounted reward of the `k <= n`
//!    steps, `a* = argmax_a Q'(s_k, a)` (DQN) or `argmax_a Q(s_k, a)` (Double DQN).
//! 2. Loss `mean_M w_i * L(Q(s, a) - y)`, `L` the Huber loss (or the square), `w_i` the
//!    importance-sampling weights of prioritized replay (1 without it); one Adam step with the
//!    same coupled L2 and per-tensor clipping as DDPG's optimisers.
//! 3. Target network: copied every `target_update_interval` updates, or Polyak-averaged by
//!    `agent.tau` after each.
//!
//! The Q-network is Linear(obs, h1) ReLU, Linear(h1, h2) ReLU, Linear(h2, A), or with the
//! dueling head Linear(h2, 1 + A) read as `V` and `A`: `Q = V + A - mean(A)`. The agent drives
//! the robot by the table `[agent.dqn] actions`: action `i` is the pair `actions[i]` in the
//! actor's units, so the environment, the PRM follower and `eval` use it as they use DDPG's
//! actor. Its checkpoint parts are `dqn.meta`, `dqn.q`, `dqn.q_target` and `dqn.optim`, under
//! the same guarantees (seeded initialisation, canonical bytes, a bit-identical next update
//! after a reload).

use std::path::Path;

use burn::module::Module;
use burn::nn::Linear;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::activation::relu;
use burn::tensor::{Bytes, Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::Bundle;
use crate::rl::checkpoint::{canonical_pack, check_finite, load_module, module_bytes};
use crate::rl::config::{AgentConfig, TargetUpdate};
use crate::rl::ddpg::{adam, devices, host, soft_update};
use crate::rl::flush::FlushToZero;
use crate::rl::networks::seeded_linear;
use crate::rl::per::Priorities;
use crate::rl::replay::ReplayBuffer;

/// Version of the DQN agent's parts.
pub const DQN_FORMAT_VERSION: u32 = 1;

/// The sizes that fix the Q-network's parameter shapes; a checkpoint must match them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct QShape {
    /// Observation length.
    pub obs_dim: usize,
    /// Discrete actions.
    pub n_actions: usize,
    /// Hidden widths.
    pub hidden: [usize; 2],
    /// Whether the head is dueling (one more output, the state value).
    pub dueling: bool,
}

/// The Q-network (see the module docs).
#[derive(Module, Debug)]
pub struct QNet {
    /// First hidden layer.
    pub fc1: Linear,
    /// Second hidden layer.
    pub fc2: Linear,
    /// Output layer: `A` action values, or `1 + A` (value, then advantages) when dueling.
    pub out: Linear,
}

impl QNet {
    fn new(shape: &QShape, cfg: &AgentConfig, rng: &mut ChaCha8Rng, device: &Device) -> Self {
        let [h1, h2] = shape.hidden;
        let outputs = shape.n_actions + usize::from(shape.dueling);
        Self {
            fc1: seeded_linear(shape.obs_dim, h1, cfg.init, rng, device),
            fc2: seeded_linear(h1, h2, cfg.init, rng, device),
            out: seeded_linear(h2, outputs, cfg.init, rng, device),
        }
    }

    /// Q-values `[batch, obs_dim] -> [batch, A]`.
    fn forward(&self, obs: Tensor<2>, dueling: bool) -> Tensor<2> {
        let x = relu(self.fc1.forward(obs)); // [batch, h1]
        let x = relu(self.fc2.forward(x)); // [batch, h2]
        let out = self.out.forward(x); // [batch, A (+1)]
        if !dueling {
            return out;
        }
        let [n, width] = out.dims();
        let value = out.clone().slice([0..n, 0..1]); // [batch, 1]
        let advantage = out.slice([0..n, 1..width]); // [batch, A]
        let mean = advantage.clone().mean_dim(1); // [batch, 1]
        advantage - mean + value
    }
}

/// A mini-batch of n-step transitions with discrete actions.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DqnBatch {
    /// Rows.
    pub len: usize,
    /// Observations, `[len * obs_dim]`.
    pub obs: Vec<f32>,
    /// Action indices, `[len]`.
    pub action: Vec<usize>,
    /// Discounted reward of the steps, `[len]`.
    pub reward: Vec<f32>,
    /// Observation after the last step, `[len * obs_dim]`.
    pub next_obs: Vec<f32>,
    /// 1.0 where the last step terminated the episode, `[len]`.
    pub terminated: Vec<f32>,
    /// `gamma^k` for the `k` steps summed, `[len]`.
    pub discount: Vec<f32>,
    /// Importance-sampling weights (1 with uniform replay), `[len]`.
    pub weight: Vec<f32>,
    /// The replay rows the transitions start at (for the priority update), `[len]`.
    pub rows: Vec<usize>,
}

/// What one DQN update measured.
#[derive(Debug, Clone, PartialEq)]
pub struct DqnStats {
    /// The weighted loss.
    pub loss: f32,
    /// Mean `Q(s, a)` of the batch before the step.
    pub mean_q: f32,
    /// `|Q(s, a) - y|` per row, for the priorities.
    pub td_abs: Vec<f32>,
}

/// Draws a batch from `replay` (uniformly, or by `priorities`), with returns of up to
/// `n_step` steps along the rows `stride` apart (one environment's consecutive transitions when
/// `stride` environments push in turn), discounted by `gamma`; importance weights use the
/// exponent `beta`. The buffer's actions are the action indices, one value a row.
#[allow(clippy::too_many_arguments)] // called by the two trainers and a bench; a struct would only rename them
pub fn sample_batch(
    replay: &ReplayBuffer,
    priorities: Option<&Priorities>,
    rng: &mut impl Rng,
    size: usize,
    n_step: usize,
    gamma: f64,
    stride: usize,
    beta: f64,
    out: &mut DqnBatch,
) -> Result<()> {
    if replay.is_empty() {
        return Err(Error::internal("cannot sample from an empty replay buffer"));
    }
    if replay.action_dim() != 1 {
        return Err(Error::internal("a DQN replay buffer holds one action index per row"));
    }
    let o = replay.obs_dim();
    let DqnBatch { len, obs, action, reward, next_obs, terminated, discount, weight, rows } = out;
    *len = size;
    for v in [&mut *obs, &mut *next_obs, &mut *reward, &mut *terminated, &mut *discount, &mut *weight] {
        v.clear();
    }
    action.clear();
    let mut probs = Vec::new();
    match priorities {
        Some(p) => p.sample(rng, size, rows, &mut probs)?,
        None => {
            rows.clear();
            rows.extend((0..size).map(|_| rng.random_range(0..replay.len())));
        }
    }
    for &row in rows.iter() {
        let first = replay.get(row).ok_or_else(|| Error::internal(format!("replay row {row} is not written")))?;
        obs.extend_from_slice(first.obs);
        action.push(first.action[0] as usize);
        let (mut ret, mut disc, mut cur) = (0.0f64, 1.0f64, row);
        let mut ended = false;
        for k in 0..n_step {
            let t = replay.get(cur).ok_or_else(|| Error::internal(format!("replay row {cur} is not written")))?;
            ret += disc * f64::from(t.reward);
            disc *= gamma;
            ended = t.terminated;
            if t.terminated || t.truncated || k + 1 == n_step {
                break;
            }
            match replay.later_row(cur, stride) {
                Some(next) => cur = next,
                None => break,
            }
        }
        let last = replay.get(cur).ok_or_else(|| Error::internal(format!("replay row {cur} is not written")))?;
        next_obs.extend_from_slice(last.next_obs);
        debug_assert_eq!(last.next_obs.len(), o);
        reward.push(ret as f32);
        terminated.push(f32::from(u8::from(ended)));
        discount.push(disc as f32);
    }
    // w_i = (N P(i))^-beta, normalised by the batch's largest.
    if probs.is_empty() {
        weight.resize(size, 1.0);
    } else {
        let n = replay.len() as f64;
        let raw: Vec<f64> = probs.iter().map(|p| (n * p).powf(-beta)).collect();
        let max = raw.iter().copied().fold(0.0, f64::max);
        weight.extend(raw.iter().map(|w| (w / max) as f32));
    }
    Ok(())
}

/// A DQN-family agent: online and target Q-networks, the optimiser, the update count.
pub struct DqnAgent {
    shape: QShape,
    cfg: AgentConfig,
    device: Device,
    plain: Device,
    q: QNet,
    /// `q.valid()`, refreshed after each step, for acting and Double DQN's argmax.
    q_infer: QNet,
    q_target: QNet,
    optim: ModuleOptimizer,
    updates: u64,
}

impl std::fmt::Debug for DqnAgent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DqnAgent").field("shape", &self.shape).field("updates", &self.updates).finish_non_exhaustive()
    }
}

/// Epsilon-greedy exploration: each row's greedy action or, with probability `epsilon`, one of
/// the `n_actions` drawn uniformly (the draws in row order, from `rng` alone).
pub fn epsilon_greedy(greedy: &[usize], epsilon: f64, n_actions: usize, rng: &mut impl Rng) -> Vec<usize> {
    greedy.iter().map(|&g| if rng.random_bool(epsilon) { rng.random_range(0..n_actions) } else { g }).collect()
}

/// Index of the largest of each row of `values` (`[rows * width]`), the first on ties.
pub fn argmax_rows(values: &[f32], width: usize) -> Vec<usize> {
    values
        .chunks(width)
        .map(|row| row.iter().enumerate().fold(0, |best, (i, v)| if *v > row[best] { i } else { best }))
        .collect()
}

/// The `dqn.meta` part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct DqnMeta {
    format_version: u32,
    shape: QShape,
    updates: u64,
}

impl DqnAgent {
    /// A fresh agent for observations of `obs_dim` values and `n_actions` discrete actions
    /// (the navigation task's `agent.dqn.actions`, the grid task's 8 moves), weights from
    /// `seed`. `cfg` must be valid.
    pub fn new(obs_dim: usize, n_actions: usize, cfg: &AgentConfig, seed: u64) -> Result<Self> {
        use crate::validate::Validate;
        cfg.validate().map_err(|e| Error::Usage(format!("invalid agent config: {e}")))?;
        if obs_dim == 0 || n_actions < 2 {
            return Err(Error::Usage("the agent needs at least one observation value and two actions".into()));
        }
        let d = &cfg.dqn;
        let shape = QShape { obs_dim, n_actions, hidden: d.hidden, dueling: d.dueling };
        let (device, plain) = devices(cfg.backend);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let q = QNet::new(&shape, cfg, &mut rng, &device);
        Ok(Self {
            shape,
            cfg: cfg.clone(),
            q_infer: q.valid(),
            q_target: q.valid(),
            q,
            device,
            plain,
            optim: adam(cfg),
            updates: 0,
        })
    }

    /// The network shape.
    pub fn shape(&self) -> &QShape {
        &self.shape
    }

    /// Updates done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Q-values of `n` observations, `[n * A]` row-major.
    pub fn q_values(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        self.q_of(&self.q_infer, obs, n)
    }

    fn q_of(&self, net: &QNet, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        if obs.len() != n * self.shape.obs_dim {
            return Err(Error::internal(format!(
                "{} observation values for {n} rows of {}",
                obs.len(),
                self.shape.obs_dim
            )));
        }
        if n == 0 {
            return Ok(Vec::new());
        }
        let _ftz = FlushToZero::enable();
        let x = Tensor::<2>::from_data(TensorData::new(obs.to_vec(), [n, self.shape.obs_dim]), &self.plain);
        host(net.forward(x, self.shape.dueling))
    }

    /// The greedy action index of each of `n` observations.
    pub fn greedy(&self, obs: &[f32], n: usize) -> Result<Vec<usize>> {
        let q = self.q_values(obs, n)?;
        if q.iter().any(|v| !v.is_finite()) {
            return Err(Error::Numerical("the Q-network's output is not finite (its weights hold NaN)".into()));
        }
        Ok(argmax_rows(&q, self.shape.n_actions))
    }

    /// The `[a_v, a_w]` pair of action `i` in the actor's units (the navigation task's table;
    /// `[0, 0]` past its end, which only a grid agent has).
    pub fn action_pair(&self, i: usize) -> [f32; 2] {
        self.cfg.dqn.actions.get(i).map_or([0.0; 2], |a| [a[0] as f32, a[1] as f32])
    }

    /// Greedy actions of `n` observations as `[n * 2]` pairs, as DDPG's actor gives them.
    pub fn act(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        Ok(self.greedy(obs, n)?.into_iter().flat_map(|i| self.action_pair(i)).collect())
    }

    /// Targets `y` of `batch` (step 1 of the module docs).
    pub fn targets(&self, batch: &DqnBatch) -> Result<Vec<f32>> {
        let a = self.shape.n_actions;
        let q_next = self.q_of(&self.q_target, &batch.next_obs, batch.len)?;
        let pick = if self.cfg.dqn.double {
            argmax_rows(&self.q_of(&self.q_infer, &batch.next_obs, batch.len)?, a)
        } else {
            argmax_rows(&q_next, a)
        };
        Ok((0..batch.len)
            .map(|i| batch.reward[i] + (1.0 - batch.terminated[i]) * batch.discount[i] * q_next[i * a + pick[i]])
            .collect())
    }

    fn check_batch(&self, b: &DqnBatch) -> Result<()> {
        let (n, o) = (b.len, self.shape.obs_dim);
        let ok = b.obs.len() == n * o
            && b.next_obs.len() == n * o
            && [b.action.len(), b.reward.len(), b.terminated.len(), b.discount.len(), b.weight.len()]
                .iter()
                .all(|&l| l == n)
            && b.action.iter().all(|&i| i < self.shape.n_actions);
        if ok { Ok(()) } else { Err(Error::internal(format!("a DQN batch of {n} rows has fields of other lengths"))) }
    }

    /// One update (see the module docs). Fails with [`Error::Numerical`] on a NaN or infinite
    /// loss, before stepping anything.
    pub fn update(&mut self, batch: &DqnBatch) -> Result<DqnStats> {
        self.check_batch(batch)?;
        let y = self.targets(batch)?;
        let _ftz = FlushToZero::enable();
        let (n, o, a) = (batch.len, self.shape.obs_dim, self.shape.n_actions);
        let obs = Tensor::<2>::from_data(TensorData::new(batch.obs.clone(), [n, o]), &self.device);
        let mut one_hot = vec![0.0f32; n * a];
        for (i, &k) in batch.action.iter().enumerate() {
            one_hot[i * a + k] = 1.0;
        }
        let mask = Tensor::<2>::from_data(TensorData::new(one_hot, [n, a]), &self.device);
        let q_sa = (self.q.forward(obs, self.shape.dueling) * mask).sum_dim(1); // [n, 1]
        let target = Tensor::<2>::from_data(TensorData::new(y, [n, 1]), &self.device);
        let delta = q_sa.clone() - target; // [n, 1]
        let per_row = if self.cfg.dqn.huber {
            // Huber with threshold 1: 0.5 d^2 inside, |d| - 0.5 outside.
            let abs = delta.clone().abs();
            let inside = abs.clone().clamp_max(1.0);
            inside.clone().powf_scalar(2.0).mul_scalar(0.5) + (abs - inside)
        } else {
            delta.clone().powf_scalar(2.0)
        };
        let w = Tensor::<2>::from_data(TensorData::new(batch.weight.clone(), [n, 1]), &self.device);
        let loss = (per_row * w).mean(); // [1]
        let loss_value: f32 = loss.clone().into_scalar();
        let mean_q = host(q_sa.inner())?.iter().sum::<f32>() / n.max(1) as f32;
        if !loss_value.is_finite() {
            return Err(Error::Numerical(format!(
                "DQN loss is {loss_value} at update {} (mean Q {mean_q}); lower agent.dqn.lr or check the \
                 rewards and observations for NaN or huge values",
                self.updates + 1
            )));
        }
        let td_abs = host(delta.inner())?.into_iter().map(f32::abs).collect();
        let grads = GradientsParams::from_grads(loss.backward(), &self.q);
        let q = self.q.clone();
        self.q = self.optim.step(self.cfg.dqn.lr, q, grads);
        self.updates += 1;
        match self.cfg.dqn.target_update {
            TargetUpdate::Hard => {
                if self.updates.is_multiple_of(self.cfg.dqn.target_update_interval) {
                    self.q_target = self.q.valid();
                }
            }
            TargetUpdate::Soft => {
                let t = self.q_target.clone();
                self.q_target = soft_update(t, &self.q, self.cfg.tau);
            }
        }
        self.q_infer = self.q.valid();
        Ok(DqnStats { loss: loss_value, mean_q, td_abs })
    }

    /// [`update`](Self::update), then the sampled rows' priorities set to
    /// `(|TD error| + priority_epsilon)^priority_alpha` when replay is prioritized: one
    /// training update as both trainers make it.
    pub fn learn(&mut self, batch: &DqnBatch, priorities: Option<&mut Priorities>) -> Result<DqnStats> {
        let stats = self.update(batch)?;
        if let Some(p) = priorities {
            let (alpha, eps) = (self.cfg.dqn.priority_alpha, self.cfg.dqn.priority_epsilon);
            for (&row, &td) in batch.rows.iter().zip(&stats.td_abs) {
                p.set(row, (f64::from(td) + eps).powf(alpha));
            }
        }
        Ok(stats)
    }

    /// Checks that every weight is finite; [`Error::Numerical`] names the network that is not.
    pub fn check_finite(&self) -> Result<()> {
        check_finite(&self.q, "dqn.q")?;
        check_finite(&self.q_target, "dqn.q_target")
    }

    /// Test hook: makes every online weight NaN, as a diverged update would.
    #[cfg(test)]
    pub(crate) fn poison(&mut self) {
        use burn::module::Param;
        struct Nan;
        impl burn::module::ModuleMapper for Nan {
            fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
                let (id, w, mapper) = param.consume();
                Param::from_mapped_value(id, w.mul_scalar(f64::NAN), mapper)
            }
        }
        self.q = self.q.clone().map(&mut Nan);
        self.q_infer = self.q.valid();
    }

    /// Adds the agent's parts to `bundle`; refuses an agent whose weights are not all finite.
    pub fn save_parts(&self, bundle: &mut Bundle) -> Result<()> {
        self.check_finite()?;
        let meta = DqnMeta { format_version: DQN_FORMAT_VERSION, shape: self.shape, updates: self.updates };
        let meta =
            serde_json::to_vec_pretty(&meta).map_err(|e| Error::internal(format!("cannot serialise dqn.meta: {e}")))?;
        bundle.insert("dqn.meta", meta);
        bundle.insert("dqn.q", module_bytes(&self.q, "dqn.q")?);
        bundle.insert("dqn.q_target", module_bytes(&self.q_target, "dqn.q_target")?);
        let bytes =
            self.optim.into_bytes().map_err(|e| Error::internal(format!("cannot serialise `dqn.optim`: {e}")))?;
        let bytes = canonical_pack(bytes).map_err(|e| Error::internal(format!("cannot serialise `dqn.optim`: {e}")))?;
        bundle.insert("dqn.optim", bytes);
        Ok(())
    }

    /// Rebuilds an agent from the parts in `bundle` for observations of `obs_dim` values and
    /// `cfg` (whose shape must match the checkpoint's); `origin` names the file in errors.
    pub fn load_parts(
        obs_dim: usize,
        n_actions: usize,
        cfg: &AgentConfig,
        bundle: &Bundle,
        origin: &Path,
    ) -> Result<Self> {
        let bad = |msg: String| Error::checkpoint(origin, msg);
        let meta_bytes = bundle.require("dqn.meta", origin)?;
        if let Some(v) = crate::io::json_u64(meta_bytes, "format_version")
            && v != u64::from(DQN_FORMAT_VERSION)
        {
            return Err(bad(crate::io::version_problem("DQN format", v, DQN_FORMAT_VERSION)));
        }
        let meta: DqnMeta =
            serde_json::from_slice(meta_bytes).map_err(|e| bad(format!("part `dqn.meta` is not valid: {e}")))?;
        let mut agent = DqnAgent::new(obs_dim, n_actions, cfg, 0)?;
        if meta.shape != agent.shape {
            let (s, c) = (&meta.shape, &agent.shape);
            return Err(bad(format!(
                "the checkpoint's Q-network (obs_dim {}, {} actions, hidden {:?}, dueling {}) differs from the \
                 configured one (obs_dim {}, {} actions, hidden {:?}, dueling {}): use the config and lidar beams \
                 it was trained with",
                s.obs_dim, s.n_actions, s.hidden, s.dueling, c.obs_dim, c.n_actions, c.hidden, c.dueling
            )));
        }
        agent.q = load_module(agent.q, bundle, "dqn.q", origin)?;
        agent.q_target = load_module(agent.q_target, bundle, "dqn.q_target", origin)?;
        agent.q_infer = agent.q.valid();
        let bytes = bundle.require("dqn.optim", origin)?;
        agent.optim = agent
            .optim
            .from_bytes(Bytes::from_bytes_vec(bytes.to_vec()))
            .map_err(|e| bad(format!("part `dqn.optim`: {e}")))?;
        agent.updates = meta.updates;
        Ok(agent)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::config::DqnConfig;
    use crate::rl::ddpg::test_util::params;
    use crate::rl::replay::Transition;

    const OBS: usize = 5;

    fn cfg(dqn: DqnConfig) -> AgentConfig {
        AgentConfig { algorithm: crate::rl::config::Algorithm::Dqn, dqn, ..AgentConfig::default() }
    }

    fn snapshot(a: &DqnAgent) -> [Vec<f32>; 2] {
        [params(&a.q), params(&a.q_target)]
    }

    /// A buffer of 3 environments x 6 steps: reward = 10 * env + step, env 1 terminates at
    /// step 2, env 2 is truncated at step 3.
    fn buffer() -> ReplayBuffer {
        let mut r = ReplayBuffer::new(64, OBS, 1).unwrap();
        for step in 0..6 {
            for env in 0..3 {
                let obs = [env as f32, step as f32, 0.0, 0.0, 0.0];
                let next = [env as f32, step as f32 + 1.0, 0.0, 0.0, 0.0];
                r.push(&Transition {
                    obs: &obs,
                    action: &[(step % 7) as f32],
                    reward: (10 * env + step) as f32,
                    next_obs: &next,
                    terminated: env == 1 && step == 2,
                    truncated: env == 2 && step == 3,
                })
                .unwrap();
            }
        }
        r
    }

    #[test]
    fn n_step_returns_follow_one_environment_and_stop_at_episode_ends() {
        let r = buffer();
        let mut b = DqnBatch::default();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        sample_batch(&r, None, &mut rng, 200, 3, 0.5, 3, 0.0, &mut b).unwrap();
        for i in 0..b.len {
            let (env, step) = (b.obs[i * OBS] as usize, b.obs[i * OBS + 1] as usize);
            let mut want = 0.0;
            let mut k = 0;
            let mut term = false;
            for s in step..(step + 3).min(6) {
                want += 0.5f64.powi(k) * (10 * env + s) as f64;
                k += 1;
                if env == 1 && s == 2 {
                    term = true;
                    break;
                }
                if env == 2 && s == 3 {
                    break;
                }
            }
            assert_eq!(b.reward[i], want as f32, "env {env} step {step}");
            assert_eq!(b.discount[i], 0.5f32.powi(k), "env {env} step {step}");
            assert_eq!(b.terminated[i], f32::from(u8::from(term)));
            assert_eq!(b.next_obs[i * OBS + 1] as usize, step + k as usize, "env {env} step {step}");
            assert_eq!(b.next_obs[i * OBS] as usize, env);
            assert_eq!(b.weight[i], 1.0);
        }
    }

    #[test]
    fn targets_follow_the_double_and_plain_rules() {
        for double in [false, true] {
            let a = DqnAgent::new(OBS, 7, &cfg(DqnConfig { double, ..DqnConfig::default() }), 3).unwrap();
            let mut b = DqnBatch::default();
            sample_batch(&buffer(), None, &mut ChaCha8Rng::seed_from_u64(2), 16, 1, 0.9, 3, 0.0, &mut b).unwrap();
            let y = a.targets(&b).unwrap();
            let qt = a.q_of(&a.q_target, &b.next_obs, b.len).unwrap();
            let qo = a.q_of(&a.q_infer, &b.next_obs, b.len).unwrap();
            let na = a.shape.n_actions;
            for i in 0..b.len {
                let pick = if double { &qo } else { &qt };
                let k = argmax_rows(&pick[i * na..(i + 1) * na], na)[0];
                let want = b.reward[i] + (1.0 - b.terminated[i]) * b.discount[i] * qt[i * na + k];
                assert_eq!(y[i], want);
            }
        }
    }

    #[test]
    fn dueling_values_are_value_plus_centred_advantage() {
        let a = DqnAgent::new(OBS, 7, &cfg(DqnConfig { dueling: true, ..DqnConfig::default() }), 4).unwrap();
        let obs: Vec<f32> = (0..3 * OBS).map(|i| (i as f32 * 0.37).sin()).collect();
        let q = a.q_values(&obs, 3).unwrap();
        let n = a.shape.n_actions;
        // The raw head's outputs, read through the network without the dueling combination.
        let x = Tensor::<2>::from_data(TensorData::new(obs.clone(), [3, OBS]), &a.plain);
        let raw = host(a.q_infer.forward(x, false)).unwrap();
        for r in 0..3 {
            let row = &raw[r * (n + 1)..(r + 1) * (n + 1)];
            let mean = row[1..].iter().sum::<f32>() / n as f32;
            for k in 0..n {
                let want = row[0] + row[1 + k] - mean;
                assert!((q[r * n + k] - want).abs() < 1e-5, "{} vs {want}", q[r * n + k]);
            }
        }
    }

    #[test]
    fn updates_learn_and_hard_targets_copy_on_schedule() {
        let dqn = DqnConfig { target_update_interval: 3, ..DqnConfig::default() };
        let mut a = DqnAgent::new(OBS, 7, &cfg(dqn), 5).unwrap();
        let r = buffer();
        let mut b = DqnBatch::default();
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let [q0, t0] = snapshot(&a);
        for k in 1..=3 {
            sample_batch(&r, None, &mut rng, 32, 1, 0.9, 3, 0.0, &mut b).unwrap();
            let s = a.update(&b).unwrap();
            assert!(s.loss.is_finite() && s.td_abs.len() == 32);
            let [q, t] = snapshot(&a);
            assert_ne!(q, q0, "update {k} did not change the online network");
            if k < 3 {
                assert_eq!(t, t0, "update {k} moved the hard target early");
            } else {
                assert_eq!(t, q, "the third update did not copy the target");
            }
        }
        // Soft targets move every update, by tau.
        let dqn = DqnConfig { target_update: TargetUpdate::Soft, ..DqnConfig::default() };
        let mut s = DqnAgent::new(OBS, 7, &AgentConfig { tau: 0.5, ..cfg(dqn) }, 5).unwrap();
        let [_, t0] = snapshot(&s);
        s.update(&b).unwrap();
        let [q1, t1] = snapshot(&s);
        for ((t0, t1), q1) in t0.iter().zip(&t1).zip(&q1) {
            assert!((t1 - (0.5 * t0 + 0.5 * q1)).abs() < 1e-6);
        }
    }

    #[test]
    fn a_reload_gives_a_bit_identical_next_update_and_other_shapes_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let c = cfg(DqnConfig { dueling: true, double: true, ..DqnConfig::default() });
        let mut a = DqnAgent::new(OBS, 7, &c, 7).unwrap();
        let r = buffer();
        let mut b = DqnBatch::default();
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for _ in 0..3 {
            sample_batch(&r, None, &mut rng, 16, 2, 0.9, 3, 0.0, &mut b).unwrap();
            a.update(&b).unwrap();
        }
        let mut bundle = Bundle::new();
        a.save_parts(&mut bundle).unwrap();
        let path = dir.path().join("dqn.bin");
        bundle.write(&path).unwrap();
        let read = Bundle::read(&path).unwrap();
        let mut back = DqnAgent::load_parts(OBS, 7, &c, &read, &path).unwrap();
        assert_eq!(snapshot(&a), snapshot(&back));
        sample_batch(&r, None, &mut rng, 16, 2, 0.9, 3, 0.0, &mut b).unwrap();
        assert_eq!(a.update(&b).unwrap(), back.update(&b).unwrap());
        assert_eq!(snapshot(&a), snapshot(&back));
        // Another shape, another file kind.
        let plain = cfg(DqnConfig::default());
        let e = DqnAgent::load_parts(OBS, 7, &plain, &read, &path).unwrap_err().to_string();
        assert!(e.contains("dqn.bin") && e.contains("dueling true") && e.contains("dueling false"), "{e}");
        let mut ddpg = Bundle::new();
        crate::rl::Agent::new(OBS, &AgentConfig::default(), 1).unwrap().save_parts(&mut ddpg).unwrap();
        let e = DqnAgent::load_parts(OBS, 7, &c, &ddpg, &path).unwrap_err().to_string();
        assert!(e.contains("`dqn.meta` is missing"), "{e}");
        // A poisoned agent is never saved.
        a.poison();
        assert!(matches!(a.save_parts(&mut Bundle::new()), Err(Error::Numerical(_))));
        assert!(matches!(a.greedy(&[0.0; OBS], 1), Err(Error::Numerical(_))));
    }

    #[test]
    fn prioritized_weights_favour_rare_rows_and_nan_is_refused() {
        let r = buffer();
        let mut p = Priorities::new(r.capacity());
        for row in 0..r.len() {
            p.set(row, if row == 4 { 9.0 } else { 1.0 });
        }
        let mut b = DqnBatch::default();
        sample_batch(&r, Some(&p), &mut ChaCha8Rng::seed_from_u64(9), 26, 1, 0.9, 3, 1.0, &mut b).unwrap();
        let hot: Vec<usize> = (0..b.len).filter(|&i| b.rows[i] == 4).collect();
        assert!(hot.len() >= 8, "row 4 holds a third of the mass: {:?}", b.rows);
        let cold = (0..b.len).find(|&i| b.rows[i] != 4).unwrap();
        assert_eq!(b.weight[cold], 1.0);
        assert!((b.weight[hot[0]] - 1.0 / 9.0).abs() < 1e-6, "{}", b.weight[hot[0]]);
        let mut a = DqnAgent::new(OBS, 7, &cfg(DqnConfig::default()), 1).unwrap();
        b.reward[0] = f32::NAN;
        let before = snapshot(&a);
        assert!(matches!(a.update(&b), Err(Error::Numerical(_))));
        assert_eq!(snapshot(&a), before);
    }
}
