//! `n_envs` environments stepped together, each with its own seed streams, auto-reset.
//!
//! The trainer does one batched actor forward per step over [`VecEnv::observations`], then
//! [`VecEnv::step`]. For each environment the step reports the reward and end flags and
//! [`VecEnv::next_observations`] holds the observation the step led to (before any reset), which
//! is what the replay buffer stores; [`VecEnv::observations`] already holds the first
//! observation of the next episode where one ended.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use rand::Rng;

use super::route::RouteTraining;
use super::scenario::MapOrder;
use super::unseen;
use super::{CostGrid, EnvConfig, NavEnv, NavState, Outcome, RewardConfig, Scenario, ScenarioConfig, StepResult};
use crate::error::{Error, Result};
use crate::planning::ReferenceConfig;
use crate::rng::{self, StreamRng};
use crate::sim::geometry::Point;
use crate::sim::lidar::Lidar;
use crate::sim::robot::DiffDrive;
use crate::sim::world::{Obstacle, World};

/// What a finished episode looked like.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// Which environment ran it.
    pub env: usize,
    /// Which training map (index into the map list).
    pub map: usize,
    /// Sum of rewards.
    pub reward: f64,
    /// Steps taken.
    pub length: usize,
    /// How it ended.
    pub outcome: Outcome,
}

/// Per-environment bookkeeping that is not part of [`NavState`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Slot {
    map: usize,
    episodes: u64,
    reward: f64,
    scenario_rng: StreamRng,
    /// The running episode's scenario, kept while it may be retried (`scenario.retry_failed`).
    #[serde(default)]
    current: Option<Scenario>,
    /// The running episode's unseen obstacles (`scenario.unseen`), so a retry and a resume
    /// rebuild the same world.
    #[serde(default)]
    unseen: Vec<Obstacle>,
    /// The running episode's route when it follows one (`scenario.route_share`): the
    /// waypoints after the start, the goal last; empty for a point-to-point episode.
    #[serde(default)]
    route: Vec<Point>,
    /// Index into `route` of the waypoint the policy aims at.
    #[serde(default)]
    waypoint: usize,
}

/// The mutable state of a [`VecEnv`], for checkpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VecEnvState {
    envs: Vec<NavState>,
    slots: Vec<Slot>,
}

/// Vectorised environments.
#[derive(Debug, Clone)]
pub struct VecEnv {
    worlds: Vec<Arc<World>>,
    scenario: ScenarioConfig,
    envs: Vec<NavEnv>,
    slots: Vec<Slot>,
    /// Each map's geodesic progress grid once made (`None` inside: Euclidean progress), so a
    /// reset onto a map seen before costs no rasterising.
    grids: Vec<Option<Option<Arc<CostGrid>>>>,
    obs_dim: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    /// `(files, share)`: the first `files` worlds get `share` of the random draws
    /// ([`VecEnv::with_files_share`]); `None`: every world alike.
    files_draw: Option<(usize, f64)>,
    /// Route episodes ([`VecEnv::with_routes`]); `None`: every episode runs point to point.
    routes: Option<RouteTraining>,
    /// Environment steps trained so far ([`VecEnv::set_steps`]), which a curriculum on the
    /// unseen obstacle count (`scenario.unseen_ramp_steps`) reads at each reset.
    steps: u64,
    /// The reference planner settings `scenario.unseen_check = "exact"` checks unseen
    /// obstacles with ([`VecEnv::with_reference`]).
    reference: ReferenceConfig,
}

