//! # prm-ddpg
//!
//! Hybrid robot navigation after "PRM-DDPG" (a MATLAB study, see README): a probabilistic
//! roadmap plans global waypoints on a known map, and a DDPG agent trained here drives a
//! differential-drive robot with a 2D lidar from waypoint to waypoint.
//!
//! Data flows one way: [`config`] -> [`world`] + [`robot`] + [`lidar`] -> environment ->
//! agent; planners read the world and return paths; evaluation composes them and hands data to
//! the plots.

pub mod cli;
pub mod config;
pub mod curves;
pub mod drive;
pub mod env;
pub mod error;
pub mod escape;
pub mod eval;
pub mod geometry;
pub mod lidar;
pub mod maps;
pub mod nav;
pub mod planning;
pub mod plot;
pub mod rl;
pub mod rng;
pub mod robot;
pub mod train;
pub mod world;

pub use error::{Error, Result};
