//! The BARN benchmark's protocol as data (its `run.py`): where the robot starts and must go,
//! when a run counts as a success, and how a run is scored.
//!
//! Coordinates here are BARN's own (Gazebo's world frame); a map loaded from a BARN world
//! places them with the offset its loader reports (see [`super::sdf::SdfWorld::offset`]).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::sim::geometry::{Point, Real, polyline_length};

/// Where the robot starts, BARN frame, metres.
pub const START: [Real; 2] = [-2.25, 3.0];
/// The start heading, radians: facing +y, up the corridor (run.py writes 1.57).
pub const START_YAW: Real = std::f64::consts::FRAC_PI_2;
/// The goal, BARN frame, metres (run.py: the start plus (0, 10)).
pub const GOAL: [Real; 2] = [-2.25, 13.0];
/// A run succeeds when the robot's centre comes this close to the goal, metres.
pub const SUCCESS_RADIUS: Real = 1.0;
/// A run that has not succeeded after this long is a timeout, seconds.
pub const TIME_LIMIT_S: Real = 100.0;
/// The speed the optimal time assumes, metres per second (the Jackal's top speed).
pub const REFERENCE_SPEED: Real = 2.0;
/// The Jackal's footprint, metres (length, width).
pub const JACKAL_FOOTPRINT: [Real; 2] = [0.51, 0.43];
/// Radius of the disc circumscribing the Jackal's footprint, metres: half the diagonal of
/// 0.51 m x 0.43 m, 0.3335 m (rounded up to 0.1 mm, so the disc covers the box).
pub const JACKAL_RADIUS: Real = 0.3336;
/// Side of a reference-path cell, metres (twice the cylinder radius 0.075 m).
pub const CELL_SIZE: Real = 0.15;
/// World x of cell column 0, metres (run.py: -0.075 - 30 * 0.15).
pub const CELL_X0: Real = -4.575;
/// World y of cell row 0, metres (run.py: 0.075 + 5).
pub const CELL_Y0: Real = 5.075;
/// The metric's clip range, in optimal times: runs faster than 2 OT score as 2 OT, slower
/// than 8 OT as 8 OT.
pub const CLIP_OPTIMAL_TIMES: [Real; 2] = [2.0, 8.0];

/// BARN's start as a point.
pub fn start() -> Point {
    Point::new(START[0], START[1])
}

/// BARN's goal as a point.
pub fn goal() -> Point {
    Point::new(GOAL[0], GOAL[1])
}

/// The centre of reference-path cell `(i, j)`, BARN frame, metres.
pub fn cell_to_world(cell: [i64; 2]) -> Point {
    Point::new(CELL_SIZE * cell[0] as Real + CELL_X0, CELL_SIZE * cell[1] as Real + CELL_Y0)
}

/// The reference length as the benchmark computes it, metres: the polyline through the
/// start, the path cells in order, and the goal.
pub fn reference_length(cells: &[[i64; 2]]) -> Real {
    let mut points = Vec::with_capacity(cells.len() + 2);
    points.push(start());
    points.extend(cells.iter().map(|&c| cell_to_world(c)));
    points.push(goal());
    polyline_length(&points)
}

/// Optimal time OT of a reference length, seconds: `length / 2 m/s`.
pub fn optimal_time(reference_length: Real) -> Real {
    reference_length / REFERENCE_SPEED
}

/// BARN's score of one run: `success * OT / clip(time, 2 OT, 8 OT)`, between 0 and 0.5.
///
/// `time_s` is the run's duration, seconds; `reference_length` in metres. A failed run
/// scores 0 whatever its time.
pub fn metric(success: bool, time_s: Real, reference_length: Real) -> Real {
    if !success {
        return 0.0;
    }
    let ot = optimal_time(reference_length);
    ot / time_s.clamp(CLIP_OPTIMAL_TIMES[0] * ot, CLIP_OPTIMAL_TIMES[1] * ot)
}

/// The reference path file beside a BARN world: `world_N.world` -> `path_N.npy`.
pub fn path_file_for(world: &Path) -> Result<PathBuf> {
    let stem = world.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let n = stem.strip_prefix("world_").filter(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()));
    match n {
        Some(n) => Ok(world.with_file_name(format!("path_{n}.npy"))),
        None => Err(Error::Usage(format!(
            "{}: not named like a BARN world (world_N.world), so its reference path path_N.npy cannot be found",
            world.display()
        ))),
    }
}

/// The reference length of a BARN world, read from the `path_N.npy` beside it, metres.
pub fn world_reference_length(world: &Path) -> Result<Real> {
    let cells = super::npy::read_cells(&path_file_for(world)?)?;
    Ok(reference_length(&cells))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jackal_disc_covers_the_footprint() {
        let half_diagonal = JACKAL_FOOTPRINT[0].hypot(JACKAL_FOOTPRINT[1]) / 2.0;
        assert!(JACKAL_RADIUS >= half_diagonal && JACKAL_RADIUS - half_diagonal < 2e-4);
    }

    #[test]
    fn metric_on_a_hand_computed_run() {
        // Cells (15, 0) and (15, 30) are (-2.325, 5.075) and (-2.325, 9.575). Start (-2.25, 3)
        // -> (-2.325, 5.075): hypot(0.075, 2.075) = 2.076355; then 4.5; then to the goal
        // (-2.25, 13): hypot(0.075, 3.425) = 3.425821. L = 10.002176 m, OT = 5.001088 s.
        let l = reference_length(&[[15, 0], [15, 30]]);
        let want = 0.075f64.hypot(2.075) + 4.5 + 0.075f64.hypot(3.425);
        assert!((l - want).abs() < 1e-12 && (l - 10.002176).abs() < 1e-6, "{l}");
        let ot = l / 2.0;
        // A 20 s run: clip(20, 10.0, 40.0) = 20, metric OT / 20 = 0.250054.
        assert!((metric(true, 20.0, l) - ot / 20.0).abs() < 1e-12);
        assert!((metric(true, 20.0, l) - 0.250054).abs() < 1e-6);
        // Faster than 2 OT scores the maximum 0.5; slower than 8 OT scores 1/8.
        assert!((metric(true, 3.0, l) - 0.5).abs() < 1e-12);
        assert!((metric(true, 90.0, l) - 0.125).abs() < 1e-12);
        assert_eq!(metric(false, 20.0, l), 0.0);
    }

    #[test]
    fn path_file_sits_beside_the_world() {
        assert_eq!(path_file_for(Path::new("a/world_17.world")).unwrap(), Path::new("a/path_17.npy"));
        assert!(path_file_for(Path::new("a/forest.world")).is_err());
    }
}
