//! Grid path planning as a reinforcement-learning task, as the DQN planners the paper compares
//! with ([13], [14]) pose it: an agent moves between the 8-connected free cells of the map's
//! occupancy grid (obstacles inflated by the robot radius and the planners' margin) from a start
//! cell to a goal cell, so its path compares with A*, GA and ACO on the same grid.
//!
//! - **Observation** (`patch^2 + 7` values): the `patch x patch` cells around the agent (1 where
//!   a move may end, -1 blocked or off the map), the unit vector to the goal, the straight
//!   distance to it scaled to [-1, 1] by `distance_scale`, and the agent's and the goal's
//!   positions in the map frame scaled to [-1, 1] by the map's size (the grid DQN planners of
//!   [13] and [14] know the cell and the goal they plan between; with a local view alone, a
//!   greedy walk behind an obstacle cannot tell which way round is shorter, measured: 15%
//!   validation success after 130,000 steps on FE and SE).
//! - **Actions**: the 8 king moves (A*'s first 8 moves). A move that is not a free move of the
//!   grid leaves the agent where it was, with the collision penalty (or ends the episode as a
//!   collision with `blocked_ends`: measured worse, since every exploratory move into a wall
//!   then ends a long episode before its goal is ever reached).
//! - **Reward**: `progress` per metre of progress along the grid's shortest path to the goal
//!   (the geodesic distance field of the goal, so walls are no trap), minus `step_penalty` per
//!   metre moved, `goal_bonus` on reaching the goal cell, `-collision_penalty` on a blocked move;
//!   episodes are cut (truncated, not terminated) after `max_steps` moves.
//!
//! Episodes start and end on free cells whose grid distance lies within
//! `scenario.min_distance..=scenario.max_distance`; with `goals` set, every episode on a map
//! ends at that map's goal (one task a map, as [13] and [14] learn it) and only the start is
//! drawn. [`GridMap`] is the grid, [`GridEpisode`] one
//! environment's state (what a checkpoint saves), and [`plan_with_policy`] the planner the
//! trained agent becomes: a greedy walk from the start to the goal.

use std::collections::BinaryHeap;
use std::time::Instant;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, FieldError, Result};
use crate::planning::astar::MOVES;
use crate::planning::grid_graph::{GridGraph, MOVES8, Prepared};
use crate::planning::{Plan, PlanStatus};
use crate::rl::DqnAgent;
use crate::sim::geometry::{Point, Real};
use crate::sim::outcome::Outcome;
use crate::sim::world::World;
use crate::validate::{self, Validate};

/// Most cells of a patch side.
const MAX_PATCH: usize = 31;

/// `[grid]`: the grid path-planning task (`task = "grid"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridTaskConfig {
    /// Cell side, metres (default 0.25). Range 0.01 to 10.
    pub resolution: Real,
    /// Side of the observed patch of cells around the agent, odd (default 9). Range 3 to 31.
    pub patch: usize,
    /// Moves before an episode is cut (default 400). Range 1 to 1,000,000.
    pub max_steps: usize,
    /// Reward per metre of progress along the goal's distance field (default 1).
    pub progress: Real,
    /// Penalty per metre moved (default 0.1).
    pub step_penalty: Real,
    /// Reward for reaching the goal cell (default 10).
    pub goal_bonus: Real,
    /// Penalty for a blocked move (default 1).
    pub collision_penalty: Real,
    /// Whether a blocked move ends the episode as a collision (default false: the agent stays
    /// in its cell).
    pub blocked_ends: bool,
    /// Straight goal distance that reads as the largest observation, metres (default 20).
    pub distance_scale: Real,
    /// One goal `[x, y]` (metres) per training map, in `map.train`'s order, or empty (the
    /// default) for a random goal every episode. Validation cases then end at these goals too.
    pub goals: Vec<[Real; 2]>,
}

impl Default for GridTaskConfig {
    fn default() -> Self {
        Self {
            resolution: 0.25,
            patch: 9,
            max_steps: 400,
            progress: 1.0,
            step_penalty: 0.1,
            goal_bonus: 10.0,
            collision_penalty: 1.0,
            blocked_ends: false,
            distance_scale: 20.0,
            goals: Vec::new(),
        }
    }
}

