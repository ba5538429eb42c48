//! The exact shortest path for a disc among obstacles, by tangents and arcs, searched lazily.
//!
//! Every obstacle grown by the robot radius `r` is a union of discs and straight sides: a
//! circle of radius `rc` is one disc of radius `rc + r`; a rectangle or convex polygon grown by
//! `r` is the convex hull of discs of radius `r` at its corners, whose boundary is those discs'
//! outward arcs joined by the sides. A shortest path for a point among such shapes is taut: it
//! runs along common tangents of discs and along free arcs of their boundaries (the sides are
//! tangents between neighbouring corner discs). So the search is over tangent segments, not
//! over polygon vertices, and is exact, with no `N`-gon in sight.
//!
//! # Search
//! A state is a directed tangent from one disc (turning counter-clockwise or clockwise round
//! it) to another, or from the start, or to the goal. A* pops states by length so far plus the
//! straight line to the goal (consistent: an arc and a tangent are never shorter than the chord
//! they span). It is lazy in the sense of Lazy Weighted A* (Cohen, Phillips and Likhachev
//! 2014): a successor is pushed after only cheap tests (the tangent exists, both its ends lie
//! on arcs no other disc or the map border covers, and the arc the robot turns on stays inside
//! one such arc), and its exact collision check ([`World::segment_free`], against the true
//! obstacles) runs when it is popped; the first state popped and found free is optimal, so most
//! of the O(n^2) tangents are never checked. Arcs are free by construction on discs whose
//! neighbourhood holds only circles (every BARN world); near rectangles and polygons, whose
//! straight sides the arc test does not subtract, the arc is checked exactly too.
//!
//! # What is returned
//! [`Path`] is a polyline, so each arc is replaced by the polyline of tangents to it at equal
//! angle steps of at most `2 pi / sides` (its vertices lie a factor `sec(step / 2)` outside the
//! disc, so the polyline never enters the grown obstacle): length `rho theta tan(phi/2) /
//! (phi/2)` for an arc `rho theta` cut into steps of `phi`, too long by at most `rho theta
//! phi^2 / 12`: 0.2 mm per radian of turning for `rho` = 1 m and `sides` = 128, less than the
//! error of the polygon-outline reference this replaces (module `reference`). Every segment
//! of the returned path is checked with [`World::segment_free`]; when the tangent polyline of
//! an arc grazes a neighbour (an arc ending a hair from where another disc covers it) its
//! steps are refined, and if that fails too the caller falls back to the outline method.

use std::collections::{BinaryHeap, HashMap};
use std::f64::consts::TAU;

use crate::sim::geometry::{Point, Real, Vector};
use crate::sim::world::{Obstacle, World};

/// Largest number of discs searched; beyond it the caller reports the map as too large.
pub const MAX_DISCS: usize = 20_000;
/// Largest number of states pushed in one search: about 72 bytes each, so at most about
/// 360 MB; BARN worlds push a few thousand.
pub const MAX_PUSHED: usize = 5_000_000;
/// Angles this close to the end of a free arc count as on it, radians: tangents along a
/// rectangle's side leave its corner disc exactly at the end of the corner's quarter arc.
const ANGLE_TOLERANCE: Real = 1e-9;
/// Discs closer than this to overlapping are not subtracted from each other's free arcs,
/// metres (tangent discs leave the touching point free, as the contact tolerance does).
const OVERLAP_TOLERANCE: Real = 1e-12;
/// Times an arc's tangent polyline is refined (4 times finer each) when it grazes a neighbour.
const ARC_REFINEMENTS: u32 = 3;
/// Refinement factor of one arc refinement.
const ARC_REFINE_FACTOR: usize = 4;

/// Why the fast search gave no answer that the caller can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum TangentFailure {
    /// More discs than [`MAX_DISCS`] or more states than [`MAX_PUSHED`].
    TooLarge,
    /// The polyline of a wrapped arc could not be made collision-free (see the module docs).
    ArcGrazes,
}

/// One disc of a grown obstacle.
#[derive(Debug, Clone)]
struct Disc {
    c: Point,
    rho: Real,
    /// Free arcs as `(start angle in [0, 2 pi), length)`, counter-clockwise, sorted; a single
    /// `(0, 2 pi)` for a disc nothing covers.
    free: Vec<(Real, Real)>,
    /// Whether `free` is exact (only circles and the border near it); else arcs are checked.
    exact: bool,
}

