//! How tight the unseen obstacles of training and of `eval --unseen` leave the way through:
//! for random start-goal pairs on each map of a folder, draws a set five ways (training's grid
//! and exact checks, `scenario.unseen_min` 1 and 3; `eval --unseen 3`) and
//! measures the room a side of the widest way with the exact reference planner (`way_spare`).
//! Figures for docs/generalist.md.
//!
//! `cargo run --release --example unseen_spare -- [DIR] [PAIRS_PER_MAP]` (DIR: a folder of TOML
//! maps such as `map generate --count` writes; default configs/maps, FE and SE; 4 pairs).

use std::path::PathBuf;

use prm_ddpg::env::unseen;
use prm_ddpg::planning::{ReferenceConfig, reference_path, widest_radius};
use prm_ddpg::sim::geometry::Point;
use prm_ddpg::sim::maps::load_map;
use rand::Rng;

const RADIUS: f64 = 0.2;
const SPAN: f64 = 0.1;
/// Random start-goal draws a map gets before it is reported as too small.
const MAX_TRIES: usize = 100_000;

/// Bins: impassable, under 2.5 cm, 2.5-5 cm, 5-10 cm, 10 cm or more.
fn bin(spare: Option<f64>) -> usize {
    match spare {
        None => 0,
        Some(s) if s < 0.025 => 1,
        Some(s) if s < 0.05 => 2,
        Some(s) if s < SPAN - 0.001 => 3,
        _ => 4,
    }
}

fn main() -> prm_ddpg::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = PathBuf::from(args.first().map(String::as_str).unwrap_or("configs/maps"));
    let pairs: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(4);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| prm_ddpg::Error::io(&dir, "cannot list", e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    let cfg = ReferenceConfig::default();
    let mut rng = prm_ddpg::rng::stream(7, "unseen-spare", 0);
    let mut counts = [[0usize; 5]; 5];
    for f in &files {
        let world = load_map(f)?.world;
        let (mut done, mut tries) = (0, 0);
        while done < pairs {
            tries += 1;
            if tries > MAX_TRIES {
                return Err(prm_ddpg::Error::Usage(format!(
                    "{}: found {done} of {pairs} start-goal pairs 1-8 m apart with 0.35 m clearance, a way \
                     through and room for 3 unseen obstacles in {MAX_TRIES} draws: pass a folder of larger maps",
                    f.display()
                )));
            }
            let p = |rng: &mut prm_ddpg::rng::StreamRng| {
                Point::new(rng.random::<f64>() * world.width(), rng.random::<f64>() * world.height())
            };
            let (s, g) = (p(&mut rng), p(&mut rng));
            let d = (s - g).norm();
            if world.clearance(&s) < 0.35 || world.clearance(&g) < 0.35 || !(1.0..=8.0).contains(&d) {
                continue;
            }
            let plan = reference_path(&world, RADIUS, &s, &g, &cfg)?;
            let Some(route) = plan.path.filter(|_| plan.status.is_solved()) else { continue };
            let draw = |least, exact| unseen::EpisodeDraw { least, most: 3, share: 1.0, exact };
            let t = unseen::draw_for_episode(&world, RADIUS, &s, &g, &draw(1, None), &mut rng)?;
            let t3 = unseen::draw_for_episode(&world, RADIUS, &s, &g, &draw(3, None), &mut rng)?;
            let x = unseen::draw_for_episode(&world, RADIUS, &s, &g, &draw(1, Some(&cfg)), &mut rng)?;
            let x3 = unseen::draw_for_episode(&world, RADIUS, &s, &g, &draw(3, Some(&cfg)), &mut rng)?;
            let e = match unseen::place(&world, RADIUS, &route, 3, &cfg, &mut rng) {
                Ok(e) => e,
                Err(_) => continue,
            };
            for (k, set) in [t, t3, x, x3, e].into_iter().enumerate() {
                let w = unseen::driven_world(&world, &set)?;
                let spare = widest_radius(&w, RADIUS, &s, &g, &cfg, SPAN)?.map(|r| r - RADIUS);
                counts[k][bin(spare)] += 1;
            }
            done += 1;
        }
    }
    println!("{}: {} maps x {pairs} pairs (1-8 m), 3 unseen", dir.display(), files.len());
    println!("| draw | impassable | < 2.5 cm | 2.5-5 cm | 5-10 cm | >= 10 cm |");
    println!("|---|---|---|---|---|---|");
    let names = [
        "training: grid check, 1-3 obstacles (the default)",
        "training: grid check, 3 (`unseen_min = 3`)",
        "training: exact check, 1-3 (`unseen_check = \"exact\"`)",
        "training: exact check, 3 (both)",
        "eval --unseen 3",
    ];
    for (name, c) in names.iter().zip(counts) {
        println!("| {name} | {} | {} | {} | {} | {} |", c[0], c[1], c[2], c[3], c[4]);
    }
    Ok(())
}
