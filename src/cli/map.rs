//! `prm-ddpg map info|render|generate`: look at a map before training or planning on it, or
//! write a random one.

use std::path::PathBuf;

use clap::Subcommand;

use crate::error::{Error, Result};
use crate::plot::{Layer, Scene, render};
use crate::sim::geometry::{Point, Vector};
use crate::sim::lidar::{Lidar, LidarConfig};
use crate::sim::maps::load_map;
use crate::sim::robot::RobotConfig;
use crate::worldgen::{GenParams, WorldKind};

/// `map` subcommands.
#[derive(Debug, Subcommand)]
pub enum MapCommand {
    /// Print size, obstacle count, free area and whether start and goal are free.
    Info {
        /// Map file (.toml, ROS .yaml or Gazebo .world) or built-in name (fe, se).
        map: String,
        /// Robot radius used for the start/goal check, metres.
        #[arg(long, default_value_t = RobotConfig::default().radius)]
        radius: f64,
    },
    /// Draw the map, its start and goal, and optionally a lidar scan.
    Render {
        /// Map file (.toml, ROS .yaml or Gazebo .world) or built-in name (fe, se).
        map: String,
        /// Output picture (.svg or .png).
        #[arg(long)]
        out: PathBuf,
        /// Draw a scan of the default lidar from this pose: x,y,theta.
        #[arg(long)]
        pose: Option<String>,
        /// Number of lidar beams for the drawn scan.
        #[arg(long, default_value_t = LidarConfig::default().beams)]
        beams: usize,
    },
    /// Write a random world (forest, rooms, maze, mixed) as a TOML map whose start and goal
    /// are joined by a path for a robot of --radius; the same seed writes the same file.
    Generate(GenerateArgs),
}

/// `map generate` options; each kind reads the ones `worldgen::GenParams` says.
#[derive(Debug, clap::Args)]
pub struct GenerateArgs {
    /// forest, rooms, maze or mixed.
    #[arg(long)]
    kind: WorldKind,
    /// Seed of the world; a draft without a path is redrawn from a stream derived from it.
    #[arg(long)]
    seed: u64,
    /// The TOML map to write; with --count above 1, the folder to write `KIND-SEED.toml` files
    /// into (a suite for `eval --suite` and `[map] train`).
    #[arg(long)]
    out: PathBuf,
    /// Worlds to write, seeds --seed to --seed + count - 1 (default 1: the one file --out).
    #[arg(long, default_value_t = 1)]
    count: u64,
    /// Map width, metres.
    #[arg(long, default_value_t = GenParams::default().width)]
    width: f64,
    /// Map height, metres.
    #[arg(long, default_value_t = GenParams::default().height)]
    height: f64,
    /// Robot radius the path is guaranteed for, metres.
    #[arg(long, default_value_t = GenParams::default().radius)]
    radius: f64,
    /// forest, mixed: fraction of the area covered by clutter.
    #[arg(long, default_value_t = GenParams::default().density)]
    density: f64,
    /// rooms, mixed: door width, metres.
    #[arg(long, default_value_t = GenParams::default().door_width)]
    door_width: f64,
    /// rooms, mixed: corridor width; maze: passage width, metres.
    #[arg(long, default_value_t = GenParams::default().passage)]
    passage: f64,
    /// rooms, mixed: typical room width, metres.
    #[arg(long, default_value_t = GenParams::default().room)]
    room: f64,
}

/// Runs a `map` subcommand.
pub fn run(cmd: MapCommand) -> Result<()> {
    match cmd {
        MapCommand::Info { map, radius } => info(&map, radius),
        MapCommand::Render { map, out, pose, beams } => render_map(&map, &out, pose.as_deref(), beams),
        MapCommand::Generate(args) => generate(&args),
    }
}

