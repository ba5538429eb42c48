//! The simulated world, at the bottom of the crate: geometry, the world and its obstacles, the
//! map files it is read from, the differential-drive robot and the 2D lidar. Nothing here
//! knows about planners, learning or evaluation.

pub mod geometry;
pub mod lidar;
pub mod maps;
pub mod robot;
pub mod world;
