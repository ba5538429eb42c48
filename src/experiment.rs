//! What the two jobs, [`crate::train`] and [`crate::eval`], share: environments made from an
//! experiment config, the training maps, the fixed evaluation scenarios, the deterministic
//! evaluation of a policy on them, and policy files (writing, finding and loading them).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::config::ExperimentConfig;
use crate::env::{NavEnv, Scenario, outcome_rates, rollout_scenarios};
use crate::error::{Error, Result};
use crate::io::{Bundle, crc32};
use crate::rl::ddpg::Agent;
use crate::rng;
use crate::run_dir::POLICY_FILES;
use crate::sim::lidar::Lidar;
use crate::sim::maps::load_map;
use crate::sim::robot::DiffDrive;
use crate::sim::world::World;
use crate::validate::Validate;

/// Result of one evaluation on the fixed scenario set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalPoint {
    /// Environment steps when it ran.
    pub step: u64,
    /// Fraction of scenarios that reached the goal.
    pub success: f64,
    /// Fraction that collided.
    pub collision: f64,
    /// Fraction that ran out of time.
    pub timeout: f64,
    /// Mean episode reward.
    pub mean_reward: f64,
}

/// The fixed evaluation set: scenarios spread over the training maps, seeded by the config,
/// drawn without the training curriculum.
pub fn eval_scenarios(cfg: &ExperimentConfig, worlds: &[Arc<World>]) -> Result<Vec<(usize, Scenario)>> {
    let mut out = Vec::with_capacity(cfg.train.eval_scenarios);
    let n_maps = worlds.len();
    for (m, world) in worlds.iter().enumerate() {
        let n = cfg.train.eval_scenarios / n_maps + usize::from(m < cfg.train.eval_scenarios % n_maps);
        let mut rng = rng::stream(cfg.seed, "eval-scenarios", m as u64);
        for s in cfg.scenario.uniform().sample_many(world, cfg.robot.radius, n, &mut rng)? {
            out.push((m, s));
        }
    }
    Ok(out)
}

/// A navigation environment with the experiment's robot, lidar, episode and reward settings.
pub fn make_env(cfg: &ExperimentConfig, world: Arc<World>) -> Result<NavEnv> {
    NavEnv::new(
        world,
        DiffDrive::new(cfg.robot.clone()),
        Lidar::new(cfg.lidar.clone()),
        cfg.env.clone(),
        cfg.reward.clone(),
        rng::stream(cfg.lidar.noise_seed, "lidar-noise-eval", 0),
    )
}

/// Runs the agent deterministically (no noise) on `scenarios`.
pub fn evaluate(
    agent: &Agent,
    cfg: &ExperimentConfig,
    worlds: &[Arc<World>],
    scenarios: &[(usize, Scenario)],
    step: u64,
) -> Result<EvalPoint> {
    let mut all = Vec::with_capacity(scenarios.len());
    for (m, world) in worlds.iter().enumerate() {
        let mine: Vec<Scenario> = scenarios.iter().filter(|(k, _)| *k == m).map(|(_, s)| *s).collect();
        let template = make_env(cfg, world.clone())?;
        all.extend(rollout_scenarios(&template, &mine, cfg.env.max_steps, false, |obs, n| agent.act(obs, n))?);
    }
    let (success, collision, timeout) = outcome_rates(&all);
    let mean_reward = all.iter().map(|r| r.reward).sum::<f64>() / all.len().max(1) as f64;
    Ok(EvalPoint { step, success, collision, timeout, mean_reward })
}

/// Loads the experiment's training maps.
pub fn load_train_worlds(cfg: &ExperimentConfig, config_path: &Path) -> Result<Vec<Arc<World>>> {
    cfg.train_map_paths(config_path).iter().map(|p| load_map(p).map(|m| Arc::new(m.world))).collect()
}

/// The config as the TOML a run directory and a checkpoint store.
pub fn config_to_toml(cfg: &ExperimentConfig) -> Result<String> {
    toml::to_string(cfg).map_err(|e| Error::internal(format!("cannot serialise the config: {e}")))
}