impl Disc {
    /// The free arc that holds angle `a`, if any.
    fn free_arc(&self, a: Real) -> Option<(Real, Real)> {
        self.free.iter().copied().find(|&(s, len)| {
            let u = (a - s).rem_euclid(TAU);
            u <= len + ANGLE_TOLERANCE || u >= TAU - ANGLE_TOLERANCE
        })
    }

    /// Angle turned going from angle `from` to angle `to` in direction `side` (+1
    /// counter-clockwise) inside one free arc, or `None` when the turn would cross a covered
    /// part.
    fn turn(&self, from: Real, to: Real, side: Real) -> Option<Real> {
        let (s, len) = self.free_arc(from)?;
        if len >= TAU - ANGLE_TOLERANCE {
            return Some((side * (to - from)).rem_euclid(TAU));
        }
        let offset = |a: Real| {
            let u = (a - s).rem_euclid(TAU);
            if u >= TAU - ANGLE_TOLERANCE { 0.0 } else { u }
        };
        let (ui, uo) = (offset(from), offset(to));
        if uo > len + ANGLE_TOLERANCE {
            return None;
        }
        let turn = side * (uo - ui);
        (turn >= -ANGLE_TOLERANCE).then_some(turn.max(0.0))
    }

    fn angle_of(&self, p: &Point) -> Real {
        let d = p - self.c;
        d.y.atan2(d.x).rem_euclid(TAU)
    }
}

/// The grown discs of every obstacle, with their free arcs.
fn discs(world: &World, radius: Real) -> Vec<Disc> {
    let mut out = Vec::new();
    // Wedges of the corner discs: outward normals of the edges before and after each corner.
    for (owner, o) in world.obstacles().iter().enumerate() {
        match o {
            Obstacle::Circle { center, radius: rc } => {
                out.push((Point::new(center[0], center[1]), rc + radius, owner, None));
            }
            Obstacle::Rect { min, max } => {
                let corners = [[min[0], min[1]], [max[0], min[1]], [max[0], max[1]], [min[0], max[1]]];
                for (k, c) in corners.iter().enumerate() {
                    // Lower-left's outward quarter is [pi, 3 pi / 2], and so on counter-clockwise.
                    let start = (k as Real + 2.0) * TAU / 4.0;
                    out.push((Point::new(c[0], c[1]), radius, owner, Some((start.rem_euclid(TAU), TAU / 4.0))));
                }
            }
            Obstacle::Polygon { points } => {
                let mut pts: Vec<Point> = points.iter().map(|p| Point::new(p[0], p[1])).collect();
                let n = pts.len();
                let area: Real = (0..n).map(|i| pts[i].coords.perp(&pts[(i + 1) % n].coords)).sum();
                if area < 0.0 {
                    pts.reverse();
                }
                let normal = |a: &Point, b: &Point| {
                    let d = b - a;
                    d.y.atan2(d.x) - TAU / 4.0
                };
                for i in 0..n {
                    let (prev, at, next) = (&pts[(i + n - 1) % n], &pts[i], &pts[(i + 1) % n]);
                    let (a0, a1) = (normal(prev, at), normal(at, next));
                    out.push((*at, radius, owner, Some((a0.rem_euclid(TAU), (a1 - a0).rem_euclid(TAU)))));
                }
            }
        }
    }
    // Grown bounds of the obstacles with straight sides, which free arcs do not subtract.
    let boxes: Vec<(usize, Point, Point)> = world
        .obstacles()
        .iter()
        .enumerate()
        .filter(|(_, o)| !matches!(o, Obstacle::Circle { .. }))
        .map(|(k, o)| {
            let (lo, hi) = o.bounds();
            (k, lo - Vector::repeat(radius), hi + Vector::repeat(radius))
        })
        .collect();
    let grid = DiscGrid::new(&out.iter().map(|d| (d.0, d.1)).collect::<Vec<_>>());
    let mut near = Vec::new();
    let mut result = Vec::with_capacity(out.len());
    for (i, &(c, rho, owner, wedge)) in out.iter().enumerate() {
        let mut covered: Vec<(Real, Real)> = Vec::new();
        if let Some((s, len)) = wedge {
            covered.push(((s + len).rem_euclid(TAU), TAU - len));
        }
        near.clear();
        grid.near(&c, rho, &mut near);
        for &j in &near {
            let (cj, rj, oj, _) = out[j];
            if j == i || oj == owner {
                continue;
            }
            let d = (cj - c).norm();
            if d >= rho + rj - OVERLAP_TOLERANCE || d + rj <= rho {
                continue;
            }
            if d + rho <= rj {
                covered.push((0.0, TAU));
                continue;
            }
            let half = ((rho * rho + d * d - rj * rj) / (2.0 * rho * d)).clamp(-1.0, 1.0).acos();
            let mid = (cj - c).y.atan2((cj - c).x);
            covered.push(((mid - half).rem_euclid(TAU), 2.0 * half));
        }
        // The border: the robot's centre stays in [r, W - r] x [r, H - r].
        let walls = [
            ((radius - c.x) / rho, TAU / 2.0),
            ((c.x - (world.width() - radius)) / rho, 0.0),
            ((radius - c.y) / rho, 3.0 * TAU / 4.0),
            ((c.y - (world.height() - radius)) / rho, TAU / 4.0),
        ];
        for (a, towards) in walls {
            // Points whose component towards the wall exceeds -a lie beyond it.
            if rho == 0.0 || a <= -1.0 {
                continue;
            }
            let half = if a >= 1.0 { TAU / 2.0 } else { (-a).acos() };
            covered.push(((towards - half).rem_euclid(TAU), 2.0 * half));
        }
        let (lo, hi) = (c - Vector::repeat(rho), c + Vector::repeat(rho));
        let exact = boxes
            .iter()
            .all(|(k, blo, bhi)| *k == owner || blo.x > hi.x || blo.y > hi.y || bhi.x < lo.x || bhi.y < lo.y);
        result.push(Disc { c, rho, free: complement(covered), exact });
    }
    result
}

