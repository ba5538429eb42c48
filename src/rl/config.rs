//! `[agent]`: the DDPG learner's hyperparameters, exploration noise and backend.
//!
//! Defaults follow the paper (section IV-B) and the MATLAB `rlDDPGAgent` setup behind it. TD3
//! (Fujimoto et al. 2018) is a configuration of the same learner, as in Stable-Baselines3:
//! `n_critics = 2`, `policy_delay = 2`, `target_noise = 0.2`, `target_noise_clip = 0.5`. The
//! defaults (`1`, `1`, `0`, `0`) give plain DDPG.

use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::validate::{self, Validate};

/// Largest hidden layer width accepted (a guard against typos such as `5000`).
const MAX_HIDDEN: usize = 4096;
/// Largest mini-batch accepted.
const MAX_BATCH: usize = 65_536;
/// Largest replay buffer accepted, transitions (about 5.4 GB at 11 observations).
const MAX_BUFFER: usize = 50_000_000;
/// Largest policy delay accepted, critic updates per actor update.
const MAX_POLICY_DELAY: usize = 1000;

/// Which Burn CPU backend runs the networks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// Burn's `flex` backend (pure Rust, SIMD): about twice as fast as ndarray for the full
    /// update here (`benches/ddpg.rs`, figures in the `rl` module docs).
    Flex,
    /// Burn's `ndarray` backend (deprecated by Burn 0.22, kept because it was asked for).
    Ndarray,
}

/// How network weights are initialised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InitKind {
    /// PyTorch's (and Burn's) default for linear layers: weights and biases uniform in
    /// `+-1/sqrt(fan_in)`.
    Kaiming,
    /// MATLAB's default (`"glorot"`): weights uniform in `+-sqrt(6/(fan_in+fan_out))`, biases 0.
    Glorot,
}

/// Which exploration process perturbs the actor's action during training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseKind {
    /// Ornstein-Uhlenbeck process with MATLAB's `rlOrnsteinUhlenbeckActionNoise` semantics.
    Ou,
    /// Independent Gaussian samples (`rlGaussianActionNoise`).
    Gaussian,
}

/// `[agent.noise]`: exploration noise added to the actor's action (in action units, [-1, 1]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseConfig {
    /// `"ou"` (Ornstein-Uhlenbeck) or `"gaussian"`.
    pub kind: NoiseKind,
    /// Initial standard deviation, action units. MATLAB calls it "Variance" but multiplies the
    /// normal sample by it, so it acts as a standard deviation.
    pub std: f64,
    /// Relative decay of `std` per agent step, 1/step: `std <- max(std_min, std * (1 - d))`.
    pub std_decay: f64,
    /// Floor of the decayed standard deviation, action units (MATLAB `StandardDeviationMin`).
    pub std_min: f64,
    /// OU pull toward the mean, 1/s (MATLAB `MeanAttractionConstant`). Unused for Gaussian.
    pub mean_attraction: f64,
    /// OU sample time, seconds (MATLAB `SampleTime`). Unused for Gaussian.
    pub sample_time: f64,
    /// Mean of the noise process, action units (MATLAB `Mean`).
    pub mean: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            // The paper and the MATLAB example use OU noise.
            kind: NoiseKind::Ou,
            // Paper: "variance ... 0.1"; MATLAB applies it as a standard deviation.
            std: 0.1,
            // Paper: "variance decay rate of 1e-5".
            std_decay: 1e-5,
            // MATLAB's default floor is 0; at 1e-5 per step the std only halves after ~69k
            // steps, so a floor matters for long runs only.
            std_min: 0.0,
            // MATLAB's default MeanAttractionConstant.
            mean_attraction: 0.15,
            // The robot's control period (paper: 0.1 s).
            sample_time: 0.1,
            // Zero-mean exploration.
            mean: 0.0,
        }
    }
}

