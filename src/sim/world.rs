//! The static world: a rectangular map whose border is a wall, and obstacles held as parry
//! shapes in one bounding-volume hierarchy.
//!
//! Frame: origin at the lower-left corner of the map, x to the right, y up, metres. All
//! queries are exact geometry (point projection, ray casts and shape distances on the true
//! shapes); nothing samples along a segment.

use parry2d_f64::bounding_volume::Aabb;
use parry2d_f64::math::Isometry;
use parry2d_f64::query::{self, PointQuery, Ray, RayCast};
use parry2d_f64::shape::{Ball, Compound, ConvexPolygon, Cuboid, Segment, SharedShape};
use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::sim::geometry::{CONTACT_TOLERANCE, Point, Real, Vector};

/// Largest number of obstacles a world accepts; beyond it loading is refused rather than
/// building a hierarchy that takes minutes and gigabytes.
pub const MAX_OBSTACLES: usize = 1_000_000;
/// Largest map side, metres. Larger values are almost certainly a unit mistake (mm for m).
pub const MAX_MAP_SIDE: Real = 100_000.0;
/// Largest number of vertices of one polygon obstacle.
pub const MAX_POLYGON_VERTICES: usize = 1_000;

/// One static obstacle, as written in a map file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum Obstacle {
    /// Axis-aligned rectangle from its lower-left to its upper-right corner.
    Rect {
        /// Lower-left corner `[x, y]`, metres.
        min: [Real; 2],
        /// Upper-right corner `[x, y]`, metres.
        max: [Real; 2],
    },
    /// Disc.
    Circle {
        /// Centre `[x, y]`, metres.
        center: [Real; 2],
        /// Radius, metres.
        radius: Real,
    },
    /// Convex polygon, vertices counter-clockwise (clockwise input is reversed).
    Polygon {
        /// Vertices `[[x, y], ...]`, metres.
        points: Vec<[Real; 2]>,
    },
}

impl Obstacle {
    /// Short name of the kind, for messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Obstacle::Rect { .. } => "rect",
            Obstacle::Circle { .. } => "circle",
            Obstacle::Polygon { .. } => "polygon",
        }
    }

    /// Checks the obstacle's numbers; `key` is its place in the file (`obstacles[3]`).
    pub fn validate(&self, key: &str) -> Result<(), FieldError> {
        let finite = |p: &[Real; 2]| p[0].is_finite() && p[1].is_finite();
        match self {
            Obstacle::Rect { min, max } => {
                if !finite(min) || !finite(max) {
                    return Err(FieldError::new(
                        format!("{key}.rect"),
                        format!("{min:?}..{max:?}"),
                        "coordinates must be finite numbers",
                    ));
                }
                if !(min[0] < max[0] && min[1] < max[1]) {
                    return Err(FieldError::new(
                        format!("{key}.rect"),
                        format!("min {min:?}, max {max:?}"),
                        "min must be below and left of max (min[0] < max[0] and min[1] < max[1])",
                    ));
                }
            }
            Obstacle::Circle { center, radius } => {
                if !finite(center) {
                    return Err(FieldError::new(
                        format!("{key}.circle.center"),
                        format!("{center:?}"),
                        "must be finite numbers",
                    ));
                }
                if !(radius.is_finite() && *radius > 0.0) {
                    return Err(FieldError::new(
                        format!("{key}.circle.radius"),
                        radius,
                        "must be a finite number greater than 0",
                    ));
                }
            }
            Obstacle::Polygon { points } => {
                let k = format!("{key}.polygon.points");
                if points.len() < 3 || points.len() > MAX_POLYGON_VERTICES {
                    return Err(FieldError::new(
                        k,
                        format!("{} vertices", points.len()),
                        format!("a polygon needs 3 to {MAX_POLYGON_VERTICES} vertices"),
                    ));
                }
                if !points.iter().all(finite) {
                    return Err(FieldError::new(k, "non-finite value", "coordinates must be finite numbers"));
                }
                if convex_ccw(points).is_none() {
                    return Err(FieldError::new(
                        k,
                        format!("{points:?}"),
                        "the polygon must be convex with no repeated or collinear-only vertices (split a concave shape into convex parts)",
                    ));
                }
            }
        }
        Ok(())
    }

    /// Builds the parry shape and its placement. Call only on a validated obstacle.
    fn shape(&self) -> Option<(Isometry<Real>, SharedShape)> {
        match self {
            Obstacle::Rect { min, max } => {
                let half = Vector::new((max[0] - min[0]) / 2.0, (max[1] - min[1]) / 2.0);
                let iso = Isometry::translation(min[0] + half.x, min[1] + half.y);
                Some((iso, SharedShape::new(Cuboid::new(half))))
            }
            Obstacle::Circle { center, radius } => {
                Some((Isometry::translation(center[0], center[1]), SharedShape::new(Ball::new(*radius))))
            }
            Obstacle::Polygon { points } => {
                let pts = convex_ccw(points)?;
                let poly = ConvexPolygon::from_convex_polyline_unmodified(pts)?;
                Some((Isometry::identity(), SharedShape::new(poly)))
            }
        }
    }

    /// Axis-aligned bounds `(min, max)` of the obstacle.
    pub fn bounds(&self) -> (Point, Point) {
        match self {
            Obstacle::Rect { min, max } => (Point::new(min[0], min[1]), Point::new(max[0], max[1])),
            Obstacle::Circle { center, radius } => {
                (Point::new(center[0] - radius, center[1] - radius), Point::new(center[0] + radius, center[1] + radius))
            }
            Obstacle::Polygon { points } => {
                let mut lo = Point::new(Real::INFINITY, Real::INFINITY);
                let mut hi = Point::new(Real::NEG_INFINITY, Real::NEG_INFINITY);
                for p in points {
                    lo = Point::new(lo.x.min(p[0]), lo.y.min(p[1]));
                    hi = Point::new(hi.x.max(p[0]), hi.y.max(p[1]));
                }
                (lo, hi)
            }
        }
    }
}

