//! Rapidly-exploring random tree (LaValle 1998) with goal bias, and RRT* (Karaman and Frazzoli
//! 2011) as an option.
//!
//! Each iteration samples a point (the goal with probability `goal_bias`, otherwise uniform
//! over the map), steers from the nearest tree node towards it by at most `step`, and adds the
//! new node if the straight motion is collision-free. Once a node lands within
//! `goal_tolerance` of the goal with a free straight link to it, the path ends exactly at the
//! goal. RRT returns the first such path; RRT* keeps going to the iteration limit, choosing each
//! new node's cheapest parent and rewiring its neighbours through it, and returns the cheapest.

use std::time::Instant;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::sim::geometry::{Point, Real};
use crate::sim::world::World;
use crate::validate::{self, Validate};

use super::path::Path;
use super::plan::{Plan, PlanStatus, check_query};
use super::spatial::PointGrid;

/// Parent of the root.
const NO_PARENT: u32 = u32::MAX;
/// Iterations between two looks at the clock (a clock read costs about as much as a step).
const CLOCK_EVERY: usize = 256;
/// Bucket size of the nearest-node grid, in steps: about one new node per bucket per ring.
const BUCKET_STEPS: Real = 2.0;

/// `planner.rrt`: sampling, steering and budget.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RrtConfig {
    /// Probability of sampling the goal itself (default 0.05, the usual choice). Range 0 to 1.
    pub goal_bias: Real,
    /// Largest extension per iteration, metres (default 0.5). Range 0.001 to 100.
    pub step: Real,
    /// Iteration limit (default 10,000). Range 1 to 10,000,000.
    pub max_iterations: usize,
    /// A node this close to the goal (metres) with a free straight link to it finishes the
    /// path (default 0.5, one step). Range 0 to 100.
    pub goal_tolerance: Real,
    /// RRT*: choose parents and rewire within `rewire_radius`, run all iterations and return the
    /// cheapest path found (default false: plain RRT, as in the paper's comparison).
    pub star: bool,
    /// Largest RRT* rewiring radius, metres (default 2); the radius used is
    /// `min(rewire_radius, gamma sqrt(ln n / n))`. Range 0.001 to 100.
    pub rewire_radius: Real,
    /// Wall-clock limit, seconds (default 10). Range 0 to 3600.
    pub time_limit_s: Real,
}

impl Default for RrtConfig {
    fn default() -> Self {
        Self {
            goal_bias: 0.05,
            step: 0.5,
            max_iterations: 10_000,
            goal_tolerance: 0.5,
            star: false,
            rewire_radius: 2.0,
            time_limit_s: 10.0,
        }
    }
}

impl Validate for RrtConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("planner.rrt.goal_bias", self.goal_bias, 0.0, 1.0)?;
        validate::in_range("planner.rrt.step", self.step, 1e-3, 100.0)?;
        validate::count_in_range("planner.rrt.max_iterations", self.max_iterations, 1, 10_000_000)?;
        validate::in_range("planner.rrt.goal_tolerance", self.goal_tolerance, 0.0, 100.0)?;
        validate::in_range("planner.rrt.rewire_radius", self.rewire_radius, 1e-3, 100.0)?;
        validate::in_range("planner.rrt.time_limit_s", self.time_limit_s, 0.0, 3600.0)?;
        Ok(())
    }
}

/// The search tree: nodes and each node's parent (the root's is none).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tree {
    /// Node positions, metres; node 0 is the start.
    pub nodes: Vec<Point>,
    /// Parent index of each node; `u32::MAX` for the root.
    pub parents: Vec<u32>,
}

impl Tree {
    /// Each edge as `(parent, child)` positions.
    pub fn edges(&self) -> Vec<(Point, Point)> {
        self.parents
            .iter()
            .enumerate()
            .filter(|(_, p)| **p != NO_PARENT)
            .map(|(i, p)| (self.nodes[*p as usize], self.nodes[i]))
            .collect()
    }

    /// Positions from the root to node `i`.
    fn branch(&self, mut i: usize) -> Vec<Point> {
        let mut out = vec![self.nodes[i]];
        while self.parents[i] != NO_PARENT {
            i = self.parents[i] as usize;
            out.push(self.nodes[i]);
        }
        out.reverse();
        out
    }
}

/// An RRT answer: the plan and the tree that found it (for pictures).
#[derive(Debug, Clone)]
pub struct RrtPlan {
    /// The plan.
    pub plan: Plan,
    /// The tree at the end of the search.
    pub tree: Tree,
}

/// The growing tree with the bookkeeping RRT* needs.
struct Search<'a> {
    world: &'a World,
    radius: Real,
    tree: Tree,
    cost: Vec<Real>,
    children: Vec<Vec<u32>>,
    grid: PointGrid,
}