impl Validate for NoiseConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::non_negative("agent.noise.std", self.std)?;
        validate::in_range("agent.noise.std_decay", self.std_decay, 0.0, 1.0)?;
        validate::non_negative("agent.noise.std_min", self.std_min)?;
        if self.std_min > self.std {
            return Err(FieldError::new(
                "agent.noise.std_min",
                self.std_min,
                format!("must not exceed agent.noise.std = {}", self.std),
            ));
        }
        validate::non_negative("agent.noise.mean_attraction", self.mean_attraction)?;
        validate::positive("agent.noise.sample_time", self.sample_time)?;
        if self.kind == NoiseKind::Ou && self.mean_attraction * self.sample_time > 1.0 {
            return Err(FieldError::new(
                "agent.noise.mean_attraction",
                self.mean_attraction,
                "times agent.noise.sample_time must be at most 1, or the OU process overshoots \
                 its mean and oscillates",
            ));
        }
        validate::in_range("agent.noise.mean", self.mean, -1.0, 1.0)?;
        Ok(())
    }
}

/// Which learner trains the policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    /// DDPG, or TD3 by its knobs (continuous actions, the paper's learner).
    Ddpg,
    /// The DQN family (discrete actions, `[agent.dqn]`): DQN, Double, Dueling, D3QN, with
    /// prioritized replay and n-step returns as options.
    Dqn,
}

/// How a DQN's target network follows the online one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TargetUpdate {
    /// Copied every `target_update_interval` updates (Mnih et al. 2015).
    Hard,
    /// Polyak-averaged by `agent.tau` after every update.
    Soft,
}

/// `[agent.dqn]`: the DQN family's actions, networks and options. Used when
/// `agent.algorithm = "dqn"`; the shared keys of `[agent]` (backend, init, l2, grad_threshold,
/// Adam's betas and epsilon, batch_size, buffer_capacity, gamma, tau, warmup_steps) apply too.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    /// The discrete actions, each `[a_v, a_w]` in the actor's units ([-1, 1]: `a_v = -1` stands
    /// still, `1` is v_max; `a_w` is the share of w_max, left positive). 2 to 64 of them.
    pub actions: Vec<[f64; 2]>,
    /// Widths of the Q-network's two hidden layers, units.
    pub hidden: [usize; 2],
    /// Adam step size, dimensionless.
    pub lr: f64,
    /// Double DQN (van Hasselt et al. 2016): the online network picks the next action, the
    /// target network values it.
    pub double: bool,
    /// Dueling head (Wang et al. 2016): `Q = V + A - mean(A)`.
    pub dueling: bool,
    /// Steps of the return before bootstrapping (1: one-step TD).
    pub n_step: usize,
    /// Prioritized experience replay (Schaul et al. 2016, proportional variant).
    pub prioritized: bool,
    /// Priority exponent: `P(i) ~ (|delta_i| + priority_epsilon)^alpha`.
    pub priority_alpha: f64,
    /// Importance-sampling exponent at the start, annealed linearly to 1 over
    /// `priority_beta_steps` environment steps.
    pub priority_beta: f64,
    /// Environment steps over which the importance-sampling exponent reaches 1.
    pub priority_beta_steps: u64,
    /// Added to every |TD error| so no transition's priority is zero.
    pub priority_epsilon: f64,
    /// Exploration: probability of a uniformly random action at the first step.
    pub epsilon_start: f64,
    /// Exploration probability after the decay.
    pub epsilon_end: f64,
    /// Environment steps over which epsilon falls linearly from start to end.
    pub epsilon_decay_steps: u64,
    /// `"hard"` (copy every `target_update_interval` updates) or `"soft"` (`agent.tau`).
    pub target_update: TargetUpdate,
    /// Updates between hard target copies.
    pub target_update_interval: u64,
    /// Huber loss on the TD error (Mnih et al. 2015's error clipping); false is the squared
    /// error.
    pub huber: bool,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            // Seven (v, w) pairs: straight on at full speed, gentle turns at full speed, sharp
            // turns at half speed, turns in place.
            actions: vec![[1.0, 0.0], [1.0, 0.5], [1.0, -0.5], [0.0, 1.0], [0.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]],
            hidden: [64, 64],
            lr: 5e-4,
            double: false,
            dueling: false,
            n_step: 1,
            prioritized: false,
            // Schaul et al. 2016, proportional variant.
            priority_alpha: 0.6,
            priority_beta: 0.4,
            priority_beta_steps: 300_000,
            priority_epsilon: 1e-6,
            epsilon_start: 1.0,
            epsilon_end: 0.05,
            epsilon_decay_steps: 100_000,
            target_update: TargetUpdate::Hard,
            target_update_interval: 1000,
            huber: true,
        }
    }
}

