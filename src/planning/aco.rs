//! Ant colony optimisation on the occupancy grid (the paper's Table III compares one): ants
//! walk cell to cell from the start to the goal, drawn by pheromone and by a heuristic pull
//! toward the goal, and the shorter their walk the more pheromone they leave on it.
//!
//! The Ant System (Dorigo, Maniezzo and Colorni 1996) with its elitist ant, on the directed
//! 8-connected moves of the grid, as grid path-planning ACOs use it:
//!
//! - Each ant starts at a cell linked to the start and moves to an unvisited free neighbour
//!   `v` of its cell `u` with probability proportional to `tau(u, v)^alpha * eta(v)^beta`,
//!   `eta(v) = 1 / (distance from v to the goal + one cell)`. An ant without an unvisited
//!   neighbour steps back (its tabu list keeps the dead end closed), and the ants start only
//!   from start links joined to the goal (a flood fill decides it first), so every ant reaches
//!   the goal; no such link proves the goal unreachable at this resolution
//!   ([`PlanStatus::NoPath`]).
//! - After all `ants` of an iteration: every move evaporates, `tau <- (1 - evaporation) tau`;
//!   each ant adds `deposit * d / L` on its moves (`L` its length, `d` the straight distance
//!   from start to goal, so the amount does not depend on the map's scale), and the best walk
//!   so far adds `elitist` times its own share. Pheromone stays within
//!   `[tau_min, tau_max]` (as in the MAX-MIN Ant System, Stützle and Hoos 2000), which keeps
//!   every move possible and the colony from freezing on its first walk.
//! - The answer is the shortest walk of any ant, returned as start, cell centres, goal.
//!
//! The defaults were chosen on validation queries only (the start and goal of 12 generated
//! worlds, seeds 100000-100002 of each kind, robot radius 0.2 m, planner margin 0): mean
//! length 1.233 times A*'s on the same grid, against 1.442 for the first guess (20 ants,
//! beta 6, evaporation 0.3); the paper's maps FE and SE were not used to tune.
//!
//! Bounded by `iterations`, `stall_iterations` without a shorter walk and `max_time_s`; the
//! last makes the result depend on the machine's speed when it binds. Seeded by the caller's RNG.

use std::time::Instant;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{FieldError, Result};
use crate::sim::geometry::{Point, Real};
use crate::sim::world::World;
use crate::validate::{self, Validate};

use super::grid_graph::{GridGraph, MOVES8, Prepared, Visited, draw};
use super::plan::{Plan, PlanStatus};

/// `planner.aco`: the colony's grid and pheromone rules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AcoConfig {
    /// Cell side, metres (default 0.1). Range 0.01 to 10.
    pub resolution: Real,
    /// Ants per iteration (default 40). Range 1 to 10,000.
    pub ants: usize,
    /// Iterations at most (default 100). Range 1 to 1,000,000.
    pub iterations: usize,
    /// Iterations without a shorter walk before stopping (default 30). Range 1 to 1,000,000.
    pub stall_iterations: usize,
    /// Weight of the pheromone, exponent (default 1). Range 0 to 5 (with `tau_max` at most 1e6,
    /// the move weights stay finite).
    pub alpha: Real,
    /// Weight of the pull toward the goal, exponent (default 30: with `eta = 1 / distance`, one
    /// cell closer at 10 m is worth only 1% more, so a small exponent barely steers). Range 0
    /// to 100.
    pub beta: Real,
    /// Share of the pheromone that evaporates per iteration (default 0.5). Range 0 to 1.
    pub evaporation: Real,
    /// Pheromone an ant leaves, in units of `straight distance / walk length` (default 1).
    /// Range 0 to 1e6.
    pub deposit: Real,
    /// Extra deposits of the best walk so far, in ants (default 5). Range 0 to 1e6.
    pub elitist: Real,
    /// Pheromone on every move at the start (default 1). Range 1e-9 to tau_max.
    pub tau_initial: Real,
    /// Least pheromone a move keeps (default 0.01). Range 0 to tau_max.
    pub tau_min: Real,
    /// Most pheromone a move holds (default 20). Range tau_min to 1e6.
    pub tau_max: Real,
    /// Wall-clock limit, seconds (default 30). Range 0.001 to 3600.
    pub max_time_s: Real,
}

impl Default for AcoConfig {
    fn default() -> Self {
        Self {
            resolution: 0.1,
            ants: 40,
            iterations: 100,
            stall_iterations: 30,
            alpha: 1.0,
            beta: 30.0,
            evaporation: 0.5,
            deposit: 1.0,
            elitist: 5.0,
            tau_initial: 1.0,
            tau_min: 0.01,
            tau_max: 20.0,
            max_time_s: 30.0,
        }
    }
}