/// The free arcs left by covered arcs `(start, length)`, as `(start, length)` sorted.
fn complement(covered: Vec<(Real, Real)>) -> Vec<(Real, Real)> {
    let mut spans: Vec<(Real, Real)> = Vec::with_capacity(covered.len() * 2);
    for (s, len) in covered {
        if len >= TAU {
            return Vec::new();
        }
        let e = s + len;
        if e > TAU {
            spans.push((s, TAU));
            spans.push((0.0, e - TAU));
        } else {
            spans.push((s, e));
        }
    }
    if spans.is_empty() {
        return vec![(0.0, TAU)];
    }
    spans.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut merged: Vec<(Real, Real)> = Vec::new();
    for (s, e) in spans {
        match merged.last_mut() {
            Some(last) if s <= last.1 => last.1 = last.1.max(e),
            _ => merged.push((s, e)),
        }
    }
    let mut free = Vec::new();
    for w in merged.windows(2) {
        if w[1].0 > w[0].1 {
            free.push((w[0].1, w[1].0 - w[0].1));
        }
    }
    let (first, last) = (merged[0], merged[merged.len() - 1]);
    let wrap = first.0 + TAU - last.1;
    if wrap > 0.0 {
        free.push((last.1.rem_euclid(TAU), wrap));
    }
    free
}

/// A uniform bucket grid of discs for "which discs overlap this one".
struct DiscGrid {
    lo: Point,
    cell: Real,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<usize>>,
    max_rho: Real,
}

impl DiscGrid {
    /// Largest number of buckets.
    const MAX_CELLS: usize = 1 << 20;
    /// Smallest bucket side, metres (all discs point-sized and at one place).
    const MIN_CELL: Real = 1e-6;

    fn new(discs: &[(Point, Real)]) -> Self {
        let mut lo = Point::new(Real::INFINITY, Real::INFINITY);
        let mut hi = Point::new(Real::NEG_INFINITY, Real::NEG_INFINITY);
        let mut max_rho: Real = 0.0;
        for (c, r) in discs {
            lo = lo.inf(c);
            hi = hi.sup(c);
            max_rho = max_rho.max(*r);
        }
        if discs.is_empty() {
            lo = Point::origin();
            hi = Point::origin();
        }
        let span = hi - lo;
        let min_cell = (span.x * span.y / Self::MAX_CELLS as Real).sqrt();
        let cell = (2.0 * max_rho).max(min_cell).max(Self::MIN_CELL);
        let nx = ((span.x / cell).floor() as usize + 1).min(Self::MAX_CELLS);
        let ny = ((span.y / cell).floor() as usize + 1).min(Self::MAX_CELLS / nx).max(1);
        let mut grid = Self { lo, cell, nx, ny, cells: vec![Vec::new(); nx * ny], max_rho };
        for (i, (c, _)) in discs.iter().enumerate() {
            let (ix, iy) = grid.cell_of(c);
            grid.cells[iy * nx + ix].push(i);
        }
        grid
    }

