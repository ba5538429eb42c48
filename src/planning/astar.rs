//! A* on an occupancy grid of the map, obstacles inflated by the robot radius, 8- or
//! 16-connected.
//!
//! A cell is free when the robot's disc centred on the cell centre is free (the exact clearance
//! query, [`World::is_free`]). The grid is filled by a quadtree over blocks of cells: clearance
//! is 1-Lipschitz, so one query at a block's centre decides the whole block when the clearance
//! there differs from the robot radius by more than the block's half-diagonal; only blocks
//! near the inflated boundary are split down to single cells. The result equals one clearance
//! query per cell, at a fraction of the queries. Each cell keeps a lower bound on its
//! clearance margin so most edges are certified free without a geometry query; the rest are
//! checked exactly with [`World::segment_free`], so the path is collision-free between cell
//! centres too, not only at them.

use std::collections::BinaryHeap;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{Error, FieldError, Result};
use crate::sim::geometry::{CONTACT_TOLERANCE, Point, Real};
use crate::sim::world::World;
use crate::validate::{self, Validate};

use super::graph::Open;
use super::path::Path;
use super::plan::{Plan, PlanStatus, check_query};

/// Largest grid accepted, cells (a 20 m x 15 m map at 0.05 m has 120,000).
pub const MAX_GRID_CELLS: usize = 20_000_000;
/// Cells subtracted from the octile heuristic: its largest overestimate of a straight goal
/// link, 0.0824 x 1.5 sqrt 2 = 0.175 cells, rounded up.
const OCTILE_SLACK: Real = 0.2;
/// Margin stored for a blocked cell whose exact margin is not needed.
const BLOCKED: f32 = -1.0;

/// `planner.astar`: grid resolution and neighbourhood.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AstarConfig {
    /// Cell side, metres (default 0.05, a quarter of the robot radius). Range 0.001 to 10.
    pub resolution: Real,
    /// Neighbours per cell: 8 (king moves) or 16 (king and knight moves, paths closer to
    /// straight lines). Default 8.
    pub connectivity: usize,
}

impl Default for AstarConfig {
    fn default() -> Self {
        Self { resolution: 0.05, connectivity: 8 }
    }
}

impl Validate for AstarConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("planner.astar.resolution", self.resolution, 1e-3, 10.0)?;
        if self.connectivity != 8 && self.connectivity != 16 {
            return Err(FieldError::new("planner.astar.connectivity", self.connectivity, "must be 8 or 16"));
        }
        Ok(())
    }
}

/// The largest `f32` not above `x` (for `x >= 0`), so a stored clearance bound never claims more
/// than the `f64` computation proved.
fn round_down(x: Real) -> f32 {
    let f = x as f32;
    if f as Real > x { f.next_down() } else { f }
}

/// Moves of the 16-neighbourhood; the first 8 are the 8-neighbourhood.
pub(crate) const MOVES: [(i32, i32); 16] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
    (2, 1),
    (2, -1),
    (-2, 1),
    (-2, -1),
    (1, 2),
    (1, -2),
    (-1, 2),
    (-1, -2),
];

/// The map as free and blocked cells for one robot radius.
#[derive(Debug, Clone)]
pub struct OccupancyGrid {
    resolution: Real,
    radius: Real,
    nx: usize,
    ny: usize,
    /// Per cell, a lower bound on `clearance(centre) - radius` (metres) if the cell is free,
    /// or a negative number if it is blocked.
    margin: Vec<f32>,
    /// Clearance queries the fill needed.
    queries: usize,
}

impl OccupancyGrid {
    /// Rasterises `world` for a disc of `radius` at `resolution` metres per cell.
    ///
    /// Fails if the grid would exceed [`MAX_GRID_CELLS`].
    pub fn new(world: &World, radius: Real, resolution: Real) -> Result<Self> {
        let nx = (world.width() / resolution).ceil().max(1.0);
        let ny = (world.height() / resolution).ceil().max(1.0);
        if nx * ny > MAX_GRID_CELLS as Real || (nx * ny).is_nan() {
            return Err(Error::Usage(format!(
                "a {} m x {} m map at {resolution} m per cell needs {:.0} cells, more than {MAX_GRID_CELLS}: raise the cell size (planner.astar.resolution for A*, reward.geodesic_resolution for geodesic progress)",
                world.width(),
                world.height(),
                nx * ny
            )));
        }
        let (nx, ny) = (nx as usize, ny as usize);
        let mut grid = Self { resolution, radius, nx, ny, margin: vec![BLOCKED; nx * ny], queries: 0 };
        let size = nx.max(ny).next_power_of_two();
        grid.fill(world, 0, 0, size);
        Ok(grid)
    }

