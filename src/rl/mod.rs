//! The DDPG agent (paper section III-B and IV-B): networks, learner, replay buffer, noise and
//! the agent's checkpoint parts. Nothing here knows the environment or the training loop.
//!
//! TD3 is a configuration of the same learner ([`AgentConfig::td3`]), as in Stable-Baselines3.

pub mod checkpoint;
pub mod config;
pub mod ddpg;
pub mod networks;
pub mod noise;
pub mod replay;

pub use checkpoint::{Bundle, write_atomic};
pub use config::{AgentConfig, BackendKind, InitKind, NoiseConfig, NoiseKind};
pub use ddpg::{Agent, UpdateStats, devices, soft_update};
pub use networks::{ACTION_DIM, Actor, Critic, NetworkShape};
pub use noise::{ActionNoise, NoiseState};
pub use replay::{Batch, ReplayBuffer, Transition};
