//! One navigation environment: a robot, its lidar, a world and a goal.

use std::collections::VecDeque;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::arcs::ArcFan;
use super::{CostGrid, DistanceField, EnvConfig, ProgressMetric, RewardConfig, StepFacts};
use crate::error::Result;
use crate::rng::StreamRng;
use crate::sim::geometry::{Point, Real};
use crate::sim::lidar::Lidar;
use crate::sim::outcome::Outcome;
use crate::sim::robot::{DiffDrive, Pose, wrap_angle};
use crate::sim::world::World;

/// Observation length for a lidar of `beams` beams under `env`: the last `env.scan_stack`
/// scans' ranges, `env.arcs` arc clearances, goal distance, goal angle, previous v and w.
pub fn obs_dim(beams: usize, env: &EnvConfig) -> usize {
    beams * env.scan_stack.max(1) + env.arcs + 4
}

/// The result of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    /// Reward of the step.
    pub reward: Real,
    /// The episode ended in a state that does not continue (goal or collision).
    pub terminated: bool,
    /// The episode was cut by the step limit.
    pub truncated: bool,
    /// How the episode ended at this step; `None` while it runs on.
    pub outcome: Option<Outcome>,
}

/// Everything that changes during an episode (for checkpoints and exact resume).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavState {
    /// Robot pose.
    pub pose: Pose,
    /// Current goal.
    pub goal: Point,
    /// Previous command (v, w).
    pub prev_cmd: (Real, Real),
    /// Steps since the last reset.
    pub steps: usize,
    /// Latest lidar ranges (with noise, if any).
    pub scan: Vec<Real>,
    /// Lidar noise stream.
    pub noise_rng: StreamRng,
    /// Earlier scans, the one of the previous step first, as many as `env.scan_stack` needs
    /// (none by default; states saved before stacking had none).
    #[serde(default)]
    pub past_scans: VecDeque<Vec<Real>>,
}

/// One environment.
#[derive(Debug, Clone)]
pub struct NavEnv {
    world: Arc<World>,
    robot: DiffDrive,
    lidar: Lidar,
    env: EnvConfig,
    reward: RewardConfig,
    state: NavState,
    /// The world rasterised for the robot, when progress is geodesic.
    grid: Option<Arc<CostGrid>>,
    /// Geodesic distances to the current goal, when progress is geodesic.
    field: Option<DistanceField>,
}

impl NavEnv {
    /// An environment on `world`; call [`NavEnv::reset`] before stepping. Fails only when
    /// geodesic progress needs a grid larger than the planner's limit.
    pub fn new(
        world: Arc<World>,
        robot: DiffDrive,
        lidar: Lidar,
        env: EnvConfig,
        reward: RewardConfig,
        noise_rng: StreamRng,
    ) -> Result<Self> {
        let scan = vec![lidar.config.max_range; lidar.beams()];
        let state = NavState {
            pose: Pose::new(0.0, 0.0, 0.0),
            goal: Point::origin(),
            prev_cmd: (0.0, 0.0),
            steps: 0,
            scan,
            noise_rng,
            past_scans: VecDeque::new(),
        };
        let grid = Self::grid_for(&world, &robot, &reward)?;
        Ok(Self { world, robot, lidar, env, reward, state, grid, field: None })
    }

    /// The geodesic progress grid of `world` for this robot and reward, or `None` when progress
    /// is Euclidean; what [`NavEnv::set_world_with_grid`] takes, so callers can cache it.
    pub fn grid_for(world: &World, robot: &DiffDrive, reward: &RewardConfig) -> Result<Option<Arc<CostGrid>>> {
        Ok(match reward.progress_metric {
            ProgressMetric::Euclidean => None,
            ProgressMetric::Geodesic => Some(Arc::new(CostGrid::new(
                world,
                robot.radius(),
                reward.geodesic_margin,
                reward.geodesic_margin_weight,
                reward.geodesic_resolution,
            )?)),
        })
    }

    fn update_field(&mut self) {
        self.field = self.grid.as_ref().map(|g| DistanceField::new(g, &self.state.goal));
    }

    /// Distances to the goal from `from` and from `to` as the progress term measures them:
    /// geodesic where configured and both points are connected to the goal, else Euclidean.
    fn progress_between(&self, from: &Point, to: &Point) -> (Real, Real) {
        if let Some(f) = &self.field
            && let (Some(a), Some(b)) = (f.distance(from), f.distance(to))
        {
            return (a, b);
        }
        ((self.state.goal - from).norm(), (self.state.goal - to).norm())
    }

