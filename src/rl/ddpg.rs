//! The DDPG learner (paper eqs. 3-9), written so that TD3 is a configuration of it.
//!
//! One [`Agent::update`] on a mini-batch of `M` transitions:
//!
//! 1. Critic target (eq. 3), from the target networks without gradients:
//!    `y = r + gamma * (1 - terminated) * min_i Q'_i(s', mu'(s') + eps)`, with one critic (DDPG)
//!    the min is `Q'` itself and `eps = 0`; TD3 uses two critics and
//!    `eps = clip(N(0, target_noise), +-target_noise_clip)` (the sum then clipped to [-1, 1]).
//!    Only `terminated` zeroes the future: a transition cut by the step limit bootstraps.
//! 2. Critic step (eq. 4): loss `sum_i mean_M (Q_i(s, a) - y)^2`, Adam on the critics only.
//! 3. Every `policy_delay` updates (every update for DDPG), actor step (eqs. 5-7): loss
//!    `-mean_M Q_1(s, mu(s))` through the just-updated first critic, Adam on the actor only;
//!    then the soft target updates (eqs. 8-9) `w' <- (1 - tau) w' + tau w` for actor and critics.
//!    [`Agent::update_imitating`] adds to that loss `weight * mean_G |mu(s_g) - a_g|^2` over a
//!    second batch `G` of states and the actions to imitate there (the training shield's
//!    replacements, `train.shield.imitation`); the critic never sees that batch.
//!
//! Both optimisers are Adam with coupled L2 regularisation (`grad + l2 * w`, biases included)
//! and per-tensor gradient clipping to an L2 norm of `grad_threshold`. Burn applies them in the
//! order clip, then L2, then Adam. A NaN or infinite loss stops the update with
//! [`Error::Numerical`] before the affected networks are stepped.
//!
//! Every learner call computes with subnormal results flushed to zero (`FlushToZero`, in
//! `rl/flush.rs`): the L2 decay of the weights around dead ReLU units otherwise fills the critic
//! with subnormal numbers, which doubled the update time on x86.

use burn::grad_clipping::GradientClippingConfig;
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::container::TensorContainer;
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::error::{Error, Result};
use crate::rl::config::{AgentConfig, BackendKind};
use crate::rl::flush::FlushToZero;
use crate::rl::networks::{ACTION_DIM, Actor, Critic, NetworkShape};
use crate::rl::replay::Batch;

/// ChaCha stream of the TD3 target-smoothing noise (stream 0 initialises the networks).
const TARGET_NOISE_STREAM: u64 = 1;

/// What one update measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// Critic loss (eq. 4): the mean squared TD error, summed over the critics.
    pub critic_loss: f32,
    /// Actor loss `-mean Q(s, mu(s))` (plus any imitation term), or `None` on an update where
    /// the actor was delayed.
    pub actor_loss: Option<f32>,
    /// Mean of the first critic's `Q(s, a)` over the batch, before its step.
    pub mean_q: f32,
}

/// The plain and autodiff devices of a backend: `(autodiff, plain)`.
pub fn devices(kind: BackendKind) -> (Device, Device) {
    let plain = match kind {
        BackendKind::Flex => Device::flex(),
        #[allow(deprecated)] // ndarray is deprecated by Burn 0.22 but was asked for.
        BackendKind::Ndarray => Device::ndarray(),
    };
    (plain.clone().autodiff(), plain)
}

/// Adam as MATLAB configures it for the paper: betas, epsilon, coupled L2, per-tensor clipping.
pub(crate) fn adam(cfg: &AgentConfig) -> ModuleOptimizer {
    // `init()`, not `build()`: `build()` silently drops the gradient clipping.
    AdamConfig::new()
        .with_beta_1(cfg.adam_beta1 as f32)
        .with_beta_2(cfg.adam_beta2 as f32)
        .with_epsilon(cfg.adam_epsilon as f32)
        .with_weight_decay((cfg.l2 > 0.0).then(|| WeightDecayConfig::new(cfg.l2 as f32)))
        .with_grad_clipping(Some(GradientClippingConfig::Norm(cfg.grad_threshold as f32)))
        .init()
}

