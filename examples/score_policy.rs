//! Scores a trained policy on seeded random scenarios of a map, the way issue 4 measures it:
//! deterministic actions, start and goal drawn with the policy's own `[scenario]` settings.
//!
//! `cargo run --release --example score_policy -- POLICY.bin [MAP] [N] [SEED]`
//! (defaults: fe, 200, 2024).

use std::path::Path;
use std::sync::Arc;

use prm_ddpg::env::{Outcome, outcome_rates, rollout_scenarios};
use prm_ddpg::maps::load_map;
use prm_ddpg::train::{load_policy, make_env};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let policy = args.first().ok_or("usage: score_policy POLICY.bin [MAP] [N] [SEED]")?;
    let map = args.get(1).map(String::as_str).unwrap_or("fe");
    let n: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(200);
    let seed: u64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(2024);
    let (agent, cfg) = load_policy(Path::new(policy))?;
    let world = Arc::new(load_map(Path::new(map))?.world);
    let mut rng = prm_ddpg::rng::stream(seed, "score-scenarios", 0);
    let scenarios = cfg.scenario.sample_many(&world, cfg.robot.radius, n, &mut rng)?;
    let rollouts = rollout_scenarios(&make_env(&cfg, world).unwrap(), &scenarios, cfg.env.max_steps, false, |o, k| {
        agent.act(o, k)
    })?;
    let (s, c, t) = outcome_rates(&rollouts);
    let mut times: Vec<f64> =
        rollouts.iter().filter(|r| r.outcome == Outcome::Goal).map(|r| r.steps as f64 * cfg.robot.dt).collect();
    times.sort_by(f64::total_cmp);
    let median = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    println!(
        "{policy} on {map}: {n} scenarios (seed {seed}): success {:.1}%, collision {:.1}%, timeout {:.1}%, median arrival {median:.1} s",
        100.0 * s,
        100.0 * c,
        100.0 * t
    );
    Ok(())
}
