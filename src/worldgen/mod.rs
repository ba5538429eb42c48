//! Generated worlds: `forest`, `rooms`, `maze` and `mixed`, written as the project's TOML
//! map with a start and a goal that a robot of the given radius can always travel between.
//!
//! Each kind is one file with a `build(params, rng) -> Draft`; this module validates the
//! parameters, renders the draft as TOML, loads the text back as a map and asks the reference
//! planner for a path between its start and goal, so the guarantee holds for the file itself
//! (coordinates are rounded to [`COORD_STEP`] before the check, not after). A draft with no path
//! is discarded and the next is drawn from the seed stream `worldgen` of the seed, number
//! `attempt`; after [`MAX_ATTEMPTS`] the call fails with a message saying which parameter to
//! relax. Everything depends on the seed only, so the same seed writes the same bytes.

use std::path::Path;

use rand::Rng;

use crate::error::{Error, FieldError, Result};
use crate::planning::{PlanStatus, ReferenceConfig, reference_path};
use crate::sim::geometry::Real;
use crate::sim::maps::{Map, parse_toml_map};
use crate::sim::world::Obstacle;

pub mod forest;
pub mod maze;
pub mod mixed;
pub mod rooms;

/// Drafts tried per call before giving up.
pub const MAX_ATTEMPTS: u64 = 32;
/// Coordinates are written rounded to this, metres (1 mm: far below any obstacle size, and
/// short numbers in the file).
pub const COORD_STEP: Real = 1e-3;
/// Steps of [`COORD_STEP`] per metre; dividing by it (not multiplying by the step) gives the
/// double nearest the decimal, so the file says `9.62`, not `9.620000000000001`.
const STEPS_PER_METRE: Real = 1e3;
/// Thickness of generated walls, metres (a plasterboard partition).
pub const WALL_THICKNESS: Real = 0.15;
/// Smallest map side accepted, metres.
pub const MIN_SIDE: Real = 4.0;
/// Largest map side accepted, metres (a generated world is meant to load in milliseconds).
pub const MAX_SIDE: Real = 200.0;
/// Free space required beyond the robot's diameter in every door and passage, metres, so the
/// guaranteed path does not depend on a nanometre.
pub const PASSAGE_SLACK: Real = 0.05;
/// Largest robot radius accepted, metres (a robot this big needs a bigger map, not a world).
pub const MAX_RADIUS: Real = 2.0;
/// Largest number of obstacles a generated world may have.
pub const MAX_GENERATED_OBSTACLES: usize = 20_000;

/// The kinds of world.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorldKind {
    /// Many small circles and boxes, BARN-like density (see [`forest`]).
    Forest,
    /// An office: rooms either side of a corridor, doors of a chosen width (see [`rooms`]).
    Rooms,
    /// A perfect maze: long walls, dead ends, U-turns (see [`maze`]).
    Maze,
    /// Rooms with forest clutter inside them (see [`mixed`]).
    Mixed,
}

impl WorldKind {
    /// All kinds, in the order help lists them.
    pub const ALL: [WorldKind; 4] = [WorldKind::Forest, WorldKind::Rooms, WorldKind::Maze, WorldKind::Mixed];

    /// The name on the command line and in the file's header.
    pub fn name(self) -> &'static str {
        match self {
            WorldKind::Forest => "forest",
            WorldKind::Rooms => "rooms",
            WorldKind::Maze => "maze",
            WorldKind::Mixed => "mixed",
        }
    }
}

impl std::str::FromStr for WorldKind {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        WorldKind::ALL.into_iter().find(|k| k.name().eq_ignore_ascii_case(s)).ok_or_else(|| {
            let names: Vec<&str> = WorldKind::ALL.iter().map(|k| k.name()).collect();
            format!("unknown world kind {s:?}: use one of {}", names.join(", "))
        })
    }
}

/// The parameters of a generated world; each kind reads the ones it documents.
#[derive(Debug, Clone, PartialEq)]
pub struct GenParams {
    /// Map width, metres, [`MIN_SIDE`] to [`MAX_SIDE`] (default 20, FE's).
    pub width: Real,
    /// Map height, metres, [`MIN_SIDE`] to [`MAX_SIDE`] (default 15, FE's).
    pub height: Real,
    /// Radius of the robot the start-goal path is guaranteed for, metres (default 0.2, the
    /// project's robot; BARN's Jackal is `sim::barn::JACKAL_RADIUS`).
    pub radius: Real,
    /// `forest`, `mixed`: fraction of the cluttered area covered by obstacles, 0 to
    /// [`forest::MAX_DENSITY`] (default 0.12: BARN's fields cover about 13%).
    pub density: Real,
    /// `rooms`, `mixed`: width of the doors, metres, at least the robot's diameter plus
    /// [`PASSAGE_SLACK`] (default 1.0, an office door is 0.8-1.0 m).
    pub door_width: Real,
    /// `rooms`, `mixed`: width of the corridor; `maze`: width of its passages; `forest`: the
    /// smallest gap kept between obstacles. Metres, at least the robot's diameter plus
    /// [`PASSAGE_SLACK`] (default 1.2).
    pub passage: Real,
    /// `rooms`, `mixed`: typical room width, metres, at least the door width plus 0.6
    /// (default 4).
    pub room: Real,
}

