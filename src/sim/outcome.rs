//! How a drive ended, whoever drove: an RL episode ([`crate::env`]), a controller's drive
//! ([`crate::drive`]) and an evaluated run ([`crate::eval`], which adds "no plan") all end in
//! one of these three ways, so they share the one type.
//!
//! The written words differ by file, for compatibility with files written before this type
//! existed: plans and `results.json` drives say [`Outcome::as_str`] (`arrived`, `collided`,
//! `timed_out`), `episodes.csv` says `train::logs::episode_outcome` (`goal`,
//! `collision`, `timeout`) and eval's run tables say `success`, `collision`, `timeout`.

use serde::{Deserialize, Serialize};

/// How a drive or an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The robot came within the goal tolerance without colliding.
    Arrived,
    /// The robot's disc hit an obstacle or the map's border (the drive ends with that step).
    Collided,
    /// The time or step limit passed first.
    TimedOut,
}

impl Outcome {
    /// The word plans and drives are written with.
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Arrived => "arrived",
            Outcome::Collided => "collided",
            Outcome::TimedOut => "timed_out",
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}
