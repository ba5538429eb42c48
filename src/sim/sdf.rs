//! Gazebo SDF worlds (`.world`) as maps: BARN's 300 benchmark worlds and worlds like them.
//!
//! Every static model with a vertical `cylinder` collision becomes a circle and one with a
//! `box` a rectangle (a polygon when its yaw is not a multiple of 90 degrees); `plane`
//! collisions (the ground) are skipped. Poses come from the world's `<state>` element, which is
//! where Gazebo saves where models actually are, falling back to the model's own `<pose>`;
//! link and collision poses inside the model are composed onto it, and `<scale>` in the state
//! scales the geometry. Anything else (a mesh, a sphere, a tilted or moving model, an
//! `<include>` we cannot resolve) is refused with the file and the model named, since dropping
//! an obstacle silently would make the benchmark easier than it is.
//!
//! # Frame
//! Maps have their origin at the lower-left corner. A world is placed by a translation only:
//! map = SDF + [`SdfWorld::offset`]. The map covers [`BARN_FRAME_MIN`]..[`BARN_FRAME_MAX`] (in
//! SDF coordinates: BARN's corridor, start and goal with 2 m of open ground around) grown to
//! keep [`FRAME_MARGIN`] of free space around any obstacle outside it, so every BARN world
//! gets the same offset, (6.75, 2.0), and one map frame.

use std::path::Path;

use roxmltree::{Document, Node, ParsingOptions};

use crate::error::{Error, Result};
use crate::sim::geometry::{Point, Real, Vector};
use crate::sim::maps::Map;
use crate::sim::world::{MAX_OBSTACLES, Obstacle, World};

use super::barn;

/// Largest `.world` file accepted, bytes (32 MiB; BARN's are under 1 MB, about 2 KB a model).
pub const MAX_SDF_FILE_BYTES: u64 = 32 << 20;
/// Largest number of XML nodes parsed; bounds memory on a file of many tiny elements.
const MAX_XML_NODES: u32 = 4_000_000;
/// Lower-left corner of the map frame, SDF coordinates, metres: 2 m left of BARN's corridor
/// (its cylinders span x = -4.43..-0.08) and below its bottom wall (y = 0.08).
pub const BARN_FRAME_MIN: [Real; 2] = [-6.75, -2.0];
/// Upper-right corner of the map frame, SDF coordinates, metres: 2 m right of the corridor
/// and 2 m beyond BARN's goal (-2.25, 13).
pub const BARN_FRAME_MAX: [Real; 2] = [2.25, 15.0];
/// Free space kept between an obstacle outside the BARN frame and the map border, metres.
pub const FRAME_MARGIN: Real = 2.0;
/// Largest roll or pitch of an obstacle accepted, radians; a tilted cylinder or box does not
/// cut the lidar plane in a circle or a rectangle.
pub const MAX_TILT: Real = 1e-3;
/// Yaws this close to a multiple of 90 degrees give an axis-aligned rectangle, radians.
const AXIS_YAW_TOLERANCE: Real = 1e-9;
/// Largest difference between a cylinder's x and y scale that still leaves a circle (a
/// rounding error in a saved `<scale>`, not a stretch).
const ROUND_SCALE_TOLERANCE: Real = 1e-12;

/// A loaded SDF world: the map and where it sits relative to the file's coordinates.
#[derive(Debug, Clone)]
pub struct SdfWorld {
    /// The map; its default query is BARN's start and goal where both are free.
    pub map: Map,
    /// Map coordinates minus SDF coordinates, metres: `map = sdf + offset`.
    pub offset: Vector,
}

impl SdfWorld {
    /// A point in SDF (BARN) coordinates, in the map frame.
    pub fn to_map(&self, sdf: Point) -> Point {
        sdf + self.offset
    }

    /// A map point in SDF (BARN) coordinates.
    pub fn to_sdf(&self, map: Point) -> Point {
        map - self.offset
    }
}

/// Loads a Gazebo `.world` file (at most [`MAX_SDF_FILE_BYTES`]).
pub fn load_sdf_world(path: &Path) -> Result<SdfWorld> {
    let text = crate::io::read_text_limited(path, MAX_SDF_FILE_BYTES, "Gazebo .world file")?;
    parse_sdf_world(&text, path)
}