fn generate(a: &GenerateArgs) -> Result<()> {
    let params = GenParams {
        width: a.width,
        height: a.height,
        radius: a.radius,
        density: a.density,
        door_width: a.door_width,
        passage: a.passage,
        room: a.room,
    };
    if a.count != 1 {
        let written = crate::worldgen::write_family(a.kind, a.seed, a.count, &params, &a.out)?;
        let obstacles: usize = written.iter().map(|(_, g)| g.map.world.obstacles().len()).sum();
        println!(
            "wrote {} {} worlds ({} m x {} m, seeds {} to {}, {obstacles} obstacles in all) into {}",
            written.len(),
            a.kind.name(),
            a.width,
            a.height,
            a.seed,
            a.seed + a.count - 1,
            a.out.display()
        );
        return Ok(());
    }
    let name = a.out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "generated".into());
    let world = crate::worldgen::generate(a.kind, a.seed, &params, &name)?;
    crate::io::write_atomic(&a.out, world.toml.as_bytes())?;
    println!(
        "wrote {} ({} {} m x {} m, {} obstacles, draft {}, reference path {:.2} m for radius {} m)",
        a.out.display(),
        a.kind.name(),
        a.width,
        a.height,
        world.map.world.obstacles().len(),
        world.attempt,
        world.reference_length,
        a.radius
    );
    Ok(())
}

fn info(map_arg: &str, radius: f64) -> Result<()> {
    if !(radius.is_finite() && radius >= 0.0) {
        return Err(Error::Usage(format!("--radius {radius}: must be a finite number of metres, at least 0")));
    }
    let map = load_map(&super::map_arg(map_arg))?;
    let w = &map.world;
    let (area, cell) = w.free_area();
    super::say!("map {} ({})", w.name(), map.source.display())?;
    super::say!("size {} m x {} m, {} obstacles", w.width(), w.height(), w.obstacles().len())?;
    super::say!(
        "free area {:.2} m^2 of {:.2} m^2 (stratified sample, one point per {:.3} m cell)",
        area,
        w.width() * w.height(),
        cell
    )?;
    let mut problems = Vec::new();
    for (name, p) in [("start", map.start), ("goal", map.goal)] {
        match p {
            None => super::say!("{name}: not given")?,
            Some(p) => {
                let problem = w.placement_problem(&p, radius);
                super::say!(
                    "{name} ({}, {}): clearance {:.3} m, {} for a robot of radius {radius} m",
                    p.x,
                    p.y,
                    w.clearance(&p),
                    if problem.is_none() { "free" } else { "NOT free" }
                )?;
                if let Some(problem) = problem {
                    problems.push(format!("{name} ({}, {}) {problem}", p.x, p.y));
                }
            }
        }
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(Error::Usage(format!("{}: {}", map.source.display(), problems.join("; "))))
    }
}

fn render_map(map_arg: &str, out: &std::path::Path, pose: Option<&str>, beams: usize) -> Result<()> {
    let map = load_map(&super::map_arg(map_arg))?;
    let mut scene =
        Scene::new(&map.world, format!("{} ({} x {} m)", map.world.name(), map.world.width(), map.world.height()));
    scene.start = map.start;
    scene.goal = map.goal;
    if let Some(text) = pose {
        let pose = super::pose_arg("--pose", text)?;
        if !map.world.contains(&pose.position()) {
            return Err(Error::Usage(format!(
                "--pose {text}: the position lies outside the map [0, {}] x [0, {}]",
                map.world.width(),
                map.world.height()
            )));
        }
        let config = LidarConfig { beams, ..LidarConfig::default() };
        crate::validate::Validate::validate(&config).map_err(|e| Error::Usage(format!("--beams: {e}")))?;
        let lidar = Lidar::new(config);
        let ranges = lidar.scan(&map.world, &pose);
        let origin = pose.position();
        let ends: Vec<Point> = lidar
            .angles()
            .iter()
            .zip(&ranges)
            .map(|(a, r)| origin + Vector::new((pose.theta + a).cos(), (pose.theta + a).sin()) * *r)
            .collect();
        scene.layers.push(Layer::Scan { origin, ends });
        let shown: Vec<String> = ranges.iter().map(|r| format!("{r:.3}")).collect();
        super::say!("scan from ({}, {}, {}): [{}] m", pose.x, pose.y, pose.theta, shown.join(", "))?;
    }
    render(&scene, out)?;
    super::say!("wrote {}", out.display())?;
    Ok(())
}
