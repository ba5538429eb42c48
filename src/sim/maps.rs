//! Map files: the project's TOML format, ROS map_server occupancy maps, and the built-in maps
//! of the paper (`fe`, `se`).
//!
//! TOML (see README, "Map files"):
//! ```toml
//! name = "FE"
//! width = 20.0
//! height = 15.0
//! start = [2.0, 2.0]
//! goal = [14.0, 12.0]
//! [[obstacles]]
//! rect = { min = [3.5, 2.8], max = [6.0, 7.0] }
//! [[obstacles]]
//! circle = { center = [12.2, 10.0], radius = 1.3 }
//! ```
//! ROS: a YAML file with `image`, `resolution`, `origin`, `negate`, `occupied_thresh`,
//! `free_thresh` (trinary mode) beside a PGM or PNG. Occupied and unknown cells become
//! obstacles; runs of cells are merged into rectangles. The map is placed with the lower-left
//! corner of the image at (0, 0); the ROS origin is checked (its yaw must be 0) but not kept.

use std::path::{Path, PathBuf};

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::error::{Error, FieldError, Result};
use crate::sim::geometry::{Point, Real};
use crate::sim::world::{MAX_OBSTACLES, Obstacle, World};

/// The paper's FE map, compiled in so `fe` works from any directory.
const FE_TOML: &str = include_str!("../../configs/maps/fe.toml");
/// The paper's SE map, compiled in so `se` works from any directory.
const SE_TOML: &str = include_str!("../../configs/maps/se.toml");

/// Largest occupancy image accepted, in cells (for example 8,000 x 8,000). Larger maps should
/// be downsampled first; the limit keeps a lying or huge header from exhausting memory.
pub const MAX_GRID_CELLS: u64 = 64_000_000;

/// Largest TOML map file accepted, bytes (8 MiB, about 125,000 rectangles; parsing one that
/// size peaked at 590 MB). Parsing TOML takes about 70 times the file's size in memory (a
/// 68 MB file of a million rectangles peaked at 4.6 GB), so the size is checked before
/// parsing; larger maps belong in a ROS occupancy map, whose cells are merged into rectangles
/// cheaply.
pub const MAX_MAP_FILE_BYTES: u64 = 8 << 20;

/// Largest ROS map YAML file accepted, bytes (16 KiB; a real one is a few hundred bytes). The
/// YAML parser takes time quadratic in the nesting of an unclosed flow sequence (100,000 `[`
/// took minutes), so the size is bounded before parsing.
pub const MAX_ROS_YAML_BYTES: u64 = 16 << 10;

/// A loaded map: the world and its default query.
#[derive(Debug, Clone)]
pub struct Map {
    /// The geometry.
    pub world: World,
    /// Default start position, if the file gives one.
    pub start: Option<Point>,
    /// Default goal position, if the file gives one.
    pub goal: Option<Point>,
    /// Where the map came from (a path, or `fe` / `se`).
    pub source: PathBuf,
}

/// The TOML map format.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapFile {
    /// Display name (defaults to the file stem).
    #[serde(default)]
    pub name: Option<String>,
    /// x extent, metres.
    pub width: Real,
    /// y extent, metres.
    pub height: Real,
    /// Default start `[x, y]`.
    #[serde(default)]
    pub start: Option<[Real; 2]>,
    /// Default goal `[x, y]`.
    #[serde(default)]
    pub goal: Option<[Real; 2]>,
    /// Static obstacles.
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
}

/// File endings a folder of maps is read by (`eval --suite DIR`, `[map] train = [DIR]`).
pub const MAP_EXTENSIONS: [&str; 3] = ["toml", "yaml", "world"];

