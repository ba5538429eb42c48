//! Probabilistic roadmap (Kavraki et al. 1996), as in MathWorks' `mobileRobotPRM` that the
//! paper uses: sample nodes uniformly in free space, connect pairs within a connection distance
//! whose straight edge is collision-free, answer queries by A* on the graph.
//!
//! The roadmap is built once ([`Prm::build`]) and queried many times ([`Prm::query`]); a query
//! links its start and goal into the graph and unlinks them afterwards, like OMPL's
//! `clearQuery`. A failed query grows the roadmap in batches up to a node limit before it gives
//! up, and the added nodes stay for later queries.

use std::collections::{HashMap, HashSet};
use std::time::Instant;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::sim::geometry::{Point, Real};
use crate::sim::world::World;
use crate::validate::{self, Validate};

use super::graph::{self, Adjacency};
use super::path::Path;
use super::plan::{Plan, PlanStatus, check_query};
use super::spatial::PointGrid;

/// Rejection-sampling attempts allowed per wanted node before sampling gives up: a map whose
/// free space is under 0.1% of its area is better planned on a grid.
pub const SAMPLE_ATTEMPTS_PER_NODE: usize = 1000;
/// Largest node limit accepted; a roadmap of a million nodes has tens of millions of edges.
const MAX_NODE_LIMIT: usize = 1_000_000;
/// Dimension of the configuration space (x, y), for the PRM* radius.
const DIMENSION: Real = 2.0;

/// `planner.prm`: roadmap size, connection rule and growth budget.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PrmConfig {
    /// Nodes sampled by the initial build (MathWorks example, which the paper follows: 100).
    /// Range 0 to `max_nodes`.
    pub nodes: usize,
    /// Largest edge length, metres (MathWorks example: 3). Ignored with `star`.
    pub connection_distance: Real,
    /// If above 0, connect each new node only to its `k_nearest` nearest nodes within the
    /// connection distance (0 = every node within it, as MathWorks does). Range 0 to 1000.
    pub k_nearest: usize,
    /// PRM* (Karaman and Frazzoli 2011): connect within the radius
    /// `gamma * sqrt(ln n / n)` that shrinks as the roadmap grows, with `gamma` from the free
    /// area (estimated from the sampling acceptance rate), instead of a fixed distance.
    pub star: bool,
    /// Nodes added per growth step when a query fails (default 100). Range 1 to `max_nodes`.
    pub growth_batch: usize,
    /// Largest roadmap, nodes (default 1000): growth stops here and the query reports
    /// `budget_exhausted`. Range 1 to 1,000,000.
    pub max_nodes: usize,
    /// Longest a query may spend growing the roadmap, seconds (default 10). Range 0 to 3600.
    pub time_limit_s: Real,
}

impl Default for PrmConfig {
    fn default() -> Self {
        Self {
            nodes: 100,
            connection_distance: 3.0,
            k_nearest: 0,
            star: false,
            growth_batch: 100,
            max_nodes: 1000,
            time_limit_s: 10.0,
        }
    }
}

impl Validate for PrmConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::count_in_range("planner.prm.max_nodes", self.max_nodes, 1, MAX_NODE_LIMIT)?;
        validate::count_in_range("planner.prm.nodes", self.nodes, 0, self.max_nodes)?;
        validate::positive("planner.prm.connection_distance", self.connection_distance)?;
        validate::count_in_range("planner.prm.k_nearest", self.k_nearest, 0, 1000)?;
        validate::count_in_range("planner.prm.growth_batch", self.growth_batch, 1, self.max_nodes)?;
        validate::in_range("planner.prm.time_limit_s", self.time_limit_s, 0.0, 3600.0)?;
        Ok(())
    }
}

/// A roadmap over one world for one robot radius.
#[derive(Debug, Clone)]
pub struct Prm<'w> {
    world: &'w World,
    radius: Real,
    config: PrmConfig,
    nodes: Vec<Point>,
    adj: Adjacency,
    grid: PointGrid,
    /// Samples drawn and accepted so far, for the free-area estimate of PRM*.
    drawn: u64,
    accepted: u64,
    build_time_s: Real,
    /// Edges a local planner failed to drive ([`Prm::query_drivable`]), either direction: a
    /// query never links its start or goal along one, and roadmap edges among them are gone.
    banned: HashSet<EdgeKey>,
}