/// Writes a policy file: the agent's parts, the config and the evaluation that chose it.
pub fn write_policy(agent: &Agent, cfg: &ExperimentConfig, eval: &EvalPoint, path: &Path) -> Result<()> {
    let mut bundle = Bundle::new();
    agent.save_parts(&mut bundle)?;
    bundle.insert("train.config", config_to_toml(cfg)?.into_bytes());
    let e = serde_json::to_vec(eval).map_err(|e| Error::internal(format!("cannot serialise the evaluation: {e}")))?;
    bundle.insert("policy.eval", e);
    bundle.write(path)
}

/// The config a checkpoint or policy file (read from `path`) was trained with, validated.
pub fn config_from_bundle(bundle: &Bundle, path: &Path) -> Result<ExperimentConfig> {
    let text = std::str::from_utf8(bundle.require("train.config", path)?)
        .map_err(|_| Error::checkpoint(path, "part train.config is not UTF-8 text"))?;
    // Written by this program, so a renamed key is no news to the user: no warning.
    let (cfg, _) = ExperimentConfig::parse(text, path).map_err(|e| {
        let reason = match e {
            Error::Parse { message, .. } => message,
            Error::Invalid { field, .. } => field.to_string(),
            other => other.to_string(),
        };
        Error::checkpoint(path, format!("part train.config does not parse: {reason}"))
    })?;
    cfg.validate().map_err(|e| Error::checkpoint(path, format!("part train.config: {e}")))?;
    Ok(cfg)
}

/// Loads the agent and its config from a policy or checkpoint file.
pub fn load_policy(path: &Path) -> Result<(Agent, ExperimentConfig)> {
    load_policy_at(path).map(|(agent, cfg, _)| (agent, cfg))
}

/// [`load_policy`], with the training step the policy was saved at when the file says (a
/// policy file's evaluation, a checkpoint's trainer state), so a user sees which policy ran.
pub fn load_policy_at(path: &Path) -> Result<(Agent, ExperimentConfig, Option<u64>)> {
    let bundle = Bundle::read(path)?;
    let step = match (bundle.get("policy.eval"), bundle.get("train.state")) {
        (Some(e), _) => crate::io::json_u64(e, "step"),
        (None, Some(s)) => crate::io::json_u64(s, "steps"),
        (None, None) => None,
    };
    let (agent, cfg) = load_from_bundle(&bundle, path)?;
    Ok((agent, cfg, step))
}

fn load_from_bundle(bundle: &Bundle, path: &Path) -> Result<(Agent, ExperimentConfig)> {
    let cfg = config_from_bundle(bundle, path)?;
    let agent = Agent::load_parts(crate::env::obs_dim(cfg.lidar.beams), &cfg.agent, bundle, path)?;
    Ok((agent, cfg))
}

/// CRC-32 of each world's size and obstacles, as a cheap identity check for resume.
pub fn map_fingerprints(worlds: &[Arc<World>]) -> Vec<u32> {
    worlds
        .iter()
        .map(|w| {
            let text = format!("{} {} {:?}", w.width(), w.height(), w.obstacles());
            crc32(text.as_bytes())
        })
        .collect()
}

/// The policy file `path` names: the file itself, or the first of [`POLICY_FILES`] in the
/// directory.
pub fn resolve_policy(path: &Path) -> Result<PathBuf> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    if path.exists() && !path.is_dir() {
        return Err(Error::Checkpoint {
            path: path.to_path_buf(),
            message: "is not a regular file or a directory (a device, a pipe?): pass a run directory of `train`, \
                      a checkpoint directory such as checkpoints/ddpg-fe, or a policy file"
                .into(),
        });
    }
    if !path.is_dir() {
        return Err(Error::Checkpoint {
            path: path.to_path_buf(),
            message: "no such file or directory: pass a run directory of `train`, a checkpoint directory \
                      such as checkpoints/ddpg-fe, or a policy file"
                .into(),
        });
    }
    POLICY_FILES.iter().map(|f| path.join(f)).find(|p| p.is_file()).ok_or_else(|| Error::Checkpoint {
        path: path.to_path_buf(),
        message: format!("holds none of {}: pass a run directory of `train` or a policy file", POLICY_FILES.join(", ")),
    })
}
