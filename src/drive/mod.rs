//! Controllers that turn a route into velocity commands, and the one control loop they share.
//!
//! - [`pursuit`]: pure pursuit along a planned path (the paper's PRM and RRT baselines);
//! - [`follower`]: hands a planner's waypoints one at a time to a local controller such as
//!   the learned policy (PRM-DDPG, paper section III-E) or DWA;
//! - [`dwa`]: the Dynamic Window Approach, the classical local planner ROS users run;
//! - [`shield`]: the policy behind DWA's collision check (`prm-ddpg-shield`).
//!
//! Every controller drives under the same [`DriveLimits`] (`[drive]` in the experiment
//! file) through [`run_loop`], so arrival, collision and time-out mean the same for every
//! method an evaluation compares.

pub mod dwa;
pub mod follower;
pub mod limits;
pub mod pursuit;
pub mod shield;

use serde::{Deserialize, Serialize};

use crate::planning::Path;
use crate::sim::geometry::{Point, Real};
use crate::sim::robot::Pose;

pub use crate::sim::outcome::Outcome;
pub use dwa::{Dwa, DwaConfig};
pub use follower::{
    LocalController, NavConfig, PolicyController, ReplanFn, Replanner, Switch, SwitchReason, WaypointDrive,
    drive_waypoints, drive_waypoints_replanning, drive_waypoints_with,
};
pub use limits::DriveLimits;
pub use pursuit::{PursuitConfig, pursue};
pub use shield::{ShieldConfig, Shielded};

/// A simulated drive along a route.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Drive {
    /// Poses from the start, one per control period.
    pub trajectory: Vec<Pose>,
    /// Distance driven, metres (the arcs' lengths).
    pub length: Real,
    /// Simulated time driven, seconds.
    pub time_s: Real,
    /// How it ended.
    pub outcome: Outcome,
}

impl Drive {
    /// Arrival time, seconds, if the robot arrived.
    pub fn arrival_time(&self) -> Option<Real> {
        (self.outcome == Outcome::Arrived).then_some(self.time_s)
    }

    /// Whether the drive ended in a collision.
    pub fn collided(&self) -> bool {
        self.outcome == Outcome::Collided
    }

    /// The driven positions as a path (for metrics and pictures).
    pub fn path(&self) -> Path {
        Path::new(self.trajectory.iter().map(Pose::position).collect())
    }
}

/// What one control step of a drive did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepped {
    /// The pose after the step.
    pub pose: Pose,
    /// Distance driven in the step, metres.
    pub distance: Real,
    /// Whether the step's motion touched an obstacle or the border.
    pub collided: bool,
}

/// The control loop every controller runs: from `start`, call `step` once per control period
/// (with the step's index and the current pose) until the robot is within the goal tolerance
/// of `goal`, a step collides, or `limits.time_limit_s` passes. A start that is not free
/// (`start_free` false) ends at once as a collision, before any step.
///
/// Arrival is tested before each step and once more after the last, so a drive that arrives
/// with its final step is not counted as a time-out.
pub fn run_loop<E>(
    start: Pose,
    goal: Point,
    start_free: bool,
    dt: Real,
    limits: &DriveLimits,
    mut step: impl FnMut(usize, Pose) -> Result<Stepped, E>,
) -> Result<Drive, E> {
    let max_steps = limits.max_steps(dt);
    let mut trajectory = vec![start];
    let finish =
        |trajectory, length, steps: usize, outcome| Drive { trajectory, length, time_s: steps as Real * dt, outcome };
    if !start_free {
        return Ok(finish(trajectory, 0.0, 0, Outcome::Collided));
    }
    let mut pose = start;
    let mut length = 0.0;
    for k in 0..max_steps {
        if limits.arrived(&pose.position(), &goal) {
            return Ok(finish(trajectory, length, k, Outcome::Arrived));
        }
        let s = step(k, pose)?;
        length += s.distance;
        trajectory.push(s.pose);
        if s.collided {
            return Ok(finish(trajectory, length, k + 1, Outcome::Collided));
        }
        pose = s.pose;
    }
    let outcome = if limits.arrived(&pose.position(), &goal) { Outcome::Arrived } else { Outcome::TimedOut };
    Ok(finish(trajectory, length, max_steps, outcome))
}
