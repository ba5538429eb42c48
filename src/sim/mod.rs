//! Worlds from elsewhere: Gazebo SDF worlds (the BARN benchmark), NumPy reference paths, and
//! the BARN protocol as data.

pub mod barn;
pub mod npy;
pub mod sdf;
