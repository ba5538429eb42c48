//! The reference: the length of the shortest collision-free path, to judge every method by.
//!
//! [`reference_path`] computes it exactly from tangents and arcs (module `tangent`); what
//! follows describes the outline method, [`reference_path_outlines`], which it replaced as the
//! default and keeps as its fallback and cross-check.
//!
//! A shortest path for a disc of radius `r` is a shortest path for a point among the obstacles
//! grown by `r` (their Minkowski sums with the disc) inside the map shrunk by `r`. It is taut:
//! straight segments between points where it wraps around grown obstacles. We replace each
//! grown obstacle by a convex polygon that circumscribes it: the Minkowski sum of the obstacle
//! with a regular `N`-gon circumscribing the disc (a circle becomes an `N`-gon, a rectangle a
//! rounded rectangle with `N/4` sides per quarter round), and search the visibility graph whose
//! vertices are the free polygon vertices plus start and goal, with A*.
//!
//! Only bitangent edges are kept (at each polygon end the polygon's two neighbouring vertices
//! lie on one side of the edge's line): a taut path never leaves a vertex into its polygon's
//! interior cone, and this prunes the O(V^2) candidate pairs to a few hundred before any
//! geometry query. Every kept edge is checked exactly with [`World::segment_free`] against the
//! true obstacles, so the returned path is collision-free for the robot.
//!
//! # Error bound
//! With `L*` the exact shortest length and `L` the length returned: `L >= L*`, because the
//! path is feasible. And `L <= L*(delta)`, the exact shortest length with every obstacle grown
//! by a further `delta = rho (1 / cos(pi / N) - 1)`, `rho` being the largest rounding radius
//! (circle radius plus robot radius; the robot radius for rectangles and polygons), because
//! each circumscribing polygon lies inside that larger grown shape. Growing a disc that a taut
//! path wraps by `d rho` lengthens the path by `theta d rho`, `theta` the angle it wraps (the
//! tangent lengths shrink exactly as much as the arc grows), so, as long as no gap narrower than
//! `2 delta` closes, `0 <= L - L* <= delta * Theta` with `Theta` the path's total turning angle.
//! For the default `N = 128` and FE's largest circle (`rho` = 1.5 m), `delta` = 0.45 mm; FE's and
//! SE's reference paths turn by less than 3 rad, so the error is below 1.5 mm.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{Error, FieldError, Result};
use crate::sim::geometry::{Point, Real, Vector};
use crate::sim::world::{Obstacle, World};
use crate::validate::{self, Validate};

use super::graph::{self, Adjacency};
use super::path::Path;
use super::plan::{Plan, PlanStatus, check_query};

/// Largest visibility graph accepted, vertices; the candidate pairs grow with its square.
pub const MAX_VERTICES: usize = 20_000;

/// Fewest sides `planner.reference.sides` accepts.
pub const MIN_SIDES: usize = 32;
/// Relative tolerance of the bitangent side test: vertices this close to the line (relative to
/// the lengths involved) count as on it, so edges along a polygon side are kept.
const SIDE_TOLERANCE: Real = 1e-9;

/// `planner.reference`: how finely rounded parts of grown obstacles are approximated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReferenceConfig {
    /// Sides of the polygon that replaces a full circle (default 128; the error shrinks with
    /// the square of it, see the module docs). A multiple of 4 from 32 to 4096.
    pub sides: usize,
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self { sides: 128 }
    }
}

impl Validate for ReferenceConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::count_in_range("planner.reference.sides", self.sides, MIN_SIDES, 4096)?;
        if !self.sides.is_multiple_of(4) {
            return Err(FieldError::new(
                "planner.reference.sides",
                self.sides,
                "must be a multiple of 4 (so rectangle sides stay straight)",
            ));
        }
        Ok(())
    }
}

/// Regular `sides`-gon circumscribing the disc of `radius` at the origin, counter-clockwise,
/// with sides tangent to the disc at angles `k 2 pi / sides` (so axis-aligned sides exist when
/// `sides` is a multiple of 4).
fn circumscribed_polygon(radius: Real, sides: usize) -> Vec<Vector> {
    let step = std::f64::consts::TAU / sides as Real;
    let r = radius / (step / 2.0).cos();
    (0..sides)
        .map(|k| Vector::new(r * ((k as Real + 0.5) * step).cos(), r * ((k as Real + 0.5) * step).sin()))
        .collect()
}