impl Validate for GridTaskConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("grid.resolution", self.resolution, 0.01, 10.0)?;
        validate::count_in_range("grid.patch", self.patch, 3, MAX_PATCH)?;
        if self.patch.is_multiple_of(2) {
            return Err(FieldError::new("grid.patch", self.patch, "must be odd, so the agent's cell is its centre"));
        }
        validate::count_in_range("grid.max_steps", self.max_steps, 1, 1_000_000)?;
        for (key, v) in [
            ("grid.progress", self.progress),
            ("grid.step_penalty", self.step_penalty),
            ("grid.goal_bonus", self.goal_bonus),
            ("grid.collision_penalty", self.collision_penalty),
        ] {
            validate::in_range(key, v, 0.0, 1e6)?;
        }
        validate::in_range("grid.distance_scale", self.distance_scale, 1e-3, 1e6)?;
        for (i, g) in self.goals.iter().enumerate() {
            for (k, v) in g.iter().enumerate() {
                validate::in_range(&format!("grid.goals[{i}][{k}]"), *v, -1e6, 1e6)?;
            }
        }
        Ok(())
    }
}

impl GridTaskConfig {
    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.patch * self.patch + 7
    }
}

/// The discrete actions of the task: the 8 king moves.
pub const GRID_ACTIONS: usize = MOVES8;

/// One world's grid: its free moves, owned (the environment outlives the grid search's borrow
/// of the world).
#[derive(Debug, Clone)]
pub struct GridMap {
    nx: usize,
    ny: usize,
    resolution: Real,
    adjacency: Vec<u8>,
    /// Cells that have at least one free move (where an episode may start or end).
    usable: Vec<usize>,
}

impl GridMap {
    /// The grid of `world` for a disc of `radius` at `resolution`.
    pub fn new(world: &World, radius: Real, resolution: Real) -> Result<Self> {
        Ok(Self::from_graph(&GridGraph::new(world, radius, resolution)?))
    }

    fn from_graph(g: &GridGraph<'_>) -> Self {
        let (nx, ny) = g.dims();
        let adjacency = g.adjacency().to_vec();
        let usable = (0..nx * ny).filter(|&c| adjacency[c] != 0).collect();
        Self { nx, ny, resolution: g.resolution(), adjacency, usable }
    }

    /// Cells in the grid.
    pub fn cells(&self) -> usize {
        self.nx * self.ny
    }

    /// The usable cell (one with a free move) nearest to `p`, or `None` when there is none
    /// within a cell diagonal.
    pub fn cell_near(&self, p: &Point) -> Option<usize> {
        let reach = self.resolution * std::f64::consts::SQRT_2;
        self.usable
            .iter()
            .map(|&c| (c, (self.center(c) - p).norm()))
            .filter(|&(_, d)| d <= reach)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(c, _)| c)
    }

    /// Centre of cell `c`, metres.
    pub fn center(&self, c: usize) -> Point {
        Point::new(((c % self.nx) as Real + 0.5) * self.resolution, ((c / self.nx) as Real + 0.5) * self.resolution)
    }

    /// The cell move `k` leads to from `c` when it is a free move.
    pub fn step(&self, c: usize, k: usize) -> Option<usize> {
        if k >= MOVES8 || self.adjacency[c] & (1 << k) == 0 {
            return None;
        }
        let (di, dj) = MOVES[k];
        let i = (c % self.nx) as i64 + di as i64;
        let j = (c / self.nx) as i64 + dj as i64;
        Some(j as usize * self.nx + i as usize)
    }

    fn move_length(&self, k: usize) -> Real {
        let (di, dj) = MOVES[k];
        self.resolution * ((di * di + dj * dj) as Real).sqrt()
    }

    /// Whether a move may end in cell `(i, j)` (inside the grid, with a free move out).
    fn open(&self, i: i64, j: i64) -> bool {
        i >= 0
            && j >= 0
            && (i as usize) < self.nx
            && (j as usize) < self.ny
            && self.adjacency[j as usize * self.nx + i as usize] != 0
    }

    /// Grid distance from every cell to the nearest of `goals`, metres (infinite where none is
    /// reachable): Dijkstra over the free moves, which are symmetric.
    pub fn distance_field(&self, goals: &[usize]) -> Vec<f32> {
        let mut dist = vec![Real::INFINITY; self.cells()];
        let mut open = BinaryHeap::new();
        for &g in goals {
            dist[g] = 0.0;
            open.push(Entry(0.0, g));
        }
        while let Some(Entry(d, u)) = open.pop() {
            if d > dist[u] {
                continue;
            }
            for k in 0..MOVES8 {
                if let Some(v) = self.step(u, k) {
                    let nd = d + self.move_length(k);
                    if nd < dist[v] {
                        dist[v] = nd;
                        open.push(Entry(nd, v));
                    }
                }
            }
        }
        dist.into_iter().map(|d| d as f32).collect()
    }

    /// Writes the observation of an agent in `cell` heading for `goal` into `out`.
    pub fn observe(&self, cfg: &GridTaskConfig, cell: usize, goal: &Point, out: &mut [f32]) {
        let h = (cfg.patch / 2) as i64;
        let (ci, cj) = ((cell % self.nx) as i64, (cell / self.nx) as i64);
        let mut k = 0;
        for dj in -h..=h {
            for di in -h..=h {
                out[k] = if self.open(ci + di, cj + dj) { 1.0 } else { -1.0 };
                k += 1;
            }
        }
        let to_goal = goal - self.center(cell);
        let d = to_goal.norm();
        let (ux, uy) = if d > 1e-12 { (to_goal.x / d, to_goal.y / d) } else { (0.0, 0.0) };
        out[k] = ux as f32;
        out[k + 1] = uy as f32;
        out[k + 2] = (2.0 * (d / cfg.distance_scale).min(1.0) - 1.0) as f32;
        let (w, h) = (self.nx as Real * self.resolution, self.ny as Real * self.resolution);
        let here = self.center(cell);
        for (i, v) in [here.x / w, here.y / h, goal.x / w, goal.y / h].into_iter().enumerate() {
            out[k + 3 + i] = (2.0 * v.clamp(0.0, 1.0) - 1.0) as f32;
        }
    }
}