/// Copies a tensor back to the host.
pub(crate) fn host<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>> {
    host_values(t)
}

/// A tensor's values on the host, row-major (for export and tests).
pub fn host_values<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>> {
    t.into_data().try_to_vec::<f32>().map_err(|e| Error::Numerical(format!("reading a tensor back failed: {e:?}")))
}

/// A DDPG (or TD3) agent: online and target networks, their optimisers, and the update count.
pub struct Agent {
    pub(super) shape: NetworkShape,
    pub(super) cfg: AgentConfig,
    /// Autodiff device (online networks, losses).
    pub(super) device: Device,
    /// Plain device (targets, inference).
    pub(super) plain: Device,
    pub(super) actor: Actor,
    /// `actor.valid()`, refreshed after each actor step, for [`Agent::act`].
    pub(super) actor_infer: Actor,
    pub(super) actor_target: Actor,
    pub(super) critics: Vec<Critic>,
    pub(super) critic_targets: Vec<Critic>,
    pub(super) actor_optim: ModuleOptimizer,
    pub(super) critic_optim: ModuleOptimizer,
    /// Updates done so far (critic steps).
    pub(super) updates: u64,
    /// Draws the TD3 target smoothing noise; untouched while `target_noise = 0`.
    pub(super) target_rng: ChaCha8Rng,
}

impl std::fmt::Debug for Agent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Agent")
            .field("shape", &self.shape)
            .field("backend", &self.cfg.backend)
            .field("n_critics", &self.critics.len())
            .field("updates", &self.updates)
            .finish_non_exhaustive()
    }
}

impl Agent {
    /// A fresh agent for observations of `obs_dim` values, networks initialised from `seed`
    /// (same seed, same weights, whatever else the process does). `cfg` must be valid.
    pub fn new(obs_dim: usize, cfg: &AgentConfig, seed: u64) -> Result<Self> {
        use crate::validate::Validate;
        cfg.validate().map_err(|e| Error::Usage(format!("invalid agent config: {e}")))?;
        if obs_dim == 0 {
            return Err(Error::Usage("the agent needs at least one observation value".into()));
        }
        let shape = NetworkShape {
            obs_dim,
            action_dim: ACTION_DIM,
            actor_hidden: cfg.actor_hidden,
            critic_hidden: cfg.critic_hidden,
        };
        let (device, plain) = devices(cfg.backend);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let actor = Actor::new(&shape, cfg.init, &mut rng, &device);
        let critics: Vec<Critic> =
            (0..cfg.n_critics).map(|_| Critic::new(&shape, cfg.init, &mut rng, &device)).collect();
        let mut target_rng = ChaCha8Rng::seed_from_u64(seed);
        target_rng.set_stream(TARGET_NOISE_STREAM);
        Ok(Self {
            shape,
            cfg: cfg.clone(),
            actor_infer: actor.valid(),
            actor_target: actor.valid(),
            critic_targets: critics.valid(),
            actor,
            critics,
            device,
            plain,
            actor_optim: adam(cfg),
            critic_optim: adam(cfg),
            updates: 0,
            target_rng,
        })
    }

    /// The network shapes.
    pub fn shape(&self) -> &NetworkShape {
        &self.shape
    }

    /// The configuration the agent was built with.
    pub fn config(&self) -> &AgentConfig {
        &self.cfg
    }

    /// Updates (critic steps) done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The online actor (autodiff device).
    pub fn actor(&self) -> &Actor {
        &self.actor
    }

    /// The online critics (autodiff device); one for DDPG.
    pub fn critics(&self) -> &[Critic] {
        &self.critics
    }

    /// The target actor (plain device).
    pub fn actor_target(&self) -> &Actor {
        &self.actor_target
    }

    /// The target critics (plain device).
    pub fn critic_targets(&self) -> &[Critic] {
        &self.critic_targets
    }