/// An undirected edge by the exact bits of its end points, smaller first.
type EdgeKey = [u64; 4];

fn edge_key(a: &Point, b: &Point) -> EdgeKey {
    let (a, b) = ([a.x.to_bits(), a.y.to_bits()], [b.x.to_bits(), b.y.to_bits()]);
    let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
    [lo[0], lo[1], hi[0], hi[1]]
}

/// What [`Prm::query_drivable`] did besides planning.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DrivableChecks {
    /// Edges the local planner was asked to drive.
    pub checked: usize,
    /// Of those, the edges it failed and the roadmap dropped.
    pub dropped: usize,
}

impl<'w> Prm<'w> {
    /// Samples `config.nodes` free nodes for a disc of `radius` and connects them.
    ///
    /// Terminates on any map: sampling stops after [`SAMPLE_ATTEMPTS_PER_NODE`] attempts per
    /// wanted node, so a map with no free space yields an empty roadmap.
    pub fn build<R: Rng + ?Sized>(world: &'w World, radius: Real, config: &PrmConfig, rng: &mut R) -> Self {
        let started = Instant::now();
        let area = world.width() * world.height();
        // About two nodes per bucket at the initial size, never coarser than the connection
        // distance, so a radius query looks at a few buckets.
        let cell = (2.0 * area / config.nodes.max(1) as Real).sqrt().min(config.connection_distance);
        let mut prm = Self {
            world,
            radius,
            config: config.clone(),
            nodes: Vec::with_capacity(config.nodes),
            adj: Vec::with_capacity(config.nodes),
            grid: PointGrid::new(world.width(), world.height(), cell),
            drawn: 0,
            accepted: 0,
            build_time_s: 0.0,
            banned: HashSet::new(),
        };
        prm.grow(config.nodes, rng);
        prm.build_time_s = started.elapsed().as_secs_f64();
        prm
    }

    /// The roadmap's nodes, metres.
    pub fn nodes(&self) -> &[Point] {
        &self.nodes
    }

    /// Each roadmap edge once, as its two end points.
    pub fn edges(&self) -> Vec<(Point, Point)> {
        let mut out = Vec::new();
        for (i, list) in self.adj.iter().enumerate() {
            for &(j, _) in list {
                if (j as usize) > i {
                    out.push((self.nodes[i], self.nodes[j as usize]));
                }
            }
        }
        out
    }

    /// Number of edges.
    pub fn edge_count(&self) -> usize {
        self.adj.iter().map(Vec::len).sum::<usize>() / 2
    }

    /// Wall-clock time of [`Prm::build`], seconds.
    pub fn build_time_s(&self) -> Real {
        self.build_time_s
    }

    /// The connection radius for a roadmap of `n` nodes, metres.
    fn connection_radius(&self, n: usize) -> Real {
        if !self.config.star {
            return self.config.connection_distance;
        }
        let n = n.max(2) as Real;
        let free_fraction = if self.drawn == 0 { 1.0 } else { self.accepted as Real / self.drawn as Real };
        let free_area = free_fraction * self.world.width() * self.world.height();
        // gamma_PRM* > 2 (1 + 1/d)^(1/d) (mu(free) / zeta_d)^(1/d), zeta_2 = pi (unit disc).
        let gamma = 2.0 * (1.0 + 1.0 / DIMENSION).powf(1.0 / DIMENSION) * (free_area / std::f64::consts::PI).sqrt();
        gamma * (n.ln() / n).powf(1.0 / DIMENSION)
    }

    /// Candidate neighbours of `p` among the roadmap nodes, by the configured rule.
    fn candidates(&self, p: &Point, n_after: usize, scratch: &mut Vec<(Real, u32)>, out: &mut Vec<u32>) {
        out.clear();
        let r = self.connection_radius(n_after);
        if self.config.k_nearest > 0 {
            self.grid.k_nearest(&self.nodes, p, self.config.k_nearest, r, scratch);
            out.extend(scratch.iter().map(|(_, i)| *i));
        } else {
            self.grid.within(&self.nodes, p, r, out);
        }
    }

