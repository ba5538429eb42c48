//! # prm-ddpg
//!
//! Hybrid robot navigation after "PRM-DDPG" (a MATLAB study, see README): a probabilistic
//! roadmap plans global waypoints on a known map, and a DDPG agent trained here drives a
//! differential-drive robot with a 2D lidar from waypoint to waypoint.
//!
//! The modules form layers, and every import points down (`tests/architecture.rs` checks it;
//! `docs/architecture.md` describes each layer):
//!
//! | layer | modules |
//! |---|---|
//! | command line | [`cli`] |
//! | the jobs | [`train`], [`eval`], [`sweep`], [`export`] |
//! | what both jobs share | [`experiment`] |
//! | the experiment file | [`config`] |
//! | controllers, learning, the RL environment, generated worlds | [`drive`], [`rl`], [`env`], [`worldgen`] |
//! | global planners; drawing | [`planning`], [`plot`] |
//! | the simulated world | [`sim`] |
//! | leaves | [`validate`], [`io`], [`error`], [`rng`], [`stats`], [`run_dir`] |

pub mod cli;
pub mod config;
pub mod drive;
pub mod env;
pub mod error;
pub mod eval;
pub mod experiment;
pub mod export;
pub mod io;
pub mod planning;
pub mod plot;
pub mod rl;
pub mod rng;
pub mod run_dir;
pub mod sim;
pub mod stats;
pub mod sweep;
pub mod train;
pub mod validate;
pub mod worldgen;

pub use error::{Error, Result};