/// The map files in `dir` (endings [`MAP_EXTENSIONS`]), sorted by name; everything else, such
/// as READMEs and BARN's `path_N.npy`, is skipped. Empty when the folder holds no map.
pub fn maps_in_folder(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, "cannot list folder", e))?;
    let mut maps = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir, "cannot list folder", e))?.path();
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        if path.is_file() && MAP_EXTENSIONS.contains(&ext) {
            maps.push(path);
        }
    }
    maps.sort();
    Ok(maps)
}

/// Text of a built-in map by name (`fe`, `se`, any case), if `name` is one.
pub fn builtin_map(name: &str) -> Option<&'static str> {
    match name.to_ascii_lowercase().as_str() {
        "fe" => Some(FE_TOML),
        "se" => Some(SE_TOML),
        _ => None,
    }
}

/// Loads a map by built-in name or path; the format follows the extension (`.toml`,
/// `.yaml` / `.yml` for ROS maps, `.world` / `.sdf` for Gazebo worlds).
pub fn load_map(name_or_path: &Path) -> Result<Map> {
    let text = name_or_path.to_string_lossy();
    if let Some(builtin) = builtin_map(&text) {
        return parse_toml_map(builtin, name_or_path);
    }
    let ext = name_or_path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("toml") => parse_toml_map(
            &crate::io::read_text_limited(
                name_or_path,
                MAX_MAP_FILE_BYTES,
                "TOML map (use a ROS occupancy map for larger maps)",
            )?,
            name_or_path,
        ),
        Some("yaml" | "yml") => load_ros_map(name_or_path),
        // Gazebo SDF worlds (BARN), placed in a map frame: see `sim::sdf`.
        Some("world" | "sdf") => crate::sim::sdf::load_sdf_world(name_or_path).map(|w| w.map),
        _ => Err(Error::Usage(format!(
            "{}: unknown map format: use a .toml map, a ROS .yaml map, a Gazebo .world, or a built-in name (fe, se)",
            name_or_path.display()
        ))),
    }
}

/// Parses a TOML map whose text came from `path`.
pub fn parse_toml_map(text: &str, path: &Path) -> Result<Map> {
    let file: MapFile = crate::io::parse_toml_str(text, path)?;
    let name = file.name.clone().unwrap_or_else(|| stem(path));
    let world = World::new(name, file.width, file.height, file.obstacles).map_err(|e| e.in_file(path))?;
    let start = file.start.map(|p| Point::new(p[0], p[1]));
    let goal = file.goal.map(|p| Point::new(p[0], p[1]));
    check_query_point(&world, "start", start).map_err(|e| e.in_file(path))?;
    check_query_point(&world, "goal", goal).map_err(|e| e.in_file(path))?;
    Ok(Map { world, start, goal, source: path.to_path_buf() })
}

/// A default start or goal must lie in the map and outside every obstacle (the robot's
/// radius is not known here; commands check it).
fn check_query_point(world: &World, key: &str, p: Option<Point>) -> Result<(), FieldError> {
    let Some(p) = p else { return Ok(()) };
    match world.placement_problem(&p, 0.0) {
        Some(problem) => Err(FieldError::new(key, format!("[{}, {}]", p.x, p.y), problem)),
        None => Ok(()),
    }
}

fn stem(path: &Path) -> String {
    path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "map".to_string())
}

/// The ROS map_server YAML, trinary mode.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RosMapYaml {
    image: String,
    resolution: Real,
    origin: Vec<Real>,
    #[serde(default)]
    negate: u8,
    occupied_thresh: Real,
    free_thresh: Real,
    #[serde(default)]
    mode: Option<String>,
    /// Our extension: default start in map coordinates (lower-left of the image at 0, 0).
    #[serde(default)]
    start: Option<[Real; 2]>,
    /// Our extension: default goal in map coordinates.
    #[serde(default)]
    goal: Option<[Real; 2]>,
}

