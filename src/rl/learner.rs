//! The learner a run trains and a policy file holds: DDPG (or TD3) or one of the DQN family.
//! Everything outside `rl` that drives, saves or loads a policy goes through this one type, so
//! the trainer, `eval` and the PRM follower take either without knowing which.

use std::path::Path;

use crate::error::{Error, Result};
use crate::io::Bundle;
use crate::rl::config::{AgentConfig, Algorithm};
use crate::rl::ddpg::Agent;
use crate::rl::dqn::DqnAgent;

/// A trained or training policy.
#[derive(Debug)]
#[allow(clippy::large_enum_variant)] // one or two per process, never in a collection: boxing buys nothing
pub enum Learner {
    /// DDPG or TD3: a deterministic actor on continuous actions.
    Ddpg(Agent),
    /// DQN, Double DQN, Dueling or D3QN: greedy over the action table.
    Dqn(DqnAgent),
}

impl Learner {
    /// A fresh learner of `cfg.algorithm` for observations of `obs_dim` values (and
    /// `discrete_actions` actions, read by the DQN family only), from `seed`.
    pub fn new(obs_dim: usize, discrete_actions: usize, cfg: &AgentConfig, seed: u64) -> Result<Self> {
        Ok(match cfg.algorithm {
            Algorithm::Ddpg => Learner::Ddpg(Agent::new(obs_dim, cfg, seed)?),
            Algorithm::Dqn => Learner::Dqn(DqnAgent::new(obs_dim, discrete_actions, cfg, seed)?),
        })
    }

    /// Which algorithm it is.
    pub fn algorithm(&self) -> Algorithm {
        match self {
            Learner::Ddpg(_) => Algorithm::Ddpg,
            Learner::Dqn(_) => Algorithm::Dqn,
        }
    }

    /// The policy's actions for `n` observations, `[n * 2]` in the actor's units: the actor's
    /// output, or the action table's pair of the greedy action.
    pub fn act(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        match self {
            Learner::Ddpg(a) => a.act(obs, n),
            Learner::Dqn(d) => d.act(obs, n),
        }
    }

    /// Updates done so far.
    pub fn updates(&self) -> u64 {
        match self {
            Learner::Ddpg(a) => a.updates(),
            Learner::Dqn(d) => d.updates(),
        }
    }

    /// Checks that every weight is finite.
    pub fn check_finite(&self) -> Result<()> {
        match self {
            Learner::Ddpg(a) => a.check_finite(),
            Learner::Dqn(d) => d.check_finite(),
        }
    }

    /// The DDPG agent, for what only an actor network has (export).
    pub fn as_ddpg(&self) -> Option<&Agent> {
        match self {
            Learner::Ddpg(a) => Some(a),
            Learner::Dqn(_) => None,
        }
    }

    /// Adds the learner's parts to `bundle`.
    pub fn save_parts(&self, bundle: &mut Bundle) -> Result<()> {
        match self {
            Learner::Ddpg(a) => a.save_parts(bundle),
            Learner::Dqn(d) => d.save_parts(bundle),
        }
    }

    /// Rebuilds the learner `cfg.algorithm` names from `bundle`; a bundle of the other kind is
    /// refused with a message that says which it holds.
    pub fn load_parts(
        obs_dim: usize,
        discrete_actions: usize,
        cfg: &AgentConfig,
        bundle: &Bundle,
        origin: &Path,
    ) -> Result<Self> {
        let (want, other_part, other) = match cfg.algorithm {
            Algorithm::Ddpg => ("agent.meta", "dqn.meta", "a DQN-family"),
            Algorithm::Dqn => ("dqn.meta", "agent.meta", "a DDPG"),
        };
        if bundle.get(want).is_none() && bundle.get(other_part).is_some() {
            return Err(Error::checkpoint(
                origin,
                format!(
                    "it holds {other} policy, but the config says agent.algorithm = {:?}: use the config it was \
                     trained with",
                    cfg.algorithm
                ),
            ));
        }
        Ok(match cfg.algorithm {
            Algorithm::Ddpg => Learner::Ddpg(Agent::load_parts(obs_dim, cfg, bundle, origin)?),
            Algorithm::Dqn => Learner::Dqn(DqnAgent::load_parts(obs_dim, discrete_actions, cfg, bundle, origin)?),
        })
    }

    /// Test hook: poisons the policy's weights with NaN.
    #[cfg(test)]
    pub(crate) fn poison(&mut self) {
        match self {
            Learner::Ddpg(a) => a.poison_actor(),
            Learner::Dqn(d) => d.poison(),
        }
    }
}
