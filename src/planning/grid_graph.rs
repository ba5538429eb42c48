//! The 8-connected graph of an occupancy grid that the population planners (GA, ACO) search:
//! the free moves of every cell decided once, the links of a query's start and goal to the
//! cells around them, a randomised depth-first walk, and cell chains turned into paths.
//!
//! The moves are those grid A* makes at connectivity 8 (the same grid, the same exact edge
//! checks, `GridAstar::edge_free`), so GA, ACO and A* answer on one graph and their paths
//! compare by length alone.

use std::collections::HashMap;
use std::time::Instant;

use rand::Rng;

use crate::error::Result;
use crate::sim::geometry::{Point, Real};
use crate::sim::world::World;

use super::astar::{AstarConfig, GridAstar, MOVES};
use super::path::Path;
use super::plan::{Plan, PlanStatus, check_query};

/// The 8-neighbourhood: the first 8 of A*'s moves.
pub(crate) const MOVES8: usize = 8;

/// The free moves of every cell of one grid.
pub(crate) struct GridGraph<'w> {
    astar: GridAstar<'w>,
    /// Per cell, bit `k` set when move `MOVES[k]` leads to a free cell along a free segment.
    adjacency: Vec<u8>,
    nx: usize,
    ny: usize,
    /// Length of move `k`, metres.
    lengths: [Real; MOVES8],
}

/// A query on the graph: the cells its start and goal link to, with the link lengths.
pub(crate) struct Query {
    /// Cells linked to the start, `(cell, metres)`.
    pub from_start: Vec<(usize, Real)>,
    /// Cells linked to the goal, by cell.
    pub to_goal: HashMap<usize, Real>,
}

/// What a query needs before any search: an answer already (a bad start or goal, a goal next to
/// the start, no link at all), or the links to search between.
pub(crate) enum Prepared {
    /// The plan is decided without a search.
    Done(Plan),
    /// Search between these links.
    Search(Query),
}

impl<'w> GridGraph<'w> {
    /// The graph of `world` for a disc of `radius` at `resolution` metres per cell.
    pub fn new(world: &'w World, radius: Real, resolution: Real) -> Result<Self> {
        let astar = GridAstar::new(world, radius, &AstarConfig { resolution, connectivity: MOVES8 })?;
        let (nx, ny) = astar.grid().dims();
        let mut lengths = [0.0; MOVES8];
        for (k, (di, dj)) in MOVES[..MOVES8].iter().enumerate() {
            lengths[k] = resolution * ((di * di + dj * dj) as Real).sqrt();
        }
        let mut adjacency = vec![0u8; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                if !astar.grid().is_free(i as i64, j as i64) {
                    continue;
                }
                for (k, (di, dj)) in MOVES[..MOVES8].iter().enumerate() {
                    let (vi, vj) = (i as i64 + *di as i64, j as i64 + *dj as i64);
                    if astar.grid().is_free(vi, vj) && astar.edge_free((i, j), (vi as usize, vj as usize), lengths[k]) {
                        adjacency[j * nx + i] |= 1 << k;
                    }
                }
            }
        }
        Ok(Self { astar, adjacency, nx, ny, lengths })
    }

    /// Per cell, the free moves as bits (bit `k` for `MOVES[k]`, the 8-neighbourhood).
    pub fn adjacency(&self) -> &[u8] {
        &self.adjacency
    }

    /// Cells in the grid.
    pub fn cells(&self) -> usize {
        self.nx * self.ny
    }

    /// Cells along x and y.
    pub fn dims(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    /// Cell side, metres.
    pub fn resolution(&self) -> Real {
        self.astar.grid().resolution()
    }

    /// Centre of cell `c`.
    pub fn center(&self, c: usize) -> Point {
        self.astar.grid().center(c % self.nx, c / self.nx)
    }

    /// The free moves out of `c`: `(move index, next cell, metres)`.
    pub fn neighbours(&self, c: usize) -> impl Iterator<Item = (usize, usize, Real)> + '_ {
        let mask = self.adjacency[c];
        (0..MOVES8).filter(move |k| mask & (1 << k) != 0).map(move |k| {
            let (di, dj) = MOVES[k];
            let v = (c / self.nx) as i64 + dj as i64;
            let u = (c % self.nx) as i64 + di as i64;
            (k, v as usize * self.nx + u as usize, self.lengths[k])
        })
    }

    /// The move from `a` to `b` when they are 8-neighbours joined by a free move.
    pub fn move_between(&self, a: usize, b: usize) -> Option<(usize, Real)> {
        self.neighbours(a).find(|&(_, v, _)| v == b).map(|(k, _, len)| (k, len))
    }

    /// Decides what can be decided before a search (the query's start and goal, a goal within
    /// two cells of the start, points that link to no cell), as grid A* does, and keeps only
    /// the start links from which a goal link can be reached (one flood fill from the goal
    /// links over the free moves, which are symmetric): none left proves that no chain exists
    /// at this resolution ([`PlanStatus::NoPath`]), and a walk from a kept link always ends at
    /// the goal.
    pub fn prepare(&self, world: &World, start: &Point, goal: &Point, started: Instant) -> Prepared {
        let radius = self.astar.grid().radius();
        if let Some(status) = check_query(world, radius, start, goal) {
            return Prepared::Done(Plan::failed(status, started, 0));
        }
        if (start - goal).norm() <= 2.0 * self.resolution() && world.segment_free(start, goal, radius) {
            return Prepared::Done(Plan::solved(Path::new(vec![*start, *goal]), started, 0));
        }
        let to_goal: HashMap<usize, Real> = self.astar.links(goal).into_iter().collect();
        let reachable = self.reachable_from(to_goal.keys().copied());
        let from_start: Vec<(usize, Real)> = self.astar.links(start).into_iter().filter(|l| reachable[l.0]).collect();
        if from_start.is_empty() || to_goal.is_empty() {
            return Prepared::Done(Plan::failed(PlanStatus::NoPath, started, 0));
        }
        Prepared::Search(Query { from_start, to_goal })
    }

    /// Which cells a chain of free moves joins to one of `seeds`.
    fn reachable_from(&self, seeds: impl Iterator<Item = usize>) -> Vec<bool> {
        let mut seen = vec![false; self.cells()];
        let mut stack: Vec<usize> = seeds.collect();
        for &s in &stack {
            seen[s] = true;
        }
        while let Some(u) = stack.pop() {
            for (_, v, _) in self.neighbours(u) {
                if !seen[v] {
                    seen[v] = true;
                    stack.push(v);
                }
            }
        }
        seen
    }

    /// The path start, cell centres of `chain`, goal.
    pub fn path(&self, start: &Point, chain: &[usize], goal: &Point) -> Path {
        let mut points = Vec::with_capacity(chain.len() + 2);
        points.push(*start);
        points.extend(chain.iter().map(|&c| self.center(c)));
        points.push(*goal);
        Path::new(points)
    }

    /// A randomised depth-first walk from `from` until `done(cell)`: at each cell the next one
    /// is drawn among the unvisited free neighbours with probability proportional to
    /// `weight(cell, move, next)`; a cell without one is left again (backtracking). Returns the
    /// walk without its dead ends, or `None` once every cell reachable from `from` was visited
    /// without `done` (then no chain exists). Visits each cell at most once, so it ends within
    /// the cell count; `expanded` counts the cells it left.
    pub fn walk<R: Rng + ?Sized>(
        &self,
        from: usize,
        done: impl Fn(usize) -> bool,
        mut weight: impl FnMut(usize, usize, usize) -> Real,
        rng: &mut R,
        visited: &mut Visited,
        expanded: &mut usize,
    ) -> Option<Vec<usize>> {
        let stamp = visited.next();
        let visited = &mut visited.marks;
        let mut stack = vec![from];
        visited[from] = stamp;
        let mut options: Vec<(usize, Real)> = Vec::with_capacity(MOVES8);
        while let Some(&u) = stack.last() {
            if done(u) {
                return Some(stack);
            }
            *expanded += 1;
            options.clear();
            for (k, v, _) in self.neighbours(u) {
                if visited[v] != stamp {
                    options.push((v, weight(u, k, v).max(0.0)));
                }
            }
            match draw(&options, rng) {
                Some(v) => {
                    visited[v] = stamp;
                    stack.push(v);
                }
                None => {
                    stack.pop();
                }
            }
        }
        None
    }
}

