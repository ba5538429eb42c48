//! Pure pursuit (Coulter 1992), as MathWorks' `controllerPurePursuit` that the paper's
//! PRM and RRT baselines drive with: steer the robot along the arc through a point one
//! lookahead distance ahead on the path, at a constant desired speed.
//!
//! The robot is the simulator's [`DiffDrive`] (exact arc kinematics, clamped commands), and a
//! step collides when the robot's disc swept along the step's chord is not free
//! ([`World::segment_free`]); a step's arc deviates from its chord by at most
//! `v dt |w dt| / 8` (0.4 mm at 0.3 m/s, 1 rad/s, 0.1 s).
//!
//! The lookahead point is found from the robot's progress along the path, which only moves
//! forward and only within one lookahead of where it was, so a path that passes near itself
//! does not make the robot skip ahead.

use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::sim::geometry::{Point, Real};
use crate::sim::robot::{DiffDrive, Pose};
use crate::sim::world::World;
use crate::validate::{self, Validate};

use super::{Drive, DriveLimits, Stepped, run_loop};
use crate::planning::Path;

/// `[pursuit]`: the controller's settings (before: `[planner.pursuit]`, still read).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PursuitConfig {
    /// Lookahead distance along the path, metres (default 0.5; shorter tracks corners more
    /// tightly, longer drives smoother but cuts corners: at 1.5 m, half the PRM and most RRT
    /// paths on FE ended in a collision). Range 0.01 to 100.
    pub lookahead: Real,
    /// Desired forward speed, m/s (paper: 0.3, the robot's top speed). Range 0.001 to 100.
    pub speed: Real,
    /// Largest turn rate commanded, rad/s (paper: 1). Range 0.001 to 100.
    pub max_angular: Real,
}

impl Default for PursuitConfig {
    fn default() -> Self {
        Self { lookahead: 0.5, speed: 0.3, max_angular: 1.0 }
    }
}

impl Validate for PursuitConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("pursuit.lookahead", self.lookahead, 0.01, 100.0)?;
        validate::in_range("pursuit.speed", self.speed, 1e-3, 100.0)?;
        validate::in_range("pursuit.max_angular", self.max_angular, 1e-3, 100.0)?;
        Ok(())
    }
}

/// The path with its cumulative arc length, for progress and lookahead queries.
struct Track<'a> {
    pts: &'a [Point],
    /// Arc length at each vertex.
    cum: Vec<Real>,
}

impl Track<'_> {
    fn total(&self) -> Real {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// The point at arc length `s` (clamped to the path).
    fn at(&self, s: Real) -> Point {
        if self.pts.len() < 2 {
            return self.pts[0];
        }
        let s = s.clamp(0.0, self.total());
        let k = self.cum.partition_point(|&c| c <= s).clamp(1, self.pts.len() - 1);
        let (a, b) = (self.pts[k - 1], self.pts[k]);
        let len = self.cum[k] - self.cum[k - 1];
        if len <= 0.0 { b } else { a + (b - a) * ((s - self.cum[k - 1]) / len) }
    }

    /// Arc length of the point nearest `p` among arc lengths in `[from, from + window]`.
    fn progress(&self, p: &Point, from: Real, window: Real) -> Real {
        let (mut best_s, mut best_d) = (from, Real::INFINITY);
        for k in 1..self.pts.len() {
            if self.cum[k] < from {
                continue;
            }
            if self.cum[k - 1] > from + window {
                break;
            }
            let (a, b) = (self.pts[k - 1], self.pts[k]);
            let ab = b - a;
            let len2 = ab.norm_squared();
            let t = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let s = (self.cum[k - 1] + t * (self.cum[k] - self.cum[k - 1])).clamp(from, from + window);
            let d = (self.at(s) - p).norm();
            if d < best_d {
                (best_s, best_d) = (s, d);
            }
        }
        best_s
    }
}

/// Drives `robot` from `start` along `path` with pure pursuit until it arrives at the path's
/// end, collides, or runs out of time (`limits`). An empty path means "stay": the goal is the
/// start.
///
/// The command is `v = speed` and `w = v * 2 y / d^2` for the lookahead point at `(x, y)` in
/// the robot frame and distance `d`, clamped to `max_angular` (and by the robot to its
/// limits); a lookahead point behind the robot turns it at the full rate, and one more than
/// `limits.turn_in_place_deg` off the heading turns it in place.
pub fn pursue(
    world: &World,
    robot: &DiffDrive,
    path: &Path,
    start: Pose,
    config: &PursuitConfig,
    limits: &DriveLimits,
) -> Drive {
    let pts: Vec<Point> = if path.points.is_empty() { vec![start.position()] } else { path.points.clone() };
    let goal = *pts.last().unwrap_or(&start.position());
    let mut cum = Vec::with_capacity(pts.len());
    let mut acc = 0.0;
    for (k, p) in pts.iter().enumerate() {
        if k > 0 {
            acc += (p - pts[k - 1]).norm();
        }
        cum.push(acc);
    }
    let track = Track { pts: &pts, cum };
    let dt = robot.config.dt;
    let radius = robot.radius();
    let mut s = 0.0;
    let start_free = world.is_free(&start.position(), radius);
    let drive = run_loop(start, goal, start_free, dt, limits, |_, pose| {
        let here = pose.position();
        s = track.progress(&here, s, config.lookahead);
        let target = track.at(s + config.lookahead);
        let (c, sn) = (pose.theta.cos(), pose.theta.sin());
        let (gx, gy) = (target.x - here.x, target.y - here.y);
        let (lx, ly) = (c * gx + sn * gy, -sn * gx + c * gy);
        let d2 = lx * lx + ly * ly;
        let v = config.speed;
        let w = if lx < 0.0 {
            config.max_angular * if ly < 0.0 { -1.0 } else { 1.0 }
        } else if d2 > 0.0 {
            (v * 2.0 * ly / d2).clamp(-config.max_angular, config.max_angular)
        } else {
            0.0
        };
        let v = if limits.turns_in_place(ly.atan2(lx)) { 0.0 } else { v };
        let (v, _) = robot.clamp(v, w);
        let next = robot.step(pose, v, w);
        let collided = !world.segment_free(&here, &next.position(), radius);
        Ok::<_, std::convert::Infallible>(Stepped { pose: next, distance: v * dt, collided })
    });
    match drive {
        Ok(d) => d,
        Err(never) => match never {},
    }
}
