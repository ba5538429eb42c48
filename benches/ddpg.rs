//! Agent speed: one full DDPG update at batch 128 (critic step, actor step, both soft updates,
//! host-to-tensor copies included) and deterministic actor inference for 1, 16 and 64
//! observations, on each CPU backend; one DQN and one D3QN update at batch 128 beside it
//! (sampling included for the n-step and prioritized variant).
//!
//! `cargo bench --bench ddpg`; the numbers behind the default backend are in the README.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use prm_ddpg::rl::dqn::sample_batch;
use prm_ddpg::rl::{
    ACTION_DIM, Agent, AgentConfig, Algorithm, BackendKind, DqnAgent, DqnBatch, DqnConfig, Priorities, ReplayBuffer,
    Transition,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The allocator of the `prm-ddpg` binary (see `src/main.rs`), so the numbers match its runs.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Observation length of the default setup: 7 beams, distance, angle, previous v and w.
const OBS: usize = 11;
/// Mini-batch of the paper.
const BATCH: usize = 128;

fn backends() -> [(BackendKind, &'static str); 2] {
    [(BackendKind::Flex, "flex"), (BackendKind::Ndarray, "ndarray")]
}

/// A replay buffer of random transitions to sample training batches from.
fn filled_buffer(rng: &mut ChaCha8Rng) -> ReplayBuffer {
    let mut buf = ReplayBuffer::new(10_000, OBS, ACTION_DIM).expect("valid buffer");
    for i in 0..10_000usize {
        let obs: Vec<f32> = (0..OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
        let next: Vec<f32> = (0..OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
        let action = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        let t = Transition {
            obs: &obs,
            action: &action,
            reward: rng.random_range(-1.0..1.0),
            next_obs: &next,
            terminated: i.is_multiple_of(50),
            truncated: i % 50 == 25,
        };
        buf.push(&t).expect("right lengths");
    }
    buf
}

fn update(c: &mut Criterion) {
    let mut group = c.benchmark_group("ddpg_update_b128");
    for (backend, name) in backends() {
        let cfg = AgentConfig { backend, ..AgentConfig::default() };
        let mut agent = Agent::new(OBS, &cfg, 0).expect("valid agent");
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let buf = filled_buffer(&mut rng);
        let batches: Vec<_> = (0..16).map(|_| buf.sample(&mut rng, BATCH).expect("non-empty")).collect();
        let mut k = 0;
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| {
                k = (k + 1) % batches.len();
                black_box(agent.update(&batches[k]).expect("finite losses"))
            })
        });
    }
    group.finish();
}

/// A replay buffer of random transitions with discrete actions (one index a row).
fn discrete_buffer(rng: &mut ChaCha8Rng, actions: usize) -> ReplayBuffer {
    let mut buf = ReplayBuffer::new(10_000, OBS, 1).expect("valid buffer");
    for i in 0..10_000usize {
        let obs: Vec<f32> = (0..OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
        let next: Vec<f32> = (0..OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
        let action = [rng.random_range(0..actions) as f32];
        let t = Transition {
            obs: &obs,
            action: &action,
            reward: rng.random_range(-1.0..1.0),
            next_obs: &next,
            terminated: i.is_multiple_of(50),
            truncated: i % 50 == 25,
        };
        buf.push(&t).expect("right lengths");
    }
    buf
}

/// DQN and D3QN updates at batch 128 on flex, beside DDPG's `ddpg_update_b128/flex`: the
/// plain update on pre-drawn batches, and D3QN's with its n-step prioritized sampling and the
/// priority update included (what one training update costs).
fn dqn_update(c: &mut Criterion) {
    let mut group = c.benchmark_group("dqn_update_b128");
    let plain = AgentConfig { algorithm: Algorithm::Dqn, ..AgentConfig::default() };
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let buf = discrete_buffer(&mut rng, plain.dqn.actions.len());
    let mut agent = DqnAgent::new(OBS, plain.dqn.actions.len(), &plain, 0).expect("valid agent");
    let batches: Vec<DqnBatch> = (0..16)
        .map(|_| {
            let mut b = DqnBatch::default();
            sample_batch(&buf, None, &mut rng, BATCH, 1, 0.99, 8, 0.0, &mut b).expect("non-empty");
            b
        })
        .collect();
    let mut k = 0;
    group.bench_function("dqn", |b| {
        b.iter(|| {
            k = (k + 1) % batches.len();
            black_box(agent.update(&batches[k]).expect("finite loss").loss)
        })
    });
    let dqn = DqnConfig { double: true, dueling: true, n_step: 3, prioritized: true, ..DqnConfig::default() };
    let d3qn = AgentConfig { dqn, ..plain.clone() };
    let mut agent = DqnAgent::new(OBS, d3qn.dqn.actions.len(), &d3qn, 0).expect("valid agent");
    let mut priorities = Priorities::new(buf.capacity());
    for row in 0..buf.len() {
        priorities.push(row);
    }
    let mut batch = DqnBatch::default();
    group.bench_function("d3qn_with_sampling", |b| {
        b.iter(|| {
            sample_batch(&buf, Some(&priorities), &mut rng, BATCH, 3, 0.99, 8, 0.4, &mut batch).expect("non-empty");
            let s = agent.update(&batch).expect("finite loss");
            for (&row, &td) in batch.rows.iter().zip(&s.td_abs) {
                priorities.set(row, (f64::from(td) + 1e-6).powf(0.6));
            }
            black_box(s.loss)
        })
    });
    group.finish();
}

/// The update's phases on flex, to see where the time goes.
fn phases(c: &mut Criterion) {
    let mut group = c.benchmark_group("update_phases_flex_b128");
    let mut agent = Agent::new(OBS, &AgentConfig::default(), 0).expect("valid agent");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let batch = filled_buffer(&mut rng).sample(&mut rng, BATCH).expect("non-empty");
    group.bench_function("critic_step", |b| b.iter(|| black_box(agent.critic_step(&batch).expect("finite"))));
    group.bench_function("actor_step", |b| b.iter(|| black_box(agent.actor_step(&batch).expect("finite"))));
    group.bench_function("soft_update_targets", |b| b.iter(|| agent.soft_update_targets()));
    group.finish();
}

fn inference(c: &mut Criterion) {
    let mut group = c.benchmark_group("actor_inference");
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let obs: Vec<f32> = (0..64 * OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
    for (backend, name) in backends() {
        let cfg = AgentConfig { backend, ..AgentConfig::default() };
        let agent = Agent::new(OBS, &cfg, 0).expect("valid agent");
        for n in [1, 16, 64] {
            group.bench_function(BenchmarkId::new(name, n), |b| {
                b.iter(|| black_box(agent.act(&obs[..n * OBS], n).expect("right length")))
            });
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .sample_size(30);
    targets = update, dqn_update, phases, inference
}
criterion_main!(benches);
