//! A path and its metrics, shared by every planner, the pure pursuit driver and evaluation.
//!
//! Corners follow one definition for a planner's few-vertex polyline and for a driven
//! trajectory of thousands of 3 cm steps (the paper's Tables II and III count corners of both):
//! simplify with Ramer-Douglas-Peucker at [`CornerConfig::tolerance`], then count the interior
//! vertices whose turning angle exceeds [`CornerConfig::angle_deg`]. Without the simplification a
//! smooth driven curve would count as zero corners however sharply it turns, and a staircase
//! grid path as hundreds.

use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::sim::geometry::{Point, Real, polyline_length};
use crate::sim::robot::Pose;
use crate::sim::world::World;
use crate::validate::{self, Validate};

/// Consecutive points closer than this (metres) are one point for corner counting: a robot
/// that stands still produces repeated poses, whose zero-length steps have no direction.
const DUPLICATE_POINT: Real = 1e-12;

/// `corners`: how corners of a path are counted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CornerConfig {
    /// Ramer-Douglas-Peucker tolerance, metres (default 0.1, half the robot radius: wiggles
    /// smaller than that are noise, not turns). Range 0 to 10.
    pub tolerance: Real,
    /// Smallest turning angle that counts as a corner, degrees (default 15). Range 0 to 180.
    pub angle_deg: Real,
}

impl Default for CornerConfig {
    fn default() -> Self {
        Self { tolerance: 0.1, angle_deg: 15.0 }
    }
}

impl Validate for CornerConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("planner.corners.tolerance", self.tolerance, 0.0, 10.0)?;
        validate::in_range("planner.corners.angle_deg", self.angle_deg, 0.0, 180.0)?;
        Ok(())
    }
}

/// A polyline from a start to a goal, metres in the map frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Path {
    /// Vertices from start to goal, `[x, y]` in JSON.
    pub points: Vec<Point>,
}

/// The numbers by which paths are compared.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PathMetrics {
    /// Length, metres.
    pub length: Real,
    /// Corners (see the module docs).
    pub corners: usize,
    /// Smallest distance from the path's centre line to an obstacle or wall, metres (exact).
    /// Compare it with the robot radius: the robot's disc is free iff it is at least that.
    pub min_clearance: Real,
    /// Wall-clock planning time, seconds, if the path came from a planner.
    pub planning_time_s: Option<Real>,
}

impl Path {
    /// A path through `points`.
    pub fn new(points: Vec<Point>) -> Self {
        Self { points }
    }

    /// Length, metres.
    pub fn length(&self) -> Real {
        polyline_length(&self.points)
    }

    /// First point, if any.
    pub fn start(&self) -> Option<Point> {
        self.points.first().copied()
    }

    /// Last point, if any.
    pub fn end(&self) -> Option<Point> {
        self.points.last().copied()
    }

    /// Number of corners under `config` (see the module docs).
    pub fn corners(&self, config: &CornerConfig) -> usize {
        count_corners(&self.points, config)
    }

    /// Exact minimum clearance along the path (see [`World::segment_clearance`]), metres; the
    /// point clearance for a one-point path and 0 for an empty one.
    pub fn min_clearance(&self, world: &World) -> Real {
        match self.points.as_slice() {
            [] => 0.0,
            [p] => world.clearance(p),
            pts => pts.windows(2).map(|w| world.segment_clearance(&w[0], &w[1])).fold(Real::INFINITY, Real::min),
        }
    }

    /// All metrics at once.
    pub fn metrics(&self, world: &World, corners: &CornerConfig, planning_time_s: Option<Real>) -> PathMetrics {
        PathMetrics {
            length: self.length(),
            corners: self.corners(corners),
            min_clearance: self.min_clearance(world),
            planning_time_s,
        }
    }

    /// The point at arc length `s` from the start, clamped to the path; `None` if empty.
    pub fn point_at(&self, s: Real) -> Option<Point> {
        let first = *self.points.first()?;
        let mut left = s.max(0.0);
        for w in self.points.windows(2) {
            let len = (w[1] - w[0]).norm();
            if left <= len && len > 0.0 {
                return Some(w[0] + (w[1] - w[0]) * (left / len));
            }
            left -= len;
        }
        Some(self.end().unwrap_or(first))
    }

