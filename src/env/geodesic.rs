//! Geodesic (shortest-path) distance to a goal on an occupancy grid, for the progress reward.
//!
//! Euclidean progress punishes every detour, so a goal behind a wall is a local minimum the
//! agent learns to sit in. Progress measured along the shortest collision-free path rewards
//! the way around instead (the reward only; the observation keeps the Euclidean goal vector).
//! The field is an 8-connected Dijkstra over the grid inflated by the robot radius, read with
//! bilinear interpolation so one 3 cm step changes it smoothly. Being 8-connected, the field
//! overestimates free-space distances by up to about 8% plus a cell; only its differences
//! between steps enter the reward.
//!
//! A shortest path grazes every obstacle it passes at exactly the robot's radius, so progress
//! along it pays for driving with no clearance at all. A [`CostGrid`] with a margin counts
//! path length within that margin of an obstacle several times over: the field then pays the
//! way around with room to spare, while a robot inside the margin still has a field to follow.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::error::Result;
use crate::planning::astar::OccupancyGrid;
use crate::sim::geometry::{Point, Real};
use crate::sim::world::World;

/// The free cells of a world for a disc robot and what a step from each one costs: its length,
/// times `near_weight` where the cell lies within the margin of an obstacle.
#[derive(Debug, Clone)]
pub struct CostGrid {
    free: OccupancyGrid,
    /// The grid inflated by radius plus margin, when there is a margin.
    near: Option<OccupancyGrid>,
    near_weight: f32,
}

/// Most cells of a geodesic progress grid. Dijkstra runs over the whole grid at every episode
/// reset, so its cost grows with the cells: a 15.6-million-cell map trained at 238 steps/s and
/// then seemed to hang. FE at the default 0.1 m has 30,000 cells.
pub const MAX_GEODESIC_CELLS: usize = 1_000_000;

impl CostGrid {
    /// Rasterises `world` at `resolution` for a robot of `radius`; cells whose clearance is
    /// below `radius + margin` cost `near_weight` times their length (`margin = 0`: none do).
    /// Fails when the grid would exceed the planner's cell limit.
    pub fn new(world: &World, radius: Real, margin: Real, near_weight: Real, resolution: Real) -> Result<Self> {
        // Every episode reset runs Dijkstra over the whole grid: bounded so that a huge map
        // asks for a coarser grid at once instead of training at a crawl.
        let cells = (world.width() / resolution).ceil() * (world.height() / resolution).ceil();
        if cells > MAX_GEODESIC_CELLS as Real {
            let coarse = ((world.width() * world.height()) / MAX_GEODESIC_CELLS as Real).sqrt();
            return Err(crate::error::Error::Usage(format!(
                "map {}: geodesic progress at reward.geodesic_resolution = {resolution} m needs {cells:.0} grid cells, \
                 more than the {MAX_GEODESIC_CELLS} allowed (each episode reset searches the whole grid): set \
                 reward.geodesic_resolution to at least {:.3} m, or reward.progress_metric = \"euclidean\"",
                world.name(),
                (coarse * 1000.0).ceil() / 1000.0
            )));
        }
        let free = OccupancyGrid::new(world, radius, resolution)?;
        let near = if margin > 0.0 { Some(OccupancyGrid::new(world, radius + margin, resolution)?) } else { None };
        Ok(Self { free, near, near_weight: near_weight as f32 })
    }

    /// Cost factor of a step that leaves the free cell `(i, j)` toward the goal (Dijkstra runs
    /// outward from the goal, so this is the cell it reaches).
    fn weight(&self, i: i64, j: i64) -> f32 {
        match &self.near {
            Some(near) if !near.is_free(i, j) => self.near_weight,
            _ => 1.0,
        }
    }
}

impl From<OccupancyGrid> for CostGrid {
    /// Every free cell at its plain length.
    fn from(free: OccupancyGrid) -> Self {
        Self { free, near: None, near_weight: 1.0 }
    }
}