impl VecEnv {
    /// `n_envs` environments over `worlds` (environment `i` starts on map `i % worlds.len()`
    /// and moves to the next map at every reset), seeded from `seed`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        worlds: Vec<Arc<World>>,
        robot: DiffDrive,
        lidar: Lidar,
        env: EnvConfig,
        reward: RewardConfig,
        scenario: ScenarioConfig,
        n_envs: usize,
        seed: u64,
    ) -> Result<Self> {
        if worlds.is_empty() || n_envs == 0 {
            return Err(Error::Usage("a VecEnv needs at least one map and one environment".into()));
        }
        let noise_seed = lidar.config.noise_seed;
        let obs_dim = super::obs_dim(lidar.beams(), &env);
        let mut envs = Vec::with_capacity(n_envs);
        let mut slots = Vec::with_capacity(n_envs);
        for i in 0..n_envs {
            let map = i % worlds.len();
            let noise = rng::stream(noise_seed, "lidar-noise", i as u64);
            envs.push(NavEnv::new(
                worlds[map].clone(),
                robot.clone(),
                lidar.clone(),
                env.clone(),
                reward.clone(),
                noise,
            )?);
            slots.push(Slot {
                map,
                episodes: 0,
                reward: 0.0,
                scenario_rng: rng::stream(seed, "scenario", i as u64),
                current: None,
                unseen: Vec::new(),
                route: Vec::new(),
                waypoint: 0,
            });
        }
        let mut v = Self {
            grids: vec![None; worlds.len()],
            worlds,
            scenario,
            envs,
            slots,
            obs_dim,
            obs: vec![0.0; n_envs * obs_dim],
            next_obs: vec![0.0; n_envs * obs_dim],
            files_draw: None,
            routes: None,
            steps: 0,
            reference: ReferenceConfig::default(),
        };
        for i in 0..n_envs {
            v.reset_env(i, false)?;
        }
        Ok(v)
    }

    /// Starts environment `i` on its current map: its last scenario (with its unseen obstacles
    /// and route) again when `retry`, else a new draw.
    fn reset_env(&mut self, i: usize, retry: bool) -> Result<()> {
        let slot = &mut self.slots[i];
        let known = self.worlds[slot.map].clone();
        let radius = self.envs[i].robot().radius();
        let (s, unseen, route) = match slot.current.filter(|_| retry) {
            Some(s) => (s, std::mem::take(&mut slot.unseen), std::mem::take(&mut slot.route)),
            None => {
                // Drawn only when routes are configured, so runs without keep their stream.
                let routes = self.routes.as_ref().filter(|r| slot.scenario_rng.random::<f64>() < r.share);
                let draw = if routes.is_some() { self.scenario.for_routes() } else { self.scenario.clone() };
                let s = draw.sample(&known, radius, &mut slot.scenario_rng)?;
                let draw = self.scenario.unseen_draw(self.steps, &self.reference);
                let u = unseen::draw_for_episode(
                    &known,
                    radius,
                    &s.start.position(),
                    &s.goal,
                    &draw,
                    &mut slot.scenario_rng,
                )?;
                let route = match routes {
                    Some(r) => r.plan(&known, radius, &s.start.position(), &s.goal, &mut slot.scenario_rng)?,
                    None => None,
                };
                (s, u, route.unwrap_or_default())
            }
        };
        if self.scenario.retry_failed > 0.0 {
            slot.current = Some(s);
        }
        slot.unseen = unseen;
        slot.reward = 0.0;
        slot.route = route;
        slot.waypoint = 0;
        let goal = self.aim(i, &s.start.position()).unwrap_or(s.goal);
        self.put_world(i)?;
        self.envs[i].reset(s.start, goal);
        self.envs[i].observe(&mut self.obs[i * self.obs_dim..(i + 1) * self.obs_dim]);
        Ok(())
    }

    /// Tells the environments how many steps training has taken, so episodes that start from
    /// now on draw as many unseen obstacles as `scenario.unseen_ramp_steps` allows by then.
    /// The trainer sets it before every step; it is not part of [`VecEnvState`], since a
    /// resumed trainer sets it again from its own count.
    pub fn set_steps(&mut self, steps: u64) {
        self.steps = steps;
    }

    /// Moves environment `i`'s route on to the waypoint the follower's rule picks from `pos`
    /// and returns it; `None` for a point-to-point episode.
    fn aim(&mut self, i: usize, pos: &Point) -> Option<Point> {
        let (rules, slot) = (self.routes.as_ref()?, &mut self.slots[i]);
        if slot.route.is_empty() {
            return None;
        }
        let radius = self.envs[i].robot().radius();
        slot.waypoint = rules.rule.select(&self.worlds[slot.map], radius, &slot.route, slot.waypoint, pos, |_, _| ());
        Some(slot.route[slot.waypoint])
    }

    /// Checks the unseen obstacles of exact draws (`scenario.unseen_check = "exact"`) with
    /// `reference` (the config's `[planner.reference]`, as `eval` does) and starts every
    /// environment's episode again with them (the first were drawn by [`VecEnv::new`] with
    /// the defaults). Nothing changes for grid draws.
    pub fn with_reference(mut self, reference: ReferenceConfig) -> Result<Self> {
        self.reference = reference;
        if self.scenario.unseen_check.reference(&self.reference).is_some() {
            for i in 0..self.envs.len() {
                self.reset_env(i, false)?;
            }
        }
        Ok(self)
    }

    /// Makes `share` of the episodes follow a PRM route on the known map
    /// (`scenario.route_share`) and starts every environment's episode again under that rule
    /// (the first episodes were drawn by [`VecEnv::new`] without it).
    pub fn with_routes(mut self, routes: RouteTraining) -> Result<Self> {
        if !(0.0..=1.0).contains(&routes.share) {
            return Err(Error::Usage(format!("scenario.route_share = {} must be in [0, 1]", routes.share)));
        }
        self.routes = Some(routes);
        for i in 0..self.envs.len() {
            self.reset_env(i, false)?;
        }
        Ok(self)
    }

    /// Gives environment `i` the world its slot names: the map itself (with its cached grid) or,
    /// when the episode has unseen obstacles, the map with them.
    fn put_world(&mut self, i: usize) -> Result<()> {
        let map = self.slots[i].map;
        if self.slots[i].unseen.is_empty() {
            let known = self.worlds[map].clone();
            if Arc::ptr_eq(self.envs[i].world(), &known) {
                return Ok(());
            }
            let grid = match &self.grids[map] {
                Some(g) => g.clone(),
                None => {
                    let env = &self.envs[i];
                    let g = NavEnv::grid_for(&known, env.robot(), env.reward_config())?;
                    self.grids[map] = Some(g.clone());
                    g
                }
            };
            self.envs[i].set_world_with_grid(known, grid);
            return Ok(());
        }
        let world = Arc::new(unseen::driven_world(&self.worlds[map], &self.slots[i].unseen)?);
        self.envs[i].set_world(world)
    }

    /// Gives the first `files` worlds (the maps of `[map] train`, ahead of the generated ones)
    /// `share` of the random draws at resets (`map.files_share`), the others the rest.
    pub fn with_files_share(mut self, files: usize, share: f64) -> Result<Self> {
        if files == 0 || files >= self.worlds.len() || !(0.0..=1.0).contains(&share) {
            return Err(Error::Usage(format!(
                "map.files_share = {share} needs a share in [0, 1] and both map files and generated worlds ({files} of {} worlds are files)",
                self.worlds.len()
            )));
        }
        self.files_draw = Some((files, share));
        Ok(self)
    }

    /// The map environment `i` moves to after its episode (`scenario.map_order`).
    fn next_map(&mut self, i: usize) -> usize {
        let n = self.worlds.len();
        let rng = &mut self.slots[i].scenario_rng;
        match (self.scenario.map_order, self.files_draw) {
            (MapOrder::Turn, _) => (self.slots[i].map + 1) % n,
            (MapOrder::Random, None) => rng.random_range(0..n),
            (MapOrder::Random, Some((files, share))) => {
                if rng.random::<f64>() < share {
                    rng.random_range(0..files)
                } else {
                    rng.random_range(files..n)
                }
            }
        }
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false: a VecEnv has at least one environment.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Observation length of one environment.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Current observations, `[n_envs, obs_dim]` row-major.
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }

    /// Observations the last step led to (before resets), `[n_envs, obs_dim]`.
    pub fn next_observations(&self) -> &[f32] {
        &self.next_obs
    }

    /// Every robot's position.
    pub fn positions(&self) -> Vec<crate::sim::geometry::Point> {
        self.envs.iter().map(|e| e.pose().position()).collect()
    }

    /// Environment `i`'s route: the waypoints its episode follows after the start, the goal
    /// last, or empty when it runs point to point (`scenario.route_share`).
    pub fn route(&self, i: usize) -> &[Point] {
        self.slots.get(i).map_or(&[], |s| s.route.as_slice())
    }

    /// The environments (read-only).
    pub fn envs(&self) -> &[NavEnv] {
        &self.envs
    }

    /// Steps every environment with its action (`actions` is `[n_envs, 2]` row-major),
    /// writes the results into `results` and the finished episodes into `finished`.
    pub fn step(
        &mut self,
        actions: &[f32],
        results: &mut Vec<StepResult>,
        finished: &mut Vec<EpisodeSummary>,
    ) -> Result<()> {
        if actions.len() != 2 * self.envs.len() {
            return Err(Error::Usage(format!(
                "VecEnv::step: {} action values for {} environments",
                actions.len(),
                self.envs.len()
            )));
        }
        results.clear();
        finished.clear();
        let d = self.obs_dim;
        for i in 0..self.envs.len() {
            let r = self.envs[i].step([actions[2 * i], actions[2 * i + 1]]);
            self.envs[i].observe(&mut self.next_obs[i * d..(i + 1) * d]);
            let slot = &mut self.slots[i];
            slot.reward += r.reward;
            results.push(r);
            if r.terminated || r.truncated {
                finished.push(EpisodeSummary {
                    env: i,
                    map: slot.map,
                    reward: slot.reward,
                    length: self.envs[i].steps(),
                    outcome: r.outcome.unwrap_or(Outcome::TimedOut),
                });
                slot.episodes += 1;
                // The draw happens only when retries are configured, so configs without them
                // keep their exact scenario stream.
                let p = self.scenario.retry_failed;
                let retry = p > 0.0 && r.outcome != Some(Outcome::Arrived) && slot.scenario_rng.random::<f64>() < p;
                if !retry {
                    self.slots[i].map = self.next_map(i);
                }
                self.reset_env(i, retry)?;
            } else {
                // A route moves on between steps: the step's reward and next observation were
                // for the waypoint it drove toward, the next action sees the new one.
                let pos = self.envs[i].pose().position();
                if let Some(goal) = self.aim(i, &pos)
                    && goal != self.envs[i].goal()
                {
                    self.envs[i].set_goal(goal);
                    self.envs[i].observe(&mut self.obs[i * d..(i + 1) * d]);
                } else {
                    self.obs[i * d..(i + 1) * d].copy_from_slice(&self.next_obs[i * d..(i + 1) * d]);
                }
            }
        }
        Ok(())
    }

    /// The mutable state, for checkpoints.
    pub fn state(&self) -> VecEnvState {
        VecEnvState { envs: self.envs.iter().map(|e| e.state().clone()).collect(), slots: self.slots.clone() }
    }

    /// Restores a state saved by [`VecEnv::state`] into a VecEnv built with the same config.
    pub fn restore(&mut self, state: VecEnvState) -> Result<()> {
        if state.envs.len() != self.envs.len() || state.slots.iter().any(|s| s.map >= self.worlds.len()) {
            return Err(Error::Usage(format!(
                "saved environment state has {} environments for this config's {}, or names a map that is not configured",
                state.envs.len(),
                self.envs.len()
            )));
        }
        for (i, (env, s)) in state.envs.into_iter().zip(state.slots).enumerate() {
            self.slots[i] = s;
            self.put_world(i)?;
            self.envs[i].restore(env);
            let d = self.obs_dim;
            self.envs[i].observe(&mut self.obs[i * d..(i + 1) * d]);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::lidar::LidarConfig;
    use crate::sim::robot::RobotConfig;

    /// Two environments on FE whose episodes end by the step limit after 3 steps.
    fn vec_env(retry_failed: f64) -> VecEnv {
        with_scenario(ScenarioConfig { retry_failed, ..ScenarioConfig::default() })
    }

    /// Two environments on FE drawing from `scenario`, ending by the step limit after 3 steps.
    #[test]
    fn exact_draws_with_a_floor_place_that_many_where_they_fit() {
        use super::super::UnseenCheck;
        let scenario = ScenarioConfig {
            unseen: 2,
            unseen_min: 2,
            unseen_share: 1.0,
            unseen_check: UnseenCheck::Exact,
            ..ScenarioConfig::default()
        };
        let mut v = with_scenario(scenario.clone()).with_reference(ReferenceConfig::default()).unwrap();
        let (mut results, mut finished, mut counts) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..4 {
            counts.extend(v.slots.iter().map(|s| s.unseen.len()));
            for _ in 0..3 {
                v.step(&[-1.0, 0.0, -1.0, 0.0], &mut results, &mut finished).unwrap();
            }
        }
        // Two wherever two find a place (start and goal 1 m apart may leave room for fewer).
        assert!(counts.iter().all(|&n| n <= 2), "{counts:?}");
        assert!(counts.iter().filter(|&&n| n == 2).count() >= 6, "mostly two: {counts:?}");
        // The same seed draws the same sets; the grid check other ones from the same stream.
        let again = with_scenario(scenario.clone()).with_reference(ReferenceConfig::default()).unwrap();
        let exact = with_scenario(scenario.clone()).with_reference(ReferenceConfig::default()).unwrap();
        assert_eq!(again.slots[0].unseen, exact.slots[0].unseen);
        let grid = with_scenario(ScenarioConfig { unseen_check: UnseenCheck::Grid, ..scenario })
            .with_reference(ReferenceConfig::default())
            .unwrap();
        assert_ne!(grid.slots[0].unseen, exact.slots[0].unseen);
    }

    fn with_scenario(scenario: ScenarioConfig) -> VecEnv {
        let world = Arc::new(crate::sim::maps::load_map(std::path::Path::new("fe")).unwrap().world);
        VecEnv::new(
            vec![world],
            DiffDrive::new(RobotConfig::default()),
            Lidar::new(LidarConfig::default()),
            EnvConfig { max_steps: 3, ..EnvConfig::default() },
            RewardConfig::default(),
            scenario,
            2,
            9,
        )
        .unwrap()
    }

    /// Start and goal of each environment's episode after `episodes` standing-still episodes.
    fn starts(v: &mut VecEnv, episodes: usize) -> Vec<Vec<(f64, f64, f64, f64)>> {
        let (mut results, mut finished) = (Vec::new(), Vec::new());
        let mut out = Vec::new();
        for _ in 0..episodes {
            out.push(v.envs().iter().map(|e| (e.pose().x, e.pose().y, e.goal().x, e.goal().y)).collect());
            for _ in 0..3 {
                v.step(&[-1.0, 0.0, -1.0, 0.0], &mut results, &mut finished).unwrap();
            }
            assert_eq!(finished.len(), 2, "both episodes time out together");
        }
        out
    }

    #[test]
    fn failed_episodes_are_retried_only_when_configured() {
        let always = starts(&mut vec_env(1.0), 3);
        assert!(always.windows(2).all(|w| w[0] == w[1]), "retry 1 repeats the scenario: {always:?}");
        let never = starts(&mut vec_env(0.0), 3);
        assert!(never.windows(2).all(|w| w[0] != w[1]), "retry 0 draws anew: {never:?}");
        // Without retries the first scenarios are what the plain stream gives.
        assert_eq!(always[0], never[0]);
    }

    #[test]
    fn the_unseen_ramp_holds_early_episodes_to_one_obstacle() {
        // Every episode has unseen obstacles (share 1), up to 4 of them.
        let scenario = ScenarioConfig { unseen: 4, unseen_share: 1.0, ..ScenarioConfig::default() };
        let most_per_episode = |mut v: VecEnv, steps: u64| {
            let (mut results, mut finished) = (Vec::new(), Vec::new());
            let mut most = 0;
            for _ in 0..12 {
                v.set_steps(steps);
                for _ in 0..3 {
                    v.step(&[-1.0, 0.0, -1.0, 0.0], &mut results, &mut finished).unwrap();
                }
                most = most.max(v.slots.iter().map(|s| s.unseen.len()).max().unwrap_or(0));
            }
            most
        };
        let ramp = ScenarioConfig { unseen_ramp_steps: 1_000_000, ..scenario.clone() };
        assert_eq!(most_per_episode(with_scenario(ramp.clone()), 0), 1, "the ramp's first stage");
        assert!(most_per_episode(with_scenario(ramp), 1_000_000) > 1, "the ramp's end allows 4");
        assert!(most_per_episode(with_scenario(scenario), 0) > 1, "without a ramp, up to 4 at once");
    }
}
