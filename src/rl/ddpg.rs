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
//!
//! Both optimisers are Adam with coupled L2 regularisation (`grad + l2 * w`, biases included)
//! and per-tensor gradient clipping to an L2 norm of `grad_threshold`. Burn applies them in the
//! order clip, then L2, then Adam. A NaN or infinite loss stops the update with
//! [`Error::Numerical`] before the affected networks are stepped.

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
use crate::rl::networks::{ACTION_DIM, Actor, Critic, NetworkShape};
use crate::rl::replay::Batch;

/// ChaCha stream of the TD3 target-smoothing noise (stream 0 initialises the networks).
const TARGET_NOISE_STREAM: u64 = 1;

/// What one update measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats {
    /// Critic loss (eq. 4): the mean squared TD error, summed over the critics.
    pub critic_loss: f32,
    /// Actor loss `-mean Q(s, mu(s))`, or `None` on an update where the actor was delayed.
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
fn adam(cfg: &AgentConfig) -> ModuleOptimizer {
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
        use crate::config::Validate;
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
            return Err(Error::Usage(format!("act: {} observation values for {n} observations of {o}", obs.len())));
        }
        if n == 0 {
            return Ok(Vec::new());
        }
        let x = Tensor::<2>::from_data(TensorData::new(obs.to_vec(), [n, o]), &self.plain);
        host(self.actor_infer.forward(x)) // [n, 2]
    }

    /// One DDPG/TD3 update on `batch` (see the module docs). On `Err` the networks that were
    /// not yet stepped are unchanged; the run should stop.
    pub fn update(&mut self, batch: &Batch) -> Result<UpdateStats> {
        let (critic_loss, mean_q) = self.critic_step(batch)?;
        let actor_loss = if self.updates.is_multiple_of(self.cfg.policy_delay as u64) {
            let loss = self.actor_step(batch)?;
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
            Err(Error::Usage(format!(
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
        self.check_batch(batch)?;
        let y = self.td_target(batch);
        host(y)
    }

    /// Step 1-2 of the update: one Adam step on the critics toward eq. 3's targets. Returns
    /// the critic loss and the first critic's mean `Q(s, a)`. Counts as an update.
    pub fn critic_step(&mut self, batch: &Batch) -> Result<(f32, f32)> {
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
            return Err(Error::Usage("the agent has no critic".into()));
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
        self.check_batch(batch)?;
        let (n, o) = (batch.len, self.shape.obs_dim);
        let obs = Tensor::<2>::from_data(TensorData::new(batch.obs.clone(), [n, o]), &self.device);
        // A frozen clone of the critic: gradients flow through it to the actor without being
        // computed for its weights (`no_grad` is permanent, hence the clone).
        let critic = self.critics[0].clone().no_grad();
        let q = critic.forward(obs.clone(), self.actor.forward(obs)); // [n, 1]
        let loss = q.mean().neg(); // [1]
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
