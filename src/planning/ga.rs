//! A genetic algorithm on the occupancy grid (the paper's Table III compares one): a population
//! of cell chains from the start to the goal, bred by tournament selection, crossover at a
//! shared cell and three mutations, judged by length plus a collision penalty.
//!
//! The scheme is the grid-path GA of the robot path-planning literature (paths as sequences of
//! free cells, crossover where two parents share a cell, mutations that reroute or straighten a
//! stretch, loops cut after each operator; Goldberg 1989 for the operators, Tuncer and Yildirim
//! 2012 for the path encoding):
//!
//! - **Initial population**: randomised depth-first walks from the start toward the goal
//!   (each step drawn among the unvisited neighbours with weight `1 / (distance to goal)^bias`),
//!   so every individual is a collision-free chain. The walks start only from start links
//!   joined to the goal (a flood fill decides it first); none proves the goal unreachable at
//!   this resolution ([`PlanStatus::NoPath`]).
//! - **Selection**: tournaments of `tournament` individuals; the `elite` best pass unchanged.
//! - **Crossover** (probability `crossover`): at a cell both parents visit, the head of one and
//!   the tail of the other.
//! - **Mutation** (each with its probability): *reroute* replaces the stretch between two
//!   cells by a new walk between them; *straighten* replaces it by the grid line between
//!   them, which may cross obstacles (each blocked move costs `collision_penalty` metres, so
//!   such individuals lose tournaments but may be repaired by later operators); *delete*
//!   drops a cell whose neighbours are joined by a free move.
//! - **Fitness**: chain length in metres plus the penalty; the answer is the shortest
//!   collision-free chain ever seen, returned as start, cell centres, goal.
//!
//! The defaults were chosen on validation queries only (the start and goal of 12 generated
//! worlds, seeds 100000-100002 of each kind, robot radius 0.2 m, planner margin 0): mean
//! length 1.185 times A*'s on the same grid, against 1.257 for the first guess (bias 2,
//! straighten and delete 0.3); the paper's maps FE and SE were not used to tune.
//!
//! Bounded by `generations`, `stall_generations` without improvement and `max_time_s`; the
//! last makes the result depend on the machine's speed when it binds (the defaults stop on the
//! first two well before it on the shipped maps). Seeded by the caller's RNG.

use std::time::Instant;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{FieldError, Result};
use crate::sim::geometry::{Point, Real};
use crate::sim::world::World;
use crate::validate::{self, Validate};

use super::grid_graph::{GridGraph, Prepared, Query, Visited, remove_loops};
use super::plan::{Plan, PlanStatus};

/// `planner.ga`: the genetic algorithm's grid and breeding.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GaConfig {
    /// Cell side, metres (default 0.1). Range 0.01 to 10.
    pub resolution: Real,
    /// Individuals per generation (default 40). Range 2 to 10,000.
    pub population: usize,
    /// Generations at most (default 300). Range 1 to 1,000,000.
    pub generations: usize,
    /// Generations without a shorter collision-free chain before stopping (default 60).
    /// Range 1 to 1,000,000.
    pub stall_generations: usize,
    /// Individuals per tournament (default 3). Range 1 to the population.
    pub tournament: usize,
    /// Best individuals copied unchanged into the next generation (default 2). Range 0 to the
    /// population.
    pub elite: usize,
    /// Probability that two parents are crossed (default 0.8). Range 0 to 1.
    pub crossover: Real,
    /// Probability of the reroute mutation per child (default 0.2). Range 0 to 1.
    pub reroute: Real,
    /// Probability of the straighten mutation per child (default 0.6). Range 0 to 1.
    pub straighten: Real,
    /// Probability of the delete mutation per child (default 0.6). Range 0 to 1.
    pub delete: Real,
    /// Exponent of the walks' pull toward their target (default 6): 0 is a uniform random
    /// walk, large values a greedy descent. Range 0 to 50.
    pub bias: Real,
    /// Penalty per move through an obstacle, metres (default 10). Range 0 to 1e6.
    pub collision_penalty: Real,
    /// Wall-clock limit, seconds (default 30). Range 0.001 to 3600.
    pub max_time_s: Real,
}