/// A 2D placement: position and yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pose2 {
    x: Real,
    y: Real,
    yaw: Real,
}

impl Pose2 {
    const IDENTITY: Pose2 = Pose2 { x: 0.0, y: 0.0, yaw: 0.0 };

    /// `self` followed by `inner` (inner given in self's frame).
    fn then(self, inner: Pose2) -> Pose2 {
        let (s, c) = self.yaw.sin_cos();
        Pose2 {
            x: self.x + c * inner.x - s * inner.y,
            y: self.y + s * inner.x + c * inner.y,
            yaw: self.yaw + inner.yaw,
        }
    }
}

/// Parses the text of a `.world` file that came from `path`.
pub fn parse_sdf_world(text: &str, path: &Path) -> Result<SdfWorld> {
    let options = ParsingOptions { allow_dtd: false, nodes_limit: MAX_XML_NODES, ..ParsingOptions::default() };
    let doc = Document::parse_with_options(text, options)
        .map_err(|e| Error::parse(path, format!("not a Gazebo SDF world: the file is not well-formed XML ({e})")))?;
    let root = doc.root_element();
    if root.tag_name().name() != "sdf" {
        return Err(Error::parse(
            path,
            format!("not a Gazebo SDF world: the root element is <{}>, expected <sdf>", root.tag_name().name()),
        ));
    }
    let worlds: Vec<Node> = elements(root, "world").collect();
    let [world] = worlds.as_slice() else {
        return Err(Error::parse(path, format!("expected exactly one <world> inside <sdf>, found {}", worlds.len())));
    };
    let at = |n: Node| {
        let pos = doc.text_pos_at(n.range().start);
        format!("line {}", pos.row)
    };
    if let Some(inc) = elements(*world, "include").next() {
        let uri = child_text(inc, "uri").unwrap_or("?");
        return Err(Error::parse(
            path,
            format!(
                "<include> of {uri:?} ({}): included models cannot be read; paste the model into the world file",
                at(inc)
            ),
        ));
    }
    // Poses and scales Gazebo saved in <state>, by model name.
    let state = elements(*world, "state").next();
    let mut obstacles = Vec::new();
    for model in elements(*world, "model") {
        let name = model.attribute("name").unwrap_or("(unnamed)");
        let problem = |msg: String| Error::parse(path, format!("model {name:?} ({}): {msg}", at(model)));
        let state_model = state.and_then(|s| elements(s, "model").find(|m| m.attribute("name") == Some(name)));
        let mut shapes = Vec::new();
        for link in elements(model, "link") {
            let link_pose = pose_of(link).map_err(&problem)?.unwrap_or(Pose2::IDENTITY);
            for collision in elements(link, "collision") {
                let pose = link_pose.then(pose_of(collision).map_err(&problem)?.unwrap_or(Pose2::IDENTITY));
                let geometry = elements(collision, "geometry")
                    .next()
                    .ok_or_else(|| problem("a <collision> without <geometry>".into()))?;
                let shape = geometry
                    .children()
                    .find(|n| n.is_element())
                    .ok_or_else(|| problem("an empty <geometry>".into()))?;
                shapes.push((pose, shape));
            }
        }
        if shapes.iter().all(|(_, s)| s.tag_name().name() == "plane") {
            // The ground (or a model with no collision at all): nothing the lidar sees.
            continue;
        }
        if let Some((_, other)) =
            shapes.iter().find(|(_, s)| !matches!(s.tag_name().name(), "cylinder" | "box" | "plane"))
        {
            return Err(problem(format!(
                "collision geometry <{}> cannot be read (only cylinder, box and plane can)",
                other.tag_name().name()
            )));
        }
        if !matches!(child_text(model, "static"), Some("1" | "true")) {
            return Err(problem("not static (<static>1</static>): only fixed obstacles can be read".into()));
        }
        let model_pose = match state_model.map(pose_of).transpose().map_err(&problem)?.flatten() {
            Some(p) => p,
            None => pose_of(model)
                .map_err(&problem)?
                .ok_or_else(|| problem("no <pose> in <state> or in the model: say where it stands".into()))?,
        };
        let scale = match state_model.and_then(|m| child_text(m, "scale")) {
            Some(text) => numbers::<3>(text).map_err(|m| problem(format!("<scale> {m}")))?,
            None => [1.0; 3],
        };
        if !scale.iter().all(|v| *v > 0.0) {
            return Err(problem(format!("<scale> {scale:?}: every factor must be greater than 0")));
        }
        for (local, shape) in shapes {
            let kind = shape.tag_name().name();
            if kind == "plane" {
                continue;
            }
            let pose = model_pose.then(Pose2 { x: local.x * scale[0], y: local.y * scale[1], yaw: local.yaw });
            let obstacle = match kind {
                "cylinder" => {
                    let r = positive(shape, "radius").map_err(&problem)?;
                    if (scale[0] - scale[1]).abs() > ROUND_SCALE_TOLERANCE {
                        return Err(problem(format!(
                            "<scale> {} {} stretches the cylinder into an ellipse, which cannot be read",
                            scale[0], scale[1]
                        )));
                    }
                    Obstacle::Circle { center: [pose.x, pose.y], radius: r * scale[0] }
                }
                "box" => {
                    let text = child_text(shape, "size").ok_or_else(|| problem("a <box> without <size>".into()))?;
                    let size = numbers::<3>(text).map_err(|m| problem(format!("<box><size> {m}")))?;
                    if !size.iter().all(|v| *v > 0.0) {
                        return Err(problem(format!("<box><size> {text:?}: sizes must be greater than 0")));
                    }
                    box_obstacle(pose, size[0] * scale[0] / 2.0, size[1] * scale[1] / 2.0)
                }
                other => {
                    return Err(problem(format!(
                        "collision geometry <{other}> cannot be read (only cylinder, box and plane can)"
                    )));
                }
            };
            if obstacles.len() >= MAX_OBSTACLES {
                return Err(problem(format!("more than {MAX_OBSTACLES} obstacles")));
            }
            obstacles.push(obstacle);
        }
    }
    if obstacles.is_empty() {
        return Err(Error::parse(path, "the world has no obstacles (no static cylinder or box models)"));
    }
    place(obstacles, path)
}