    /// Decides the cells of the `size` x `size` block at `(i0, j0)` (clipped to the grid).
    fn fill(&mut self, world: &World, i0: usize, j0: usize, size: usize) {
        if i0 >= self.nx || j0 >= self.ny {
            return;
        }
        let (i1, j1) = ((i0 + size).min(self.nx), (j0 + size).min(self.ny));
        // Centre of the block's cell centres and the largest distance from it to one of them.
        let cx = (i0 + i1) as Real * 0.5 * self.resolution;
        let cy = (j0 + j1) as Real * 0.5 * self.resolution;
        let half_diag = 0.5 * self.resolution * (((i1 - i0 - 1).pow(2) + (j1 - j0 - 1).pow(2)) as Real).sqrt();
        let m = world.clearance(&Point::new(cx, cy)) - self.radius;
        self.queries += 1;
        if size == 1 {
            self.margin[j0 * self.nx + i0] = if m >= -CONTACT_TOLERANCE { round_down(m.max(0.0)) } else { BLOCKED };
            return;
        }
        // clearance(c) >= clearance(centre) - |c - centre| (1-Lipschitz), and <= + |c - centre|.
        if m - half_diag > 0.0 {
            let lower = round_down(m - half_diag);
            for j in j0..j1 {
                self.margin[j * self.nx + i0..j * self.nx + i1].fill(lower);
            }
            return;
        }
        if m + half_diag < -CONTACT_TOLERANCE {
            // Blocked cells are already BLOCKED.
            return;
        }
        let h = size / 2;
        for (di, dj) in [(0, 0), (h, 0), (0, h), (h, h)] {
            self.fill(world, i0 + di, j0 + dj, h);
        }
    }

    /// Cells along x and y.
    pub fn dims(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    /// Cell side, metres.
    pub fn resolution(&self) -> Real {
        self.resolution
    }

    /// Robot radius the grid was inflated by, metres.
    pub fn radius(&self) -> Real {
        self.radius
    }

    /// Clearance queries the fill used (compare with the cell count).
    pub fn queries(&self) -> usize {
        self.queries
    }

    /// Whether cell `(i, j)` is free; cells outside the grid are blocked.
    pub fn is_free(&self, i: i64, j: i64) -> bool {
        i >= 0
            && j >= 0
            && (i as usize) < self.nx
            && (j as usize) < self.ny
            && self.margin_at(i as usize, j as usize) >= 0.0
    }

    fn margin_at(&self, i: usize, j: usize) -> f32 {
        self.margin[j * self.nx + i]
    }

    /// Number of free cells.
    pub fn free_cells(&self) -> usize {
        self.margin.iter().filter(|m| **m >= 0.0).count()
    }

    /// Centre of cell `(i, j)`, metres.
    pub fn center(&self, i: usize, j: usize) -> Point {
        Point::new((i as Real + 0.5) * self.resolution, (j as Real + 0.5) * self.resolution)
    }

    /// The cell containing `p`, clamped to the grid.
    pub(crate) fn cell_of(&self, p: &Point) -> (usize, usize) {
        let i = (p.x / self.resolution).floor().clamp(0.0, (self.nx - 1) as Real) as usize;
        let j = (p.y / self.resolution).floor().clamp(0.0, (self.ny - 1) as Real) as usize;
        (i, j)
    }
}

/// Grid A* over one world: the grid is built once, then [`GridAstar::plan`] answers queries.
#[derive(Debug, Clone)]
pub struct GridAstar<'w> {
    world: &'w World,
    grid: OccupancyGrid,
    config: AstarConfig,
}

impl<'w> GridAstar<'w> {
    /// Builds the grid of `world` for a disc of `radius`.
    pub fn new(world: &'w World, radius: Real, config: &AstarConfig) -> Result<Self> {
        Ok(Self { world, grid: OccupancyGrid::new(world, radius, config.resolution)?, config: config.clone() })
    }

    /// The occupancy grid.
    pub fn grid(&self) -> &OccupancyGrid {
        &self.grid
    }

    /// Whether the straight move between the centres of cells `a` and `b` (both free) is free:
    /// certified by the cells' clearance bounds when they suffice, else checked exactly.
    pub(crate) fn edge_free(&self, a: (usize, usize), b: (usize, usize), len: Real) -> bool {
        // Every point of the segment is within len/2 of an end... and clearance is 1-Lipschitz:
        // the segment's clearance is at least (m_a + m_b - len) / 2 above the radius.
        let (ma, mb) = (self.grid.margin_at(a.0, a.1) as Real, self.grid.margin_at(b.0, b.1) as Real);
        if ma + mb >= len {
            return true;
        }
        self.world.segment_free(&self.grid.center(a.0, a.1), &self.grid.center(b.0, b.1), self.grid.radius)
    }