/// Rotates a counter-clockwise polygon so it starts at its lowest (then leftmost) vertex.
fn from_lowest<T: Copy>(pts: &[T], key: impl Fn(&T) -> (Real, Real)) -> Vec<T> {
    let lowest = (0..pts.len())
        .min_by(|&a, &b| {
            let (ka, kb) = (key(&pts[a]), key(&pts[b]));
            ka.1.total_cmp(&kb.1).then(ka.0.total_cmp(&kb.0))
        })
        .unwrap_or(0);
    pts[lowest..].iter().chain(&pts[..lowest]).copied().collect()
}

/// Minkowski sum of a convex counter-clockwise polygon with a convex counter-clockwise polygon
/// given as offsets, by merging their edges in angle order; parallel edges merge into one.
fn minkowski(poly: &[Point], offsets: &[Vector]) -> Vec<Point> {
    let p = from_lowest(poly, |p| (p.x, p.y));
    let q = from_lowest(offsets, |v| (v.x, v.y));
    let (n, m) = (p.len(), q.len());
    let mut out = Vec::with_capacity(n + m);
    let (mut i, mut j) = (0, 0);
    while i < n || j < m {
        out.push(p[i % n] + q[j % m]);
        let ep = p[(i + 1) % n] - p[i % n];
        let eq = q[(j + 1) % m] - q[j % m];
        let cross = if i >= n {
            -1.0
        } else if j >= m {
            1.0
        } else {
            let c = ep.perp(&eq);
            // Parallel within rounding: merge.
            if c.abs() <= SIDE_TOLERANCE * ep.norm() * eq.norm() { 0.0 } else { c }
        };
        if cross >= 0.0 {
            i += 1;
        }
        if cross <= 0.0 {
            j += 1;
        }
    }
    out
}

/// The circumscribing polygon of `obstacle` grown by `radius` with `sides` per full turn,
/// counter-clockwise (see the module docs).
pub fn grown_outline(obstacle: &Obstacle, radius: Real, sides: usize) -> Vec<Point> {
    match obstacle {
        Obstacle::Circle { center, radius: rc } => {
            let c = Point::new(center[0], center[1]);
            circumscribed_polygon(rc + radius, sides).into_iter().map(|v| c + v).collect()
        }
        Obstacle::Rect { min, max } => {
            let corners = [
                Point::new(min[0], min[1]),
                Point::new(max[0], min[1]),
                Point::new(max[0], max[1]),
                Point::new(min[0], max[1]),
            ];
            minkowski(&corners, &circumscribed_polygon(radius, sides))
        }
        Obstacle::Polygon { points } => {
            let mut pts: Vec<Point> = points.iter().map(|p| Point::new(p[0], p[1])).collect();
            let area: Real = (0..pts.len()).map(|i| pts[i].coords.perp(&pts[(i + 1) % pts.len()].coords)).sum();
            if area < 0.0 {
                pts.reverse();
            }
            minkowski(&pts, &circumscribed_polygon(radius, sides))
        }
    }
}

/// A visibility-graph vertex: a polygon corner with its two neighbours, or a free point.
#[derive(Debug, Clone, Copy)]
struct Vertex {
    at: Point,
    /// Previous and next corner of its polygon; `None` for start and goal.
    neighbours: Option<(Point, Point)>,
}

impl Vertex {
    /// Whether the line from this vertex towards `to` leaves its polygon on one side only.
    fn tangent_towards(&self, to: &Point) -> bool {
        let Some((a, b)) = self.neighbours else { return true };
        let d = to - self.at;
        let (ea, eb) = (a - self.at, b - self.at);
        let (sa, sb) = (d.perp(&ea), d.perp(&eb));
        let tol = SIDE_TOLERANCE * d.norm() * ea.norm().max(eb.norm());
        (sa >= -tol && sb >= -tol) || (sa <= tol && sb <= tol)
    }
}