    /// Deterministic actions for `n` observations stored row-major in `obs`
    /// (`n * obs_dim` values): `n * 2` values in [-1, 1], row-major. No noise, no gradients.
    pub fn act(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        let o = self.shape.obs_dim;
        if obs.len() != n * o {
            return Err(Error::internal(format!("act: {} observation values for {n} observations of {o}", obs.len())));
        }
        if n == 0 {
            return Ok(Vec::new());
        }
        let x = Tensor::<2>::from_data(TensorData::new(obs.to_vec(), [n, o]), &self.plain);
        host(self.actor_infer.forward(x)) // [n, 2]
    }

    /// The value of `n` observation-action pairs (row-major, `n * obs_dim` and `n * 2` values)
    /// by the target critics, the smallest over them as in the TD target: the agent's own
    /// judgement of an action, for an ensemble that picks among proposals
    /// ([`crate::rl::ensemble::Combine::Critic`]). The targets, not the online critics, because
    /// they live on the plain device and move slowly.
    pub fn value(&self, obs: &[f32], actions: &[f32], n: usize) -> Result<Vec<f32>> {
        let o = self.shape.obs_dim;
        if obs.len() != n * o || actions.len() != n * ACTION_DIM {
            return Err(Error::internal(format!(
                "value: {} observation and {} action values for {n} pairs of {o} and {ACTION_DIM}",
                obs.len(),
                actions.len()
            )));
        }
        if n == 0 {
            return Ok(Vec::new());
        }
        let x = Tensor::<2>::from_data(TensorData::new(obs.to_vec(), [n, o]), &self.plain);
        let a = Tensor::<2>::from_data(TensorData::new(actions.to_vec(), [n, ACTION_DIM]), &self.plain);
        let mut q = self.critic_targets[0].forward(x.clone(), a.clone()); // [n, 1]
        for target in &self.critic_targets[1..] {
            q = q.min_pair(target.forward(x.clone(), a.clone()));
        }
        host(q)
    }

    /// One DDPG/TD3 update on `batch` (see the module docs). On `Err` the networks that were
    /// not yet stepped are unchanged; the run should stop.
    pub fn update(&mut self, batch: &Batch) -> Result<UpdateStats> {
        self.update_imitating(batch, None)
    }

    /// [`update`](Self::update), with the actor also pulled toward `guide`'s actions on
    /// `guide`'s states with `weight` (step 3 of the module docs); `None` is `update`.
    pub fn update_imitating(&mut self, batch: &Batch, guide: Option<(&Batch, f32)>) -> Result<UpdateStats> {
        let _ftz = FlushToZero::enable();
        let (critic_loss, mean_q) = self.critic_step(batch)?;
        let actor_loss = if self.updates.is_multiple_of(self.cfg.policy_delay as u64) {
            let loss = self.actor_step_imitating(batch, guide)?;
            self.soft_update_targets();
            Some(loss)
        } else {
            None
        };
        Ok(UpdateStats { critic_loss, actor_loss, mean_q })
    }

    /// Checks a batch's field lengths against the network shape.
    fn check_batch(&self, batch: &Batch) -> Result<()> {
        let (n, o, a) = (batch.len, self.shape.obs_dim, self.shape.action_dim);
        let ok = n > 0
            && batch.obs.len() == n * o
            && batch.next_obs.len() == n * o
            && batch.action.len() == n * a
            && batch.reward.len() == n
            && batch.terminated.len() == n;
        if ok {
            Ok(())
        } else {
            Err(Error::internal(format!(
                "batch of {n} with obs {} / next_obs {} / action {} / reward {} / terminated {} \
                 values does not fit obs_dim {o} and action_dim {a}",
                batch.obs.len(),
                batch.next_obs.len(),
                batch.action.len(),
                batch.reward.len(),
                batch.terminated.len()
            )))
        }
    }