/// Returns the vertices counter-clockwise if they form a strictly convex polygon.
fn convex_ccw(points: &[[Real; 2]]) -> Option<Vec<Point>> {
    let mut pts: Vec<Point> = points.iter().map(|p| Point::new(p[0], p[1])).collect();
    let n = pts.len();
    let cross = |a: &Point, b: &Point, c: &Point| (b - a).perp(&(c - b));
    let signed_area: Real = (0..n).map(|i| pts[i].coords.perp(&pts[(i + 1) % n].coords)).sum();
    if signed_area.abs() < 1e-12 {
        return None;
    }
    if signed_area < 0.0 {
        pts.reverse();
    }
    // Every turn must be a strict left turn, and the boundary must wind once (no star shapes).
    let mut total_turn = 0.0;
    for i in 0..n {
        let (a, b, c) = (&pts[i], &pts[(i + 1) % n], &pts[(i + 2) % n]);
        if cross(a, b, c) <= 0.0 {
            return None;
        }
        let (u, v) = (b - a, c - b);
        total_turn += u.perp(&v).atan2(u.dot(&v));
    }
    ((total_turn - std::f64::consts::TAU).abs() < 1e-6).then_some(pts)
}

/// Whether both coordinates of `p` are finite numbers.
fn finite(p: &Point) -> bool {
    p.x.is_finite() && p.y.is_finite()
}

/// A validated map: bounds, obstacles and the acceleration structure over them.
#[derive(Clone)]
pub struct World {
    name: String,
    width: Real,
    height: Real,
    obstacles: Vec<Obstacle>,
    /// All obstacles in one compound shape (its BVH prunes every query); `None` when empty,
    /// since parry's compound requires at least one part.
    compound: Option<Compound>,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("name", &self.name)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("obstacles", &self.obstacles.len())
            .finish()
    }
}

impl World {
    /// Builds a world, validating the size and every obstacle.
    ///
    /// Obstacles may overlap each other and the border; parts outside the map are harmless.
    pub fn new(
        name: impl Into<String>,
        width: Real,
        height: Real,
        obstacles: Vec<Obstacle>,
    ) -> Result<Self, FieldError> {
        for (key, v) in [("width", width), ("height", height)] {
            if !(v.is_finite() && v > 0.0 && v <= MAX_MAP_SIDE) {
                return Err(FieldError::new(
                    key,
                    v,
                    format!("must be a number of metres greater than 0 and at most {MAX_MAP_SIDE}"),
                ));
            }
        }
        if obstacles.len() > MAX_OBSTACLES {
            return Err(FieldError::new(
                "obstacles",
                format!("{} entries", obstacles.len()),
                format!("at most {MAX_OBSTACLES} obstacles are supported; merge small ones"),
            ));
        }
        let mut parts = Vec::with_capacity(obstacles.len());
        for (i, o) in obstacles.iter().enumerate() {
            let key = format!("obstacles[{i}]");
            o.validate(&key)?;
            let part = o.shape().ok_or_else(|| FieldError::new(key, o.kind(), "degenerate shape"))?;
            parts.push(part);
        }
        let compound = (!parts.is_empty()).then(|| Compound::new(parts));
        Ok(Self { name: name.into(), width, height, obstacles, compound })
    }