    /// Samples up to `count` more free nodes and connects each to the roadmap; returns how many
    /// were added (fewer when the sampling budget runs out).
    pub fn grow<R: Rng + ?Sized>(&mut self, count: usize, rng: &mut R) -> usize {
        let count = count.min(self.config.max_nodes.saturating_sub(self.nodes.len()));
        let mut attempts = count.saturating_mul(SAMPLE_ATTEMPTS_PER_NODE);
        let (w, h) = (self.world.width(), self.world.height());
        let mut added = 0;
        let mut near = Vec::new();
        let mut scratch = Vec::new();
        while added < count && attempts > 0 {
            attempts -= 1;
            self.drawn += 1;
            let p = Point::new(rng.random::<Real>() * w, rng.random::<Real>() * h);
            if !self.world.is_free(&p, self.radius) {
                continue;
            }
            self.accepted += 1;
            let i = self.nodes.len();
            self.candidates(&p, i + 1, &mut scratch, &mut near);
            self.nodes.push(p);
            self.adj.push(Vec::new());
            for &j in &near {
                let q = self.nodes[j as usize];
                if self.world.segment_free(&p, &q, self.radius) {
                    let d = (p - q).norm();
                    self.adj[i].push((j, d));
                    self.adj[j as usize].push((i as u32, d));
                }
            }
            self.grid.insert(i as u32, &p);
            added += 1;
        }
        added
    }

    /// Links `p` (node index `at`) to its free neighbours; returns the neighbours linked.
    fn link(&mut self, p: &Point, at: usize, near: &mut Vec<u32>, scratch: &mut Vec<(Real, u32)>) {
        self.candidates(p, self.nodes.len(), scratch, near);
        near.retain(|&j| {
            let q = &self.nodes[j as usize];
            (j as usize) < at && self.world.segment_free(p, q, self.radius) && !self.banned.contains(&edge_key(p, q))
        });
        for &j in near.iter() {
            let d = (p - self.nodes[j as usize]).norm();
            self.adj[at].push((j, d));
            self.adj[j as usize].push((at as u32, d));
        }
    }

    /// One search on the current roadmap with `start` and `goal` linked in and removed again.
    fn search(&mut self, start: &Point, goal: &Point) -> Option<Path> {
        let n = self.nodes.len();
        let (mut near_s, mut near_g, mut scratch) = (Vec::new(), Vec::new(), Vec::new());
        self.nodes.push(*start);
        self.nodes.push(*goal);
        self.adj.push(Vec::new());
        self.adj.push(Vec::new());
        self.link(start, n, &mut near_s, &mut scratch);
        self.link(goal, n + 1, &mut near_g, &mut scratch);
        // Start and goal count as nodes of the roadmap: linked directly when close and visible.
        if (start - goal).norm() <= self.connection_radius(n + 2)
            && self.world.segment_free(start, goal, self.radius)
            && !self.banned.contains(&edge_key(start, goal))
        {
            let d = (start - goal).norm();
            self.adj[n].push((n as u32 + 1, d));
            self.adj[n + 1].push((n as u32, d));
        }
        let found = if self.adj[n].is_empty() || self.adj[n + 1].is_empty() {
            None
        } else {
            graph::astar(&self.nodes, &self.adj, n, n + 1)
        };
        let path = found.map(|seq| Path::new(seq.iter().map(|&i| self.nodes[i]).collect()));
        // Unlink the query: the roadmap is left exactly as it was.
        for &j in near_s.iter().chain(&near_g) {
            self.adj[j as usize].retain(|&(k, _)| (k as usize) < n);
        }
        self.nodes.truncate(n);
        self.adj.truncate(n);
        path
    }