    /// The critic targets `y` of eq. 3 for `batch`, `[len, 1]` on the plain device.
    fn td_target(&mut self, batch: &Batch) -> Tensor<2> {
        let (n, o) = (batch.len, self.shape.obs_dim);
        let next_obs = Tensor::<2>::from_data(TensorData::new(batch.next_obs.clone(), [n, o]), &self.plain);
        let mut next_action = self.actor_target.forward(next_obs.clone()); // [n, 2]
        if self.cfg.target_noise > 0.0 {
            let clip = self.cfg.target_noise_clip as f32;
            let std = self.cfg.target_noise as f32;
            let eps: Vec<f32> = (0..n * ACTION_DIM)
                .map(|_| (std * self.target_rng.sample::<f32, _>(StandardNormal)).clamp(-clip, clip))
                .collect();
            let eps = Tensor::<2>::from_data(TensorData::new(eps, [n, ACTION_DIM]), &self.plain);
            next_action = (next_action + eps).clamp(-1.0, 1.0);
        }
        let mut q_next = self.critic_targets[0].forward(next_obs.clone(), next_action.clone()); // [n, 1]
        for target in &self.critic_targets[1..] {
            q_next = q_next.min_pair(target.forward(next_obs.clone(), next_action.clone()));
        }
        let reward = Tensor::<2>::from_data(TensorData::new(batch.reward.clone(), [n, 1]), &self.plain);
        let not_done: Vec<f32> = batch.terminated.iter().map(|t| 1.0 - t).collect();
        let not_done = Tensor::<2>::from_data(TensorData::new(not_done, [n, 1]), &self.plain);
        reward + not_done * q_next.mul_scalar(self.cfg.gamma) // [n, 1]
    }

    /// The critic targets of eq. 3 for `batch`, one per transition, read back to the host.
    /// Draws target noise (and so advances the agent's RNG) when TD3 smoothing is on.
    pub fn targets(&mut self, batch: &Batch) -> Result<Vec<f32>> {
        let _ftz = FlushToZero::enable();
        self.check_batch(batch)?;
        let y = self.td_target(batch);
        host(y)
    }

    /// Step 1-2 of the update: one Adam step on the critics toward eq. 3's targets. Returns
    /// the critic loss and the first critic's mean `Q(s, a)`. Counts as an update.
    pub fn critic_step(&mut self, batch: &Batch) -> Result<(f32, f32)> {
        let _ftz = FlushToZero::enable();
        self.check_batch(batch)?;
        let (n, o, a) = (batch.len, self.shape.obs_dim, self.shape.action_dim);
        let y = self.td_target(batch).autodiff(); // [n, 1], a constant for the graph
        let obs = Tensor::<2>::from_data(TensorData::new(batch.obs.clone(), [n, o]), &self.device);
        let action = Tensor::<2>::from_data(TensorData::new(batch.action.clone(), [n, a]), &self.device);
        let mut loss: Option<Tensor<1>> = None;
        let mut mean_q: Option<Tensor<1>> = None;
        for critic in &self.critics {
            let q = critic.forward(obs.clone(), action.clone()); // [n, 1]
            if mean_q.is_none() {
                mean_q = Some(q.clone().detach().mean());
            }
            let l = (q - y.clone()).square().mean(); // [1]
            loss = Some(match loss {
                Some(sum) => sum + l,
                None => l,
            });
        }
        let (Some(loss), Some(mean_q)) = (loss, mean_q) else {
            return Err(Error::internal("the agent has no critic"));
        };
        let loss_value: f32 = loss.clone().into_scalar();
        let mean_q: f32 = mean_q.into_scalar();
        if !loss_value.is_finite() {
            return Err(Error::Numerical(format!(
                "critic loss is {loss_value} at update {} (mean Q {mean_q}); lower agent.critic_lr \
                 or check the rewards and observations for NaN or huge values",
                self.updates + 1
            )));
        }
        let grads = GradientsParams::from_grads(loss.backward(), &self.critics);
        let critics = std::mem::take(&mut self.critics);
        self.critics = self.critic_optim.step(self.cfg.critic_lr, critics, grads);
        self.updates += 1;
        Ok((loss_value, mean_q))
    }

    /// Step 3 of the update: one Adam step on the actor along `-mean Q_1(s, mu(s))`; the
    /// critic is read, not stepped. Returns the actor loss. Does not touch the targets.
    pub fn actor_step(&mut self, batch: &Batch) -> Result<f32> {
        self.actor_step_imitating(batch, None)
    }

