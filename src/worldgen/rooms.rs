//! `rooms`: an office, a row of rooms either side of a corridor along the map's middle.
//!
//! Reads `width`, `height`, `passage` (the corridor's width), `door_width` and `room` (the
//! typical room width; each room is 0.75 to 1.25 times it). Every room has a door onto the
//! corridor, and neighbouring rooms share a door with probability [`SIDE_DOOR_PROBABILITY`].
//! Walls are [`WALL_THICKNESS`] thick; the map border closes the rooms and the corridor's ends.
//! The start is in the first room of the lower row, the goal in the last room of the upper
//! row, so the path runs out of one room, along the corridor and into another.

use rand::Rng;

use crate::sim::geometry::Real;
use crate::sim::world::Obstacle;

use super::{Draft, GenParams, WALL_THICKNESS, rect, round, uniform};

/// Smallest distance from a door to the end of its wall, metres.
pub const DOOR_MARGIN: Real = 0.3;
/// Chance that two neighbouring rooms share a door.
pub const SIDE_DOOR_PROBABILITY: f64 = 0.5;
/// Range of room widths, in `room`.
pub const ROOM_WIDTH_RANGE: [Real; 2] = [0.75, 1.25];

/// An office layout: its draft and, for `mixed`, the inside of each room and each door centre.
#[derive(Debug, Clone)]
pub struct Layout {
    /// Walls, start and goal.
    pub draft: Draft,
    /// The free inside of each room, `[x0, y0, x1, y1]`.
    pub rooms: Vec<[Real; 4]>,
    /// Door centres.
    pub doors: Vec<[Real; 2]>,
}

/// An office.
pub fn build<R: Rng + ?Sized>(p: &GenParams, rng: &mut R) -> Draft {
    layout(p, rng).draft
}

/// Walls along `[a, b]` of one axis, with gaps `doors` (their starts), as rectangles made by
/// `make(from, to)`.
fn wall_with_doors(
    a: Real,
    b: Real,
    mut doors: Vec<Real>,
    width: Real,
    make: impl Fn(Real, Real) -> Obstacle,
) -> Vec<Obstacle> {
    doors.sort_by(|x, y| x.total_cmp(y));
    let mut out = Vec::new();
    let mut from = a;
    for d in doors {
        if d > from {
            out.push(make(from, d));
        }
        from = d + width;
    }
    if b > from {
        out.push(make(from, b));
    }
    out
}

/// Where a door of `width` starts on a wall from `a` to `b`.
fn door_start<R: Rng + ?Sized>(rng: &mut R, a: Real, b: Real, width: Real) -> Real {
    let (lo, hi) = (a + DOOR_MARGIN, b - DOOR_MARGIN - width);
    round(if hi >= lo { uniform(rng, lo, hi) } else { (a + b - width) / 2.0 })
}

/// The office layout.
pub fn layout<R: Rng + ?Sized>(p: &GenParams, rng: &mut R) -> Layout {
    let t = WALL_THICKNESS;
    let (w, h) = (p.width, p.height);
    let y0 = round(h / 2.0 - p.passage / 2.0);
    let y1 = round(h / 2.0 + p.passage / 2.0);
    let mut obstacles = Vec::new();
    let mut rooms = Vec::new();
    let mut doors = Vec::new();
    // Lower row: rooms between y = 0 and the corridor wall [y0 - t, y0]; upper row: between
    // the wall [y1, y1 + t] and y = h.
    let rows = [(0.0, y0 - t, y0 - t, y0), (y1 + t, h, y1, y1 + t)];
    let mut firsts = Vec::new();
    for &(inner0, inner1, wall0, wall1) in &rows {
        let mut xs = vec![0.0];
        loop {
            let last = xs[xs.len() - 1];
            if w - last < p.room * (ROOM_WIDTH_RANGE[0] + ROOM_WIDTH_RANGE[1]) {
                break;
            }
            xs.push(round(last + p.room * uniform(rng, ROOM_WIDTH_RANGE[0], ROOM_WIDTH_RANGE[1])));
        }
        xs.push(w);
        // Doors onto the corridor, one a room.
        let mut corridor_doors = Vec::new();
        for k in 0..xs.len() - 1 {
            let (a, b) = (xs[k] + t / 2.0, xs[k + 1] - t / 2.0);
            let d = door_start(rng, a, b, p.door_width);
            corridor_doors.push(d);
            doors.push([d + p.door_width / 2.0, (wall0 + wall1) / 2.0]);
            rooms.push([round(a + t / 2.0), inner0, round(b - t / 2.0), inner1]);
        }
        obstacles.extend(wall_with_doors(0.0, w, corridor_doors, p.door_width, |a, b| rect(a, wall0, b, wall1)));
        // Walls between neighbouring rooms, some with a door.
        for &x in &xs[1..xs.len() - 1] {
            let side_doors = if rng.random_bool(SIDE_DOOR_PROBABILITY) {
                let d = door_start(rng, inner0, inner1, p.door_width);
                doors.push([x, d + p.door_width / 2.0]);
                vec![d]
            } else {
                Vec::new()
            };
            obstacles.extend(wall_with_doors(inner0, inner1, side_doors, p.door_width, |a, b| {
                rect(x - t / 2.0, a, x + t / 2.0, b)
            }));
        }
        firsts.push(xs);
    }
    let centre = |xs: &[Real], k: usize, (inner0, inner1): (Real, Real)| {
        [round((xs[k] + xs[k + 1]) / 2.0), round((inner0 + inner1) / 2.0)]
    };
    let start = centre(&firsts[0], 0, (rows[0].0, rows[0].1));
    let last = firsts[1].len() - 2;
    let goal = centre(&firsts[1], last, (rows[1].0, rows[1].1));
    Layout { draft: Draft { obstacles, start, goal }, rooms, doors }
}