/// A min-heap entry of the distance field.
#[derive(PartialEq)]
struct Entry(Real, usize);

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.0.total_cmp(&self.0).then_with(|| other.1.cmp(&self.1))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// One environment's episode in progress (what a checkpoint saves; the distance field is
/// recomputed from `goal` on restore).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridEpisode {
    /// Which world (index into the training worlds).
    pub map: usize,
    /// The agent's cell.
    pub cell: usize,
    /// The goal cell.
    pub goal: usize,
    /// Moves so far.
    pub steps: usize,
    /// Reward so far.
    pub reward: f64,
}

/// What one move gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridStep {
    /// The reward.
    pub reward: f64,
    /// Whether the episode ended at the goal or against an obstacle.
    pub terminated: bool,
    /// Whether it was cut by the step limit.
    pub truncated: bool,
    /// How it ended, when it did.
    pub outcome: Option<Outcome>,
}

/// An episode with its goal's distance field.
#[derive(Debug, Clone)]
pub struct GridEnv {
    /// The episode.
    pub episode: GridEpisode,
    field: Vec<f32>,
}

impl GridEnv {
    /// A fresh episode on `map` (world index `map_index`): the goal `goal` or one drawn from
    /// `rng`, a start drawn with a grid distance to it in `[min_distance, max_distance]`.
    pub fn reset<R: Rng + ?Sized>(
        grid: &GridMap,
        map_index: usize,
        goal: Option<usize>,
        min_distance: Real,
        max_distance: Real,
        rng: &mut R,
    ) -> Result<Self> {
        if grid.usable.is_empty() {
            return Err(Error::Usage(format!(
                "map {map_index} (of map.train, or map.validation) has no free cell on the grid for an episode: lower \
                 grid.resolution or planner.margin"
            )));
        }
        // A fixed goal's field is the same every draw: computed once.
        let fixed = goal.map(|g| grid.distance_field(&[g]));
        let draws = if fixed.is_some() { 1 } else { 200 };
        for _ in 0..draws {
            let goal = goal.unwrap_or_else(|| grid.usable[rng.random_range(0..grid.usable.len())]);
            let field = fixed.clone().unwrap_or_else(|| grid.distance_field(&[goal]));
            let starts: Vec<usize> = grid
                .usable
                .iter()
                .copied()
                .filter(|&c| c != goal && (min_distance..=max_distance).contains(&Real::from(field[c])))
                .collect();
            if !starts.is_empty() {
                let cell = starts[rng.random_range(0..starts.len())];
                return Ok(Self { episode: GridEpisode { map: map_index, cell, goal, steps: 0, reward: 0.0 }, field });
            }
        }
        Err(Error::Usage(match goal {
            Some(_) => format!(
                "map {map_index}: no start cell {min_distance}-{max_distance} m from its goal (grid.goals[{map_index}]) \
                 along the grid: move that goal out of the enclosed area, or widen \
                 scenario.min_distance..scenario.max_distance"
            ),
            None => format!(
                "map {map_index}: no start and goal cells {min_distance}-{max_distance} m apart along the grid in 200 \
                 draws: widen scenario.min_distance..scenario.max_distance"
            ),
        }))
    }