    /// Starts an episode at `start` with `goal`: the previous command is zero.
    pub fn reset(&mut self, start: Pose, goal: Point) {
        self.state.pose = start;
        self.state.goal = goal;
        self.state.prev_cmd = (0.0, 0.0);
        self.state.steps = 0;
        self.update_field();
        self.rescan();
        // Before the first step the robot has stood where it starts: every stacked scan is
        // this one (as frame stacks start).
        let history = self.env.scan_history();
        self.state.past_scans.clear();
        self.state.past_scans.extend(std::iter::repeat_n(self.state.scan.clone(), history));
    }

    /// Keeps the scan about to be replaced among the earlier ones `env.scan_stack` observes,
    /// reusing the oldest one's buffer.
    fn remember_scan(&mut self) {
        let past = &mut self.state.past_scans;
        if self.env.scan_history() == 0 {
            return;
        }
        let mut oldest =
            if past.len() >= self.env.scan_history() { past.pop_back().unwrap_or_default() } else { Vec::new() };
        oldest.clone_from(&self.state.scan);
        past.push_front(oldest);
    }

    /// Switches to a new goal without touching pose, command or step count (waypoints).
    pub fn set_goal(&mut self, goal: Point) {
        self.state.goal = goal;
        self.update_field();
    }

    /// Replaces the world (for example with unseen obstacles), keeping the state.
    pub fn set_world(&mut self, world: Arc<World>) -> Result<()> {
        self.grid = Self::grid_for(&world, &self.robot, &self.reward)?;
        self.world = world;
        self.update_field();
        self.rescan();
        Ok(())
    }

    /// [`NavEnv::set_world`] with `grid` already made by [`NavEnv::grid_for`] for `world`
    /// (training caches one per map instead of rasterising at every reset).
    pub fn set_world_with_grid(&mut self, world: Arc<World>, grid: Option<Arc<CostGrid>>) {
        self.grid = grid;
        self.world = world;
        self.update_field();
        self.rescan();
    }

    /// The lidar.
    pub fn lidar(&self) -> &Lidar {
        &self.lidar
    }

    /// The reward settings.
    pub fn reward_config(&self) -> &RewardConfig {
        &self.reward
    }

    fn rescan(&mut self) {
        self.lidar.scan_into(&self.world, &self.state.pose, &mut self.state.scan);
        self.lidar.add_noise(&mut self.state.scan, &mut self.state.noise_rng);
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        obs_dim(self.lidar.beams(), &self.env)
    }

    /// The fan of arcs the observation's clearances are checked on (`env.arcs`).
    pub fn arc_fan(&self) -> ArcFan {
        ArcFan::new(&self.env, &self.robot.config)
    }

    /// Current pose.
    pub fn pose(&self) -> Pose {
        self.state.pose
    }

    /// Current goal.
    pub fn goal(&self) -> Point {
        self.state.goal
    }

    /// The world the robot drives and senses.
    pub fn world(&self) -> &Arc<World> {
        &self.world
    }

    /// The robot.
    pub fn robot(&self) -> &DiffDrive {
        &self.robot
    }

    /// Steps since the last reset.
    pub fn steps(&self) -> usize {
        self.state.steps
    }

    /// Latest lidar ranges, m.
    pub fn scan(&self) -> &[Real] {
        &self.state.scan
    }

    /// The mutable state, for checkpoints.
    pub fn state(&self) -> &NavState {
        &self.state
    }

    /// Restores a state saved with [`NavEnv::state`].
    pub fn restore(&mut self, state: NavState) {
        self.state = state;
        self.update_field();
    }

    /// Distance from the robot to the goal, m.
    pub fn goal_distance(&self) -> Real {
        (self.state.goal - self.state.pose.position()).norm()
    }

    /// Maps an actor output in [-1, 1]^2 to a command (v, w) within the robot's limits.
    pub fn action_to_command(&self, a: [f32; 2]) -> (Real, Real) {
        let c = &self.robot.config;
        let a1 = Real::from(a[0]).clamp(-1.0, 1.0);
        let a2 = Real::from(a[1]).clamp(-1.0, 1.0);
        self.robot.clamp((a1 + 1.0) / 2.0 * c.v_max, a2 * c.w_max)
    }