/// Most discrete actions accepted.
pub const MAX_DISCRETE_ACTIONS: usize = 64;
/// Longest n-step return accepted.
const MAX_N_STEP: usize = 100;

impl Validate for DqnConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::count_in_range("agent.dqn.actions", self.actions.len(), 2, MAX_DISCRETE_ACTIONS)?;
        for (i, a) in self.actions.iter().enumerate() {
            for (k, v) in a.iter().enumerate() {
                validate::in_range(&format!("agent.dqn.actions[{i}][{k}]"), *v, -1.0, 1.0)?;
            }
        }
        for (i, &h) in self.hidden.iter().enumerate() {
            validate::count_in_range(&format!("agent.dqn.hidden[{i}]"), h, 1, MAX_HIDDEN)?;
        }
        validate::in_range("agent.dqn.lr", self.lr, 1e-12, 1.0)?;
        validate::count_in_range("agent.dqn.n_step", self.n_step, 1, MAX_N_STEP)?;
        validate::in_range("agent.dqn.priority_alpha", self.priority_alpha, 0.0, 1.0)?;
        validate::in_range("agent.dqn.priority_beta", self.priority_beta, 0.0, 1.0)?;
        validate::in_range("agent.dqn.priority_epsilon", self.priority_epsilon, 1e-12, 1.0)?;
        validate::in_range("agent.dqn.epsilon_start", self.epsilon_start, 0.0, 1.0)?;
        validate::in_range("agent.dqn.epsilon_end", self.epsilon_end, 0.0, self.epsilon_start)?;
        if self.target_update_interval == 0 {
            return Err(FieldError::new("agent.dqn.target_update_interval", 0, "must be at least 1 update"));
        }
        Ok(())
    }
}

impl DqnConfig {
    /// Exploration probability after `steps` environment steps.
    pub fn epsilon(&self, steps: u64) -> f64 {
        let left = if self.epsilon_decay_steps == 0 {
            0.0
        } else {
            1.0 - (steps as f64 / self.epsilon_decay_steps as f64).min(1.0)
        };
        self.epsilon_end + (self.epsilon_start - self.epsilon_end) * left
    }

    /// Importance-sampling exponent after `steps` environment steps.
    pub fn priority_beta_at(&self, steps: u64) -> f64 {
        let done =
            if self.priority_beta_steps == 0 { 1.0 } else { (steps as f64 / self.priority_beta_steps as f64).min(1.0) };
        self.priority_beta + (1.0 - self.priority_beta) * done
    }
}