    /// The same map with extra obstacles (for example unseen ones for evaluation).
    pub fn with_extra_obstacles(&self, extra: &[Obstacle]) -> Result<Self, FieldError> {
        let mut all = self.obstacles.clone();
        all.extend_from_slice(extra);
        World::new(self.name.clone(), self.width, self.height, all)
    }

    /// Name of the map (from its file).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Width (x extent), metres.
    pub fn width(&self) -> Real {
        self.width
    }

    /// Height (y extent), metres.
    pub fn height(&self) -> Real {
        self.height
    }

    /// The obstacles as given.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Whether `p` lies inside the map rectangle (border included).
    pub fn contains(&self, p: &Point) -> bool {
        p.x >= 0.0 && p.y >= 0.0 && p.x <= self.width && p.y <= self.height
    }

    /// Distance from `p` to the map border, 0 outside the map.
    fn wall_distance(&self, p: &Point) -> Real {
        if !self.contains(p) {
            return 0.0;
        }
        p.x.min(self.width - p.x).min(p.y).min(self.height - p.y)
    }

    /// Distance from `p` to the nearest obstacle, 0 inside one, infinite in an empty map; 0 for
    /// a point with a NaN or infinite coordinate (treated as a collision).
    pub fn obstacle_distance(&self, p: &Point) -> Real {
        if !finite(p) {
            // parry's nearest-point search unwraps a result that a NaN point never produces.
            return 0.0;
        }
        match &self.compound {
            Some(c) => c.distance_to_local_point(p, true),
            None => Real::INFINITY,
        }
    }

    /// Clearance of `p`: distance to the nearest obstacle or wall; 0 inside an obstacle or
    /// outside the map.
    pub fn clearance(&self, p: &Point) -> Real {
        self.wall_distance(p).min(self.obstacle_distance(p))
    }

    /// Whether a disc of `radius` centred at `p` is collision-free (tangency counts as free,
    /// within [`CONTACT_TOLERANCE`]).
    pub fn is_free(&self, p: &Point, radius: Real) -> bool {
        self.clearance(p) >= radius - CONTACT_TOLERANCE
    }

    /// Why a disc of `radius` cannot start or end at `p`, or `None` if it can: outside the
    /// map (or not a finite point), inside an obstacle, or closer to one than `radius`. The
    /// message says what to change; callers put the point and its name in front.
    pub fn placement_problem(&self, p: &Point, radius: Real) -> Option<String> {
        if !self.contains(p) {
            // Also catches NaN coordinates: every comparison with NaN is false.
            return Some(format!("lies outside the map [0, {}] x [0, {}]: move it inside", self.width, self.height));
        }
        if let Some(i) = self.obstacle_at(p) {
            return Some(format!("lies inside obstacles[{i}] ({}): move it into free space", self.obstacles[i].kind()));
        }
        if !self.is_free(p, radius) {
            return Some(format!(
                "has clearance {:.3} m, less than the robot radius {radius} m: move it away from obstacles and walls",
                self.clearance(p)
            ));
        }
        None
    }

    /// Index of an obstacle that contains `p`, if any (for messages); `None` for a point that
    /// is not finite.
    pub fn obstacle_at(&self, p: &Point) -> Option<usize> {
        if !finite(p) {
            return None;
        }
        let c = self.compound.as_ref()?;
        c.bvh()
            .intersect_aabb(&Aabb::new(*p, *p))
            .find(|&i| {
                let (iso, shape) = &c.shapes()[i as usize];
                shape.contains_point(iso, p)
            })
            .map(|i| i as usize)
    }