/// Loads a ROS map_server map (YAML + PGM/PNG).
pub fn load_ros_map(yaml_path: &Path) -> Result<Map> {
    let text = crate::io::read_text_limited(yaml_path, MAX_ROS_YAML_BYTES, "ROS map YAML file")?;
    let y: RosMapYaml = serde_yaml_ng::from_str(&text).map_err(|e| Error::parse(yaml_path, e.to_string()))?;
    let bad = |key: &str, value: String, problem: &str| Err(FieldError::new(key, value, problem).in_file(yaml_path));
    if !(y.resolution.is_finite() && y.resolution > 0.0 && y.resolution <= 100.0) {
        return bad("resolution", y.resolution.to_string(), "must be metres per cell, greater than 0 and at most 100");
    }
    if y.origin.len() != 3 || !y.origin.iter().all(|v| v.is_finite()) {
        return bad("origin", format!("{:?}", y.origin), "must be [x, y, yaw] with finite numbers");
    }
    if y.origin[2].abs() > 1e-9 {
        return bad(
            "origin",
            format!("{:?}", y.origin),
            "rotated maps (yaw != 0) are not supported: rotate the image instead",
        );
    }
    if y.negate > 1 {
        return bad("negate", y.negate.to_string(), "must be 0 or 1");
    }
    if !(0.0..=1.0).contains(&y.free_thresh)
        || !(0.0..=1.0).contains(&y.occupied_thresh)
        || y.free_thresh > y.occupied_thresh
    {
        return bad(
            "free_thresh",
            format!("{} (occupied_thresh {})", y.free_thresh, y.occupied_thresh),
            "thresholds must lie in [0, 1] with free_thresh <= occupied_thresh",
        );
    }
    if let Some(mode) = &y.mode
        && mode != "trinary"
    {
        return bad("mode", mode.clone(), "only trinary mode is supported");
    }
    let image_path = match yaml_path.parent() {
        Some(dir) if Path::new(&y.image).is_relative() => dir.join(&y.image),
        _ => PathBuf::from(&y.image),
    };
    let grid = read_occupancy(&image_path, yaml_path, &y)?;
    let rects = merge_cells(&grid, y.resolution).ok_or_else(|| {
        Error::parse(
            &image_path,
            format!("the occupancy image needs more than {MAX_OBSTACLES} rectangles (a very noisy map): clean or downsample it"),
        )
    })?;
    let width = grid.cols as Real * y.resolution;
    let height = grid.rows as Real * y.resolution;
    let world = World::new(stem(yaml_path), width, height, rects).map_err(|e| e.in_file(yaml_path))?;
    let start = y.start.map(|p| Point::new(p[0], p[1]));
    let goal = y.goal.map(|p| Point::new(p[0], p[1]));
    check_query_point(&world, "start", start).map_err(|e| e.in_file(yaml_path))?;
    check_query_point(&world, "goal", goal).map_err(|e| e.in_file(yaml_path))?;
    Ok(Map { world, start, goal, source: yaml_path.to_path_buf() })
}

/// Blocked cells of an occupancy image, row 0 at the bottom (world y up).
struct Grid {
    rows: usize,
    cols: usize,
    blocked: Vec<bool>,
}

