//! Measures the reference planner on a folder of BARN worlds: the tangent method against the
//! outline method it replaced, for the project's robot (0.2 m) and the Jackal disc, plus SDF
//! loading time and BARN's own reference length. Figures for docs/worlds.md.
//!
//! `cargo run --release --example barn_reference -- DIR [--no-outlines]` (DIR holds
//! `world_N.world` and `path_N.npy`).

use std::path::PathBuf;
use std::time::Instant;

use prm_ddpg::planning::{ReferenceConfig, reference_path, reference_path_outlines};
use prm_ddpg::sim::{barn, sdf};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

fn main() -> prm_ddpg::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = PathBuf::from(args.first().map(String::as_str).unwrap_or("configs/maps/barn"));
    let outlines = !args.iter().any(|a| a == "--no-outlines");
    let mut worlds: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| prm_ddpg::Error::io(&dir, "cannot list", e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "world"))
        .collect();
    worlds.sort();
    let cfg = ReferenceConfig::default();
    let (mut load_ms, mut counts) = (Vec::new(), Vec::new());
    for r in [0.2, barn::JACKAL_RADIUS] {
        let (mut new_ms, mut old_ms, mut diffs) = (Vec::new(), Vec::new(), Vec::new());
        let (mut solved, mut mismatched, mut ratio) = (0, 0, Vec::new());
        for w in &worlds {
            let t = Instant::now();
            let s = sdf::load_sdf_world(w)?;
            load_ms.push(t.elapsed().as_secs_f64() * 1e3);
            counts.push(s.map.world.obstacles().len() as f64);
            let (start, goal) = (s.map.start.expect("BARN start"), s.map.goal.expect("BARN goal"));
            let t = Instant::now();
            let new = reference_path(&s.map.world, r, &start, &goal, &cfg)?;
            new_ms.push(t.elapsed().as_secs_f64() * 1e3);
            if let Some(p) = &new.path {
                solved += 1;
                if let Ok(l) = barn::world_reference_length(w) {
                    ratio.push(p.length() / l);
                }
            }
            if outlines {
                let t = Instant::now();
                let old = reference_path_outlines(&s.map.world, r, &start, &goal, &cfg)?;
                old_ms.push(t.elapsed().as_secs_f64() * 1e3);
                match (&new.path, &old.path) {
                    (Some(a), Some(b)) => diffs.push((a.length() - b.length()).abs()),
                    (None, None) => {}
                    _ => mismatched += 1,
                }
            }
        }
        let worst_new = new_ms.iter().copied().fold(0.0, f64::max);
        let worst_diff = diffs.iter().copied().fold(0.0, f64::max);
        println!(
            "radius {r}: {} worlds, {solved} solved; tangent median {:.2} ms, worst {:.2} ms; outlines median {:.1} ms; |new - old| worst {:.2e} m; status mismatches {mismatched}; shortest / BARN reference length median {:.3}",
            worlds.len(),
            median(&mut new_ms),
            worst_new,
            median(&mut old_ms),
            worst_diff,
            median(&mut ratio)
        );
    }
    let (lo, hi) = (counts.iter().copied().fold(f64::INFINITY, f64::min), counts.iter().copied().fold(0.0, f64::max));
    println!("SDF load median {:.2} ms; cylinders {lo}..{hi}", median(&mut load_ms));
    Ok(())
}