    /// Writes the observation (see the module docs for the layout) into `out`.
    pub fn observe(&self, out: &mut [f32]) {
        let r_max = self.lidar.config.max_range;
        let beams = self.state.scan.len();
        let every = self.env.scan_stack_every.max(1);
        let stacked = self.env.scan_stack.max(1);
        for k in 0..stacked {
            // A state restored from before stacking has no earlier scans: it sees the current
            // one again, as at a reset.
            let scan = match k {
                0 => &self.state.scan,
                _ => self.state.past_scans.get(k * every - 1).unwrap_or(&self.state.scan),
            };
            for (o, r) in out[k * beams..(k + 1) * beams].iter_mut().zip(scan) {
                *o = (2.0 * r / r_max - 1.0) as f32;
            }
        }
        let mut n = beams * stacked;
        if self.env.arcs > 0 {
            let arcs = &mut out[n..n + self.env.arcs];
            // The scan's hits seen from the origin facing +x: the robot's own frame.
            let hits: Vec<Point> = self.lidar.hits(&Pose::new(0.0, 0.0, 0.0), &self.state.scan).collect();
            self.arc_fan().clearances(&hits, arcs);
            n += self.env.arcs;
        }
        let to_goal = self.state.goal - self.state.pose.position();
        let d = to_goal.norm();
        let angle = if d > 0.0 { wrap_angle(to_goal.y.atan2(to_goal.x) - self.state.pose.theta) } else { 0.0 };
        let c = &self.robot.config;
        out[n] = (2.0 * (d / self.env.distance_scale).min(1.0) - 1.0) as f32;
        out[n + 1] = (angle / std::f64::consts::PI) as f32;
        out[n + 2] = (2.0 * self.state.prev_cmd.0 / c.v_max - 1.0) as f32;
        out[n + 3] = (self.state.prev_cmd.1 / c.w_max) as f32;
    }