/// A box of half sizes `hx`, `hy` at `pose`: a rectangle when axis-aligned, else a polygon.
fn box_obstacle(pose: Pose2, hx: Real, hy: Real) -> Obstacle {
    let quarter = std::f64::consts::FRAC_PI_2;
    let turns = pose.yaw / quarter;
    if (turns - turns.round()).abs() * quarter < AXIS_YAW_TOLERANCE {
        let (hx, hy) = if turns.round().rem_euclid(2.0) == 1.0 { (hy, hx) } else { (hx, hy) };
        return Obstacle::Rect { min: [pose.x - hx, pose.y - hy], max: [pose.x + hx, pose.y + hy] };
    }
    let points = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        .iter()
        .map(|&(x, y)| {
            let p = pose.then(Pose2 { x, y, yaw: 0.0 });
            [p.x, p.y]
        })
        .collect();
    Obstacle::Polygon { points }
}

/// Places the obstacles (SDF coordinates) in the map frame described in the module docs.
fn place(obstacles: Vec<Obstacle>, path: &Path) -> Result<SdfWorld> {
    let mut lo = Point::new(BARN_FRAME_MIN[0], BARN_FRAME_MIN[1]);
    let mut hi = Point::new(BARN_FRAME_MAX[0], BARN_FRAME_MAX[1]);
    for o in &obstacles {
        let (a, b) = o.bounds();
        lo = lo.inf(&(a - Vector::repeat(FRAME_MARGIN)));
        hi = hi.sup(&(b + Vector::repeat(FRAME_MARGIN)));
    }
    let offset = -lo.coords;
    let shift = |p: [Real; 2]| [p[0] + offset.x, p[1] + offset.y];
    let placed: Vec<Obstacle> = obstacles
        .into_iter()
        .map(|o| match o {
            Obstacle::Rect { min, max } => Obstacle::Rect { min: shift(min), max: shift(max) },
            Obstacle::Circle { center, radius } => Obstacle::Circle { center: shift(center), radius },
            Obstacle::Polygon { points } => Obstacle::Polygon { points: points.into_iter().map(shift).collect() },
        })
        .collect();
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "world".into());
    let size = hi - lo;
    let world = World::new(name, size.x, size.y, placed).map_err(|e| e.in_file(path))?;
    // BARN's query, kept only where it is free (another world may have an obstacle there).
    let query = |p: Point| {
        let p = p + offset;
        world.placement_problem(&p, 0.0).is_none().then_some(p)
    };
    let (start, goal) = (query(barn::start()), query(barn::goal()));
    Ok(SdfWorld { map: Map { world, start, goal, source: path.to_path_buf() }, offset })
}

