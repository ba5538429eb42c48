//! Deterministic rollouts of a policy over a fixed set of scenarios, all scenarios stepped
//! together so the policy runs one batched forward per step.
//!
//! The policy is a closure from `n` observations (row-major) to `n * 2` actions, so this
//! module knows nothing about the agent; training uses it for periodic evaluation and the
//! evaluation commands for their scenario statistics.

use super::route::Following;
use super::{NavEnv, Outcome, Scenario};
use crate::error::Result;
use crate::sim::geometry::{Real, polyline_length};
use crate::sim::robot::Pose;

/// What one scenario's rollout did.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    /// How it ended (`TimedOut` at the step limit).
    pub outcome: Outcome,
    /// Steps taken.
    pub steps: usize,
    /// Sum of rewards.
    pub reward: Real,
    /// Driven path length, m.
    pub path_length: Real,
    /// Poses from the start, one per step (only when recording).
    pub trajectory: Vec<Pose>,
}

/// Runs every scenario from `template` (cloned per scenario, so its world, robot, lidar and
/// reward apply) for at most `max_steps` steps, with actions from `policy`.
pub fn rollout_scenarios<P>(
    template: &NavEnv,
    scenarios: &[Scenario],
    max_steps: usize,
    record: bool,
    policy: P,
) -> Result<Vec<Rollout>>
where
    P: FnMut(&[f32], usize) -> Result<Vec<f32>>,
{
    let envs = scenarios
        .iter()
        .map(|s| {
            let mut e = template.clone();
            e.reset(s.start, s.goal);
            e
        })
        .collect();
    rollout_envs(envs, max_steps, record, policy)
}

/// Runs environments already reset (each on its own world, say) for at most `max_steps` steps,
/// all stepped together, with actions from `policy`; what [`rollout_scenarios`] does after
/// cloning its template.
pub fn rollout_envs<P>(envs: Vec<NavEnv>, max_steps: usize, record: bool, policy: P) -> Result<Vec<Rollout>>
where
    P: FnMut(&[f32], usize) -> Result<Vec<f32>>,
{
    rollout_following(envs.into_iter().map(|e| (e, None)).collect(), max_steps, record, policy)
}

/// [`rollout_envs`] where an environment may follow a route: its goal is the waypoint the
/// follower's rule picks, from the start and again between steps, as in a route episode of
/// training (`scenario.route_share`); the rollout ends at the route's last waypoint.
pub fn rollout_following<P>(
    envs: Vec<(NavEnv, Option<Following>)>,
    max_steps: usize,
    record: bool,
    mut policy: P,
) -> Result<Vec<Rollout>>
where
    P: FnMut(&[f32], usize) -> Result<Vec<f32>>,
{
    let (mut envs, mut routes): (Vec<NavEnv>, Vec<Option<Following>>) = envs.into_iter().unzip();
    for (env, route) in envs.iter_mut().zip(&mut routes) {
        if let Some(f) = route {
            aim(env, f);
        }
    }
    let Some(d) = envs.first().map(NavEnv::obs_dim) else { return Ok(Vec::new()) };
    let mut out: Vec<Rollout> = envs
        .iter()
        .map(|e| Rollout {
            outcome: Outcome::TimedOut,
            steps: 0,
            reward: 0.0,
            path_length: 0.0,
            trajectory: if record { vec![e.pose()] } else { Vec::new() },
        })
        .collect();
    let mut active: Vec<usize> = (0..envs.len()).collect();
    let mut obs = Vec::with_capacity(envs.len() * d);
    for _ in 0..max_steps {
        if active.is_empty() {
            break;
        }
        obs.clear();
        obs.resize(active.len() * d, 0.0);
        for (k, &i) in active.iter().enumerate() {
            envs[i].observe(&mut obs[k * d..(k + 1) * d]);
        }
        let actions = policy(&obs, active.len())?;
        let mut still = Vec::with_capacity(active.len());
        for (k, &i) in active.iter().enumerate() {
            let before = envs[i].pose();
            let r = envs[i].step([actions[2 * k], actions[2 * k + 1]]);
            let o = &mut out[i];
            o.steps += 1;
            o.reward += r.reward;
            o.path_length += polyline_length(&[before.position(), envs[i].pose().position()]);
            if record {
                o.trajectory.push(envs[i].pose());
            }
            if let (true, Some(outcome)) = (r.terminated, r.outcome) {
                o.outcome = outcome;
            } else {
                if let Some(f) = &mut routes[i] {
                    aim(&mut envs[i], f);
                }
                still.push(i);
            }
        }
        active = still;
    }
    Ok(out)
}

/// Gives `env` the waypoint `route` picks from where the robot is, when it changed.
fn aim(env: &mut NavEnv, route: &mut Following) {
    let goal = route.aim(env.robot().radius(), &env.pose().position());
    if goal != env.goal() {
        env.set_goal(goal);
    }
}

/// Success, collision and timeout fractions of a set of rollouts.
pub fn outcome_rates(rollouts: &[Rollout]) -> (f64, f64, f64) {
    let n = rollouts.len().max(1) as f64;
    let count = |o: Outcome| rollouts.iter().filter(|r| r.outcome == o).count() as f64 / n;
    (count(Outcome::Arrived), count(Outcome::Collided), count(Outcome::TimedOut))
}
