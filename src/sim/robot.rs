//! Differential-drive (unicycle) robot: pose, command limits and exact kinematics.
//!
//! The paper's robot (section V, following MathWorks' obstacle-avoidance example) is a disc of
//! radius 0.2 m commanded by a linear velocity `v` in [0, 0.3] m/s and an angular velocity `w`
//! in [-1, 1] rad/s, stepped every 0.1 s. We integrate the unicycle exactly along the arc of
//! constant `(v, w)` instead of with Euler steps, so the simulated pose does not drift with the
//! step size.

use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::sim::geometry::Point;
use crate::validate::{self, Validate};

/// Below this |w| (rad/s) the arc formula is replaced by its series, which avoids 0/0.
const STRAIGHT_LINE_W: f64 = 1e-9;

/// Length of a command, and of the policy's action: (v, w).
pub const ACTION_DIM: usize = 2;

/// A planar pose: position in metres (map frame) and heading in radians from the +x axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// Heading in radians, kept in (-pi, pi].
    pub theta: f64,
}

impl Pose {
    /// A pose from its parts; the heading is wrapped to (-pi, pi].
    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta: wrap_angle(theta) }
    }

    /// The position as a point.
    pub fn position(&self) -> Point {
        Point::new(self.x, self.y)
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    } else if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// `[robot]`: geometry, command limits and control period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Radius of the robot's disc, metres (paper: 0.2).
    pub radius: f64,
    /// Largest forward speed, m/s (paper: 0.3). The robot never drives backwards.
    pub v_max: f64,
    /// Largest turn rate magnitude, rad/s (paper: 1.0).
    pub w_max: f64,
    /// Control period, seconds (paper: 0.1).
    pub dt: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self { radius: 0.2, v_max: 0.3, w_max: 1.0, dt: 0.1 }
    }
}

impl Validate for RobotConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("robot.radius", self.radius, 1e-3, 10.0)?;
        validate::in_range("robot.v_max", self.v_max, 1e-3, 100.0)?;
        validate::in_range("robot.w_max", self.w_max, 1e-3, 100.0)?;
        validate::in_range("robot.dt", self.dt, 1e-4, 10.0)?;
        Ok(())
    }
}

/// The robot: its limits and its motion model.
#[derive(Debug, Clone, PartialEq)]
pub struct DiffDrive {
    /// The configuration it was built from.
    pub config: RobotConfig,
}

impl DiffDrive {
    /// A robot with the given limits.
    pub fn new(config: RobotConfig) -> Self {
        Self { config }
    }

    /// Radius of the robot's disc, metres.
    pub fn radius(&self) -> f64 {
        self.config.radius
    }

    /// Clamps a command to the robot's limits: `v` to [0, v_max], `w` to [-w_max, w_max].
    /// A NaN component becomes 0 so a faulty controller stops the robot rather than teleports it.
    pub fn clamp(&self, v: f64, w: f64) -> (f64, f64) {
        let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, self.config.v_max) };
        let w = if w.is_nan() { 0.0 } else { w.clamp(-self.config.w_max, self.config.w_max) };
        (v, w)
    }

    /// The actor's action in [-1, 1]^2 for the command `(v, w)`: the inverse of
    /// `NavEnv::action_to_command`, for controllers that drive where the policy would.
    pub fn action_for(&self, v: f64, w: f64) -> [f32; 2] {
        [(2.0 * v / self.config.v_max - 1.0) as f32, (w / self.config.w_max) as f32]
    }

    /// Pose after one control period with the command clamped to the limits.
    pub fn step(&self, pose: Pose, v: f64, w: f64) -> Pose {
        let (v, w) = self.clamp(v, w);
        integrate(pose, v, w, self.config.dt)
    }
}

/// Exact unicycle motion for `dt` seconds at constant `(v, w)` (no clamping).
///
/// For `w != 0` the robot moves on a circle of radius `v / w`:
/// `x' = x + v/w (sin(th + w dt) - sin th)`, `y' = y - v/w (cos(th + w dt) - cos th)`.
pub fn integrate(pose: Pose, v: f64, w: f64, dt: f64) -> Pose {
    let th = pose.theta;
    let dth = w * dt;
    let (dx, dy) = if w.abs() < STRAIGHT_LINE_W {
        // Second-order series of the arc: exact to rounding for |w dt| below 1e-9.
        let s = v * dt;
        (s * (th + 0.5 * dth).cos(), s * (th + 0.5 * dth).sin())
    } else {
        let r = v / w;
        (r * ((th + dth).sin() - th.sin()), -r * ((th + dth).cos() - th.cos()))
    };
    Pose::new(pose.x + dx, pose.y + dy, th + dth)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn straight_line_moves_along_heading() {
        let p = integrate(Pose::new(1.0, 2.0, FRAC_PI_2), 0.3, 0.0, 10.0);
        assert!(close(p.x, 1.0) && close(p.y, 5.0) && close(p.theta, FRAC_PI_2), "{p:?}");
    }

    #[test]
    fn pure_rotation_stays_in_place() {
        let p = integrate(Pose::new(1.0, 2.0, 0.0), 0.0, 1.0, 0.5);
        assert!(close(p.x, 1.0) && close(p.y, 2.0) && close(p.theta, 0.5), "{p:?}");
    }

    #[test]
    fn half_circle_arc_matches_closed_form() {
        // v = 0.3, w = 0.3: radius 1 m; after pi / 0.3 s the robot has turned by pi and sits
        // 2 m to its left of where it started.
        let mut p = Pose::new(0.0, 0.0, 0.0);
        let robot = DiffDrive::new(RobotConfig { dt: 0.1, ..RobotConfig::default() });
        let steps = 100;
        let dt = PI / 0.3 / steps as f64;
        for _ in 0..steps {
            p = integrate(p, 0.3, 0.3, dt);
        }
        assert!((p.x - 0.0).abs() < 1e-9 && (p.y - 2.0).abs() < 1e-9, "{p:?}");
        assert!((p.theta.abs() - PI).abs() < 1e-9);
        // The clamped step never exceeds the limits.
        let q = robot.step(Pose::new(0.0, 0.0, 0.0), 5.0, -9.0);
        assert!(close(q.theta, -0.1));
    }

    #[test]
    fn clamp_limits_and_nan() {
        let robot = DiffDrive::new(RobotConfig::default());
        assert_eq!(robot.clamp(-1.0, 2.0), (0.0, 1.0));
        assert_eq!(robot.clamp(f64::NAN, f64::NAN), (0.0, 0.0));
    }

    #[test]
    fn wrap_angle_range() {
        assert!(close(wrap_angle(3.0 * PI), PI));
        assert!(close(wrap_angle(-PI), PI));
        assert!(close(wrap_angle(-0.5), -0.5));
    }
}