/// The reference shortest path from `start` to `goal` for a disc of `radius`: exact, by
/// tangents and arcs searched lazily (module `tangent`), its arcs drawn as tangent polylines
/// with `config.sides` steps per full turn, so it is at least as exact as the outline method
/// ([`reference_path_outlines`], the module docs' error bound) and, on a BARN world, about a
/// hundred times faster. Falls back to the outline method in the rare case it cannot draw an
/// arc collision-free, or when the map has more than `tangent::MAX_DISCS` discs.
///
/// `Plan::nodes` counts the tangents checked exactly. Fails only when the fallback's graph
/// would exceed [`MAX_VERTICES`]; an unreachable goal is [`PlanStatus::NoPath`].
pub fn reference_path(
    world: &World,
    radius: Real,
    start: &Point,
    goal: &Point,
    config: &ReferenceConfig,
) -> Result<Plan> {
    let started = Instant::now();
    if let Some(plan) = trivial_answer(world, radius, start, goal, started) {
        return Ok(plan);
    }
    match super::tangent::shortest_path(world, radius, start, goal, config.sides) {
        Ok((Some(points), checked)) => Ok(Plan::solved(Path::new(points), started, checked)),
        Ok((None, checked)) => Ok(Plan::failed(PlanStatus::NoPath, started, checked)),
        Err(_) => reference_path_outlines(world, radius, start, goal, config),
    }
}

/// Bisection steps of [`widest_radius`]: the span is resolved to 1/128 of itself.
const WIDEST_STEPS: usize = 7;

/// How much room the best way through leaves: the widest disc radius from `radius` to
/// `radius + span` for which [`reference_path`] finds a way from `start` to `goal` on
/// `world`, to within `span / 128` below the true value (bisection: a wider disc's free space
/// lies inside a narrower one's). The start's and goal's own clearance caps it. `None` when
/// not even a disc of `radius` has a way.
///
/// This tells a blocked corridor from a squeeze: a case whose every way through leaves the
/// robot a centimetre a side is solvable on paper but not for a robot that keeps a margin
/// from what its lidar saw.
pub fn widest_radius(
    world: &World,
    radius: Real,
    start: &Point,
    goal: &Point,
    config: &ReferenceConfig,
    span: Real,
) -> Result<Option<Real>> {
    if !reference_path(world, radius, start, goal, config)?.status.is_solved() {
        return Ok(None);
    }
    widen_way(world, radius, start, goal, config, span).map(Some)
}