    /// [`actor_step`](Self::actor_step) with `weight` times the mean squared distance from
    /// `mu(s)` to `guide`'s actions on `guide`'s states added to the loss.
    pub fn actor_step_imitating(&mut self, batch: &Batch, guide: Option<(&Batch, f32)>) -> Result<f32> {
        let _ftz = FlushToZero::enable();
        self.check_batch(batch)?;
        let (n, o) = (batch.len, self.shape.obs_dim);
        let obs = Tensor::<2>::from_data(TensorData::new(batch.obs.clone(), [n, o]), &self.device);
        // A frozen clone of the critic: gradients flow through it to the actor without being
        // computed for its weights (`no_grad` is permanent, hence the clone).
        let critic = self.critics[0].clone().no_grad();
        let q = critic.forward(obs.clone(), self.actor.forward(obs)); // [n, 1]
        let mut loss = q.mean().neg(); // [1]
        if let Some((g, weight)) = guide {
            self.check_batch(g)?;
            let m = g.len;
            let g_obs = Tensor::<2>::from_data(TensorData::new(g.obs.clone(), [m, o]), &self.device);
            let target = Tensor::<2>::from_data(TensorData::new(g.action.clone(), [m, ACTION_DIM]), &self.device);
            let gap = (self.actor.forward(g_obs) - target).square().sum_dim(1).mean(); // [1]
            loss = loss + gap.mul_scalar(weight);
        }
        let loss_value: f32 = loss.clone().into_scalar();
        if !loss_value.is_finite() {
            return Err(Error::Numerical(format!(
                "actor loss is {loss_value} at update {}; lower agent.actor_lr or agent.critic_lr",
                self.updates
            )));
        }
        let mut grads = loss.backward();
        let grads = GradientsParams::from_module(&mut grads, &self.actor);
        let actor = self.actor.clone();
        self.actor = self.actor_optim.step(self.cfg.actor_lr, actor, grads);
        self.actor_infer = self.actor.valid();
        Ok(loss_value)
    }

    /// Eqs. 8-9 for the actor and every critic: `w' <- (1 - tau) w' + tau w`.
    pub fn soft_update_targets(&mut self) {
        let _ftz = FlushToZero::enable();
        let tau = self.cfg.tau;
        let actor_target = self.actor_target.clone();
        self.actor_target = soft_update(actor_target, &self.actor, tau);
        let critic_targets = std::mem::take(&mut self.critic_targets);
        self.critic_targets = soft_update(critic_targets, &self.critics, tau);
    }
}

/// Polyak averaging of eqs. 8-9: every parameter of `target` becomes
/// `(1 - tau) * target + tau * online`, matched by parameter id (`valid()` copies keep the
/// ids). Parameters of `target` without a match in `online` are left unchanged.
pub fn soft_update<M: Module>(target: M, online: &M, tau: f64) -> M {
    struct Collect<'a> {
        tau: f64,
        scaled: &'a mut TensorContainer<ParamId>,
    }
    impl ModuleVisitor for Collect<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            self.scaled.register(param.id, param.val().inner().mul_scalar(self.tau));
        }
    }
    struct Blend {
        keep: f64,
        scaled: TensorContainer<ParamId>,
    }
    impl ModuleMapper for Blend {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            let (id, w_target, mapper) = param.consume();
            let blended = match self.scaled.remove::<Tensor<D>>(&id) {
                Some(tau_w) => w_target.mul_scalar(self.keep) + tau_w,
                None => w_target,
            };
            Param::from_mapped_value(id, blended, mapper)
        }
    }
    let mut scaled = TensorContainer::new();
    online.visit(&mut Collect { tau, scaled: &mut scaled });
    target.map(&mut Blend { keep: 1.0 - tau, scaled })
}

/// Helpers shared by the learner's and the checkpoint's tests.
#[cfg(test)]
pub(crate) mod test_util {
    use super::*;
    use burn::module::ModuleVisitor;

