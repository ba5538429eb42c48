//! `[drive]`: the limits every evaluated drive runs under, whatever its controller.
//!
//! Before this section the same three keys existed twice, in `[nav]` (read by `eval`) and in
//! `[planner.pursuit]` (read by `plan`), and `eval` silently let the first override the
//! second. The old keys are still accepted, with a warning ([`crate::config`] moves them here).

use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::sim::geometry::{Point, Real};
use crate::validate::{self, Validate};

/// The limits of a drive: when it has arrived, when it gives up, and when a controller turns
/// in place instead of driving on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveLimits {
    /// Arrival when the robot's centre is this close to the final goal, metres (default 0.2,
    /// the paper's). Range 0.001 to 100.
    pub goal_tolerance: Real,
    /// Give up after this much simulated time, seconds (default 300: a 20 m x 15 m map's
    /// paths take about a minute at 0.3 m/s). Range 0.1 to 100,000.
    pub time_limit_s: Real,
    /// Turn in place at the full rate while the point a controller aims at lies more than
    /// this many degrees off the heading (default 90; 180 turns it off). For the policy the
    /// observation's goal angle jumps from +1 to -1 directly behind the robot, and a policy
    /// that sees its turn direction flip every step can freeze there; pure pursuit at 180
    /// keeps MathWorks' behaviour of driving on at full speed while turning, which swings the
    /// robot into obstacles beside a start that faces away from the path. Every method gets
    /// the same rule, so none gets help the others lack. Range 0 to 180.
    pub turn_in_place_deg: Real,
    /// Once a waypoint follower turns the robot in place, it keeps turning until its waypoint
    /// lies within this many degrees of the heading (default: none, the same angle as
    /// `turn_in_place_deg`, which is how every table before it was measured). Without a gap a
    /// policy that turns back from a waypoint just past `turn_in_place_deg` (a careful one
    /// facing a wall, say) is turned one step and turns back the next, and stands there until
    /// the time runs out. Only the waypoint follower holds the turn; pure pursuit, which turns
    /// toward its target by itself, uses `turn_in_place_deg` alone. Range 0 to
    /// `turn_in_place_deg`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub turn_in_place_exit_deg: Option<Real>,
    /// Seconds per metre of a case's shortest path that `eval` allows when that is more than
    /// `time_limit_s` (default 0: the fixed limit alone). A fixed 300 s is too short for a
    /// long maze route: at 0.3 m/s no method finishes a 90 m one. With 10 a case gets the
    /// larger of `time_limit_s` and 10 s a metre, three times what its path takes at full
    /// speed (300 s for a 30 m path, so FE and SE keep 300 s). BARN's protocol keeps its
    /// fixed limit. Range 0 to 1,000.
    pub time_per_metre_s: Real,
}

impl Default for DriveLimits {
    fn default() -> Self {
        Self {
            goal_tolerance: 0.2,
            time_limit_s: 300.0,
            turn_in_place_deg: 90.0,
            turn_in_place_exit_deg: None,
            time_per_metre_s: 0.0,
        }
    }
}

impl Validate for DriveLimits {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("drive.goal_tolerance", self.goal_tolerance, 1e-3, 100.0)?;
        validate::in_range("drive.time_limit_s", self.time_limit_s, 0.1, 100_000.0)?;
        validate::in_range("drive.turn_in_place_deg", self.turn_in_place_deg, 0.0, 180.0)?;
        if let Some(exit) = self.turn_in_place_exit_deg
            && !(exit.is_finite() && (0.0..=self.turn_in_place_deg).contains(&exit))
        {
            let hint = format!("must be between 0 and drive.turn_in_place_deg ({})", self.turn_in_place_deg);
            return Err(FieldError::new("drive.turn_in_place_exit_deg", exit, hint));
        }
        validate::in_range("drive.time_per_metre_s", self.time_per_metre_s, 0.0, 1_000.0)?;
        Ok(())
    }
}

impl DriveLimits {
    /// The limits of a case whose shortest path is `shortest` metres long: the time limit
    /// grown to `time_per_metre_s` a metre where that is longer.
    pub fn for_shortest(&self, shortest: Real) -> Self {
        Self { time_limit_s: self.time_limit_s.max(self.time_per_metre_s * shortest), ..self.clone() }
    }

    /// Control steps of `dt` seconds that fit the time limit (rounded up).
    pub fn max_steps(&self, dt: Real) -> usize {
        (self.time_limit_s / dt).ceil() as usize
    }

    /// Whether a robot at `position` has arrived at `goal`.
    pub fn arrived(&self, position: &Point, goal: &Point) -> bool {
        (position - goal).norm() <= self.goal_tolerance
    }

    /// Whether a controller whose target lies `off` radians off the heading turns in place.
    pub fn turns_in_place(&self, off: Real) -> bool {
        self.turn_in_place_deg < 180.0 && off.abs() > self.turn_in_place_deg.to_radians()
    }

    /// Whether a follower that was turning in place (`turning`) or not turns in place now,
    /// its target `off` radians off the heading: a turn begins past `turn_in_place_deg` and,
    /// once begun, ends within `turn_in_place_exit_deg`.
    pub fn keeps_turning(&self, off: Real, turning: bool) -> bool {
        match (turning, self.turn_in_place_exit_deg) {
            (true, Some(exit)) if self.turn_in_place_deg < 180.0 => off.abs() > exit.to_radians(),
            _ => self.turns_in_place(off),
        }
    }
}