    fn cell_of(&self, p: &Point) -> (usize, usize) {
        let ix = ((p.x - self.lo.x) / self.cell).floor().clamp(0.0, (self.nx - 1) as Real) as usize;
        let iy = ((p.y - self.lo.y) / self.cell).floor().clamp(0.0, (self.ny - 1) as Real) as usize;
        (ix, iy)
    }

    /// Discs whose centre lies within `rho + max_rho` of `c` (a superset of those overlapping).
    fn near(&self, c: &Point, rho: Real, out: &mut Vec<usize>) {
        let reach = rho + self.max_rho;
        let (x0, y0) = self.cell_of(&(c - Vector::repeat(reach)));
        let (x1, y1) = self.cell_of(&(c + Vector::repeat(reach)));
        for iy in y0..=y1 {
            for ix in x0..=x1 {
                out.extend_from_slice(&self.cells[iy * self.nx + ix]);
            }
        }
    }
}

/// The common tangent leaving the disc `(c1, r1)` with it on side `s1` (+1: on the left,
/// turning counter-clockwise round it) and reaching `(c2, r2)` on side `s2`: its two touching
/// points, or `None` when the discs are placed so that it does not exist.
fn tangent(c1: &Point, r1: Real, s1: Real, c2: &Point, r2: Real, s2: Real) -> Option<(Point, Point)> {
    let d = c2 - c1;
    let dist = d.norm();
    if dist <= 0.0 {
        return None;
    }
    let (big1, big2) = (s1 * r1, s2 * r2);
    let a = (big2 - big1) / dist;
    if a.abs() > 1.0 {
        return None;
    }
    let b = (1.0 - a * a).sqrt();
    let u = d / dist;
    let p = Vector::new(-u.y, u.x);
    // Left normal of the tangent line: the disc on the left lies at +r along it.
    let n = u * a + p * b;
    Some((c1 - n * big1, c2 - n * big2))
}

/// A node of the search: the start (0), the goal (1), or disc `i` turning counter-clockwise
/// (`2 + 2 i`) or clockwise (`3 + 2 i`).
type Node = u32;
const START: Node = 0;
const GOAL: Node = 1;

fn disc_of(node: Node) -> Option<(usize, Real)> {
    (node >= 2).then(|| (((node - 2) / 2) as usize, if node.is_multiple_of(2) { 1.0 } else { -1.0 }))
}

/// A directed tangent `from -> to` as one hash key.
fn key(from: Node, to: Node) -> u64 {
    (u64::from(from) << 32) | u64::from(to)
}

/// A multiply-shift hasher for the `u64` state keys (SipHash costs more than the geometry here).
#[derive(Default, Clone, Copy)]
struct KeyHasher(u64);

impl std::hash::Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (v ^ (v >> 29)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

type KeyMap<V> = HashMap<u64, V, std::hash::BuildHasherDefault<KeyHasher>>;

/// A state reached: the tangent `from -> to` leaving at `leave`, ending at `at`.
#[derive(Debug, Clone, Copy)]
struct Reached {
    from: Node,
    to: Node,
    leave: Point,
    at: Point,
    /// Angle turned on `from` before leaving it, radians (0 for the start).
    turn: Real,
    /// Record of the state this one continues.
    parent: usize,
}

/// A pushed, not yet checked state.
#[derive(Debug, Clone, Copy)]
struct Pending {
    f: Real,
    g: Real,
    reached: Reached,
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == std::cmp::Ordering::Equal
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Pending {
    /// Reversed, so `BinaryHeap` pops the smallest `f` (then the longest `g`) first.
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.f.total_cmp(&self.f).then_with(|| self.g.total_cmp(&other.g))
    }
}

/// The tangent polyline of the arc on `disc` from `from` turning `turn` radians in direction
/// `side`, with steps of at most `step` radians: the points strictly between the two ends.
fn arc_points(disc: &Disc, from: &Point, turn: Real, side: Real, step: Real) -> Vec<Point> {
    if disc.rho <= 0.0 || turn <= ANGLE_TOLERANCE {
        return Vec::new();
    }
    let k = (turn / step).ceil().max(1.0) as usize;
    let phi = turn / k as Real;
    let r = disc.rho / (phi / 2.0).cos();
    let a0 = disc.angle_of(from);
    (0..k)
        .map(|m| {
            let a = a0 + side * (m as Real + 0.5) * phi;
            disc.c + Vector::new(a.cos(), a.sin()) * r
        })
        .collect()
}

/// Whether the polyline `from`, `mid...`, `to` is collision-free.
fn chain_free(world: &World, radius: Real, from: &Point, mid: &[Point], to: &Point) -> bool {
    let mut prev = *from;
    for p in mid.iter().chain(std::iter::once(to)) {
        if !world.segment_free(&prev, p, radius) {
            return false;
        }
        prev = *p;
    }
    true
}

/// One search: the discs, the query and the arc step.
struct Search<'a> {
    world: &'a World,
    radius: Real,
    start: Point,
    goal: Point,
    discs: Vec<Disc>,
    /// Every node a tangent may lead to.
    targets: Vec<Node>,
    step: Real,
}