    /// Every float parameter of `m`, flattened in visiting order.
    pub fn params<M: Module>(m: &M) -> Vec<f32> {
        struct Flat(Vec<f32>);
        impl ModuleVisitor for Flat {
            fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
                self.0.extend(host(param.val()).unwrap());
            }
        }
        let mut f = Flat(Vec::new());
        m.visit(&mut f);
        f.0
    }

    /// A snapshot of all four network sets of an agent.
    pub fn snapshot(a: &Agent) -> [Vec<f32>; 4] {
        [params(&a.actor), params(&a.critics), params(&a.actor_target), params(&a.critic_targets)]
    }

    /// A random batch of `n` transitions (observations in [-1, 1], some terminated/truncated).
    pub fn random_batch(n: usize, obs_dim: usize, seed: u64) -> Batch {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut v = |k: usize| (0..k).map(|_| rng.random_range(-1.0f32..1.0)).collect::<Vec<_>>();
        let obs = v(n * obs_dim);
        let next_obs = v(n * obs_dim);
        let action = v(n * ACTION_DIM);
        let reward = v(n);
        let terminated = (0..n).map(|i| f32::from(u8::from(i.is_multiple_of(7)))).collect();
        let truncated = (0..n).map(|i| f32::from(u8::from(i % 7 == 3))).collect();
        Batch { len: n, obs, action, reward, next_obs, terminated, truncated }
    }
}

#[cfg(test)]
mod tests {
    use super::test_util::*;
    use super::*;
    use crate::rl::config::InitKind;
    use burn::nn::Linear;

    const OBS: usize = 11;

    fn agent(cfg: &AgentConfig, seed: u64) -> Agent {
        Agent::new(OBS, cfg, seed).unwrap()
    }

    #[test]
    fn critic_step_leaves_the_actor_alone_and_actor_step_the_critic() {
        let mut a = agent(&AgentConfig::default(), 1);
        let b = random_batch(32, OBS, 2);
        let [actor0, critic0, at0, ct0] = snapshot(&a);
        a.critic_step(&b).unwrap();
        let [actor1, critic1, at1, ct1] = snapshot(&a);
        assert_eq!(actor1, actor0, "critic step changed the actor");
        assert_ne!(critic1, critic0, "critic step did not change the critic");
        assert_eq!((&at1, &ct1), (&at0, &ct0), "critic step touched a target");
        a.actor_step(&b).unwrap();
        let [actor2, critic2, at2, ct2] = snapshot(&a);
        assert_ne!(actor2, actor1, "actor step did not change the actor");
        assert_eq!(critic2, critic1, "actor step changed the critic");
        assert_eq!((&at2, &ct2), (&at0, &ct0), "actor step touched a target");
    }

    #[test]
    fn every_update_changes_every_network() {
        // BURN-NOTES trap 1: gradients from a non-autodiff copy are silently empty.
        let mut a = agent(&AgentConfig::default(), 3);
        for k in 0..3 {
            let before = snapshot(&a);
            let stats = a.update(&random_batch(64, OBS, 10 + k)).unwrap();
            let after = snapshot(&a);
            for (i, (x, y)) in before.iter().zip(&after).enumerate() {
                assert_ne!(x, y, "update {k}: network set {i} unchanged");
            }
            assert!(stats.critic_loss.is_finite() && stats.actor_loss.is_some());
        }
        assert_eq!(a.updates(), 3);
    }

    #[test]
    fn td3_delays_the_actor_and_uses_two_critics() {
        let mut a = agent(&AgentConfig::default().td3(), 4);
        assert_eq!(a.critics().len(), 2);
        let b = random_batch(16, OBS, 5);
        let [actor0, _, at0, _] = snapshot(&a);
        assert_eq!(a.update(&b).unwrap().actor_loss, None);
        let [actor1, _, at1, _] = snapshot(&a);
        assert_eq!((&actor1, &at1), (&actor0, &at0), "delayed update moved the actor or its target");
        assert!(a.update(&b).unwrap().actor_loss.is_some());
        assert_ne!(snapshot(&a)[0], actor0);
        // Target smoothing draws noise: the same batch gives different targets twice.
        assert_ne!(a.targets(&b).unwrap(), a.targets(&b).unwrap());
    }