    /// The environment of a saved episode.
    pub fn restore(grid: &GridMap, episode: GridEpisode) -> Result<Self> {
        if episode.cell >= grid.cells() || episode.goal >= grid.cells() {
            return Err(Error::internal("a saved grid episode lies outside its grid"));
        }
        let field = grid.distance_field(&[episode.goal]);
        Ok(Self { episode, field })
    }

    /// The observation into `out`.
    pub fn observe(&self, grid: &GridMap, cfg: &GridTaskConfig, out: &mut [f32]) {
        grid.observe(cfg, self.episode.cell, &grid.center(self.episode.goal), out);
    }

    /// Moves by action `k`.
    pub fn step(&mut self, grid: &GridMap, cfg: &GridTaskConfig, k: usize) -> GridStep {
        let e = &mut self.episode;
        e.steps += 1;
        let (reward, terminated, outcome) = match grid.step(e.cell, k) {
            None if cfg.blocked_ends => (-cfg.collision_penalty, true, Some(Outcome::Collided)),
            None => (-cfg.collision_penalty, false, None),
            Some(next) => {
                let progress = Real::from(self.field[e.cell] - self.field[next]);
                e.cell = next;
                let mut r = cfg.progress * progress - cfg.step_penalty * grid.move_length(k);
                if next == e.goal {
                    r += cfg.goal_bonus;
                    (r, true, Some(Outcome::Arrived))
                } else {
                    (r, false, None)
                }
            }
        };
        let truncated = !terminated && e.steps >= cfg.max_steps;
        e.reward += reward;
        GridStep { reward, terminated, truncated, outcome: outcome.or(truncated.then_some(Outcome::TimedOut)) }
    }
}

