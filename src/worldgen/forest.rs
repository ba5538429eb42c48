//! `forest`: many small circles and boxes scattered over the whole map, like BARN's fields.
//!
//! Reads `width`, `height`, `density` and `radius`. The start lies 1 m from the left border
//! and the goal 1 m from the right, at random heights, each in a clearing of
//! [`CLEARING_RADIUS`]. Obstacles are drawn until their areas add up to `density` times the
//! map's area (overlaps count twice, so the covered fraction is a little lower): half circles
//! of radius [`CIRCLE_RADIUS`], half boxes with sides in [`BOX_SIDE`], half of those turned
//! by a random angle (written as polygons). They may overlap and form blobs and walls, as
//! BARN's cylinders do.

use rand::Rng;

use crate::sim::geometry::Real;
use crate::sim::world::Obstacle;

use super::{Draft, GenParams, round, uniform};

/// Largest density accepted: beyond about a third, random clutter almost never leaves a path.
pub const MAX_DENSITY: Real = 0.35;
/// Radius of the free disc kept round the start and the goal, metres.
pub const CLEARING_RADIUS: Real = 1.0;
/// Range of circle radii, metres (BARN's cylinders are 0.075 m).
pub const CIRCLE_RADIUS: [Real; 2] = [0.075, 0.3];
/// Range of box sides, metres.
pub const BOX_SIDE: [Real; 2] = [0.15, 0.6];
/// Distance of the start and the goal from the left and right borders, metres.
pub const QUERY_INSET: Real = 1.0;
/// Draws per placed obstacle before the scatter stops (a clearing may leave no room).
const MAX_DRAWS_PER_OBSTACLE: usize = 20;

/// A forest over the whole map.
pub fn build<R: Rng + ?Sized>(p: &GenParams, rng: &mut R) -> Draft {
    let start = [QUERY_INSET, round(uniform(rng, QUERY_INSET, p.height - QUERY_INSET))];
    let goal = [p.width - QUERY_INSET, round(uniform(rng, QUERY_INSET, p.height - QUERY_INSET))];
    let region = [0.0, 0.0, p.width, p.height];
    let obstacles = scatter(rng, region, p.density, &[start, goal], CLEARING_RADIUS);
    Draft { obstacles, start, goal }
}

/// Obstacles covering `density` of `region` (`[x0, y0, x1, y1]`), none within `clear_radius`
/// of a point of `keep_clear` and none reaching outside the region.
pub fn scatter<R: Rng + ?Sized>(
    rng: &mut R,
    region: [Real; 4],
    density: Real,
    keep_clear: &[[Real; 2]],
    clear_radius: Real,
) -> Vec<Obstacle> {
    let area = (region[2] - region[0]) * (region[3] - region[1]);
    let target = density * area;
    let mut covered = 0.0;
    let mut out = Vec::new();
    let mut misses = 0;
    while covered < target && misses < MAX_DRAWS_PER_OBSTACLE {
        let (obstacle, reach, obstacle_area) = draw(rng);
        let c =
            [uniform(rng, region[0] + reach, region[2] - reach), uniform(rng, region[1] + reach, region[3] - reach)];
        let clear = keep_clear.iter().all(|q| (q[0] - c[0]).hypot(q[1] - c[1]) >= clear_radius + reach);
        if !clear || region[2] - region[0] < 2.0 * reach || region[3] - region[1] < 2.0 * reach {
            misses += 1;
            continue;
        }
        misses = 0;
        covered += obstacle_area;
        out.push(place(obstacle, c));
    }
    out
}

/// One obstacle centred at the origin, with its circumscribed radius and its area.
fn draw<R: Rng + ?Sized>(rng: &mut R) -> (Obstacle, Real, Real) {
    if rng.random_bool(0.5) {
        let r = round(uniform(rng, CIRCLE_RADIUS[0], CIRCLE_RADIUS[1]));
        (Obstacle::Circle { center: [0.0, 0.0], radius: r }, r, std::f64::consts::PI * r * r)
    } else {
        let (w, h) = (uniform(rng, BOX_SIDE[0], BOX_SIDE[1]), uniform(rng, BOX_SIDE[0], BOX_SIDE[1]));
        let reach = w.hypot(h) / 2.0;
        if rng.random_bool(0.5) {
            (Obstacle::Rect { min: [-w / 2.0, -h / 2.0], max: [w / 2.0, h / 2.0] }, reach, w * h)
        } else {
            let yaw = uniform(rng, 0.0, std::f64::consts::FRAC_PI_2);
            let (s, c) = yaw.sin_cos();
            let points = [(-w, -h), (w, -h), (w, h), (-w, h)]
                .iter()
                .map(|&(x, y)| [x / 2.0 * c - y / 2.0 * s, x / 2.0 * s + y / 2.0 * c])
                .collect();
            (Obstacle::Polygon { points }, reach, w * h)
        }
    }
}

/// The obstacle moved to `c`, coordinates rounded.
fn place(o: Obstacle, c: [Real; 2]) -> Obstacle {
    let at = |p: [Real; 2]| [round(p[0] + c[0]), round(p[1] + c[1])];
    match o {
        Obstacle::Circle { radius, .. } => Obstacle::Circle { center: at([0.0, 0.0]), radius },
        Obstacle::Rect { min, max } => Obstacle::Rect { min: at(min), max: at(max) },
        Obstacle::Polygon { points } => Obstacle::Polygon { points: points.into_iter().map(at).collect() },
    }
}