impl Validate for AcoConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("planner.aco.resolution", self.resolution, 0.01, 10.0)?;
        validate::count_in_range("planner.aco.ants", self.ants, 1, 10_000)?;
        validate::count_in_range("planner.aco.iterations", self.iterations, 1, 1_000_000)?;
        validate::count_in_range("planner.aco.stall_iterations", self.stall_iterations, 1, 1_000_000)?;
        validate::in_range("planner.aco.alpha", self.alpha, 0.0, 5.0)?;
        validate::in_range("planner.aco.beta", self.beta, 0.0, 100.0)?;
        validate::in_range("planner.aco.evaporation", self.evaporation, 0.0, 1.0)?;
        validate::in_range("planner.aco.deposit", self.deposit, 0.0, 1e6)?;
        validate::in_range("planner.aco.elitist", self.elitist, 0.0, 1e6)?;
        validate::in_range("planner.aco.tau_max", self.tau_max, 1e-9, 1e6)?;
        validate::in_range("planner.aco.tau_initial", self.tau_initial, 1e-9, self.tau_max)?;
        validate::in_range("planner.aco.tau_min", self.tau_min, 0.0, self.tau_max)?;
        validate::in_range("planner.aco.max_time_s", self.max_time_s, 1e-3, 3600.0)
    }
}

/// The colony over one grid: built once, then [`Aco::plan`] answers queries.
pub struct Aco<'w> {
    world: &'w World,
    graph: GridGraph<'w>,
    config: AcoConfig,
}

/// One ant's walk: its cells and their moves, and its length with the links.
struct Walk {
    cells: Vec<usize>,
    length: Real,
}

impl<'w> Aco<'w> {
    /// Builds the grid of `world` for a disc of `radius`.
    pub fn new(world: &'w World, radius: Real, config: &AcoConfig) -> Result<Self> {
        Ok(Self { world, graph: GridGraph::new(world, radius, config.resolution)?, config: config.clone() })
    }

    /// Lets the colony walk from `start` to `goal`; see the module docs. `nodes` of the plan
    /// counts the cells the ants expanded.
    pub fn plan<R: Rng + ?Sized>(&self, start: &Point, goal: &Point, rng: &mut R) -> Plan {
        let started = Instant::now();
        let q = match self.graph.prepare(self.world, start, goal, started) {
            Prepared::Done(plan) => return plan,
            Prepared::Search(q) => q,
        };
        let c = &self.config;
        let g = &self.graph;
        let res = g.resolution();
        // eta(v)^beta per cell, computed once.
        let pull: Vec<Real> = (0..g.cells()).map(|v| ((g.center(v) - goal).norm() + res).powf(-c.beta)).collect();
        let mut tau = vec![c.tau_initial; g.cells() * MOVES8];
        let mut visited = Visited::new(g.cells());
        let mut expanded = 0usize;
        let scale = (goal - start).norm().max(res);
        let start_weights: Vec<(usize, Real)> = q.from_start.iter().map(|&(cell, _)| (cell, pull[cell])).collect();
        let mut best: Option<Walk> = None;
        let mut stall = 0;
        for _ in 0..c.iterations {
            if started.elapsed().as_secs_f64() > c.max_time_s || stall >= c.stall_iterations {
                break;
            }
            let mut walks = Vec::with_capacity(c.ants);
            for _ in 0..c.ants {
                let Some(from) = draw(&start_weights, rng) else { break };
                let tau_ref = &tau;
                let cells = g.walk(
                    from,
                    |cell| q.to_goal.contains_key(&cell),
                    |u, k, v| tau_ref[u * MOVES8 + k].powf(c.alpha) * pull[v],
                    rng,
                    &mut visited,
                    &mut expanded,
                );
                let Some(cells) = cells else {
                    // Unreachable: every start link is joined to the goal (GridGraph::prepare).
                    return Plan::failed(PlanStatus::NoPath, started, expanded);
                };
                let links = q.from_start.iter().find(|l| l.0 == cells[0]).map_or(0.0, |l| l.1)
                    + cells.last().and_then(|l| q.to_goal.get(l)).copied().unwrap_or(0.0);
                let length =
                    links + cells.windows(2).filter_map(|w| g.move_between(w[0], w[1])).map(|m| m.1).sum::<Real>();
                walks.push(Walk { cells, length });
            }
            for t in tau.iter_mut() {
                *t *= 1.0 - c.evaporation;
            }
            let mut improved = false;
            for w in walks {
                self.lay(&mut tau, &w, c.deposit * scale / w.length.max(res));
                if best.as_ref().is_none_or(|b| w.length < b.length - 1e-12) {
                    best = Some(w);
                    improved = true;
                }
            }
            if let Some(b) = &best {
                self.lay(&mut tau, b, c.elitist * c.deposit * scale / b.length.max(res));
            }
            for t in tau.iter_mut() {
                *t = t.clamp(c.tau_min, c.tau_max);
            }
            stall = if improved { 0 } else { stall + 1 };
        }
        match best {
            Some(w) => Plan::solved(g.path(start, &w.cells, goal), started, expanded),
            None => Plan::failed(PlanStatus::BudgetExhausted, started, expanded),
        }
    }

    /// Adds `amount` of pheromone on every move of `walk`.
    fn lay(&self, tau: &mut [Real], walk: &Walk, amount: Real) {
        for w in walk.cells.windows(2) {
            if let Some((k, _)) = self.graph.move_between(w[0], w[1]) {
                tau[w[0] * MOVES8 + k] += amount;
            }
        }
    }
}