/// Plans from `start` to `goal` on `world` with the trained grid agent: the greedy walk from
/// the cell next to the start until a cell linked to the goal, as start, cell centres, goal.
/// A blocked move, a cell entered a third time (the walk loops) or `max_steps` moves end in
/// [`PlanStatus::BudgetExhausted`]; an unusable start or goal gets its status as every planner
/// gives it, and a goal no chain of free moves reaches [`PlanStatus::NoPath`] (the grid's flood
/// fill, before any walk).
pub fn plan_with_policy(
    agent: &DqnAgent,
    world: &World,
    radius: Real,
    cfg: &GridTaskConfig,
    start: &Point,
    goal: &Point,
) -> Result<Plan> {
    let started = Instant::now();
    let graph = GridGraph::new(world, radius, cfg.resolution)?;
    let q = match graph.prepare(world, start, goal, started) {
        Prepared::Done(plan) => return Ok(plan),
        Prepared::Search(q) => q,
    };
    let grid = GridMap::from_graph(&graph);
    // The start link nearest the start; the goal as training showed goals, a cell centre (of
    // the goal link nearest the goal).
    // Ties go to the lower cell index, so the answer does not depend on the hash map's order.
    let nearest = |links: &mut dyn Iterator<Item = (usize, Real)>| {
        links.min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0))).map(|l| l.0)
    };
    let (Some(first), Some(goal_cell)) =
        (nearest(&mut q.from_start.iter().copied()), nearest(&mut q.to_goal.iter().map(|(&c, &d)| (c, d))))
    else {
        return Ok(Plan::failed(PlanStatus::NoPath, started, 0));
    };
    let seen_goal = grid.center(goal_cell);
    let mut cells = vec![first];
    let mut visits = vec![0u8; grid.cells()];
    visits[first] = 1;
    let mut obs = vec![0.0f32; cfg.obs_dim()];
    let mut cell = first;
    for moves in 0..=cfg.max_steps {
        if q.to_goal.contains_key(&cell) {
            return Ok(Plan::solved(graph.path(start, &cells, goal), started, cells.len()));
        }
        if moves == cfg.max_steps {
            break;
        }
        grid.observe(cfg, cell, &seen_goal, &mut obs);
        let k = agent.greedy(&obs, 1)?[0];
        let Some(next) = grid.step(cell, k) else { break };
        visits[next] = visits[next].saturating_add(1);
        if visits[next] > 2 {
            break;
        }
        cells.push(next);
        cell = next;
    }
    Ok(Plan::failed(PlanStatus::BudgetExhausted, started, cells.len()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::world::Obstacle;
    use rand::SeedableRng;

    fn grid() -> (World, GridMap) {
        let w = World::new("wall", 6.0, 4.0, vec![Obstacle::Rect { min: [2.9, 0.0], max: [3.1, 3.0] }]).unwrap();
        let g = GridMap::new(&w, 0.2, 0.25).unwrap();
        (w, g)
    }

    #[test]
    fn the_distance_field_goes_around_walls() {
        let (_, g) = grid();
        let cell_at = |x: Real, y: Real| (y / 0.25) as usize * g.nx + (x / 0.25) as usize;
        let (a, b) = (cell_at(1.0, 1.0), cell_at(5.0, 1.0));
        let field = g.distance_field(&[b]);
        let straight = (g.center(a) - g.center(b)).norm();
        // Around the wall's end at y = 3 (plus the inflation): about 2 sqrt(2^2 + 2.5^2) = 6.4 m
        // against the straight 4 m.
        assert!(f64::from(field[a]) > straight + 2.0, "{} vs {straight}", field[a]);
        assert_eq!(field[b], 0.0);
    }

    #[test]
    fn episodes_reward_progress_and_end_at_goals_and_walls() {
        let (_, g) = grid();
        let cfg = GridTaskConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut env = GridEnv::reset(&g, 0, None, 1.0, 3.0, &mut rng).unwrap();
        let d0 = env.field[env.episode.cell];
        assert!((1.0..=3.0).contains(&f64::from(d0)));
        // Following the field downhill reaches the goal with the bonus.
        let mut total = 0.0;
        loop {
            let c = env.episode.cell;
            let k = (0..8)
                .filter(|&k| g.step(c, k).is_some())
                .min_by(|&a, &b| env.field[g.step(c, a).unwrap()].total_cmp(&env.field[g.step(c, b).unwrap()]));
            let s = env.step(&g, &cfg, k.unwrap());
            total += s.reward;
            if s.terminated {
                assert_eq!(s.outcome, Some(Outcome::Arrived));
                break;
            }
        }
        // Progress equals the distance moved on a shortest path: the reward is d0 minus the step
        // penalty on it, plus the bonus.
        let want = (1.0 - cfg.step_penalty) * f64::from(d0) + cfg.goal_bonus;
        assert!((total - want).abs() < 1e-4, "{total} vs {want}");
        // A blocked move bumps (the agent stays), or ends the episode as a collision.
        let corner = 0;
        let mut env =
            GridEnv::restore(&g, GridEpisode { map: 0, cell: corner, goal: 5, steps: 0, reward: 0.0 }).unwrap();
        let blocked = (0..8).find(|&k| g.step(corner, k).is_none()).unwrap();
        let s = env.step(&g, &cfg, blocked);
        assert!(!s.terminated && s.outcome.is_none() && s.reward == -cfg.collision_penalty);
        assert_eq!(env.episode.cell, corner);
        let ends = GridTaskConfig { blocked_ends: true, ..cfg.clone() };
        let s = env.step(&g, &ends, blocked);
        assert!(s.terminated && s.outcome == Some(Outcome::Collided));
    }

    #[test]
    fn the_patch_reads_walls_and_the_goal_direction() {
        let (_, g) = grid();
        let cfg = GridTaskConfig { patch: 3, ..GridTaskConfig::default() };
        let mut out = vec![0.0; cfg.obs_dim()];
        // Cell (0, 0): the row and column below and left of it are off the map.
        g.observe(&cfg, 0, &Point::new(5.0, 0.125), &mut out);
        assert_eq!(&out[..3], &[-1.0, -1.0, -1.0]);
        assert_eq!(out[3], -1.0);
        assert!((out[9] - 1.0).abs() < 1e-6 && out[10].abs() < 1e-6, "{out:?}");
        assert!(GridTaskConfig { patch: 4, ..GridTaskConfig::default() }.validate().is_err());
    }
}