    /// Whether a disc of `radius` swept along the segment `a`-`b` stays collision-free.
    ///
    /// Exact: the swept disc is the set of points within `radius` of the segment, so the
    /// motion is free iff both ends are inside the shrunken map rectangle (which is convex) and
    /// the segment's distance to every obstacle whose bounds come near it is at least `radius`.
    /// A segment with a non-finite end is never free.
    pub fn segment_free(&self, a: &Point, b: &Point, radius: Real) -> bool {
        if !(finite(a) && finite(b)) {
            return false;
        }
        if self.wall_distance(a) < radius - CONTACT_TOLERANCE || self.wall_distance(b) < radius - CONTACT_TOLERANCE {
            return false;
        }
        let Some(c) = &self.compound else { return true };
        let reach = (radius - CONTACT_TOLERANCE).max(0.0);
        let mut swept = Aabb::new(a.inf(b), a.sup(b));
        swept.mins -= Vector::repeat(reach);
        swept.maxs += Vector::repeat(reach);
        let segment = Segment::new(*a, *b);
        let identity = Isometry::identity();
        c.bvh().intersect_aabb(&swept).all(|i| {
            let (iso, shape) = &c.shapes()[i as usize];
            match query::distance(&identity, &segment, iso, shape.as_ref()) {
                Ok(d) => d >= reach,
                Err(_) => false,
            }
        })
    }

    /// Clearance of the segment `a`-`b`: the smallest distance from any of its points to an
    /// obstacle or the map border, metres; 0 if it touches or crosses an obstacle or leaves the
    /// map; infinite only in an empty map of infinite size (never, in practice).
    ///
    /// Exact, so a path's minimum clearance does not depend on a sampling step: the wall
    /// distance is a minimum of four affine functions inside the map (concave), so along a
    /// segment it is smallest at an end; obstacle distances are exact segment-to-shape
    /// distances, and only obstacles whose bounds come within the ends' clearance (an upper
    /// bound on the answer) are visited.
    pub fn segment_clearance(&self, a: &Point, b: &Point) -> Real {
        let ends = self.clearance(a).min(self.clearance(b));
        if ends <= 0.0 || a == b {
            return ends.max(0.0);
        }
        let Some(c) = &self.compound else { return ends };
        let mut best = ends;
        let mut near = Aabb::new(a.inf(b), a.sup(b));
        near.mins -= Vector::repeat(best);
        near.maxs += Vector::repeat(best);
        let segment = Segment::new(*a, *b);
        let identity = Isometry::identity();
        for i in c.bvh().intersect_aabb(&near) {
            let (iso, shape) = &c.shapes()[i as usize];
            match query::distance(&identity, &segment, iso, shape.as_ref()) {
                Ok(d) => best = best.min(d),
                // parry supports every shape we build; treat the impossible case as contact.
                Err(_) => return 0.0,
            }
        }
        best.max(0.0)
    }

    /// Distance along a ray from `origin` in direction `angle` (radians) to the first obstacle
    /// or wall, at most `max_range`; `None` if nothing is hit within it. A ray starting inside
    /// an obstacle or outside the map, or from a non-finite origin or angle, hits at distance 0.
    pub fn cast_ray(&self, origin: &Point, angle: Real, max_range: Real) -> Option<Real> {
        if !(finite(origin) && angle.is_finite()) {
            return Some(0.0);
        }
        let dir = Vector::new(angle.cos(), angle.sin());
        let wall = self.wall_hit(origin, &dir);
        let obstacle = self.compound.as_ref().and_then(|c| c.cast_local_ray(&Ray::new(*origin, dir), max_range, true));
        let hit = match (wall, obstacle) {
            (Some(w), Some(o)) => w.min(o),
            (w, o) => w.or(o)?,
        };
        (hit <= max_range).then_some(hit)
    }

    /// Distance from `origin` along unit `dir` to the map border (from inside); 0 outside.
    fn wall_hit(&self, origin: &Point, dir: &Vector) -> Option<Real> {
        if !self.contains(origin) {
            return Some(0.0);
        }
        let axis = |o: Real, d: Real, hi: Real| {
            if d > 0.0 {
                (hi - o) / d
            } else if d < 0.0 {
                -o / d
            } else {
                Real::INFINITY
            }
        };
        let t = axis(origin.x, dir.x, self.width).min(axis(origin.y, dir.y, self.height));
        t.is_finite().then_some(t)
    }