/// `[agent]`: networks, optimisers, replay, exploration and the TD3 knobs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AgentConfig {
    /// `"ddpg"` (the paper's learner, TD3 by its knobs) or `"dqn"` (discrete actions,
    /// `[agent.dqn]`).
    pub algorithm: Algorithm,
    /// CPU backend: `"flex"` or `"ndarray"`.
    pub backend: BackendKind,
    /// Weight initialisation: `"kaiming"` (PyTorch/Burn) or `"glorot"` (MATLAB).
    pub init: InitKind,
    /// Widths of the actor's two hidden layers, units.
    pub actor_hidden: [usize; 2],
    /// Critic widths: `[state path first layer, joint width]`; the second state layer and the
    /// action layer both have the joint width, units.
    pub critic_hidden: [usize; 2],
    /// Actor learning rate (Adam step size), dimensionless.
    pub actor_lr: f64,
    /// Critic learning rate (Adam step size), dimensionless.
    pub critic_lr: f64,
    /// L2 regularisation factor added to the gradient as `l2 * w` (coupled, biases included),
    /// dimensionless.
    pub l2: f64,
    /// Gradient threshold: each parameter tensor's gradient is rescaled to at most this L2 norm
    /// (MATLAB's `"l2norm"` method), gradient units.
    pub grad_threshold: f64,
    /// Adam first-moment decay, dimensionless.
    pub adam_beta1: f64,
    /// Adam second-moment decay, dimensionless.
    pub adam_beta2: f64,
    /// Adam denominator offset, dimensionless.
    pub adam_epsilon: f64,
    /// Transitions per mini-batch.
    pub batch_size: usize,
    /// Replay buffer capacity, transitions.
    pub buffer_capacity: usize,
    /// Discount factor per step, dimensionless.
    pub gamma: f64,
    /// Target smoothing factor per update (paper eqs. 8-9), dimensionless.
    pub tau: f64,
    /// Environment steps with uniformly random actions before the actor drives, steps.
    pub warmup_steps: usize,
    /// Exploration noise.
    pub noise: NoiseConfig,
    /// Number of critics: 1 (DDPG) or 2 (TD3's clipped double Q).
    pub n_critics: usize,
    /// Critic updates per actor (and target) update: 1 for DDPG, 2 for TD3.
    pub policy_delay: usize,
    /// Std of the Gaussian noise added to the target action (TD3 target smoothing), action
    /// units; 0 disables it.
    pub target_noise: f64,
    /// Clip of the target smoothing noise, action units.
    pub target_noise_clip: f64,
    /// The DQN family's settings (read when `algorithm = "dqn"`).
    pub dqn: DqnConfig,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            // The paper's learner.
            algorithm: Algorithm::Ddpg,
            // Measured about 2x faster than ndarray for the full update here (rl module docs).
            backend: BackendKind::Flex,
            // Burn's and PyTorch's default; MATLAB's Glorot is one key away.
            init: InitKind::Kaiming,
            // Paper figure 8: actor 50-50-2.
            actor_hidden: [50, 50],
            // Paper figure 8: critic state path 50 then 25, action path 25.
            critic_hidden: [50, 25],
            // Paper: actor learning rate 1e-4.
            actor_lr: 1e-4,
            // Paper: critic learning rate 1e-3.
            critic_lr: 1e-3,
            // Paper: "L2 regularization of 1e-4" (MATLAB L2RegularizationFactor).
            l2: 1e-4,
            // Paper: "a gradient threshold of 1" (MATLAB GradientThreshold, method l2norm).
            grad_threshold: 1.0,
            // MATLAB and PyTorch Adam defaults.
            adam_beta1: 0.9,
            adam_beta2: 0.999,
            // MATLAB and PyTorch use 1e-8 (Burn's default 1e-5 is not used).
            adam_epsilon: 1e-8,
            // Paper: mini-batch 128.
            batch_size: 128,
            // Paper: experience buffer 1e6 (printed as "1e-6").
            buffer_capacity: 1_000_000,
            // The MATLAB example's discount factor.
            gamma: 0.995,
            // Paper eqs. 8-9 with the MATLAB example's TargetSmoothFactor 1e-3.
            tau: 1e-3,
            // The paper starts with the actor at once; a few random steps help filling the
            // buffer, so the trainer may raise this.
            warmup_steps: 0,
            noise: NoiseConfig::default(),
            // DDPG: one critic, actor every update, no target smoothing.
            n_critics: 1,
            policy_delay: 1,
            target_noise: 0.0,
            // TD3's usual clip, inert while target_noise = 0.
            target_noise_clip: 0.5,
            dqn: DqnConfig::default(),
        }
    }
}

/// Most memory a DDPG update may be estimated to take (8 GiB, beside the replay buffer's own
/// limit): networks, gradients, Adam moments and targets, and the activations of one batch.
pub const MAX_UPDATE_BYTES: u64 = 8 << 30;

/// Copies of each trained network an update holds: the weights, their gradients and Adam's
/// two moments.
const TRAINED_COPIES: u64 = 4;

/// Batch-sized activation buffers per layer width in one update: forward outputs, their
/// gradients and the copies Burn's ops allocate (a rough factor; the estimate is an order of
/// magnitude, meant to refuse configs tens of times too large, not to budget exactly).
const ACTIVATION_COPIES: u64 = 3;

impl AgentConfig {
    /// Estimated bytes of one update for observations of `obs_dim` values: parameters (the
    /// trained networks with gradients and Adam moments, plus the targets) and the batch's
    /// activations through the actor and the critics, forward and backward.
    pub fn update_bytes_estimate(&self, obs_dim: usize) -> u64 {
        let (o, a) = (obs_dim as u64, crate::sim::robot::ACTION_DIM as u64);
        let [a0, a1] = self.actor_hidden.map(|h| h as u64);
        let [c0, c1] = self.critic_hidden.map(|h| h as u64);
        let actor_params = o * a0 + a0 + a0 * a1 + a1 + a1 * a + a;
        let critic_params = o * c0 + c0 + c0 * c1 + c1 + a * c1 + c1 + c1 + 1;
        let critics = self.n_critics as u64;
        let params = (actor_params + critics * critic_params) * (TRAINED_COPIES + 1);
        // The actor runs on the batch and on its next states; each critic on both as well.
        let widths = 2 * (o + a0 + a1 + a) + 2 * critics * (o + a + c0 + 2 * c1 + 1);
        let activations = self.batch_size as u64 * widths * ACTIVATION_COPIES;
        4u64.saturating_mul(params.saturating_add(activations))
    }
}