impl Default for GaConfig {
    fn default() -> Self {
        Self {
            resolution: 0.1,
            population: 40,
            generations: 300,
            stall_generations: 60,
            tournament: 3,
            elite: 2,
            crossover: 0.8,
            reroute: 0.2,
            straighten: 0.6,
            delete: 0.6,
            bias: 6.0,
            collision_penalty: 10.0,
            max_time_s: 30.0,
        }
    }
}

impl Validate for GaConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("planner.ga.resolution", self.resolution, 0.01, 10.0)?;
        validate::count_in_range("planner.ga.population", self.population, 2, 10_000)?;
        validate::count_in_range("planner.ga.generations", self.generations, 1, 1_000_000)?;
        validate::count_in_range("planner.ga.stall_generations", self.stall_generations, 1, 1_000_000)?;
        validate::count_in_range("planner.ga.tournament", self.tournament, 1, self.population)?;
        validate::count_in_range("planner.ga.elite", self.elite, 0, self.population)?;
        for (key, p) in [
            ("planner.ga.crossover", self.crossover),
            ("planner.ga.reroute", self.reroute),
            ("planner.ga.straighten", self.straighten),
            ("planner.ga.delete", self.delete),
        ] {
            validate::in_range(key, p, 0.0, 1.0)?;
        }
        validate::in_range("planner.ga.bias", self.bias, 0.0, 50.0)?;
        validate::in_range("planner.ga.collision_penalty", self.collision_penalty, 0.0, 1e6)?;
        validate::in_range("planner.ga.max_time_s", self.max_time_s, 1e-3, 3600.0)
    }
}

/// One individual: a chain of cells from a start-linked cell to a goal-linked cell.
#[derive(Debug, Clone)]
struct Individual {
    chain: Vec<usize>,
    /// Length, metres (blocked moves counted at their straight length).
    length: Real,
    /// Moves that are not free moves of the grid.
    blocked: usize,
}

impl Individual {
    fn fitness(&self, penalty: Real) -> Real {
        self.length + penalty * self.blocked as Real
    }
}

/// The genetic algorithm over one grid: built once, then [`Ga::plan`] answers queries.
pub struct Ga<'w> {
    world: &'w World,
    graph: GridGraph<'w>,
    config: GaConfig,
}

impl<'w> Ga<'w> {
    /// Builds the grid of `world` for a disc of `radius`.
    pub fn new(world: &'w World, radius: Real, config: &GaConfig) -> Result<Self> {
        Ok(Self { world, graph: GridGraph::new(world, radius, config.resolution)?, config: config.clone() })
    }

    /// Breeds chains from `start` to `goal`; see the module docs. `nodes` of the plan counts
    /// the cells the walks expanded.
    pub fn plan<R: Rng + ?Sized>(&self, start: &Point, goal: &Point, rng: &mut R) -> Plan {
        let started = Instant::now();
        let q = match self.graph.prepare(self.world, start, goal, started) {
            Prepared::Done(plan) => return plan,
            Prepared::Search(q) => q,
        };
        let mut search = Search::new(self, &q, goal);
        let Some(first) = search.initial(rng) else {
            return Plan::failed(PlanStatus::NoPath, started, search.expanded);
        };
        let mut population = vec![first];
        while population.len() < self.config.population {
            match search.initial(rng) {
                Some(ind) => population.push(ind),
                None => break,
            }
        }
        let penalty = self.config.collision_penalty;
        let mut best = population.iter().min_by(|a, b| a.length.total_cmp(&b.length)).cloned();
        let mut stall = 0;
        for _ in 0..self.config.generations {
            if started.elapsed().as_secs_f64() > self.config.max_time_s || stall >= self.config.stall_generations {
                break;
            }
            population.sort_by(|a, b| a.fitness(penalty).total_cmp(&b.fitness(penalty)));
            let mut next: Vec<Individual> = population[..self.config.elite.min(population.len())].to_vec();
            while next.len() < self.config.population {
                let a = search.tournament(&population, rng);
                let b = search.tournament(&population, rng);
                let mut child = if rng.random_bool(self.config.crossover) {
                    search.crossover(&a.chain, &b.chain, rng)
                } else {
                    a.chain.clone()
                };
                search.mutate(&mut child, rng);
                next.push(search.judge(child));
            }
            population = next;
            let shortest = population.iter().filter(|i| i.blocked == 0).min_by(|a, b| a.length.total_cmp(&b.length));
            match (shortest, &best) {
                (Some(s), Some(b)) if s.length < b.length - 1e-12 => {
                    best = Some(s.clone());
                    stall = 0;
                }
                _ => stall += 1,
            }
        }
        match best {
            Some(ind) => Plan::solved(self.graph.path(start, &ind.chain, goal), started, search.expanded),
            None => Plan::failed(PlanStatus::BudgetExhausted, started, search.expanded),
        }
    }
}