impl Search<'_> {
    /// Centre, radius and side of a node.
    fn geometry(&self, node: Node) -> (Point, Real, Real) {
        match (node, disc_of(node)) {
            (START, _) => (self.start, 0.0, 1.0),
            (_, Some((i, s))) => (self.discs[i].c, self.discs[i].rho, s),
            _ => (self.goal, 0.0, 1.0),
        }
    }

    /// The tangent polyline of an arc on disc node `node`, made collision-free by refining its
    /// steps, if it can be.
    fn arc(&self, node: Node, from: &Point, to: &Point, turn: Real) -> Option<Vec<Point>> {
        let (i, side) = disc_of(node)?;
        let disc = &self.discs[i];
        let mut step = self.step;
        for _ in 0..=ARC_REFINEMENTS {
            let mid = arc_points(disc, from, turn, side, step);
            if chain_free(self.world, self.radius, from, &mid, to) {
                return Some(mid);
            }
            step /= ARC_REFINE_FACTOR as Real;
        }
        None
    }

    /// Pushes every tangent leaving the end of `rec` that passes the cheap tests.
    fn expand(
        &self,
        rec: &Reached,
        index: usize,
        g: Real,
        closed: &KeyMap<()>,
        open: &mut BinaryHeap<Pending>,
    ) -> usize {
        let (c1, r1, s1) = self.geometry(rec.to);
        let disc1 = disc_of(rec.to).map(|(i, _)| &self.discs[i]).filter(|d| d.rho > 0.0);
        let a_in = disc1.map(|d| d.angle_of(&rec.at));
        let own = disc_of(rec.to).map(|(i, _)| i);
        let mut pushed = 0;
        for &target in &self.targets {
            let other = disc_of(target);
            if target == rec.to || (own.is_some() && other.map(|(j, _)| j) == own) {
                continue;
            }
            if closed.contains_key(&key(rec.to, target)) {
                continue;
            }
            let (c2, r2, s2) = self.geometry(target);
            let Some((leave, arrive)) = tangent(&c1, r1, s1, &c2, r2, s2) else { continue };
            let turn = match (disc1, a_in) {
                (Some(d), Some(a_in)) => match d.turn(a_in, d.angle_of(&leave), s1) {
                    Some(t) => t,
                    None => continue,
                },
                _ => 0.0,
            };
            if let Some((j, _)) = other {
                let d2 = &self.discs[j];
                if d2.rho > 0.0 && d2.free_arc(d2.angle_of(&arrive)).is_none() {
                    continue;
                }
            }
            let g2 = g + r1 * turn + (arrive - leave).norm();
            let f = g2 + (self.goal - arrive).norm();
            open.push(Pending {
                f,
                g: g2,
                reached: Reached { from: rec.to, to: target, leave, at: arrive, turn, parent: index },
            });
            pushed += 1;
        }
        pushed
    }
}