    /// Applies one action for one control period.
    ///
    /// Collision is checked exactly on the chord of the step's arc with the robot radius
    /// enlarged by the arc's sagitta `R (1 - cos(w dt / 2))`, so the check is conservative for
    /// the true arc (the enlargement is below 0.4 mm at the paper's limits).
    pub fn step(&mut self, action: [f32; 2]) -> StepResult {
        let (v, w) = self.action_to_command(action);
        let from = self.state.pose;
        let to = self.robot.step(from, v, w);
        let dt = self.robot.config.dt;
        let sagitta = if w.abs() > 1e-12 { (v / w).abs() * (1.0 - (w * dt / 2.0).cos()) } else { 0.0 };
        let collided = !self.world.segment_free(&from.position(), &to.position(), self.robot.radius() + sagitta);
        self.state.pose = to;
        self.state.prev_cmd = (v, w);
        self.state.steps += 1;
        self.remember_scan();
        self.rescan();
        let (before, after) = self.progress_between(&from.position(), &to.position());
        let reached = !collided && self.goal_distance() <= self.reward.goal_tolerance;
        let d_min = self.state.scan.iter().copied().fold(Real::INFINITY, Real::min);
        let c = &self.robot.config;
        let stillness = (1.0 - v / c.v_max).clamp(0.0, 1.0) * (1.0 - w.abs() / c.w_max).clamp(0.0, 1.0);
        let facts = StepFacts { d_min, v, w, goal_before: before, goal_after: after, reached, collided, stillness };
        let reward = self.reward.reward(&facts);
        let outcome = if collided {
            Some(Outcome::Collided)
        } else if reached {
            Some(Outcome::Arrived)
        } else if self.state.steps >= self.env.max_steps {
            Some(Outcome::TimedOut)
        } else {
            None
        };
        StepResult { reward, terminated: collided || reached, truncated: outcome == Some(Outcome::TimedOut), outcome }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::lidar::LidarConfig;
    use crate::sim::robot::RobotConfig;
    use crate::sim::world::Obstacle;

    fn env(world: World) -> NavEnv {
        env_with(world, RewardConfig::default())
    }

    fn env_with(world: World, reward: RewardConfig) -> NavEnv {
        NavEnv::new(
            Arc::new(world),
            DiffDrive::new(RobotConfig::default()),
            Lidar::new(LidarConfig::default()),
            EnvConfig { max_steps: 50, ..EnvConfig::default() },
            reward,
            crate::rng::stream(0, "test", 0),
        )
        .unwrap()
    }

    #[test]
    fn geodesic_progress_rewards_the_way_around_a_wall() {
        let wall = Obstacle::Rect { min: [4.0, 0.0], max: [5.0, 8.0] };
        let world = World::new("w", 10.0, 10.0, vec![wall]).unwrap();
        let geo = RewardConfig { progress_metric: ProgressMetric::Geodesic, ..RewardConfig::default() };
        let (mut g, mut e) = (env_with(world.clone(), geo), env(world));
        // Facing up along the wall, away from a goal straight behind it.
        for env in [&mut g, &mut e] {
            env.reset(Pose::new(3.0, 2.0, std::f64::consts::FRAC_PI_2), Point::new(7.0, 2.0));
        }
        let (rg, re) = (g.step([1.0, 0.0]).reward, e.step([1.0, 0.0]).reward);
        // Euclidean progress is slightly negative (moving sideways); geodesic is positive.
        assert!(rg > re + 0.2, "geodesic {rg} vs euclidean {re}");
    }

    #[test]
    fn a_geodesic_margin_pays_for_leaving_it() {
        let wall = Obstacle::Rect { min: [4.0, 0.0], max: [5.0, 8.0] };
        let world = World::new("w", 10.0, 10.0, vec![wall]).unwrap();
        let geo = RewardConfig { progress_metric: ProgressMetric::Geodesic, ..RewardConfig::default() };
        let roomy = RewardConfig { geodesic_margin: 0.5, ..geo.clone() };
        let (mut g, mut m) = (env_with(world.clone(), geo), env_with(world, roomy));
        // 0.15 m from the wall (inside the margin), facing away from it; the goal is behind it.
        for env in [&mut g, &mut m] {
            env.reset(Pose::new(3.65, 2.0, std::f64::consts::PI), Point::new(7.0, 2.0));
        }
        let (rg, rm) = (g.step([1.0, 0.0]).reward, m.step([1.0, 0.0]).reward);
        // Without the margin, stepping away from the wall is no progress; with it, the step
        // leaves path length that costs three times over.
        assert!(rm > rg + 0.5, "with margin {rm} vs without {rg}");
    }

    #[test]
    fn observation_layout_and_scaling() {
        let mut e = env(World::new("open", 10.0, 10.0, vec![]).unwrap());
        e.reset(Pose::new(5.0, 5.0, 0.0), Point::new(5.0, 7.5));
        let mut obs = vec![0.0f32; e.obs_dim()];
        e.observe(&mut obs);
        assert_eq!(obs.len(), 11);
        // All beams read the maximum range (walls are 5 m away): 2 * 3 / 3 - 1 = 1.
        assert!(obs[..7].iter().all(|&o| (o - 1.0).abs() < 1e-6), "{obs:?}");
        // Distance 2.5 of scale 10: 2 * 0.25 - 1 = -0.5; the goal is 90 degrees left: 0.5.
        assert!((obs[7] + 0.5).abs() < 1e-6 && (obs[8] - 0.5).abs() < 1e-6, "{obs:?}");
        // Previous command zero: v reads -1, w reads 0.
        assert_eq!((obs[9], obs[10]), (-1.0, 0.0));
        assert_eq!(e.action_to_command([1.0, -1.0]), (0.3, -1.0));
        assert_eq!(e.action_to_command([-1.0, 0.0]), (0.0, 0.0));
        assert_eq!(e.action_to_command([5.0, f32::NAN]), (0.3, 0.0));
    }

    #[test]
    fn stacked_scans_are_the_earlier_scans_newest_first() {
        let wall = Obstacle::Rect { min: [6.0, 0.0], max: [7.0, 10.0] };
        let world = Arc::new(World::new("wall", 10.0, 10.0, vec![wall]).unwrap());
        let cfg = EnvConfig { max_steps: 50, scan_stack: 3, scan_stack_every: 2, ..EnvConfig::default() };
        let (robot, lidar) = (DiffDrive::new(RobotConfig::default()), Lidar::new(LidarConfig::default()));
        let mut e =
            NavEnv::new(world, robot, lidar, cfg, RewardConfig::default(), crate::rng::stream(0, "t", 0)).unwrap();
        assert_eq!(e.obs_dim(), 3 * 7 + 4);
        e.reset(Pose::new(4.0, 5.0, 0.0), Point::new(4.0, 8.0));
        let mut obs = vec![0.0f32; e.obs_dim()];
        e.observe(&mut obs);
        // At the start every stacked scan is the first one.
        assert_eq!(obs[..7], obs[7..14]);
        assert_eq!(obs[..7], obs[14..21]);
        let mut scans = vec![obs[..7].to_vec()];
        // Drive at the wall 1.8 m ahead: the front beam shortens every step.
        for _ in 0..6 {
            e.step([1.0, 0.0]);
            e.observe(&mut obs);
            scans.push(obs[..7].to_vec());
        }
        let now = scans.len() - 1;
        assert_eq!(obs[7..14], scans[now - 2][..], "second block: the scan 2 steps back");
        assert_eq!(obs[14..21], scans[now - 4][..], "third block: the scan 4 steps back");
        assert_ne!(scans[now], scans[now - 2], "the front beam moved");
        // Goal and command after the scans: 0.3 m/s reads 1.
        assert_eq!(obs[23], 1.0);
        // A reset forgets the drive: every block is the new first scan again.
        e.reset(Pose::new(2.0, 5.0, 0.0), Point::new(2.0, 8.0));
        e.observe(&mut obs);
        assert_eq!(obs[..7], obs[14..21]);
        assert_ne!(obs[..7], scans[now][..]);
        // A state saved before stacking existed (no earlier scans) observes its scan again.
        let mut old = e.state().clone();
        old.past_scans.clear();
        e.restore(old);
        e.observe(&mut obs);
        assert_eq!(obs[..7], obs[7..14]);
    }

    #[test]
    fn arc_clearances_sit_between_the_scans_and_the_goal() {
        // A wall face 1 m ahead: straight on, the 0.2 m disc meets its hits after 0.8 m, that
        // is 2.67 s at 0.3 m/s, beyond the 1.5 s horizon: every arc is free. Moved to 0.51 m
        // ahead, the disc meets the wall after 1.03 s straight on (the last pose checked
        // before: 1.0 s), and the hardest turns curve away from it.
        let wall = Obstacle::Rect { min: [6.0, 0.0], max: [7.0, 10.0] };
        let world = Arc::new(World::new("wall", 10.0, 10.0, vec![wall]).unwrap());
        let cfg = EnvConfig { arcs: 3, ..EnvConfig::default() };
        let (robot, lidar) = (DiffDrive::new(RobotConfig::default()), Lidar::new(LidarConfig::default()));
        let mut e =
            NavEnv::new(world, robot, lidar, cfg, RewardConfig::default(), crate::rng::stream(0, "t", 0)).unwrap();
        assert_eq!(e.obs_dim(), 7 + 3 + 4);
        let mut obs = vec![0.0f32; e.obs_dim()];
        e.reset(Pose::new(5.0, 5.0, 0.0), Point::new(5.0, 7.5));
        e.observe(&mut obs);
        assert_eq!(obs[7..10], [1.0, 1.0, 1.0], "{obs:?}");
        // The goal distance still follows the arcs: 2.5 m of 10 reads -0.5.
        assert!((obs[10] + 0.5).abs() < 1e-6, "{obs:?}");
        e.reset(Pose::new(5.49, 5.0, 0.0), Point::new(5.0, 7.5));
        e.observe(&mut obs);
        let straight = (obs[8] + 1.0) / 2.0 * 1.5;
        assert!((straight - 1.0).abs() < 1e-5, "straight free for {straight} s: {obs:?}");
        assert!(obs[7] > obs[8] && obs[9] > obs[8], "{obs:?}");
    }

    #[test]
    fn episode_ends_at_goal_collision_and_step_limit() {
        let wall = Obstacle::Rect { min: [6.0, 0.0], max: [7.0, 10.0] };
        let mut e = env(World::new("wall", 10.0, 10.0, vec![wall]).unwrap());
        // Straight at the wall face 1 m ahead: 0.8 m of room once the 0.2 m radius is counted.
        e.reset(Pose::new(5.0, 5.0, 0.0), Point::new(5.0, 9.0));
        let mut last = e.step([1.0, 0.0]);
        let mut n = 1;
        while last.outcome.is_none() {
            last = e.step([1.0, 0.0]);
            n += 1;
        }
        assert_eq!(last.outcome, Some(Outcome::Collided));
        assert!(last.terminated && !last.truncated);
        assert_eq!(n, 27, "0.8 m of room at 0.03 m per step: the 27th step overlaps");
        // Goal 0.25 m ahead: two steps of 0.03 m bring it within 0.2 m.
        e.reset(Pose::new(2.0, 5.0, 0.0), Point::new(2.25, 5.0));
        assert_eq!(e.step([1.0, 0.0]).outcome, None);
        let r = e.step([1.0, 0.0]);
        assert_eq!(r.outcome, Some(Outcome::Arrived));
        assert!(r.terminated && r.reward > 10.0);
        // Standing still: truncated at the step limit, not terminated.
        e.reset(Pose::new(2.0, 5.0, 0.0), Point::new(2.0, 8.0));
        let mut r = e.step([-1.0, 0.0]);
        for _ in 1..50 {
            r = e.step([-1.0, 0.0]);
        }
        assert_eq!(r.outcome, Some(Outcome::TimedOut));
        assert!(r.truncated && !r.terminated);
    }
}
