//! Rollout and training speed: one vectorised environment step for 1 and 16 environments,
//! and training steps per second end to end (collect, store, one update per step).

use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use prm_ddpg::config::ExperimentConfig;
use prm_ddpg::env::{EpisodeSummary, StepResult, VecEnv};
use prm_ddpg::sim::lidar::Lidar;
use prm_ddpg::sim::maps::load_map;
use prm_ddpg::sim::robot::DiffDrive;
use prm_ddpg::train::{RunOptions, train};

/// The allocator of the `prm-ddpg` binary (see `src/main.rs`), so the numbers match its runs.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn bench_vec_env(c: &mut Criterion) {
    let cfg = ExperimentConfig::default();
    let world = Arc::new(load_map(Path::new("fe")).expect("built-in map").world);
    for n in [1usize, 16] {
        let mut envs = VecEnv::new(
            vec![world.clone()],
            DiffDrive::new(cfg.robot.clone()),
            Lidar::new(cfg.lidar.clone()),
            cfg.env.clone(),
            cfg.reward.clone(),
            cfg.scenario.clone(),
            n,
            1,
        )
        .expect("envs");
        // A gentle left arc: episodes end by time, collision or arrival, as in training.
        let actions: Vec<f32> = (0..n).flat_map(|_| [0.5f32, 0.2]).collect();
        let mut results: Vec<StepResult> = Vec::new();
        let mut finished: Vec<EpisodeSummary> = Vec::new();
        c.bench_function(&format!("vec_env_step_{n}_envs"), |b| {
            b.iter(|| {
                envs.step(black_box(&actions), &mut results, &mut finished).expect("step");
                black_box(results.len())
            })
        });
    }
}

/// Trains `steps` environment steps from scratch (one update per step after 2,000 steps of
/// warm-up); criterion reports the time, README the resulting steps per second.
fn bench_training(c: &mut Criterion) {
    let mut group = c.benchmark_group("train_end_to_end");
    group.sample_size(10).measurement_time(Duration::from_secs(60));
    let steps = 10_000u64;
    group.bench_function(format!("train_{steps}_steps_fe"), |b| {
        b.iter(|| {
            let dir = tempfile::tempdir().expect("temp dir");
            let mut cfg = ExperimentConfig::default();
            cfg.agent.warmup_steps = 2_000;
            cfg.train.max_steps = steps;
            cfg.train.eval_interval = 0;
            cfg.train.eval_scenarios = 1;
            cfg.train.save_replay = false;
            let summary = train(
                cfg,
                Path::new("bench.toml"),
                &RunOptions { out: dir.path().join("run"), resume: false, quiet: true, stop: None },
            )
            .expect("training");
            black_box(summary.updates)
        })
    });
    group.finish();
}

criterion_group!(benches, bench_vec_env, bench_training);
criterion_main!(benches);
