//! Arc clearances (`env.arcs`): how long the robot could drive each of a fan of arcs at full
//! speed before its disc meets a point of the current scan.
//!
//! DWA avoids obstacles with the policy's own beams because it simulates each command against
//! the scan's hits; a policy that reads only the ranges has to learn that geometry. These
//! features hand it the same answer DWA computes, for a few turn rates: the robot's frame,
//! the latest (noisy) scan, no map and no memory, so a real robot computes them from what it
//! senses.

use super::EnvConfig;
use crate::sim::geometry::{Point, Real};
use crate::sim::robot::{Pose, RobotConfig, integrate};

/// Time between two checked poses along an arc, seconds (1.5 cm at 0.3 m/s, well below the
/// 0.15 m obstacles of the generated worlds).
pub const ARC_STEP_S: Real = 0.05;

/// The fan of arcs and what the robot is: the inputs of [`ArcFan::clearances`] that a run
/// keeps fixed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArcFan {
    /// Number of arcs; their turn rates spread evenly over [-w_max, w_max] (one arc: straight).
    pub arcs: usize,
    /// How far ahead each arc is checked, seconds.
    pub horizon_s: Real,
    /// Forward speed along every arc, m/s (the robot's top speed).
    pub v: Real,
    /// The largest turn rate, rad/s.
    pub w_max: Real,
    /// The robot's radius, m.
    pub radius: Real,
}

impl ArcFan {
    /// The fan `env` asks for (`env.arcs`, `env.arc_horizon_s`) for `robot`: its top speed,
    /// turn-rate limit and radius.
    pub fn new(env: &EnvConfig, robot: &RobotConfig) -> Self {
        Self { arcs: env.arcs, horizon_s: env.arc_horizon_s, v: robot.v_max, w_max: robot.w_max, radius: robot.radius }
    }

    /// Turn rate of arc `j`, rad/s, from right (negative) to left.
    pub fn turn_rate(&self, j: usize) -> Real {
        if self.arcs <= 1 { 0.0 } else { self.w_max * (2.0 * j as Real / (self.arcs - 1) as Real - 1.0) }
    }

    /// For each arc, `2 t / horizon - 1` where `t` is how long the robot drives it from its
    /// pose before its disc comes within its radius of a hit (the last free pose checked;
    /// the horizon when none is; 0 when the disc already overlaps one), so 1 is free for the
    /// whole horizon and -1 blocked at once. `hits` are the scan's hit points in the robot's
    /// frame (x ahead, y to the left), as [`crate::sim::lidar::Lidar::hits`] gives them from
    /// the origin.
    pub fn clearances(&self, hits: &[Point], out: &mut [f32]) {
        let steps = (self.horizon_s / ARC_STEP_S).round().max(1.0) as usize;
        let r2 = self.radius * self.radius;
        for (j, o) in out.iter_mut().enumerate().take(self.arcs) {
            let w = self.turn_rate(j);
            let blocked = |t: Real| {
                // The exact arc from the origin facing +x: the robot's own frame, as the hits.
                let p = integrate(Pose::new(0.0, 0.0, 0.0), self.v, w, t).position();
                hits.iter().any(|h| (h - p).norm_squared() < r2)
            };
            let free_steps = (0..=steps).take_while(|&k| !blocked(k as Real * ARC_STEP_S)).count();
            let t = free_steps.saturating_sub(1) as Real * ARC_STEP_S;
            let t = if free_steps > steps { self.horizon_s } else { t.min(self.horizon_s) };
            *o = (2.0 * t / self.horizon_s - 1.0) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fan(arcs: usize) -> ArcFan {
        ArcFan { arcs, horizon_s: 1.5, v: 0.3, w_max: 1.0, radius: 0.2 }
    }

    #[test]
    fn turn_rates_spread_from_right_to_left_and_one_arc_is_straight() {
        let f = fan(5);
        let w: Vec<Real> = (0..5).map(|j| f.turn_rate(j)).collect();
        assert_eq!(w, vec![-1.0, -0.5, 0.0, 0.5, 1.0]);
        assert_eq!(fan(1).turn_rate(0), 0.0);
    }

    #[test]
    fn an_empty_scan_leaves_every_arc_free() {
        let mut out = [0.0f32; 5];
        fan(5).clearances(&[], &mut out);
        assert_eq!(out, [1.0; 5]);
    }

    #[test]
    fn a_post_ahead_blocks_the_straight_arc_when_the_disc_reaches_it() {
        // A hit 0.51 m straight ahead: the disc (0.2 m) touches it after 0.31 m, at 1.033 s
        // of 0.3 m/s; the last free pose checked is the one at 1.0 s.
        let mut out = [0.0f32; 1];
        fan(1).clearances(&[Point::new(0.51, 0.0)], &mut out);
        let t = (out[0] as Real + 1.0) / 2.0 * 1.5;
        assert!((t - 1.0).abs() < 1e-6, "free for {t} s");
        // The hardest turns curve past it (the arc's circle keeps 0.28 m from the post): free
        // for the horizon either way.
        let mut out = [0.0f32; 3];
        fan(3).clearances(&[Point::new(0.51, 0.0)], &mut out);
        assert_eq!([out[0], out[2]], [1.0, 1.0], "{out:?}");
        assert!(out[1] < 0.5, "straight {}", out[1]);
    }

    #[test]
    fn a_hit_inside_the_disc_blocks_every_arc_at_once() {
        let mut out = [0.0f32; 3];
        fan(3).clearances(&[Point::new(0.1 * 1.0f64.cos(), 0.1 * 1.0f64.sin())], &mut out);
        assert_eq!(out, [-1.0; 3]);
    }
}