impl Default for GenParams {
    fn default() -> Self {
        Self { width: 20.0, height: 15.0, radius: 0.2, density: 0.12, door_width: 1.0, passage: 1.2, room: 4.0 }
    }
}

impl GenParams {
    /// Checks the parameters `kind` reads; keys are the command-line options.
    pub fn validate(&self, kind: WorldKind) -> std::result::Result<(), FieldError> {
        for (key, v) in [("--width", self.width), ("--height", self.height)] {
            if !(v.is_finite() && (MIN_SIDE..=MAX_SIDE).contains(&v)) {
                return Err(FieldError::new(key, v, format!("must be {MIN_SIDE} to {MAX_SIDE} metres")));
            }
        }
        if !(self.radius.is_finite() && self.radius > 0.0 && self.radius <= 2.0) {
            return Err(FieldError::new(
                "--radius",
                self.radius,
                "must be a robot radius greater than 0 and at most 2 metres",
            ));
        }
        let narrowest = 2.0 * self.radius + PASSAGE_SLACK;
        let wide_enough = |key: &str, v: Real| {
            if v.is_finite() && v >= narrowest && v <= self.width.min(self.height) / 2.0 {
                Ok(())
            } else {
                Err(FieldError::new(
                    key,
                    v,
                    format!(
                        "must be at least the robot's diameter plus {PASSAGE_SLACK} m ({narrowest} m for --radius {}) and at most half the map's smaller side",
                        self.radius
                    ),
                ))
            }
        };
        match kind {
            WorldKind::Forest => wide_enough("--passage", self.passage)?,
            WorldKind::Maze => wide_enough("--passage", self.passage)?,
            WorldKind::Rooms | WorldKind::Mixed => {
                wide_enough("--passage", self.passage)?;
                wide_enough("--door-width", self.door_width)?;
                let smallest = self.door_width + rooms::DOOR_MARGIN * 2.0;
                if !(self.room.is_finite() && self.room >= smallest && self.room <= self.width / 2.0) {
                    return Err(FieldError::new(
                        "--room",
                        self.room,
                        format!(
                            "must be at least --door-width plus {} m ({smallest} m) and at most half the width",
                            2.0 * rooms::DOOR_MARGIN
                        ),
                    ));
                }
            }
        }
        if matches!(kind, WorldKind::Forest | WorldKind::Mixed)
            && !(self.density.is_finite() && (0.0..=forest::MAX_DENSITY).contains(&self.density))
        {
            return Err(FieldError::new(
                "--density",
                self.density,
                format!("must be a fraction from 0 to {}", forest::MAX_DENSITY),
            ));
        }
        Ok(())
    }
}

/// What a kind builds: obstacles (map frame, lower-left origin) and a query.
#[derive(Debug, Clone, PartialEq)]
pub struct Draft {
    /// Obstacles, coordinates rounded to [`COORD_STEP`].
    pub obstacles: Vec<Obstacle>,
    /// Start `[x, y]`, metres.
    pub start: [Real; 2],
    /// Goal `[x, y]`, metres.
    pub goal: [Real; 2],
}

/// A generated world: its TOML text, the map it loads as, and which attempt gave it.
#[derive(Debug, Clone)]
pub struct Generated {
    /// The file's text.
    pub toml: String,
    /// The map the text loads as.
    pub map: Map,
    /// The attempt (0-based) whose draft had a path.
    pub attempt: u64,
    /// Length of the reference path between start and goal, metres.
    pub reference_length: Real,
}

/// Rounds a coordinate to [`COORD_STEP`].
pub fn round(v: Real) -> Real {
    (v * STEPS_PER_METRE).round() / STEPS_PER_METRE
}

/// The rectangle between corners `[x0, y0]` and `[x1, y1]` (any order), coordinates rounded.
pub fn rect(x0: Real, y0: Real, x1: Real, y1: Real) -> Obstacle {
    Obstacle::Rect { min: [round(x0.min(x1)), round(y0.min(y1))], max: [round(x0.max(x1)), round(y0.max(y1))] }
}

/// A uniform draw from `[lo, hi]` (`lo` when the range is empty).
pub fn uniform<R: Rng + ?Sized>(rng: &mut R, lo: Real, hi: Real) -> Real {
    if hi > lo { rng.random_range(lo..hi) } else { lo }
}