    /// Plans from `start` to `goal`, growing the roadmap in batches of `growth_batch` while the
    /// query fails, until `max_nodes` or `time_limit_s`.
    pub fn query<R: Rng + ?Sized>(&mut self, start: &Point, goal: &Point, rng: &mut R) -> Plan {
        let started = Instant::now();
        if let Some(status) = check_query(self.world, self.radius, start, goal) {
            return Plan::failed(status, started, self.nodes.len());
        }
        loop {
            if let Some(path) = self.search(start, goal) {
                return Plan::solved(path, started, self.nodes.len());
            }
            let out_of_time = started.elapsed().as_secs_f64() >= self.config.time_limit_s;
            if out_of_time || self.nodes.len() >= self.config.max_nodes {
                return Plan::failed(PlanStatus::BudgetExhausted, started, self.nodes.len());
            }
            if self.grow(self.config.growth_batch, rng) == 0 {
                return Plan::failed(PlanStatus::BudgetExhausted, started, self.nodes.len());
            }
        }
    }

    /// Plans like [`Prm::query`], but keeps a path only where the local planner can drive each
    /// of its edges: PRM-RL (Faust et al. 2018), which builds roadmaps whose edges the policy
    /// is known to follow. The edges are checked lazily, as Lazy PRM (Bohlen and Kavraki 2000)
    /// checks collisions: only those of a found path, each at most once; a failed edge leaves
    /// the roadmap and the query searches again, so a roadmap of a few hundred edges costs a
    /// handful of rollouts rather than one per edge.
    ///
    /// `drivable(a, b)` answers whether the local planner drives from `a` to `b`. At most
    /// `max_checks` edges are checked; past that (or past the time limit) the query reports
    /// `budget_exhausted`.
    pub fn query_drivable<R, F>(
        &mut self,
        start: &Point,
        goal: &Point,
        rng: &mut R,
        max_checks: usize,
        mut drivable: F,
    ) -> (Plan, DrivableChecks)
    where
        R: Rng + ?Sized,
        F: FnMut(&Point, &Point) -> bool,
    {
        let started = Instant::now();
        let mut verdicts: HashMap<EdgeKey, bool> = HashMap::new();
        let mut checks = DrivableChecks::default();
        loop {
            let plan = self.query(start, goal, rng);
            let Some(path) = &plan.path else {
                return (Plan { planning_time_s: started.elapsed().as_secs_f64(), ..plan }, checks);
            };
            let mut failed = None;
            for w in path.points.windows(2) {
                let key = edge_key(&w[0], &w[1]);
                let ok = match verdicts.get(&key) {
                    Some(&ok) => ok,
                    None if checks.checked >= max_checks => {
                        return (Plan::failed(PlanStatus::BudgetExhausted, started, self.nodes.len()), checks);
                    }
                    None => {
                        checks.checked += 1;
                        let ok = drivable(&w[0], &w[1]);
                        verdicts.insert(key, ok);
                        ok
                    }
                };
                if !ok {
                    failed = Some((w[0], w[1]));
                    break;
                }
            }
            let Some((a, b)) = failed else {
                return (Plan { planning_time_s: started.elapsed().as_secs_f64(), ..plan }, checks);
            };
            checks.dropped += 1;
            self.ban(&a, &b);
            if started.elapsed().as_secs_f64() >= self.config.time_limit_s {
                return (Plan::failed(PlanStatus::BudgetExhausted, started, self.nodes.len()), checks);
            }
        }
    }

    /// Drops the edge from `a` to `b` for good: from the adjacency where both are roadmap
    /// nodes (every node at either point: a roadmap may hold one point twice), and from every
    /// later query's links where one is a start or goal.
    fn ban(&mut self, a: &Point, b: &Point) {
        let key = edge_key(a, b);
        self.banned.insert(key);
        let at = |p: &Point| -> Vec<usize> { (0..self.nodes.len()).filter(|&i| self.nodes[i] == *p).collect() };
        for i in at(a).into_iter().chain(at(b)) {
            let nodes = &self.nodes;
            self.adj[i].retain(|&(k, _)| edge_key(&nodes[i], &nodes[k as usize]) != key);
        }
    }
}