    /// The pose at the start, heading along the first segment of non-zero length (0 rad if
    /// there is none); where a robot following the path begins.
    pub fn start_pose(&self) -> Option<Pose> {
        let s = self.start()?;
        let heading = self
            .points
            .iter()
            .find(|p| (*p - s).norm() > DUPLICATE_POINT)
            .map(|p| (p.y - s.y).atan2(p.x - s.x))
            .unwrap_or(0.0);
        Some(Pose::new(s.x, s.y, heading))
    }
}

/// Distance from `p` to the segment `a`-`b`.
fn point_segment_distance(p: &Point, a: &Point, b: &Point) -> Real {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 == 0.0 {
        return (p - a).norm();
    }
    let t = ((p - a).dot(&ab) / len2).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// Ramer-Douglas-Peucker simplification: keeps the ends and every vertex needed so that no
/// dropped point lies farther than `tolerance` (metres) from the simplified polyline.
///
/// Iterative (an explicit stack), so a trajectory of a million steps cannot overflow the call
/// stack. Distances are to segments, not infinite lines, so a path that doubles back keeps its
/// turning point.
pub fn simplify_rdp(points: &[Point], tolerance: Real) -> Vec<Point> {
    if points.len() < 3 {
        return points.to_vec();
    }
    let mut keep = vec![false; points.len()];
    keep[0] = true;
    keep[points.len() - 1] = true;
    let mut stack = vec![(0usize, points.len() - 1)];
    while let Some((lo, hi)) = stack.pop() {
        let (mut far, mut far_d) = (lo, -1.0);
        for (i, p) in points.iter().enumerate().take(hi).skip(lo + 1) {
            let d = point_segment_distance(p, &points[lo], &points[hi]);
            if d > far_d {
                (far, far_d) = (i, d);
            }
        }
        if far_d > tolerance {
            keep[far] = true;
            stack.push((lo, far));
            stack.push((far, hi));
        }
    }
    points.iter().zip(&keep).filter(|(_, k)| **k).map(|(p, _)| *p).collect()
}

/// Turning angle at `b` between the directions `a -> b` and `b -> c`, radians in [0, pi].
fn turning_angle(a: &Point, b: &Point, c: &Point) -> Real {
    let (u, v) = (b - a, c - b);
    u.perp(&v).abs().atan2(u.dot(&v))
}

/// Corners of the polyline `points` under `config` (see the module docs).
pub fn count_corners(points: &[Point], config: &CornerConfig) -> usize {
    let mut dedup: Vec<Point> = Vec::with_capacity(points.len());
    for p in points {
        if dedup.last().is_none_or(|q| (p - q).norm() > DUPLICATE_POINT) {
            dedup.push(*p);
        }
    }
    let simple = simplify_rdp(&dedup, config.tolerance);
    let threshold = config.angle_deg.to_radians();
    simple.windows(3).filter(|w| turning_angle(&w[0], &w[1], &w[2]) > threshold).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(v: &[(Real, Real)]) -> Vec<Point> {
        v.iter().map(|&(x, y)| Point::new(x, y)).collect()
    }

    #[test]
    fn rdp_drops_points_within_tolerance() {
        let line = pts(&[(0.0, 0.0), (1.0, 0.05), (2.0, -0.05), (3.0, 0.0)]);
        assert_eq!(simplify_rdp(&line, 0.1), pts(&[(0.0, 0.0), (3.0, 0.0)]));
        assert_eq!(simplify_rdp(&line, 0.01).len(), 4);
    }

    #[test]
    fn rdp_keeps_a_turn_back() {
        // Out and back along the same line: the far point is 0 from the infinite line but 2 m
        // from the segment between the ends.
        let v = pts(&[(0.0, 0.0), (2.0, 0.0), (0.0, 0.0)]);
        assert_eq!(simplify_rdp(&v, 0.1).len(), 3);
        assert_eq!(count_corners(&v, &CornerConfig::default()), 1);
    }

    #[test]
    fn metrics_of_an_l() {
        let w = World::new("t", 10.0, 10.0, vec![]).unwrap();
        let p = Path::new(pts(&[(1.0, 1.0), (5.0, 1.0), (5.0, 4.0)]));
        let m = p.metrics(&w, &CornerConfig::default(), Some(0.5));
        assert_eq!(m.length, 7.0);
        assert_eq!(m.corners, 1);
        assert!((m.min_clearance - 1.0).abs() < 1e-12);
        let pose = p.start_pose().unwrap();
        assert_eq!((pose.x, pose.y, pose.theta), (1.0, 1.0, 0.0));
    }
}