/// [`widest_radius`] for a query the caller has just solved for a disc of `radius` (as `eval`
/// has, for the robot): the same answer without asking the reference planner that again.
pub fn widen_way(
    world: &World,
    radius: Real,
    start: &Point,
    goal: &Point,
    config: &ReferenceConfig,
    span: Real,
) -> Result<Real> {
    let way = |r: Real| Ok::<_, Error>(reference_path(world, r, start, goal, config)?.status.is_solved());
    let (mut lo, mut hi) = (radius, radius + span.max(0.0));
    if way(hi)? {
        return Ok(hi);
    }
    for _ in 0..WIDEST_STEPS {
        let mid = 0.5 * (lo + hi);
        if way(mid)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(lo)
}

/// The answer both methods give before any search: a failed query (start or goal not free,
/// outside the map), or the straight segment when it is free.
fn trivial_answer(world: &World, radius: Real, start: &Point, goal: &Point, started: Instant) -> Option<Plan> {
    if let Some(status) = check_query(world, radius, start, goal) {
        return Some(Plan::failed(status, started, 0));
    }
    world.segment_free(start, goal, radius).then(|| Plan::solved(Path::new(vec![*start, *goal]), started, 2))
}

/// The reference by the outline method: the visibility graph of the circumscribing polygons
/// of the grown obstacles (see the module docs for the construction and its error bound).
/// Kept as the fallback of [`reference_path`] and as the independent method tests and
/// benches compare it with.
///
/// Fails only when the graph would exceed [`MAX_VERTICES`]; an unreachable goal is
/// [`PlanStatus::NoPath`].
pub fn reference_path_outlines(
    world: &World,
    radius: Real,
    start: &Point,
    goal: &Point,
    config: &ReferenceConfig,
) -> Result<Plan> {
    let started = Instant::now();
    if let Some(plan) = trivial_answer(world, radius, start, goal, started) {
        return Ok(plan);
    }
    let mut vertices = vec![Vertex { at: *start, neighbours: None }, Vertex { at: *goal, neighbours: None }];
    for o in world.obstacles() {
        let outline = grown_outline(o, radius, config.sides);
        let n = outline.len();
        for i in 0..n {
            let at = outline[i];
            if world.is_free(&at, radius) {
                vertices.push(Vertex { at, neighbours: Some((outline[(i + n - 1) % n], outline[(i + 1) % n])) });
            }
        }
        if vertices.len() > MAX_VERTICES {
            // Fewer sides helps only while the obstacles alone leave room for them.
            let hint = if world.obstacles().len() * MIN_SIDES / 2 > MAX_VERTICES {
                "too many obstacles for this method even at the fewest sides: use a map with fewer, larger \
                 obstacles (for an occupancy map, a coarser resolution merges cells)"
                    .to_string()
            } else {
                format!("lower planner.reference.sides (now {}, at least {MIN_SIDES})", config.sides)
            };
            return Err(Error::Usage(format!(
                "the reference path's visibility graph would exceed {MAX_VERTICES} vertices on this map ({} obstacles): {hint}",
                world.obstacles().len()
            )));
        }
    }
    let n = vertices.len();
    let points: Vec<Point> = vertices.iter().map(|v| v.at).collect();
    let mut adj: Adjacency = vec![Vec::new(); n];
    for i in 0..n {
        for j in i + 1..n {
            let (u, v) = (&vertices[i], &vertices[j]);
            if u.tangent_towards(&v.at) && v.tangent_towards(&u.at) && world.segment_free(&u.at, &v.at, radius) {
                let d = (u.at - v.at).norm();
                adj[i].push((j as u32, d));
                adj[j].push((i as u32, d));
            }
        }
    }
    Ok(match graph::astar(&points, &adj, 0, 1) {
        Some(seq) => Plan::solved(Path::new(seq.iter().map(|&i| points[i]).collect()), started, n),
        None => Plan::failed(PlanStatus::NoPath, started, n),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: on a map of many obstacles the message said to lower
    /// planner.reference.sides, which cannot help when the obstacles alone are too many.
    #[test]
    fn too_many_obstacles_are_not_answered_with_fewer_sides() {
        let circles = (0..2500)
            .map(|k| Obstacle::Circle {
                center: [1.0 + (k % 50) as Real * 1.0, 1.0 + (k / 50) as Real * 1.0],
                radius: 0.1,
            })
            .collect();
        let world = World::new("dense", 52.0, 52.0, circles).unwrap();
        let (a, b) = (Point::new(0.5, 0.5), Point::new(51.5, 51.5));
        let e = reference_path_outlines(&world, 0.2, &a, &b, &ReferenceConfig::default()).unwrap_err().to_string();
        assert!(e.contains("too many obstacles") && !e.contains("lower planner.reference.sides"), "{e}");
    }

    #[test]
    fn grown_rectangle_is_a_rounded_rectangle() {
        let o = Obstacle::Rect { min: [0.0, 0.0], max: [2.0, 1.0] };
        let out = grown_outline(&o, 0.5, 32);
        // 32 offsets plus the 4 corners, with parallel sides merged: 32 vertices.
        assert_eq!(out.len(), 32);
        // Every vertex is at distance 0.5 / cos(pi / 32) from the rectangle (corner arcs).
        let sec = 0.5 / (std::f64::consts::PI / 32.0).cos();
        for p in &out {
            let dx = (-p.x).max(p.x - 2.0).max(0.0);
            let dy = (-p.y).max(p.y - 1.0).max(0.0);
            assert!(((dx * dx + dy * dy).sqrt() - sec).abs() < 1e-12, "{p:?}");
        }
    }

    #[test]
    fn around_one_disc_matches_the_closed_form() {
        // From (0.01, 5) to (9.99, 5) around a disc at (5, 5) of radius 1 (robot r = 1e-3):
        // two tangents of length sqrt(d^2 - rho^2) and the arc rho (pi - 2 acos(rho / d)).
        let w = World::new("t", 10.0, 10.0, vec![Obstacle::Circle { center: [5.0, 5.0], radius: 1.0 }]).unwrap();
        let r = 1e-3;
        let rho: Real = 1.0 + r;
        let d: Real = 4.99;
        let exact = 2.0 * (d * d - rho * rho).sqrt() + rho * (std::f64::consts::PI - 2.0 * (rho / d).acos());
        let cfg = ReferenceConfig { sides: 256 };
        let plan = reference_path(&w, r, &Point::new(0.01, 5.0), &Point::new(9.99, 5.0), &cfg).unwrap();
        let got = plan.path.unwrap().length();
        assert!(got >= exact - 1e-9 && got - exact < 1e-4, "{got} vs {exact}");
    }
}