    #[test]
    fn soft_update_matches_eqs_8_and_9_on_known_tensors() {
        let device = Device::flex();
        let make = |w: [f32; 6], bias: [f32; 3], ids: Option<(ParamId, ParamId)>| {
            let (wid, bid) = ids.unwrap_or_else(|| (ParamId::new(), ParamId::new()));
            let w = Tensor::<2>::from_data(TensorData::new(w.to_vec(), [2, 3]), &device);
            let b = Tensor::<1>::from_data(TensorData::new(bias.to_vec(), [3]), &device);
            Linear { weight: Param::initialized(wid, w), bias: Some(Param::initialized(bid, b)) }
        };
        let online = make([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [-1.0, 0.0, 1.0], None);
        let ids = (online.weight.id, online.bias.as_ref().map(|b| b.id).unwrap());
        let target = make([10.0, 10.0, 10.0, 0.0, 0.0, 0.0], [2.0, 2.0, 2.0], Some(ids));
        let tau = 0.25f32;
        let out = params(&soft_update(target, &online, f64::from(tau)));
        let t = [10.0f32, 10.0, 10.0, 0.0, 0.0, 0.0, 2.0, 2.0, 2.0];
        let w = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0, -1.0, 0.0, 1.0];
        let expected: Vec<f32> = t.iter().zip(&w).map(|(t, w)| (1.0 - tau) * t + tau * w).collect();
        assert_eq!(out, expected);

        // The agent's own targets after an update: (1 - tau) w_t + tau w, w the stepped weights.
        let mut a = agent(&AgentConfig { tau: 0.1, ..AgentConfig::default() }, 6);
        let b = random_batch(16, OBS, 7);
        a.critic_step(&b).unwrap();
        a.actor_step(&b).unwrap();
        let [actor, critic, at0, ct0] = snapshot(&a);
        a.soft_update_targets();
        let [_, _, at1, ct1] = snapshot(&a);
        for (w, t0, t1) in [(&actor, &at0, &at1), (&critic, &ct0, &ct1)] {
            for ((w, t0), t1) in w.iter().zip(t0).zip(t1) {
                let e = 0.9 * t0 + 0.1 * w;
                assert!((e - t1).abs() <= 1e-6 * (1.0 + e.abs()), "{t1} vs {e}");
            }
        }
    }

    /// `x W + b` on the host, `W` stored `[d_in, d_out]` as Burn does.
    fn lin(x: &[f32], l: &Linear) -> Vec<f32> {
        let [d_in, d_out] = l.weight.val().dims();
        let w = host(l.weight.val()).unwrap();
        let b = host(l.bias.as_ref().unwrap().val()).unwrap();
        (0..d_out).map(|j| b[j] + (0..d_in).map(|i| x[i] * w[i * d_out + j]).sum::<f32>()).collect()
    }

    fn relu_v(v: Vec<f32>) -> Vec<f32> {
        v.into_iter().map(|x| x.max(0.0)).collect()
    }

    #[test]
    fn target_equals_eq_3_on_a_hand_made_batch() {
        let cfg = AgentConfig { gamma: 0.9, init: InitKind::Glorot, ..AgentConfig::default() };
        let mut a = agent(&cfg, 8);
        // Three transitions: plain, terminated, truncated (which must bootstrap).
        let mut b = random_batch(3, OBS, 9);
        b.reward = vec![1.0, -2.0, 0.5];
        b.terminated = vec![0.0, 1.0, 0.0];
        b.truncated = vec![0.0, 0.0, 1.0];
        let y = a.targets(&b).unwrap();
        for i in 0..3 {
            let s = &b.next_obs[i * OBS..(i + 1) * OBS];
            let at = &a.actor_target;
            let mu: Vec<f32> =
                lin(&relu_v(lin(&relu_v(lin(s, &at.fc1)), &at.fc2)), &at.out).into_iter().map(f32::tanh).collect();
            let c = &a.critic_targets[0];
            let hs = lin(&relu_v(lin(s, &c.state_fc1)), &c.state_fc2);
            let ha = lin(&mu, &c.action_fc);
            let joint: Vec<f32> = hs.iter().zip(&ha).map(|(x, y)| (x + y).max(0.0)).collect();
            let q = lin(&joint, &c.out)[0];
            let expected = b.reward[i] + 0.9 * (1.0 - b.terminated[i]) * q;
            assert!((y[i] - expected).abs() < 1e-5, "row {i}: {} vs {expected}", y[i]);
        }
        assert_eq!(y[1], -2.0, "a terminated transition has no future value");
    }

