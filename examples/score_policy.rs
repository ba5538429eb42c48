//! Scores a trained policy on seeded random scenarios of a map, the way issue 4 measures it:
//! deterministic actions, start and goal drawn as the paper's example draws them (the default
//! `[scenario]`: clearances 0.5 m, 1 to 8 m apart, no curricula, no share of goals in sight),
//! whatever the policy trained on, so every policy meets the same scenarios. (The shipped FE
//! policies trained with exactly these settings.)
//!
//! `cargo run --release --example score_policy -- POLICY.bin [MAP] [N] [SEED] [STEPS]`
//! (defaults: fe, 200, 2024, the policy's `env.max_steps`). POLICY may also be a checkpoint
//! directory, an ensemble directory (`ensemble.toml`) or several policies joined by commas,
//! which then drive as one ensemble (`eval --checkpoint`'s rules).
//!
//! Besides the rates it splits success by whether the goal is in line of sight of the start
//! (the segment is free for the robot's radius), because that is where a memoryless policy
//! fails, counts the scenarios no controller can finish in time (the shortest path for the
//! robot's disc is longer than `v_max` drives in the episode: a ceiling on any success rate),
//! and lists each failure so it can be looked at with `eval`.

use std::path::Path;
use std::sync::Arc;

use prm_ddpg::env::{Outcome, outcome_rates, rollout_scenarios};
use prm_ddpg::experiment::{load_policies, make_env, policy_of};
use prm_ddpg::sim::maps::load_map;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    prm_ddpg::cli::default_sigpipe();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let policy = args.first().ok_or("usage: score_policy POLICY.bin [MAP] [N] [SEED] [STEPS]")?;
    let map = args.get(1).map(String::as_str).unwrap_or("fe");
    let n: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(200);
    let seed: u64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(2024);
    let paths: Vec<std::path::PathBuf> = policy.split(',').map(std::path::PathBuf::from).collect();
    let loaded = load_policies(&paths)?;
    let cfg = loaded.cfg;
    let agent = policy_of(&loaded.learners, None, loaded.combine)?.ok_or("no policy to score")?;
    let steps: usize = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(cfg.env.max_steps);
    let world = Arc::new(load_map(Path::new(map))?.world);
    let mut rng = prm_ddpg::rng::stream(seed, "score-scenarios", 0);
    let draw = prm_ddpg::env::ScenarioConfig::default();
    let scenarios = draw.sample_many(&world, cfg.robot.radius, n, &mut rng)?;
    let rollouts =
        rollout_scenarios(&make_env(&cfg, world.clone())?, &scenarios, steps, false, |o, k| agent.act_many(o, k))?;
    let (s, c, t) = outcome_rates(&rollouts);
    let mut times: Vec<f64> =
        rollouts.iter().filter(|r| r.outcome == Outcome::Arrived).map(|r| r.steps as f64 * cfg.robot.dt).collect();
    times.sort_by(f64::total_cmp);
    let median = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    println!(
        "{policy} on {map}: {n} scenarios (seed {seed}, {steps} steps): success {:.1}%, collision {:.1}%, timeout {:.1}%, median arrival {median:.1} s",
        100.0 * s,
        100.0 * c,
        100.0 * t
    );
    let sight: Vec<bool> =
        scenarios.iter().map(|sc| world.segment_free(&sc.start.position(), &sc.goal, cfg.robot.radius)).collect();
    for visible in [true, false] {
        let group: Vec<_> = rollouts.iter().zip(&sight).filter(|(_, v)| **v == visible).map(|(r, _)| r).collect();
        let ok = group.iter().filter(|r| r.outcome == Outcome::Arrived).count();
        println!(
            "  goal {} from the start: {ok}/{} reached",
            if visible { "in sight" } else { "out of sight" },
            group.len()
        );
    }
    // The robot drives at most v_max a step; arriving within the goal tolerance is enough.
    let reach = cfg.robot.v_max * cfg.robot.dt * steps as f64 + cfg.reward.goal_tolerance;
    let mut too_far = 0;
    for sc in &scenarios {
        let plan = prm_ddpg::planning::reference::reference_path(
            &world,
            cfg.robot.radius,
            &sc.start.position(),
            &sc.goal,
            &cfg.planner.reference,
        )?;
        if plan.path.as_ref().is_none_or(|p| p.length() > reach) {
            too_far += 1;
        }
    }
    println!(
        "  out of reach in {steps} steps (shortest path over {reach:.1} m, or none): {too_far}/{n}, a ceiling of {:.1}%",
        100.0 * (n - too_far) as f64 / n as f64
    );
    for (i, (r, sc)) in rollouts.iter().zip(&scenarios).enumerate() {
        if r.outcome != Outcome::Arrived {
            println!(
                "  failed {i}: {:?} after {} steps and {:.1} m, start ({:.2}, {:.2}, {:.2}) goal ({:.2}, {:.2}), {:.1} m apart, {}",
                r.outcome,
                r.steps,
                r.path_length,
                sc.start.x,
                sc.start.y,
                sc.start.theta,
                sc.goal.x,
                sc.goal.y,
                (sc.goal - sc.start.position()).norm(),
                if sight[i] { "in sight" } else { "out of sight" }
            );
        }
    }
    Ok(())
}