impl Search<'_> {
    fn add(&mut self, p: Point, parent: u32, cost: Real) -> usize {
        let i = self.tree.nodes.len();
        self.tree.nodes.push(p);
        self.tree.parents.push(parent);
        self.cost.push(cost);
        self.children.push(Vec::new());
        if parent != NO_PARENT {
            self.children[parent as usize].push(i as u32);
        }
        self.grid.insert(i as u32, &p);
        i
    }

    /// RRT*: makes `new` the parent of `child` and updates the costs below it.
    fn rewire(&mut self, child: usize, new: usize, cost: Real) {
        let old = self.tree.parents[child] as usize;
        self.children[old].retain(|&c| c as usize != child);
        self.children[new].push(child as u32);
        self.tree.parents[child] = new as u32;
        let delta = cost - self.cost[child];
        let mut stack = vec![child];
        while let Some(i) = stack.pop() {
            self.cost[i] += delta;
            stack.extend(self.children[i].iter().map(|&c| c as usize));
        }
    }
}

/// Plans from `start` to `goal` for a disc of `radius`.
pub fn rrt<R: Rng + ?Sized>(
    world: &World,
    radius: Real,
    start: &Point,
    goal: &Point,
    config: &RrtConfig,
    rng: &mut R,
) -> RrtPlan {
    let started = Instant::now();
    if let Some(status) = check_query(world, radius, start, goal) {
        return RrtPlan { plan: Plan::failed(status, started, 0), tree: Tree::default() };
    }
    let mut s = Search {
        world,
        radius,
        tree: Tree::default(),
        cost: Vec::new(),
        children: Vec::new(),
        grid: PointGrid::new(world.width(), world.height(), config.step * BUCKET_STEPS),
    };
    s.add(*start, NO_PARENT, 0.0);
    // RRT*'s gamma from the whole map area (an upper bound on the free area: a larger radius).
    let gamma = 2.0 * (1.5f64).sqrt() * (world.width() * world.height() / std::f64::consts::PI).sqrt();
    // Nodes linked to the goal by a free straight segment.
    let mut at_goal: Vec<usize> = Vec::new();
    // The start itself may already be within the goal tolerance, with a free link.
    if (start - goal).norm() <= config.goal_tolerance && world.segment_free(start, goal, radius) {
        at_goal.push(0);
    }
    let mut near = Vec::new();
    for it in 0..config.max_iterations {
        if !config.star && !at_goal.is_empty() {
            break;
        }
        if it % CLOCK_EVERY == 0 && started.elapsed().as_secs_f64() >= config.time_limit_s {
            break;
        }
        let sample = if rng.random::<Real>() < config.goal_bias {
            *goal
        } else {
            Point::new(rng.random::<Real>() * world.width(), rng.random::<Real>() * world.height())
        };
        let Some(nearest) = s.grid.nearest(&s.tree.nodes, &sample) else { break };
        let from = s.tree.nodes[nearest as usize];
        let d = (sample - from).norm();
        if d < 1e-12 {
            continue;
        }
        let new = if d <= config.step { sample } else { from + (sample - from) * (config.step / d) };
        if !world.segment_free(&from, &new, radius) {
            continue;
        }
        let i = if config.star {
            let n = s.tree.nodes.len() as Real + 1.0;
            let r = config.rewire_radius.min(gamma * (n.ln() / n).sqrt()).max(config.step);
            near.clear();
            s.grid.within(&s.tree.nodes, &new, r, &mut near);
            near.retain(|&j| j == nearest || world.segment_free(&s.tree.nodes[j as usize], &new, radius));
            let (mut parent, mut cost) = (nearest as usize, s.cost[nearest as usize] + (new - from).norm());
            for &j in &near {
                let c = s.cost[j as usize] + (new - s.tree.nodes[j as usize]).norm();
                if c < cost {
                    (parent, cost) = (j as usize, c);
                }
            }
            let i = s.add(new, parent as u32, cost);
            for &j in &near {
                let j = j as usize;
                let c = cost + (new - s.tree.nodes[j]).norm();
                if j != parent && c < s.cost[j] {
                    s.rewire(j, i, c);
                }
            }
            i
        } else {
            let c = s.cost[nearest as usize] + (new - from).norm();
            s.add(new, nearest, c)
        };
        if (new - goal).norm() <= config.goal_tolerance && s.world.segment_free(&new, goal, s.radius) {
            at_goal.push(i);
            if !config.star {
                break;
            }
        }
    }
    let best = at_goal.iter().copied().min_by(|&a, &b| {
        let ca = s.cost[a] + (s.tree.nodes[a] - goal).norm();
        let cb = s.cost[b] + (s.tree.nodes[b] - goal).norm();
        ca.total_cmp(&cb)
    });
    let n = s.tree.nodes.len();
    let plan = match best {
        Some(i) => {
            let mut pts = s.tree.branch(i);
            // Always start and goal, also when they coincide (a one-point path has no length).
            if pts.len() < 2 || pts.last() != Some(goal) {
                pts.push(*goal);
            }
            Plan::solved(Path::new(pts), started, n)
        }
        None => Plan::failed(PlanStatus::BudgetExhausted, started, n),
    };
    RrtPlan { plan, tree: s.tree }
}
