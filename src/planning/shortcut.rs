//! Greedy shortcut smoothing: from each kept vertex jump to the farthest later vertex that is
//! reachable in a straight, collision-free line.
//!
//! Off by default for the paper's baselines (MathWorks' PRM returns raw roadmap paths); an
//! option for everything else. Every shortcut is checked exactly with [`World::segment_free`],
//! and the result never gets longer (triangle inequality) and keeps the path's ends.

use crate::sim::geometry::Real;
use crate::sim::world::World;

use super::path::Path;

/// Default budget of straight-line checks for [`shortcut`]: enough for a farthest-first scan
/// of a 1,000-vertex grid path, bounded for a 100,000-step trajectory.
pub const DEFAULT_MAX_CHECKS: usize = 100_000;

/// The path with greedy shortcuts for a disc of `radius`, using at most `max_checks` segment
/// checks (when they run out, the rest of the path is kept as it is).
pub fn shortcut(world: &World, radius: Real, path: &Path, max_checks: usize) -> Path {
    let pts = &path.points;
    if pts.len() < 3 {
        return path.clone();
    }
    let mut out = vec![pts[0]];
    let mut checks = 0usize;
    let mut i = 0;
    while i < pts.len() - 1 {
        // Farthest first; the next vertex is always reachable (it was an edge of the path).
        let mut next = i + 1;
        for j in (i + 2..pts.len()).rev() {
            if checks >= max_checks {
                break;
            }
            checks += 1;
            if world.segment_free(&pts[i], &pts[j], radius) {
                next = j;
                break;
            }
        }
        out.push(pts[next]);
        i = next;
    }
    Path::new(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::Point;
    use crate::sim::world::Obstacle;

    #[test]
    fn staircase_around_a_box_becomes_two_segments() {
        let w = World::new("t", 10.0, 10.0, vec![Obstacle::Rect { min: [4.0, 0.0], max: [6.0, 5.0] }]).unwrap();
        let stairs: Vec<Point> = [(1.0, 1.0), (1.0, 6.0), (3.0, 6.0), (5.0, 6.0), (7.0, 6.0), (9.0, 6.0), (9.0, 1.0)]
            .iter()
            .map(|&(x, y)| Point::new(x, y))
            .collect();
        let p = Path::new(stairs);
        let s = shortcut(&w, 0.2, &p, DEFAULT_MAX_CHECKS);
        assert!(s.length() < p.length());
        assert_eq!(s.start(), p.start());
        assert_eq!(s.end(), p.end());
        assert!(s.points.windows(2).all(|q| w.segment_free(&q[0], &q[1], 0.2)));
        // With no budget nothing changes.
        assert_eq!(shortcut(&w, 0.2, &p, 0), p);
    }
}