    /// Regression: weights into and out of a dead joint unit decayed geometrically under L2 and
    /// Adam into the subnormal range, which made every update twice as slow on x86.
    #[test]
    fn weights_around_a_dead_unit_never_turn_subnormal() {
        let mut a = agent(&AgentConfig::default(), 15);
        // Kill joint unit 0: its pre-activation s + a stays far below zero on any batch.
        let bias = &mut a.critics[0].state_fc2.bias;
        let mut b = host(bias.as_ref().unwrap().val()).unwrap();
        b[0] = -100.0;
        let (joint, device) = (b.len(), a.device.clone());
        *bias =
            bias.take().map(|p| p.map(|_| Tensor::<1>::from_data(TensorData::new(b, [joint]), &device).require_grad()));
        let batches: Vec<Batch> = (0..8).map(|k| random_batch(8, OBS, 40 + k)).collect();
        let subnormal = |a: &Agent| {
            [params(&a.critics[0]), params(&a.critic_targets[0])].concat().iter().filter(|w| w.is_subnormal()).count()
        };
        for k in 0..2_000 {
            a.update(&batches[k % batches.len()]).unwrap();
            assert_eq!(subnormal(&a), 0, "subnormal critic weights after update {k}");
        }
        // The decay did happen (in IEEE mode it passes through the subnormal range before 2,000
        // updates; flushed, it stalls near 1e-33, where Adam's first moment would be subnormal).
        let w = host(a.critics[0].state_fc2.weight.val()).unwrap();
        let into_dead_unit = (0..50).map(|row| w[row * 25].abs()).fold(0.0, f32::max);
        assert!(into_dead_unit < 1e-30, "weights into the dead unit did not decay: {into_dead_unit}");
    }

    #[test]
    fn nan_loss_is_a_numerical_error_and_steps_nothing() {
        let mut a = agent(&AgentConfig::default(), 11);
        let mut b = random_batch(8, OBS, 12);
        b.reward[3] = f32::NAN;
        let before = snapshot(&a);
        assert!(matches!(a.update(&b), Err(Error::Numerical(_))));
        assert_eq!(snapshot(&a), before);
        b.reward.pop();
        assert!(matches!(a.update(&b), Err(Error::Internal(_))), "a short batch is refused (a fault of the caller)");
    }

    #[test]
    fn act_is_batched_bounded_and_checked() {
        let a = agent(&AgentConfig::default(), 13);
        let b = random_batch(64, OBS, 14);
        for n in [1, 16, 64] {
            let act = a.act(&b.obs[..n * OBS], n).unwrap();
            assert_eq!(act.len(), 2 * n);
            assert!(act.iter().all(|v| (-1.0..=1.0).contains(v)));
        }
        // Row 0 alone equals row 0 of the batch.
        assert_eq!(a.act(&b.obs[..OBS], 1).unwrap()[..], a.act(&b.obs, 64).unwrap()[..2]);
        assert!(a.act(&b.obs[..OBS + 1], 1).is_err());
        assert!(a.act(&[], 0).unwrap().is_empty());
    }

    #[test]
    fn same_seed_same_run_on_both_backends() {
        for backend in [BackendKind::Flex, BackendKind::Ndarray] {
            let cfg = AgentConfig { backend, ..AgentConfig::default() };
            let (mut a, mut b) = (agent(&cfg, 21), agent(&cfg, 21));
            for k in 0..3 {
                let batch = random_batch(32, OBS, 30 + k);
                assert_eq!(a.update(&batch).unwrap(), b.update(&batch).unwrap());
            }
            assert_eq!(snapshot(&a), snapshot(&b), "{backend:?}");
            assert_ne!(snapshot(&a)[0], snapshot(&agent(&cfg, 22))[0], "another seed, other weights");
        }
    }
}
