//! Simulator speed: lidar scans, swept-disc segment checks and point checks on FE and SE.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use prm_ddpg::sim::geometry::Point;
use prm_ddpg::sim::lidar::{Lidar, LidarConfig};
use prm_ddpg::sim::maps::load_map;
use prm_ddpg::sim::robot::Pose;
use rand::{Rng, SeedableRng};

/// Free poses spread over the map, so the scan cost is averaged over typical positions.
fn free_poses(world: &prm_ddpg::sim::world::World, n: usize, seed: u64) -> Vec<Pose> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let p = Point::new(rng.random::<f64>() * world.width(), rng.random::<f64>() * world.height());
        if world.is_free(&p, 0.2) {
            out.push(Pose::new(p.x, p.y, rng.random::<f64>() * std::f64::consts::TAU));
        }
    }
    out
}

fn bench_world(c: &mut Criterion) {
    for name in ["fe", "se"] {
        let world = load_map(Path::new(name)).expect("built-in map").world;
        let poses = free_poses(&world, 1024, 1);
        for beams in [7usize, 24] {
            let lidar = Lidar::new(LidarConfig { beams, ..LidarConfig::default() });
            let mut out = vec![0.0; beams];
            let mut i = 0;
            c.bench_function(&format!("scan_{beams}_beams_{name}"), |b| {
                b.iter(|| {
                    i = (i + 1) % poses.len();
                    lidar.scan_into(&world, black_box(&poses[i]), &mut out);
                    black_box(out[0])
                })
            });
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let pts: Vec<Point> = (0..2048)
            .map(|_| Point::new(rng.random::<f64>() * world.width(), rng.random::<f64>() * world.height()))
            .collect();
        let mut i = 0;
        c.bench_function(&format!("segment_free_{name}"), |b| {
            b.iter(|| {
                i = (i + 2) % pts.len();
                black_box(world.segment_free(&pts[i], &pts[(i + 1) % pts.len()], 0.2))
            })
        });
        let mut j = 0;
        c.bench_function(&format!("is_free_{name}"), |b| {
            b.iter(|| {
                j = (j + 1) % pts.len();
                black_box(world.is_free(&pts[j], 0.2))
            })
        });
    }
}

criterion_group!(benches, bench_world);
criterion_main!(benches);