    /// Cells next to `p` (its own and the 8 around it) whose centres it reaches by a free
    /// straight segment, with the segment lengths.
    pub(crate) fn links(&self, p: &Point) -> Vec<(usize, Real)> {
        let (ci, cj) = self.grid.cell_of(p);
        let mut out = Vec::new();
        for dj in -1i64..=1 {
            for di in -1i64..=1 {
                let (i, j) = (ci as i64 + di, cj as i64 + dj);
                if self.grid.is_free(i, j) {
                    let c = self.grid.center(i as usize, j as usize);
                    if self.world.segment_free(p, &c, self.grid.radius) {
                        out.push((j as usize * self.grid.nx + i as usize, (c - p).norm()));
                    }
                }
            }
        }
        out
    }

    /// Plans from `start` to `goal`; the path runs start, cell centres, goal.
    ///
    /// Bounded by the cell count: each cell is expanded at most once, so a walled-in goal ends
    /// with [`PlanStatus::NoPath`] after the reachable cells are exhausted.
    pub fn plan(&self, start: &Point, goal: &Point) -> Plan {
        let started = Instant::now();
        if let Some(status) = check_query(self.world, self.grid.radius, start, goal) {
            return Plan::failed(status, started, 0);
        }
        let nx = self.grid.nx;
        let res = self.grid.resolution;
        if (start - goal).norm() <= 2.0 * res && self.world.segment_free(start, goal, self.grid.radius) {
            return Plan::solved(Path::new(vec![*start, *goal]), started, 0);
        }
        let from_start = self.links(start);
        let to_goal = self.links(goal);
        if from_start.is_empty() || to_goal.is_empty() {
            return Plan::failed(PlanStatus::NoPath, started, 0);
        }
        let n = nx * self.grid.ny;
        // Nodes 0..n are cells, n is the goal (the start is never re-entered).
        let goal_node = n;
        let mut to_goal_cost = std::collections::HashMap::with_capacity(to_goal.len());
        for &(c, d) in &to_goal {
            to_goal_cost.insert(c, d);
        }
        let mut g = vec![Real::INFINITY; n + 1];
        let mut parent = vec![u32::MAX; n + 1];
        let mut closed = vec![false; n + 1];
        let (gi, gj) = (goal.x / res, goal.y / res);
        let eight = self.config.connectivity == 8;
        // Octile distance is exact for 8-connected moves but overestimates the final straight
        // link to the goal (at most 1.5 sqrt 2 cells long) by up to 8.2% of it, so it is
        // lowered by OCTILE_SLACK cells to stay admissible. Euclidean for 16 is admissible.
        let h = |c: usize| -> Real {
            let (i, j) = ((c % nx) as Real + 0.5, (c / nx) as Real + 0.5);
            let (dx, dy) = ((i - gi).abs(), (j - gj).abs());
            let cells = if eight {
                dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)
            } else {
                (dx * dx + dy * dy).sqrt()
            };
            if eight { (cells - OCTILE_SLACK).max(0.0) * res } else { cells * res }
        };
        let mut open = BinaryHeap::new();
        for &(c, d) in &from_start {
            if d < g[c] {
                g[c] = d;
                parent[c] = u32::MAX;
                open.push(Open { f: d + h(c), node: c as u32 });
            }
        }
        let moves = &MOVES[..self.config.connectivity];
        let lengths: Vec<Real> = moves.iter().map(|(di, dj)| res * ((di * di + dj * dj) as Real).sqrt()).collect();
        let mut expanded = 0usize;
        while let Some(Open { node, .. }) = open.pop() {
            let u = node as usize;
            if closed[u] {
                continue;
            }
            closed[u] = true;
            if u == goal_node {
                let mut cells = Vec::new();
                let mut cur = parent[goal_node];
                while cur != u32::MAX {
                    cells.push(cur as usize);
                    cur = parent[cur as usize];
                }
                cells.reverse();
                let mut pts = Vec::with_capacity(cells.len() + 2);
                pts.push(*start);
                pts.extend(cells.iter().map(|&c| self.grid.center(c % nx, c / nx)));
                pts.push(*goal);
                return Plan::solved(Path::new(pts), started, expanded);
            }
            expanded += 1;
            if let Some(&d) = to_goal_cost.get(&u) {
                let cand = g[u] + d;
                if cand < g[goal_node] {
                    g[goal_node] = cand;
                    parent[goal_node] = u as u32;
                    open.push(Open { f: cand, node: goal_node as u32 });
                }
            }
            let (ui, uj) = (u % nx, u / nx);
            for (k, &(di, dj)) in moves.iter().enumerate() {
                let (vi, vj) = (ui as i64 + di as i64, uj as i64 + dj as i64);
                if !self.grid.is_free(vi, vj) {
                    continue;
                }
                let v = vj as usize * nx + vi as usize;
                let cand = g[u] + lengths[k];
                if closed[v] || cand >= g[v] {
                    continue;
                }
                if !self.edge_free((ui, uj), (vi as usize, vj as usize), lengths[k]) {
                    continue;
                }
                g[v] = cand;
                parent[v] = u as u32;
                open.push(Open { f: cand + h(v), node: v as u32 });
            }
        }
        Plan::failed(PlanStatus::NoPath, started, expanded)
    }
}
