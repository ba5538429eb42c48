//! The one set of math types used everywhere: nalgebra's `f64` points and vectors, the same
//! types parry2d-f64 works with, so no conversion layer exists anywhere in the crate.

/// Scalar type of all geometry (metres, radians).
pub type Real = f64;
/// A point in the map frame, metres.
pub type Point = nalgebra::Point2<Real>;
/// A displacement in the map frame, metres.
pub type Vector = nalgebra::Vector2<Real>;

/// Distances closer than this (metres) count as touching-but-free.
///
/// Paths that run exactly along an inflated obstacle (a visibility-graph shortest path, say)
/// have clearance equal to the robot radius up to rounding; without a tolerance their
/// collision status would depend on the last bit of a float. One nanometre is far below any
/// physical meaning and far above `f64` rounding at map scales.
pub const CONTACT_TOLERANCE: Real = 1e-9;

/// Length of the polyline through `points`, metres.
pub fn polyline_length(points: &[Point]) -> Real {
    points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// Parses `x,y` (as given on a command line) into a point.
pub fn parse_point(text: &str) -> Option<Point> {
    let v = parse_numbers(text)?;
    match v.as_slice() {
        [x, y] => Some(Point::new(*x, *y)),
        _ => None,
    }
}

/// Parses a comma-separated list of finite numbers.
pub fn parse_numbers(text: &str) -> Option<Vec<Real>> {
    text.split(',').map(|s| s.trim().parse::<Real>().ok().filter(|v| v.is_finite())).collect()
}