/// Generates a world of `kind` from `seed` (see the module docs). `name` goes into the file.
pub fn generate(kind: WorldKind, seed: u64, params: &GenParams, name: &str) -> Result<Generated> {
    params.validate(kind).map_err(|e| Error::Usage(format!("map generate --kind {}: {e}", kind.name())))?;
    let source = Path::new(name);
    for attempt in 0..MAX_ATTEMPTS {
        let mut rng = crate::rng::stream(seed, "worldgen", attempt);
        let draft = match kind {
            WorldKind::Forest => forest::build(params, &mut rng),
            WorldKind::Rooms => rooms::build(params, &mut rng),
            WorldKind::Maze => maze::build(params, &mut rng),
            WorldKind::Mixed => mixed::build(params, &mut rng),
        };
        if draft.obstacles.len() > MAX_GENERATED_OBSTACLES {
            return Err(Error::Usage(format!(
                "map generate: {} obstacles, more than {MAX_GENERATED_OBSTACLES}: lower --density or the map size",
                draft.obstacles.len()
            )));
        }
        let toml = render(kind, seed, attempt, params, name, &draft);
        let map = parse_toml_map(&toml, source)?;
        let (start, goal) = (map.start.unwrap_or_default(), map.goal.unwrap_or_default());
        let plan = reference_path(&map.world, params.radius, &start, &goal, &ReferenceConfig::default())?;
        if plan.status == PlanStatus::Solved
            && let Some(path) = &plan.path
        {
            return Ok(Generated { toml, attempt, reference_length: path.length(), map });
        }
    }
    Err(Error::Usage(format!(
        "map generate --kind {} --seed {seed}: none of {MAX_ATTEMPTS} drafts joins start and goal for --radius {}: lower --density or widen --passage / --door-width",
        kind.name(),
        params.radius
    )))
}

/// Most worlds one `map generate --count` writes.
pub const MAX_FAMILY: u64 = 100_000;

/// The name of the world of `kind` and `seed` in a family: `forest-17`, the file `forest-17.toml`
/// (and the name `[map] generate` gives the same world in training).
pub fn family_name(kind: WorldKind, seed: u64) -> String {
    format!("{}-{seed}", kind.name())
}

/// Writes the worlds of `kind` for seeds `first` to `first + count - 1` into the folder `dir`
/// (created when missing) as `KIND-SEED.toml`, each the file `map generate --seed SEED` writes
/// but named for the family. Refuses a folder that already holds one of those files, so a
/// suite is never half overwritten.
pub fn write_family(
    kind: WorldKind,
    first: u64,
    count: u64,
    params: &GenParams,
    dir: &Path,
) -> Result<Vec<(std::path::PathBuf, Generated)>> {
    if count == 0 || count > MAX_FAMILY {
        return Err(Error::Usage(format!("map generate --count {count}: must be 1 to {MAX_FAMILY}")));
    }
    let Some(end) = first.checked_add(count) else {
        return Err(Error::Usage(format!("map generate --seed {first} --count {count}: the seeds run past 2^64")));
    };
    let paths: Vec<_> = (first..end).map(|seed| dir.join(format!("{}.toml", family_name(kind, seed)))).collect();
    if let Some(p) = paths.iter().find(|p| p.exists()) {
        return Err(Error::Usage(format!(
            "map generate --out {}: {} already exists: write the suite into a new folder or remove the old one",
            dir.display(),
            p.display()
        )));
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "cannot create the suite folder", e))?;
    let mut out = Vec::with_capacity(paths.len());
    for (seed, path) in (first..end).zip(paths) {
        let g = generate(kind, seed, params, &family_name(kind, seed))?;
        crate::io::write_atomic(&path, g.toml.as_bytes())?;
        out.push((path, g));
    }
    Ok(out)
}

/// The TOML text of a draft, in the style of `configs/maps/fe.toml`.
fn render(kind: WorldKind, seed: u64, attempt: u64, p: &GenParams, name: &str, d: &Draft) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ =
        writeln!(s, "# Generated by `prm-ddpg map generate --kind {} --seed {seed}` (draft {attempt}).", kind.name());
    let _ = writeln!(
        s,
        "# width {} height {} radius {} density {} door_width {} passage {} room {}",
        p.width, p.height, p.radius, p.density, p.door_width, p.passage, p.room
    );
    let _ = writeln!(s, "# The start and goal are joined by a path for a robot of radius {} m.", p.radius);
    let _ = writeln!(s, "name = {:?}", name);
    let _ = writeln!(s, "width = {:?}", p.width);
    let _ = writeln!(s, "height = {:?}", p.height);
    let _ = writeln!(s, "start = [{:?}, {:?}]", d.start[0], d.start[1]);
    let _ = writeln!(s, "goal = [{:?}, {:?}]", d.goal[0], d.goal[1]);
    for o in &d.obstacles {
        let _ = writeln!(s, "\n[[obstacles]]");
        match o {
            Obstacle::Rect { min, max } => {
                let _ =
                    writeln!(s, "rect = {{ min = [{:?}, {:?}], max = [{:?}, {:?}] }}", min[0], min[1], max[0], max[1]);
            }
            Obstacle::Circle { center, radius } => {
                let _ =
                    writeln!(s, "circle = {{ center = [{:?}, {:?}], radius = {:?} }}", center[0], center[1], radius);
            }
            Obstacle::Polygon { points } => {
                let pts: Vec<String> = points.iter().map(|p| format!("[{:?}, {:?}]", p[0], p[1])).collect();
                let _ = writeln!(s, "polygon = {{ points = [{}] }}", pts.join(", "));
            }
        }
    }
    s
}
