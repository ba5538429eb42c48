//! The learners: the DDPG agent (paper section III-B and IV-B) with its networks, replay
//! buffer, noise and checkpoint parts, and beside it the DQN family on discrete actions
//! ([`dqn`], with prioritized replay in [`per`]); [`Learner`] is either. Nothing here knows the
//! environment or the training loop.
//!
//! TD3 is a configuration of the same learner ([`AgentConfig::td3`]), as in Stable-Baselines3.
//!
//! # Backend speed (`cargo bench --bench ddpg`, 2-core machine, 11 observations)
//!
//! One full update at batch 128 (critic step, actor step, both soft updates) took a criterion
//! median of 0.40 ms on `flex` and 2.2 ms on `ndarray`, actor inference for 1 / 16 / 64
//! observations 3.3 / 6.4 / 13.6 us on flex and 55 / 77 / 92 us on ndarray (one run while other
//! builds loaded the machine; README, Speed). Hence `flex` is the default backend.

pub mod checkpoint;
pub mod config;
pub mod ddpg;
pub mod dqn;
pub mod ensemble;
mod flush;
pub mod learner;
pub mod networks;
pub mod noise;
pub mod per;
pub mod replay;

pub use config::{AgentConfig, Algorithm, BackendKind, DqnConfig, InitKind, NoiseConfig, NoiseKind, TargetUpdate};
pub use ddpg::{Agent, UpdateStats, devices, host_values, soft_update};
pub use dqn::{DqnAgent, DqnBatch};
pub use ensemble::{Combine, Policy};
pub use learner::Learner;
pub use networks::{ACTION_DIM, Actor, Critic, NetworkShape};
pub use noise::{ActionNoise, NoiseState};
pub use per::Priorities;
pub use replay::{Batch, ReplayBuffer, Transition};