/// Child elements of `node` named `name`.
fn elements<'a, 'input: 'a>(node: Node<'a, 'input>, name: &'a str) -> impl Iterator<Item = Node<'a, 'input>> + 'a {
    node.children().filter(move |n| n.is_element() && n.tag_name().name() == name)
}

/// Trimmed text of the first child element `name`.
fn child_text<'a>(node: Node<'a, '_>, name: &str) -> Option<&'a str> {
    node.children().find(|n| n.is_element() && n.tag_name().name() == name).map(|n| n.text().unwrap_or("").trim())
}

/// The `<pose>` of `node` as a 2D placement; `None` when it has none. Refuses a malformed or
/// tilted pose, or one relative to another frame.
fn pose_of(node: Node) -> std::result::Result<Option<Pose2>, String> {
    let Some(pose) = elements(node, "pose").next() else { return Ok(None) };
    if let Some(frame) = pose.attribute("frame").or(pose.attribute("relative_to"))
        && !frame.is_empty()
        && frame != "world"
    {
        return Err(format!("<pose> relative to frame {frame:?} is not supported"));
    }
    let text = pose.text().unwrap_or("").trim();
    let [x, y, _z, roll, pitch, yaw] = numbers::<6>(text).map_err(|m| format!("<pose> {m}"))?;
    if roll.abs() > MAX_TILT || pitch.abs() > MAX_TILT {
        return Err(format!(
            "<pose> {text:?} is tilted (roll {roll}, pitch {pitch}): only upright obstacles can be read"
        ));
    }
    Ok(Some(Pose2 { x, y, yaw }))
}

/// The positive number in child element `name` of `node`.
fn positive(node: Node, name: &str) -> std::result::Result<Real, String> {
    let kind = node.tag_name().name();
    let text = child_text(node, name).ok_or_else(|| format!("a <{kind}> without <{name}>"))?;
    match text.parse::<Real>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("<{kind}><{name}> {text:?}: must be a number of metres greater than 0")),
    }
}

/// Exactly `N` finite whitespace-separated numbers.
fn numbers<const N: usize>(text: &str) -> std::result::Result<[Real; N], String> {
    let parsed: Option<Vec<Real>> =
        text.split_whitespace().map(|s| s.parse::<Real>().ok().filter(|v| v.is_finite())).collect();
    parsed
        .and_then(|v| <[Real; N]>::try_from(v).ok())
        .ok_or_else(|| format!("{text:?}: expected {N} finite numbers separated by spaces"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotated_boxes_become_polygons_and_quarter_turns_rectangles() {
        let p = Pose2 { x: 1.0, y: 2.0, yaw: std::f64::consts::FRAC_PI_2 };
        assert_eq!(box_obstacle(p, 0.5, 0.25), Obstacle::Rect { min: [0.75, 1.5], max: [1.25, 2.5] });
        let p = Pose2 { x: 0.0, y: 0.0, yaw: std::f64::consts::FRAC_PI_4 };
        let Obstacle::Polygon { points } = box_obstacle(p, 1.0, 1.0) else { panic!("polygon") };
        let s2 = 2f64.sqrt();
        assert!((points[0][0] - 0.0).abs() < 1e-12 && (points[0][1] + s2).abs() < 1e-12, "{points:?}");
    }
}
