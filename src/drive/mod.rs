//! Local controllers that turn a route into commands.

pub mod dwa;