impl Validate for AgentConfig {
    fn validate(&self) -> Result<(), FieldError> {
        for (i, &h) in self.actor_hidden.iter().enumerate() {
            validate::count_in_range(&format!("agent.actor_hidden[{i}]"), h, 1, MAX_HIDDEN)?;
        }
        for (i, &h) in self.critic_hidden.iter().enumerate() {
            validate::count_in_range(&format!("agent.critic_hidden[{i}]"), h, 1, MAX_HIDDEN)?;
        }
        validate::in_range("agent.actor_lr", self.actor_lr, 1e-12, 1.0)?;
        validate::in_range("agent.critic_lr", self.critic_lr, 1e-12, 1.0)?;
        validate::in_range("agent.l2", self.l2, 0.0, 1.0)?;
        validate::positive("agent.grad_threshold", self.grad_threshold)?;
        validate::in_range("agent.adam_beta1", self.adam_beta1, 0.0, 0.999_999)?;
        validate::in_range("agent.adam_beta2", self.adam_beta2, 0.0, 0.999_999_999)?;
        validate::in_range("agent.adam_epsilon", self.adam_epsilon, 1e-12, 1.0)?;
        validate::count_in_range("agent.batch_size", self.batch_size, 1, MAX_BATCH)?;
        validate::count_in_range("agent.buffer_capacity", self.buffer_capacity, 1, MAX_BUFFER)?;
        if self.buffer_capacity < self.batch_size {
            return Err(FieldError::new(
                "agent.buffer_capacity",
                self.buffer_capacity,
                format!("must be at least agent.batch_size = {}", self.batch_size),
            ));
        }
        validate::in_range("agent.gamma", self.gamma, 0.0, 1.0)?;
        validate::in_range("agent.tau", self.tau, 0.0, 1.0)?;
        self.noise.validate()?;
        validate::count_in_range("agent.n_critics", self.n_critics, 1, 2)?;
        validate::count_in_range("agent.policy_delay", self.policy_delay, 1, MAX_POLICY_DELAY)?;
        validate::in_range("agent.target_noise", self.target_noise, 0.0, 10.0)?;
        validate::in_range("agent.target_noise_clip", self.target_noise_clip, 0.0, 10.0)?;
        self.dqn.validate()?;
        Ok(())
    }
}

impl AgentConfig {
    /// TD3 with Stable-Baselines3's defaults, everything else as this config.
    pub fn td3(mut self) -> Self {
        self.n_critics = 2;
        self.policy_delay = 2;
        self.target_noise = 0.2;
        self.target_noise_clip = 0.5;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_ddpg() {
        let c = AgentConfig::default();
        assert_eq!(c.validate(), Ok(()));
        assert_eq!((c.n_critics, c.policy_delay, c.target_noise), (1, 1, 0.0));
        assert_eq!(c.clone().td3().validate(), Ok(()));
    }

    #[test]
    fn toml_defaults_and_dotted_errors() {
        let c: AgentConfig = toml::from_str("batch_size = 64\n[noise]\nstd = 0.2\n").unwrap();
        assert_eq!(c.batch_size, 64);
        assert_eq!(c.noise.std, 0.2);
        assert_eq!(c.noise.mean_attraction, 0.15);
        assert!(toml::from_str::<AgentConfig>("batch_sise = 64\n").is_err());
        assert!(toml::from_str::<AgentConfig>("backend = \"gpu\"\n").is_err());

        let bad = AgentConfig { batch_size: 0, ..AgentConfig::default() };
        assert_eq!(bad.validate().unwrap_err().key, "agent.batch_size");
        let bad = AgentConfig { critic_hidden: [50, 0], ..AgentConfig::default() };
        assert_eq!(bad.validate().unwrap_err().key, "agent.critic_hidden[1]");
        let mut bad = AgentConfig::default();
        bad.noise.std_min = 0.5;
        assert_eq!(bad.validate().unwrap_err().key, "agent.noise.std_min");
    }
}