    /// Free area for a point robot, m^2, estimated by stratified sampling on a grid of at most
    /// about a million cells: one point per cell at a seeded random place inside it. Testing
    /// cell centres instead aliased with obstacles laid out on the grid's period (a striped
    /// map of 40% obstacles came out 100% free); a jittered point per cell is unbiased whatever
    /// the layout, with an error of about one cell's area per cell an obstacle edge crosses.
    /// Deterministic: the same world gives the same figure. Returns the area and the cell size.
    pub fn free_area(&self) -> (Real, Real) {
        let cell = ((self.width * self.height) / 1.0e6).sqrt().max(0.01);
        let nx = (self.width / cell).ceil().max(1.0) as usize;
        let ny = (self.height / cell).ceil().max(1.0) as usize;
        let (cx, cy) = (self.width / nx as Real, self.height / ny as Real);
        let mut free = 0usize;
        for j in 0..ny {
            for i in 0..nx {
                let (u, v) = jitter((j * nx + i) as u64);
                let p = Point::new((i as Real + u) * cx, (j as Real + v) * cy);
                // Containment, not `obstacle_distance > 0`: parry's projection of a point inside
                // a rectangle can come out a rounding error (1e-16 m) away from it.
                if self.obstacle_at(&p).is_none() {
                    free += 1;
                }
            }
        }
        (free as Real * cx * cy, cx.max(cy))
    }
}

/// Two numbers in [0, 1) from a cell index (SplitMix64), the sample's place inside its cell.
fn jitter(index: u64) -> (Real, Real) {
    use crate::rng::mix;
    let a = mix(index);
    let b = mix(a);
    let unit = |z: u64| (z >> 11) as Real / (1u64 << 53) as Real;
    (unit(a), unit(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: stripes on the sampling grid's period were counted all free or all taken.
    #[test]
    fn free_area_does_not_alias_with_stripes_on_the_grid() {
        // 10 m x 10 m: the grid's cells are 1 cm. 999 stripes 6 mm wide, one per cell column,
        // first over the cell centres (cell-centre sampling said 0% free), then between them
        // (it said 100% free): 40.06% free either way.
        for offset in [0.005, 0.0095] {
            let stripes = (0..999)
                .map(|i| {
                    let x = 0.01 * i as Real + offset;
                    Obstacle::Rect { min: [x - 0.003, 0.0], max: [x + 0.003, 10.0] }
                })
                .collect();
            let w = World::new("stripes", 10.0, 10.0, stripes).unwrap();
            let (free, _) = w.free_area();
            assert!((free - 40.06).abs() < 0.5, "offset {offset}: {free} m^2 free, 40.06 expected");
        }
        // A circle: pi r^2 taken.
        let w = World::new("disc", 10.0, 10.0, vec![Obstacle::Circle { center: [5.0, 5.0], radius: 2.0 }]).unwrap();
        let expected = 100.0 - std::f64::consts::PI * 4.0;
        assert!((w.free_area().0 - expected).abs() < 0.05, "{} vs {expected}", w.free_area().0);
    }

    #[test]
    fn segment_clearance_matches_hand_values() {
        let w = World::new(
            "t",
            10.0,
            6.0,
            vec![
                Obstacle::Rect { min: [4.0, 2.0], max: [6.0, 4.0] },
                Obstacle::Circle { center: [8.0, 1.0], radius: 0.5 },
            ],
        )
        .unwrap();
        // Passing 1 m below the rectangle at y = 1, from x = 1 to x = 6.5: the rectangle is
        // 1 m away, the bottom wall 1 m, the circle (8, 1; 0.5) is 1.5 - 0.5 = 1.0 from (6.5, 1).
        let c = w.segment_clearance(&Point::new(1.0, 1.0), &Point::new(6.5, 1.0));
        assert!((c - 1.0).abs() < 1e-9, "{c}");
        // Above the rectangle at y = 5: the top wall is 1 m away, the rectangle 1 m.
        let c = w.segment_clearance(&Point::new(4.5, 5.0), &Point::new(5.5, 5.5));
        assert!((c - 0.5).abs() < 1e-9, "{c}");
        // The minimum is inside the segment, not at an end: passing over the rectangle's corner.
        let c = w.segment_clearance(&Point::new(2.0, 4.3), &Point::new(9.0, 4.3));
        assert!((c - 0.3).abs() < 1e-9, "{c}");
        // Crossing an obstacle or leaving the map: 0.
        assert_eq!(w.segment_clearance(&Point::new(3.0, 3.0), &Point::new(7.0, 3.0)), 0.0);
        assert_eq!(w.segment_clearance(&Point::new(1.0, 1.0), &Point::new(-1.0, 1.0)), 0.0);
        // A degenerate segment is a point.
        let p = Point::new(1.0, 1.0);
        assert_eq!(w.segment_clearance(&p, &p), w.clearance(&p));
    }
}