/// Which cells a walk visited, reused from walk to walk without clearing: a cell is visited
/// when its mark equals the walk's stamp.
pub(crate) struct Visited {
    marks: Vec<u32>,
    stamp: u32,
}

impl Visited {
    /// Marks for `cells` cells.
    pub fn new(cells: usize) -> Self {
        Self { marks: vec![0; cells], stamp: 0 }
    }

    /// A stamp no cell holds yet.
    fn next(&mut self) -> u32 {
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.marks.fill(0);
            self.stamp = 1;
        }
        self.stamp
    }
}

/// One of `options` drawn with probability proportional to its weight (uniformly when all
/// weights are zero), or `None` when there are none.
pub(crate) fn draw<R: Rng + ?Sized>(options: &[(usize, Real)], rng: &mut R) -> Option<usize> {
    let total: Real = options.iter().map(|o| o.1).sum();
    if options.is_empty() {
        return None;
    }
    if !(total > 0.0 && total.is_finite()) {
        return Some(options[rng.random_range(0..options.len())].0);
    }
    let mut x = rng.random_range(0.0..total);
    for &(v, w) in options {
        if x < w {
            return Some(v);
        }
        x -= w;
    }
    options.last().map(|o| o.0)
}

/// Removes the loops of a cell chain: where a cell comes again, the part between its two
/// visits is cut, so every cell appears once.
pub(crate) fn remove_loops(chain: &mut Vec<usize>) {
    let mut at: HashMap<usize, usize> = HashMap::with_capacity(chain.len());
    let mut out: Vec<usize> = Vec::with_capacity(chain.len());
    for &c in chain.iter() {
        if let Some(&i) = at.get(&c) {
            for dropped in out.drain(i + 1..) {
                at.remove(&dropped);
            }
        } else {
            at.insert(c, out.len());
            out.push(c);
        }
    }
    *chain = out;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loops_are_cut_back_to_the_first_visit() {
        let mut c = vec![1, 2, 3, 4, 2, 5, 6, 5, 7];
        remove_loops(&mut c);
        assert_eq!(c, vec![1, 2, 5, 7]);
        let mut c = vec![3, 3, 3];
        remove_loops(&mut c);
        assert_eq!(c, vec![3]);
    }

    #[test]
    fn draw_follows_the_weights() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let opts = [(10, 1.0), (20, 3.0), (30, 0.0)];
        let mut counts = [0usize; 3];
        for _ in 0..4000 {
            match draw(&opts, &mut rng) {
                Some(10) => counts[0] += 1,
                Some(20) => counts[1] += 1,
                _ => counts[2] += 1,
            }
        }
        assert_eq!(counts[2], 0, "a zero weight is never drawn");
        assert!((2700..3300).contains(&counts[1]), "{counts:?}");
        assert_eq!(draw(&[], &mut rng), None);
        assert_eq!(draw(&[(5, 0.0)], &mut rng), Some(5));
    }
}