fn read_occupancy(image_path: &Path, yaml_path: &Path, y: &RosMapYaml) -> Result<Grid> {
    if !image_path.exists() {
        return Err(Error::parse(
            yaml_path,
            format!(
                "image = {:?}: file {} does not exist (paths are relative to the YAML file)",
                y.image,
                image_path.display()
            ),
        ));
    }
    let open = || {
        image::ImageReader::open(image_path)
            .map_err(|e| Error::io(image_path, "cannot read", e))?
            .with_guessed_format()
            .map_err(|e| Error::io(image_path, "cannot read", e))
    };
    let (cols, rows) = open()?
        .into_dimensions()
        .map_err(|e| Error::parse(image_path, format!("not a readable PGM/PNG image: {e}")))?;
    if cols == 0 || rows == 0 || u64::from(cols) * u64::from(rows) > MAX_GRID_CELLS {
        return Err(Error::parse(
            image_path,
            format!(
                "image is {cols} x {rows} = {} cells; between 1 and {MAX_GRID_CELLS} cells are supported (downsample the map)",
                u64::from(cols) * u64::from(rows)
            ),
        ));
    }
    let img = open()?
        .decode()
        .map_err(|e| {
            Error::parse(image_path, format!("cannot decode image (truncated or header does not match the data?): {e}"))
        })?
        .to_luma8();
    let (cols, rows) = (cols as usize, rows as usize);
    let mut blocked = vec![false; rows * cols];
    for (r_img, row) in img.rows().enumerate() {
        let r = rows - 1 - r_img;
        for (c, px) in row.enumerate() {
            let v = Real::from(px.0[0]) / 255.0;
            let occ = if y.negate == 1 { v } else { 1.0 - v };
            // Trinary: free below free_thresh, occupied above occupied_thresh, unknown between;
            // unknown is blocked because the robot cannot know it is safe.
            blocked[r * cols + c] = occ >= y.free_thresh;
        }
    }
    Ok(Grid { rows, cols, blocked })
}

/// Merges blocked cells into few axis-aligned rectangles: runs along each row, then runs with
/// the same columns in consecutive rows are stacked into one rectangle. Linear in the number
/// of runs (open rectangles are looked up by their column span). Stops with `None` as soon as
/// more than [`MAX_OBSTACLES`] rectangles would be needed, so a noisy image cannot exhaust
/// memory.
fn merge_cells(grid: &Grid, res: Real) -> Option<Vec<Obstacle>> {
    // Open rectangles keyed by their column run (c0, c1), valued by their first row.
    let mut open: HashMap<(usize, usize), usize> = HashMap::new();
    let mut out = Vec::new();
    let rect = |c0: usize, c1: usize, r0: usize, r_end: usize| Obstacle::Rect {
        min: [c0 as Real * res, r0 as Real * res],
        max: [c1 as Real * res, r_end as Real * res],
    };
    for r in 0..=grid.rows {
        let mut next_open = HashMap::new();
        if r < grid.rows {
            let row = &grid.blocked[r * grid.cols..(r + 1) * grid.cols];
            let mut c = 0;
            while c < grid.cols {
                if row[c] {
                    let start = c;
                    while c < grid.cols && row[c] {
                        c += 1;
                    }
                    let r0 = open.remove(&(start, c)).unwrap_or(r);
                    next_open.insert((start, c), r0);
                } else {
                    c += 1;
                }
            }
        }
        // What did not continue into this row closes here, in a fixed order.
        let mut closed: Vec<((usize, usize), usize)> = open.drain().collect();
        closed.sort_unstable();
        for ((c0, c1), r0) in closed {
            out.push(rect(c0, c1, r0, r));
        }
        if out.len() + next_open.len() > MAX_OBSTACLES {
            return None;
        }
        open = next_open;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_cells_makes_rectangles() {
        // Row 0 (bottom): ##.. ; row 1: ##.# ; a 2x2 block and a single cell.
        let blocked = vec![true, true, false, false, true, true, false, true];
        let grid = Grid { rows: 2, cols: 4, blocked };
        let rects = merge_cells(&grid, 0.5).unwrap();
        assert_eq!(rects.len(), 2, "{rects:?}");
        assert!(rects.contains(&Obstacle::Rect { min: [0.0, 0.0], max: [1.0, 1.0] }));
        assert!(rects.contains(&Obstacle::Rect { min: [1.5, 0.5], max: [2.0, 1.0] }));
    }

    #[test]
    fn builtin_maps_load() {
        let fe = load_map(Path::new("fe")).unwrap();
        assert_eq!(fe.world.obstacles().len(), 12);
        let se = load_map(Path::new("SE")).unwrap();
        assert_eq!(se.world.obstacles().len(), 18);
        assert_eq!(se.start, Some(Point::new(1.0, 12.0)));
    }
}