/// The state of one query's search: the links, the goal, scratch space and counters.
struct Search<'a, 'w> {
    ga: &'a Ga<'w>,
    q: &'a Query,
    goal: Point,
    visited: Visited,
    expanded: usize,
}

impl<'a, 'w> Search<'a, 'w> {
    fn new(ga: &'a Ga<'w>, q: &'a Query, goal: &Point) -> Self {
        Self { ga, q, goal: *goal, visited: Visited::new(ga.graph.cells()), expanded: 0 }
    }

    /// A walk from a random start link to any goal link.
    fn initial<R: Rng + ?Sized>(&mut self, rng: &mut R) -> Option<Individual> {
        let from = self.q.from_start[rng.random_range(0..self.q.from_start.len())].0;
        let (graph, goal, bias, to_goal) = (&self.ga.graph, self.goal, self.ga.config.bias, &self.q.to_goal);
        let res = graph.resolution();
        let chain = graph.walk(
            from,
            |c| to_goal.contains_key(&c),
            |_, _, v| ((graph.center(v) - goal).norm() + res).powf(-bias),
            rng,
            &mut self.visited,
            &mut self.expanded,
        )?;
        Some(self.judge(chain))
    }

    /// Length and blocked moves of `chain`, with its start and goal links.
    fn judge(&self, mut chain: Vec<usize>) -> Individual {
        remove_loops(&mut chain);
        let g = &self.ga.graph;
        // The operators keep the first cell a start link and the last a goal link; a chain
        // that lost one would count it as a blocked move.
        let start_link = self.q.from_start.iter().find(|(c, _)| *c == chain[0]).map(|l| l.1);
        let goal_link = chain.last().and_then(|c| self.q.to_goal.get(c)).copied();
        let mut blocked = usize::from(start_link.is_none()) + usize::from(goal_link.is_none());
        let mut length = start_link.unwrap_or(0.0) + goal_link.unwrap_or(0.0);
        for w in chain.windows(2) {
            match g.move_between(w[0], w[1]) {
                Some((_, len)) => length += len,
                None => {
                    length += (g.center(w[0]) - g.center(w[1])).norm();
                    blocked += 1;
                }
            }
        }
        Individual { chain, length, blocked }
    }