/// Distances from every free cell to one goal, metres (infinite where unreachable); with a
/// [`CostGrid`] margin, metres weighted by their cost factor.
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
    /// Dijkstra from `goal` over the free cells of `costs`. The goal's own cell is the source
    /// even if the grid calls it blocked, so a goal close to a wall still has a field.
    pub fn new(costs: &CostGrid, goal: &Point) -> Self {
        let grid = &costs.free;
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
                let nd = d + costs.weight(a, b) * if di != 0 && dj != 0 { diag } else { straight };
                if nd < dist[n] {
                    dist[n] = nd;
                    heap.push(Entry(nd, n));
                }
            }
        }
        Self { nx, ny, resolution: res, dist }
    }

    /// The cell of `p`, clamped into the grid.
    fn cell_of(&self, p: &Point) -> usize {
        let i = ((p.x / self.resolution).floor().max(0.0) as usize).min(self.nx - 1);
        let j = ((p.y / self.resolution).floor().max(0.0) as usize).min(self.ny - 1);
        j * self.nx + i
    }

    /// Whether the cell of `p` is joined to the goal (a stricter test than [`Self::distance`],
    /// which also answers from a neighbouring cell).
    pub fn reaches(&self, p: &Point) -> bool {
        self.dist[self.cell_of(p)].is_finite()
    }

    /// A way from `start` to `goal` (the point the field was made for) along the field's
    /// steepest descent: `start`, the centres of the cells passed, `goal`. `None` when `start`'s
    /// cell is not joined to the goal. A grid path, up to 8% long and a cell off the exact one:
    /// what training places unseen obstacles along, where an exact path costs too much time.
    pub fn descend(&self, start: &Point, goal: &Point) -> Option<Vec<Point>> {
        let mut c = self.cell_of(start);
        if !self.dist[c].is_finite() {
            return None;
        }
        let mut points = vec![*start];
        let res = self.resolution;
        // Every move goes to a strictly smaller distance, so at most one visit a cell.
        for _ in 0..self.dist.len() {
            let (i, j) = ((c % self.nx) as i64, (c / self.nx) as i64);
            let mut best = c;
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                let (a, b) = (i + di, j + dj);
                if a < 0 || b < 0 || a >= self.nx as i64 || b >= self.ny as i64 {
                    continue;
                }
                let n = b as usize * self.nx + a as usize;
                if self.dist[n] < self.dist[best] {
                    best = n;
                }
            }
            if best == c {
                break;
            }
            c = best;
            points.push(Point::new(((c % self.nx) as Real + 0.5) * res, ((c / self.nx) as Real + 0.5) * res));
        }
        points.push(*goal);
        Some(points)
    }

    /// Distance from `p` to the goal along free space (cost-weighted where there is a margin),
    /// bilinearly interpolated between cell centres; `None` where `p` is not connected to the
    /// goal.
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

    /// Regression: a huge map at the default resolution built a 15.6-million-cell grid and
    /// trained at a crawl; now it is refused with the resolution that fits.
    #[test]
    fn a_grid_beyond_the_cell_limit_is_refused_with_a_resolution_that_fits() {
        let world = World::new("huge", 1000.0, 1000.0, vec![]).unwrap();
        let Err(e) = CostGrid::new(&world, 0.2, 0.0, 3.0, 0.1) else { panic!("a 100-million-cell grid was built") };
        let e = e.to_string();
        assert!(e.contains("map huge") && e.contains("reward.geodesic_resolution to at least 1.000 m"), "{e}");
        assert!(CostGrid::new(&world, 0.2, 0.0, 3.0, 1.0).is_ok());
    }
    use crate::sim::world::{Obstacle, World};

    #[test]
    fn field_goes_around_a_wall() {
        // A wall from the bottom up to y = 8 at x in [4, 5]; the goal sits behind it.
        let wall = Obstacle::Rect { min: [4.0, 0.0], max: [5.0, 8.0] };
        let world = World::new("w", 10.0, 10.0, vec![wall]).unwrap();
        let grid = OccupancyGrid::new(&world, 0.2, 0.1).unwrap();
        let goal = Point::new(7.0, 2.0);
        let f = DistanceField::new(&grid.into(), &goal);
        // 8-connected grid distances run up to 8% long, plus up to a cell of offset.
        let near = f.distance(&Point::new(6.0, 2.0)).unwrap();
        assert!(near > 1.0 - 0.01 && near < 1.0 * 1.08 + 0.1, "{near}");
        // From (2, 2) the shortest way passes the inflated corners (3.8, 8.2) and (5.2, 8.2).
        let behind = f.distance(&Point::new(2.0, 2.0)).unwrap();
        let around = 2.0 * (1.8f64.powi(2) + 6.2f64.powi(2)).sqrt() + 1.4;
        assert!(behind > around - 0.1 && behind < around * 1.08 + 0.1, "{behind} vs {around}");
        // Moving up along the wall gets closer along the path although not in a straight line.
        assert!(f.distance(&Point::new(2.0, 4.0)).unwrap() < behind);

        // With a 0.5 m margin at three times the cost, the cheapest way keeps 0.5 m more room:
        // tangent to arcs of radius 0.7 round the wall's top corners, then 1 m across the top.
        let costs = CostGrid::new(&world, 0.2, 0.5, 3.0, 0.1).unwrap();
        let g = DistanceField::new(&costs, &goal);
        let roomy = g.distance(&Point::new(2.0, 2.0)).unwrap();
        let (r, d) = (0.7f64, 40f64.sqrt()); // corner (4, 8) is sqrt(40) m from (2, 2)
        let tangent = (d * d - r * r).sqrt();
        // The arc runs from the tangent point (at the direction to (2, 2), turned back by
        // acos(r / d)) up to the corner's top at 90 degrees.
        let to_start = 2.0 * std::f64::consts::PI + (-6f64).atan2(-2.0);
        let arc = r * (to_start - (r / d).acos() - std::f64::consts::FRAC_PI_2);
        let wide = 2.0 * (tangent + arc) + 1.0;
        assert!(roomy > wide - 0.1 && roomy < wide * 1.08 + 0.1, "{roomy} vs {wide}");
        assert!(roomy > behind + 0.5, "the margin must cost something: {roomy} vs {behind}");
        // Far from every obstacle the margin changes nothing.
        let open = g.distance(&Point::new(6.0, 2.0)).unwrap();
        assert!((open - near).abs() < 1e-9, "{open} vs {near}");
        // Right beside the wall the robot is inside the margin and still has a field, dearer
        // than without the margin.
        let hugging = Point::new(3.75, 2.0);
        assert!(g.distance(&hugging).unwrap() > f.distance(&hugging).unwrap() + 0.5);

        // The descent from (2, 2) runs over free cells, a cell at a time, around the wall, about
        // as long as the field says.
        let start = Point::new(2.0, 2.0);
        let way = f.descend(&start, &goal).unwrap();
        assert_eq!((way[0], *way.last().unwrap()), (start, goal));
        assert!(way.iter().any(|p| p.y > 8.0), "the way passes over the wall");
        for w in way.windows(2) {
            assert!((w[1] - w[0]).norm() <= 0.1 * std::f64::consts::SQRT_2 + 0.08, "{:?}", w);
        }
        assert!(way[1..way.len() - 1].iter().all(|p| world.clearance(p) >= 0.2 - 0.05));
        let length: Real = way.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        assert!((length - behind).abs() < 0.3, "{length} against {behind}");
        assert!(f.reaches(&start));
        // A point walled in reaches nothing and has no way.
        let boxed =
            World::new("boxed", 10.0, 10.0, vec![Obstacle::Rect { min: [0.0, 4.0], max: [10.0, 5.0] }]).unwrap();
        let split = DistanceField::new(&OccupancyGrid::new(&boxed, 0.2, 0.1).unwrap().into(), &Point::new(5.0, 8.0));
        assert!(!split.reaches(&Point::new(5.0, 1.0)));
        assert!(split.descend(&Point::new(5.0, 1.0), &Point::new(5.0, 8.0)).is_none());
    }
}
