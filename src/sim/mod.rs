//! The simulated world, at the bottom of the crate: geometry, the world and its obstacles, the
//! map files it is read from (the project's TOML, ROS map_server, Gazebo SDF worlds such as
//! BARN's, with NumPy reference paths), the BARN protocol as data, the differential-drive robot
//! and the 2D lidar. Nothing here knows about planners, learning or evaluation.

pub mod barn;
pub mod geometry;
pub mod lidar;
pub mod maps;
pub mod npy;
pub mod outcome;
pub mod robot;
pub mod sdf;
pub mod world;