    fn tournament<'p, R: Rng + ?Sized>(&self, population: &'p [Individual], rng: &mut R) -> &'p Individual {
        let penalty = self.ga.config.collision_penalty;
        let mut best = &population[rng.random_range(0..population.len())];
        for _ in 1..self.ga.config.tournament {
            let other = &population[rng.random_range(0..population.len())];
            if other.fitness(penalty) < best.fitness(penalty) {
                best = other;
            }
        }
        best
    }

    /// The head of `a` up to a cell both visit, then the tail of `b` from it (a copy of `a`
    /// when they share none).
    fn crossover<R: Rng + ?Sized>(&self, a: &[usize], b: &[usize], rng: &mut R) -> Vec<usize> {
        let in_b: std::collections::HashMap<usize, usize> = b.iter().enumerate().map(|(i, &c)| (c, i)).collect();
        let shared: Vec<(usize, usize)> =
            a.iter().enumerate().filter_map(|(i, c)| in_b.get(c).map(|&j| (i, j))).collect();
        if shared.is_empty() {
            return a.to_vec();
        }
        let (i, j) = shared[rng.random_range(0..shared.len())];
        let mut child = a[..i].to_vec();
        child.extend_from_slice(&b[j..]);
        child
    }

    /// Two positions `i < j` of `chain` at least two apart, or `None` for a short chain.
    fn stretch<R: Rng + ?Sized>(chain: &[usize], rng: &mut R) -> Option<(usize, usize)> {
        if chain.len() < 3 {
            return None;
        }
        let i = rng.random_range(0..chain.len() - 2);
        let j = rng.random_range(i + 2..chain.len());
        Some((i, j))
    }

    fn mutate<R: Rng + ?Sized>(&mut self, chain: &mut Vec<usize>, rng: &mut R) {
        let c = &self.ga.config;
        let (reroute, straighten, delete) = (c.reroute, c.straighten, c.delete);
        if rng.random_bool(reroute)
            && let Some((i, j)) = Self::stretch(chain, rng)
        {
            self.reroute(chain, i, j, rng);
        }
        if rng.random_bool(straighten)
            && let Some((i, j)) = Self::stretch(chain, rng)
        {
            let line = self.grid_line(chain[i], chain[j]);
            chain.splice(i..=j, line);
        }
        if rng.random_bool(delete) {
            self.delete(chain, rng);
        }
    }

    /// Replaces `chain[i..=j]` by a new walk from `chain[i]` to `chain[j]` (kept as it was when
    /// the walk finds no way).
    fn reroute<R: Rng + ?Sized>(&mut self, chain: &mut Vec<usize>, i: usize, j: usize, rng: &mut R) {
        let (from, to) = (chain[i], chain[j]);
        let graph = &self.ga.graph;
        let (target, bias, res) = (graph.center(to), self.ga.config.bias, graph.resolution());
        let walk = graph.walk(
            from,
            |c| c == to,
            |_, _, v| ((graph.center(v) - target).norm() + res).powf(-bias),
            rng,
            &mut self.visited,
            &mut self.expanded,
        );
        if let Some(w) = walk {
            chain.splice(i..=j, w);
        }
    }

    /// The cells of the 8-connected grid line from `a` to `b`, both included (Bresenham's
    /// line, diagonal and straight steps interleaved): it may run through obstacles.
    fn grid_line(&self, a: usize, b: usize) -> Vec<usize> {
        let nx = self.ga.graph.dims().0;
        let (mut i, mut j) = ((a % nx) as i64, (a / nx) as i64);
        let (bi, bj) = ((b % nx) as i64, (b / nx) as i64);
        let mut out = vec![a];
        // Bresenham over the longer axis keeps the line within half a cell of the segment.
        let (dx, dy) = ((bi - i).abs(), (bj - j).abs());
        let (sx, sy) = ((bi - i).signum(), (bj - j).signum());
        let mut err = dx - dy;
        while (i, j) != (bi, bj) {
            let e2 = 2 * err;
            if e2 > -dy {
                err -= dy;
                i += sx;
            }
            if e2 < dx {
                err += dx;
                j += sy;
            }
            out.push(j as usize * nx + i as usize);
        }
        out
    }

    /// Drops one cell whose neighbours in the chain are joined by a free move.
    fn delete<R: Rng + ?Sized>(&self, chain: &mut Vec<usize>, rng: &mut R) {
        if chain.len() < 3 {
            return;
        }
        let g = &self.ga.graph;
        let candidates: Vec<usize> =
            (1..chain.len() - 1).filter(|&k| g.move_between(chain[k - 1], chain[k + 1]).is_some()).collect();
        if !candidates.is_empty() {
            chain.remove(candidates[rng.random_range(0..candidates.len())]);
        }
    }
}