/// The shortest path from `start` to `goal` for a disc of `radius`, arcs drawn with steps of
/// at most `2 pi / sides`: `Ok((Some(points), checked))`, `Ok((None, checked))` when no path
/// exists, `checked` being the number of tangents checked exactly; or why the caller should
/// use another method. Start and goal must be valid placements (checked by the caller).
pub(crate) fn shortest_path(
    world: &World,
    radius: Real,
    start: &Point,
    goal: &Point,
    sides: usize,
) -> Result<(Option<Vec<Point>>, usize), TangentFailure> {
    if world.obstacles().len() > MAX_DISCS {
        return Err(TangentFailure::TooLarge);
    }
    let discs = discs(world, radius);
    if discs.len() > MAX_DISCS {
        return Err(TangentFailure::TooLarge);
    }
    // Targets of every expansion: the goal, and each disc with some free arc on each side
    // (one side for a point-sized disc, whose two sides are the same tangents).
    let mut targets: Vec<Node> = vec![GOAL];
    for (i, d) in discs.iter().enumerate() {
        if !d.free.is_empty() {
            let node = 2 + 2 * i as Node;
            targets.push(node);
            if d.rho > 0.0 {
                targets.push(node + 1);
            }
        }
    }
    let search = Search { world, radius, start: *start, goal: *goal, discs, targets, step: TAU / sides.max(4) as Real };
    let mut records = vec![Reached { from: START, to: START, leave: *start, at: *start, turn: 0.0, parent: 0 }];
    let mut closed: KeyMap<()> = KeyMap::default();
    let mut segment_ok: KeyMap<bool> = KeyMap::default();
    let mut open = BinaryHeap::new();
    let mut pushed = search.expand(&records[0], 0, 0.0, &closed, &mut open);
    let mut checked = 0usize;
    while let Some(p) = open.pop() {
        if pushed > MAX_PUSHED {
            return Err(TangentFailure::TooLarge);
        }
        let r = p.reached;
        let k = key(r.from, r.to);
        if closed.contains_key(&k) {
            continue;
        }
        checked += 1;
        if !*segment_ok.entry(k).or_insert_with(|| world.segment_free(&r.leave, &r.at, radius)) {
            continue;
        }
        // The arc on `from` between where the parent arrived and where this tangent leaves,
        // unless the free arcs of its disc are exact.
        let exact = disc_of(r.from).is_none_or(|(i, _)| search.discs[i].exact);
        if !exact && search.arc(r.from, &records[r.parent].at, &r.leave, r.turn).is_none() {
            continue;
        }
        closed.insert(k, ());
        records.push(r);
        let index = records.len() - 1;
        if r.to == GOAL {
            return build_path(&search, &records, index).map(|pts| (Some(pts), checked));
        }
        pushed += search.expand(&r, index, p.g, &closed, &mut open);
    }
    Ok((None, checked))
}

/// The polyline of the state chain ending at record `last`, arcs drawn as tangent polylines.
fn build_path(search: &Search, records: &[Reached], last: usize) -> Result<Vec<Point>, TangentFailure> {
    let mut chain = Vec::new();
    let mut i = last;
    while i != 0 {
        chain.push(records[i]);
        i = records[i].parent;
    }
    chain.reverse();
    let mut points = vec![search.start];
    for rec in &chain {
        if rec.from != START {
            let arrived = records[rec.parent].at;
            let mid = search.arc(rec.from, &arrived, &rec.leave, rec.turn).ok_or(TangentFailure::ArcGrazes)?;
            points.extend(mid);
            points.push(rec.leave);
        }
        points.push(rec.at);
    }
    points.dedup();
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tangents_touch_both_discs() {
        let (c1, c2) = (Point::new(0.0, 0.0), Point::new(5.0, 1.0));
        for (s1, s2) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            let (a, b) = tangent(&c1, 1.0, s1, &c2, 0.5, s2).unwrap();
            assert!(((a - c1).norm() - 1.0).abs() < 1e-12 && ((b - c2).norm() - 0.5).abs() < 1e-12);
            let u = (b - a).normalize();
            // Perpendicular to both radii, with each disc on its side.
            assert!((a - c1).dot(&u).abs() < 1e-12 && (b - c2).dot(&u).abs() < 1e-12);
            assert!(s1 * u.perp(&(c1 - a)) > 0.0 && s2 * u.perp(&(c2 - b)) > 0.0);
        }
        assert!(tangent(&c1, 1.0, 1.0, &Point::new(1.0, 0.0), 1.0, -1.0).is_none());
    }

    #[test]
    fn complement_wraps_and_merges() {
        assert_eq!(complement(vec![]), vec![(0.0, TAU)]);
        // [1, 2] and [1.5, 2.5] merge; [6, 7] wraps past 2 pi to 0.717.
        let free = complement(vec![(1.0, 1.0), (1.5, 1.0), (6.0, 1.0)]);
        assert_eq!(free.len(), 2, "{free:?}");
        assert!((free[0].0 - (7.0 - TAU)).abs() < 1e-12 && (free[0].1 - (1.0 - (7.0 - TAU))).abs() < 1e-12, "{free:?}");
        assert!((free[1].0 - 2.5).abs() < 1e-12 && (free[1].1 - 3.5).abs() < 1e-12, "{free:?}");
        assert!(complement(vec![(0.0, TAU)]).is_empty());
    }
}
