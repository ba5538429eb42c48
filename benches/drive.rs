//! DWA's time per control step on FE: the robot 10 s into the paper's query along the shortest
//! path, with what it remembered on the way, deciding its next command. Targets one core under
//! 1 ms with the policy's 7 beams (issue 14), so the local planner is never the bottleneck.

use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use prm_ddpg::config::ExperimentConfig;
use prm_ddpg::drive::dwa::{Dwa, DwaConfig, Sensed};
use prm_ddpg::drive::follower::drive_waypoints_with;
use prm_ddpg::drive::{DriveLimits, NavConfig};
use prm_ddpg::planning::{ReferenceConfig, reference_path};
use prm_ddpg::sim::maps::load_map;
use prm_ddpg::sim::robot::{DiffDrive, Pose};

/// Simulated seconds driven before timing, so the memory holds a typical load.
const WARM_UP_S: f64 = 10.0;

fn bench_dwa(c: &mut Criterion) {
    let map = load_map(Path::new("fe")).expect("built-in map");
    let (start, goal) = (map.start.expect("start"), map.goal.expect("goal"));
    let cfg = ExperimentConfig::default();
    let route = reference_path(&map.world, cfg.robot.radius, &start, &goal, &ReferenceConfig::default())
        .expect("reference")
        .path
        .expect("a path")
        .points;
    let heading = (route[1] - route[0]).y.atan2((route[1] - route[0]).x);
    let robot = DiffDrive::new(cfg.robot.clone());
    let variants = [
        ("dwa_step_7_beams_fe", DwaConfig::default()),
        ("dwa_step_7_beams_map_layer_fe", DwaConfig { map_layer: true, ..DwaConfig::default() }),
        ("dwa_step_360_beams_fe", DwaConfig { beams: 360, ..DwaConfig::default() }),
        // The generalist's 36 beams all round, with the default memory and with the finer one
        // of configs/eval-clutter-fine.toml (a hit per 5 mm cell: more points to check).
        ("dwa_step_36_beams_fe", DwaConfig { beams: 36, ..DwaConfig::default() }),
        (
            "dwa_step_36_beams_fine_memory_fe",
            DwaConfig { beams: 36, memory_cell: 0.005, inflation: 0.0075, ..DwaConfig::default() },
        ),
    ];
    for (name, dwa_cfg) in variants {
        let mut env = prm_ddpg::experiment::make_env(&cfg, Arc::new(map.world.clone())).expect("env");
        let mut dwa = Dwa::new(&dwa_cfg, &robot, &cfg.lidar).with_route(&route);
        let nav = DriveLimits { time_limit_s: WARM_UP_S, ..DriveLimits::default() };
        let out = drive_waypoints_with(
            &mut env,
            &map.world,
            &[goal],
            Pose::new(start.x, start.y, heading),
            &NavConfig::default(),
            &nav,
            &mut dwa,
        )
        .expect("drive");
        let pose = *out.drive.trajectory.last().expect("poses");
        let ranges = dwa.lidar().scan(&map.world, &pose);
        let sensed = Sensed {
            pose,
            velocity: env.state().prev_cmd,
            time_s: WARM_UP_S,
            ranges: &ranges,
            known: Some(&map.world),
            target: goal,
        };
        c.bench_function(name, |b| b.iter(|| black_box(dwa.step(black_box(&sensed)).expect("step"))));
    }
}

criterion_group!(benches, bench_dwa);
criterion_main!(benches);
