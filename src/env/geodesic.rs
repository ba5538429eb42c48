//! Geodesic (shortest-path) distance to a goal on an occupancy grid, for the progress reward.
//!
//! Euclidean progress punishes every detour, so a goal behind a wall is a local minimum the
//! agent learns to sit in. Progress measured along the shortest collision-free path rewards
//! the way around instead (the reward only; the observation keeps the Euclidean goal vector).
//! The field is an 8-connected Dijkstra over the grid inflated by the robot radius, read with
//! bilinear interpolation so one 3 cm step changes it smoothly. Being 8-connected, the field
//! overestimates free-space distances by up to about 8% plus a cell; only its differences
//! between steps enter the reward.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::geometry::{Point, Real};
use crate::planning::astar::OccupancyGrid;

/// Distances from every free cell to one goal, metres (infinite where unreachable).
#[derive(Debug, Clone)]
pub struct DistanceField {
    nx: usize,
    ny: usize,
    resolution: Real,
    dist: Vec<f32>,
}

#[derive(PartialEq)]
struct Entry(f32, usize);

impl Eq for Entry {}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Entry {
    // Min-heap on distance; ties by cell index so the order is deterministic.
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then_with(|| other.1.cmp(&self.1))
    }
}

impl DistanceField {
    /// Dijkstra from `goal` over the free cells of `grid`. The goal's own cell is the source
    /// even if the grid calls it blocked, so a goal close to a wall still has a field.
    pub fn new(grid: &OccupancyGrid, goal: &Point) -> Self {
        let (nx, ny) = grid.dims();
        let res = grid.resolution();
        let mut dist = vec![f32::INFINITY; nx * ny];
        let gi = ((goal.x / res).floor().max(0.0) as usize).min(nx - 1);
        let gj = ((goal.y / res).floor().max(0.0) as usize).min(ny - 1);
        let src = gj * nx + gi;
        dist[src] = (grid.center(gi, gj) - goal).norm() as f32;
        let mut heap = BinaryHeap::new();
        heap.push(Entry(dist[src], src));
        let diag = (res * std::f64::consts::SQRT_2) as f32;
        let straight = res as f32;
        while let Some(Entry(d, c)) = heap.pop() {
            if d > dist[c] {
                continue;
            }
            let (i, j) = ((c % nx) as i64, (c / nx) as i64);
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                let (a, b) = (i + di, j + dj);
                if !grid.is_free(a, b) {
                    continue;
                }
                // A diagonal move must not cut a blocked corner.
                if di != 0 && dj != 0 && !(grid.is_free(i + di, j) && grid.is_free(i, j + dj)) {
                    continue;
                }
                let n = b as usize * nx + a as usize;
                let nd = d + if di != 0 && dj != 0 { diag } else { straight };
                if nd < dist[n] {
                    dist[n] = nd;
                    heap.push(Entry(nd, n));
                }
            }
        }
        Self { nx, ny, resolution: res, dist }
    }

    /// Distance from `p` to the goal along free space, bilinearly interpolated between cell
    /// centres; `None` where `p` is not connected to the goal.
    pub fn distance(&self, p: &Point) -> Option<Real> {
        let fx = (p.x / self.resolution - 0.5).clamp(0.0, (self.nx - 1) as Real);
        let fy = (p.y / self.resolution - 0.5).clamp(0.0, (self.ny - 1) as Real);
        let (i0, j0) = (fx.floor() as usize, fy.floor() as usize);
        let (i1, j1) = ((i0 + 1).min(self.nx - 1), (j0 + 1).min(self.ny - 1));
        let (tx, ty) = (fx - i0 as Real, fy - j0 as Real);
        let corners = [
            (i0, j0, (1.0 - tx) * (1.0 - ty)),
            (i1, j0, tx * (1.0 - ty)),
            (i0, j1, (1.0 - tx) * ty),
            (i1, j1, tx * ty),
        ];
        let (mut sum, mut weight) = (0.0, 0.0);
        for (i, j, w) in corners {
            let d = self.dist[j * self.nx + i];
            if d.is_finite() && w > 0.0 {
                sum += w * Real::from(d);
                weight += w;
            }
        }
        if weight > 0.0 {
            return Some(sum / weight);
        }
        // All four neighbours blocked (the robot touches an obstacle): nearest finite corner.
        corners
            .iter()
            .map(|(i, j, _)| self.dist[j * self.nx + i])
            .filter(|d| d.is_finite())
            .map(Real::from)
            .reduce(Real::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Obstacle, World};

    #[test]
    fn field_goes_around_a_wall() {
        // A wall from the bottom up to y = 8 at x in [4, 5]; the goal sits behind it.
        let wall = Obstacle::Rect { min: [4.0, 0.0], max: [5.0, 8.0] };
        let world = World::new("w", 10.0, 10.0, vec![wall]).unwrap();
        let grid = OccupancyGrid::new(&world, 0.2, 0.1).unwrap();
        let goal = Point::new(7.0, 2.0);
        let f = DistanceField::new(&grid, &goal);
        // 8-connected grid distances run up to 8% long, plus up to a cell of offset.
        let near = f.distance(&Point::new(6.0, 2.0)).unwrap();
        assert!(near > 1.0 - 0.01 && near < 1.0 * 1.08 + 0.1, "{near}");
        // From (2, 2) the shortest way passes the inflated corners (3.8, 8.2) and (5.2, 8.2).
        let behind = f.distance(&Point::new(2.0, 2.0)).unwrap();
        let around = 2.0 * (1.8f64.powi(2) + 6.2f64.powi(2)).sqrt() + 1.4;
        assert!(behind > around - 0.1 && behind < around * 1.08 + 0.1, "{behind} vs {around}");
        // Moving up along the wall gets closer along the path although not in a straight line.
        assert!(f.distance(&Point::new(2.0, 4.0)).unwrap() < behind);
    }
}
