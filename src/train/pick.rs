//! `[train.pick]`: judging each periodically evaluated policy the way `eval` measures it, so
//! that `best.bin` is the policy that drives best as it will be used (PRM-DDPG with replanning
//! among obstacles the map does not show), not the one that drives best alone on training's
//! validation task.
//!
//! The pick reads nothing of the training state and draws from no training stream: a run with
//! it trains the same weights as without it, and only which policy `best.bin` keeps changes.

use std::sync::Arc;

use crate::config::{ExperimentConfig, take_eval_sections};
use crate::error::{Error, Result};
use crate::eval::{Case, EvalPlan, Evaluator, Method};
use crate::experiment::{EvalPoint, load_map_list};
use crate::rl::Learner;
use crate::sim::world::World;
use crate::validate::Validate;

/// The figures of one set of the pick's cases: one map at one unseen count.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct PickRow {
    /// The map's name.
    pub(super) map: String,
    /// Unseen obstacles per case.
    pub(super) unseen: usize,
    /// Cases run.
    pub(super) runs: usize,
    pub(super) successes: usize,
    pub(super) collisions: usize,
    pub(super) timeouts: usize,
}

/// What an evaluation of the pick found: a row a set, and their pooled rates as the point
/// `best.bin` is chosen by (its `mean_reward` is 0: `eval`'s methods earn no reward).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct PickResult {
    pub(super) rows: Vec<PickRow>,
    pub(super) point: EvalPoint,
}

/// One set of the pick's cases: a map and an unseen count, drawn once.
struct PickSet {
    map: Arc<World>,
    unseen: usize,
    cases: Vec<Case>,
}

/// The pick of a run: its cases drawn once, and the settings it drives with.
pub(super) struct Pick {
    /// The experiment with the evaluation sections of `train.pick.set` (on the defaults).
    cfg: ExperimentConfig,
    maps: Vec<Arc<World>>,
    sets: Vec<PickSet>,
    method: Method,
}

impl Pick {
    /// The pick of `cfg` (its maps written relative to the experiment file `config_path`), or
    /// `None` when `[train.pick]` has no maps. Fails when a map does not load or the method
    /// does not drive this kind of policy, before any training step.
    pub(super) fn new(cfg: &ExperimentConfig, config_path: &std::path::Path) -> Result<Option<Self>> {
        let pc = &cfg.train.pick;
        if !pc.enabled() {
            return Ok(None);
        }
        let method = pc.method.name().parse::<Method>().map_err(Error::Usage)?;
        let method = method.for_policy(cfg.agent.algorithm).map_err(|e| {
            Error::Usage(format!("{}: train.pick.method = {:?}: {e}", config_path.display(), pc.method.name()))
        })?;
        let mut judged = cfg.clone();
        take_eval_sections(&mut judged, pc.settings()?);
        judged.validate().map_err(|e| {
            Error::Usage(format!("{}: train.pick.set makes settings that do not validate: {e}", config_path.display()))
        })?;
        let maps = load_map_list(&pc.maps, "train.pick.maps", config_path)?;
        // `pick.csv` names each set by its map's name: two maps of one name could not be told apart.
        for (i, map) in maps.iter().enumerate() {
            if maps[..i].iter().any(|m| m.name() == map.name()) {
                return Err(Error::Usage(format!(
                    "{}: train.pick.maps lists two maps named `{}`: list each map once, or give them \
                     different names (a TOML map's `name`, a ROS map's file name; pick.csv tells the \
                     sets apart by name)",
                    config_path.display(),
                    map.name()
                )));
            }
        }
        // Drawn here, so a map that cannot supply them is refused before training starts,
        // and each evaluation drives them without solving their shortest paths again.
        let drawer = Evaluator::new(judged.clone(), None);
        let mut sets = Vec::with_capacity(maps.len() * pc.unseen.len());
        for map in &maps {
            for &unseen in &pc.unseen {
                let plan = Self::plan(method, pc.seed, unseen);
                let cases = drawer.scenario_cases(map, pc.scenarios, pc.min_distance, &plan).map_err(|e| match e {
                    Error::Usage(message) => Error::Usage(format!(
                        "{}: train.pick (map {}, {unseen} unseen): {message}",
                        config_path.display(),
                        map.name()
                    )),
                    other => other,
                })?;
                sets.push(PickSet { map: map.clone(), unseen, cases });
            }
        }
        Ok(Some(Self { cfg: judged, maps, sets, method }))
    }

    /// The pick's maps, in the order of `train.pick.maps` (their fingerprints go into the
    /// checkpoint, so a resume on edited ones is refused).
    pub(super) fn maps(&self) -> &[Arc<World>] {
        &self.maps
    }

    /// What `eval --seed seed --unseen unseen --methods METHOD --scenarios N` plans.
    fn plan(method: Method, seed: u64, unseen: usize) -> EvalPlan {
        EvalPlan { methods: vec![method], seed, runs: 1, unseen, show: 0 }
    }

    /// Runs `agent` on every set of the pick's cases, as `eval --scenarios` does, and pools
    /// them into the point of `step`.
    pub(super) fn judge(&self, agent: &Learner, step: u64) -> Result<PickResult> {
        let pc = &self.cfg.train.pick;
        let evaluator = Evaluator::new(self.cfg.clone(), Some(agent)).keep_trajectories(false);
        let mut rows = Vec::with_capacity(self.sets.len());
        for set in &self.sets {
            let plan = Self::plan(self.method, pc.seed, set.unseen);
            let eval = evaluator.scenarios_on(set.map.clone(), set.cases.clone(), &plan)?;
            let Some(s) = eval.report.methods.iter().find(|s| s.method == self.method) else {
                return Err(Error::internal(format!("the pick's evaluation has no {} row", self.method)));
            };
            rows.push(PickRow {
                map: set.map.name().to_string(),
                unseen: set.unseen,
                runs: s.runs,
                successes: s.successes,
                collisions: s.collisions,
                timeouts: s.timeouts,
            });
        }
        let total = rows.iter().map(|r| r.runs).sum::<usize>().max(1) as f64;
        let rate = |f: fn(&PickRow) -> usize| rows.iter().map(f).sum::<usize>() as f64 / total;
        let point = EvalPoint {
            step,
            success: rate(|r| r.successes),
            collision: rate(|r| r.collisions),
            timeout: rate(|r| r.timeouts),
            mean_reward: 0.0,
        };
        Ok(PickResult { rows, point })
    }
}
