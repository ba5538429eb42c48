//! PRM-DDPG navigation (paper section III-E): a global planner's waypoints are handed to the
//! learned policy one at a time as its goal, so the policy only ever solves the short,
//! mostly visible hops it was trained on, and its obstacle avoidance handles what the map
//! does not show.
//!
//! The follower knows two worlds apart: the *known* map the waypoints were planned on (which
//! it uses for line-of-sight checks, as a real robot would), and the environment's world,
//! which the robot drives and senses (the same map, or the map plus unseen obstacles).

use serde::{Deserialize, Serialize};

use super::{Drive, DriveLimits, Stepped, run_loop};
use crate::env::NavEnv;
pub use crate::env::route::SwitchReason;
use crate::env::route::WaypointRule;
use crate::error::{FieldError, Result};
use crate::sim::geometry::{Point, Real};
use crate::sim::outcome::Outcome;
use crate::sim::robot::{Pose, wrap_angle};
use crate::sim::world::{Obstacle, World};
use crate::validate::{self, Validate};

/// `[nav]`: how a learned policy follows waypoints (the limits it drives under are
/// [`DriveLimits`], shared by every method).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavConfig {
    /// Switch to the next waypoint when the robot's centre is this close to the current one,
    /// metres (default 0.5, as the paper's MATLAB follower). Range 0.01 to 100.
    pub switch_radius: Real,
    /// Also switch early to the farthest later waypoint in clear line of sight on the known
    /// map (default true): this is what lets the local policy cut the roadmap's corners.
    pub line_of_sight: bool,
    /// Free margin beyond the robot's radius that a line-of-sight check demands, metres
    /// (default 0.2), so a skip never aims the policy along a line grazing an obstacle (at
    /// 0.05 an earlier policy collided on SE three times as often). Range 0 to 10.
    pub sight_margin: Real,
    /// Never skip to a waypoint farther than this, metres (default 8: the longest goal
    /// distance the shipped policy was trained on). Range 0.01 to 1,000,000.
    pub max_skip_distance: Real,
    /// Replan when stuck, as move_base does when blocked (default false, the paper's
    /// follower): when the robot has come no closer than `replan_progress` to its waypoint for
    /// `replan_after_s`, what the lidar has seen is added to the known map and the route is
    /// planned again from where the robot is, with the method's own planner.
    pub replan: bool,
    /// Seconds without progress before a replan (default 10). Range 0.1 to 1,000,000.
    pub replan_after_s: Real,
    /// Metres closer to the waypoint that count as progress (default 0.3). Range 0 to 100.
    pub replan_progress: Real,
    /// Most replans in one drive (default 10). Range 1 to 10,000.
    pub max_replans: usize,
    /// Roadmaps the policy can drive (PRM-RL, Faust et al. 2018; default false): a PRM path
    /// for a policy method keeps an edge only where the policy alone, on the known map,
    /// arrives from its start at its end from every one of `drivable_rollouts` headings;
    /// failed edges leave the roadmap and PRM searches again. Only the edges of found paths
    /// are driven (lazily), so a query costs a few rollouts, not one per edge.
    pub drivable_roadmap: bool,
    /// Rollouts an edge must all arrive in (default 3). Range 1 to 100.
    pub drivable_rollouts: usize,
    /// The rollouts start facing the edge's end and turned up to this far to either side,
    /// spread evenly, degrees (default 30): a follower rarely arrives at a node facing the
    /// next one. Range 0 to 180.
    pub drivable_heading_deg: Real,
    /// Most edges one query checks before it gives up as `budget_exhausted` (default 200).
    /// Range 1 to 100,000.
    pub drivable_max_checks: usize,
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            switch_radius: 0.5,
            line_of_sight: true,
            sight_margin: 0.2,
            max_skip_distance: 8.0,
            replan: false,
            replan_after_s: 10.0,
            replan_progress: 0.3,
            max_replans: 10,
            drivable_roadmap: false,
            drivable_rollouts: 3,
            drivable_heading_deg: 30.0,
            drivable_max_checks: 200,
        }
    }
}

impl NavConfig {
    /// The switching rule of these settings, which training's route episodes follow too.
    pub fn waypoint_rule(&self) -> WaypointRule {
        WaypointRule {
            switch_radius: self.switch_radius,
            line_of_sight: self.line_of_sight,
            sight_margin: self.sight_margin,
            max_skip_distance: self.max_skip_distance,
        }
    }
}

impl Validate for NavConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("nav.switch_radius", self.switch_radius, 0.01, 100.0)?;
        validate::in_range("nav.sight_margin", self.sight_margin, 0.0, 10.0)?;
        validate::in_range("nav.max_skip_distance", self.max_skip_distance, 0.01, 1e6)?;
        validate::in_range("nav.replan_after_s", self.replan_after_s, 0.1, 1e6)?;
        validate::in_range("nav.replan_progress", self.replan_progress, 0.0, 100.0)?;
        validate::count_in_range("nav.max_replans", self.max_replans, 1, 10_000)?;
        validate::count_in_range("nav.drivable_rollouts", self.drivable_rollouts, 1, 100)?;
        validate::in_range("nav.drivable_heading_deg", self.drivable_heading_deg, 0.0, 180.0)?;
        validate::count_in_range("nav.drivable_max_checks", self.drivable_max_checks, 1, 100_000)?;
        Ok(())
    }
}

/// The moment the follower moved on to another waypoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Switch {
    /// Control step at which the new waypoint became the goal (0 = before the first step).
    pub step: usize,
    /// Index of the new waypoint.
    pub waypoint: usize,
    /// Why: the robot came within the switch radius of the previous one, or could see the
    /// new one.
    pub reason: SwitchReason,
}

/// A drive through waypoints: the drive itself and when each waypoint was taken up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointDrive {
    /// Trajectory, length, time and outcome, as for pure pursuit.
    pub drive: Drive,
    /// Every waypoint switch, in order.
    pub switches: Vec<Switch>,
    /// Steps the follower turned in place itself instead of asking the policy.
    pub turn_steps: usize,
    /// Routes planned again when stuck (`nav.replan`).
    pub replans: usize,
}

/// A planner a stuck follower asks for a new route (`nav.replan`): waypoints from `from` to
/// `goal` on `map` (the known map plus the lidar hits seen so far), or `None` when it finds
/// none; the last argument counts the replans of the drive, for seeding.
pub type ReplanFn<'a> = dyn FnMut(&World, &Point, &Point, usize) -> Result<Option<Vec<Point>>> + 'a;

/// What replanning needs: the planner, and the distance from the robot's centre it needs free
/// (its planning radius). Hits closer than that to the robot are left out of the map: a stuck
/// robot is often nearer an obstacle than a planner's margin, and would otherwise have no start.
pub struct Replanner<'a> {
    /// The planner.
    pub plan: &'a mut ReplanFn<'a>,
    /// The planner's radius, metres.
    pub start_clearance: Real,
}

/// Side of the cells lidar hits are pooled in before they join the map as obstacles, metres.
const HIT_CELL: Real = 0.05;
/// Radius of the disc a remembered hit becomes, metres: small, so the map grows by about
/// this much where the lidar saw a surface, and a gap the robot fits through stays open
/// (a disc of half a cell at the cell's centre closed gaps up to 0.12 m wider than the robot).
const HIT_RADIUS: Real = 0.01;

/// Lidar hits seen during a drive, the latest one a [`HIT_CELL`] cell, where it was measured.
#[derive(Default)]
struct SeenHits {
    cells: std::collections::BTreeMap<(i64, i64), Point>,
}

impl SeenHits {
    /// Adds the hits of `env`'s latest scan (beams that ended before the maximum range).
    fn add_scan(&mut self, env: &NavEnv) {
        let pose = env.pose();
        for hit in env.lidar().hits(&pose, env.scan()) {
            self.cells.insert(((hit.x / HIT_CELL).floor() as i64, (hit.y / HIT_CELL).floor() as i64), hit);
        }
    }

    /// `known` with a small disc at every remembered hit farther than `keep_clear` from `at`,
    /// so the robot's own place stays free for the planner. Hits on the known map's own
    /// obstacles (within [`HIT_CELL`] of them) add nothing and are left out.
    fn map_with_hits(&self, known: &World, at: &Point, keep_clear: Real) -> Result<World> {
        let discs: Vec<Obstacle> = self
            .cells
            .values()
            .filter(|c| (*c - at).norm() > keep_clear + HIT_RADIUS && known.contains(c) && known.is_free(c, HIT_CELL))
            .map(|c| Obstacle::Circle { center: [c.x, c.y], radius: HIT_RADIUS })
            .collect();
        known.with_extra_obstacles(&discs).map_err(|e| crate::error::Error::internal(format!("seen obstacles: {e}")))
    }
}

/// Drives from `start` through `waypoints` (the last is the goal) with `policy`, which maps one
/// observation to one action in [-1, 1]^2, until the robot arrives within the goal tolerance,
/// collides in `env`'s world, or runs out of time.
///
/// `env` supplies the robot, the lidar and the world driven and sensed; its own step limit and
/// goal test are not used (the time limit and tolerance come from `limits`). `known` is the map
/// for line-of-sight checks. An empty `waypoints` means "stay at the start".
pub fn drive_waypoints<P>(
    env: &mut NavEnv,
    known: &World,
    waypoints: &[Point],
    start: Pose,
    cfg: &NavConfig,
    limits: &DriveLimits,
    policy: P,
) -> Result<WaypointDrive>
where
    P: FnMut(&[f32]) -> Result<[f32; 2]>,
{
    let mut controller = PolicyController::new(env.obs_dim(), policy);
    drive_waypoints_with(env, known, waypoints, start, cfg, limits, &mut controller)
}

/// The local controller a waypoint drive asks for each step's action: the learned policy
/// ([`drive_waypoints`]) or a classical one such as DWA ([`crate::drive::dwa::Dwa`]).
pub trait LocalController {
    /// The action in [-1, 1]^2 (mapped to a command by [`NavEnv::action_to_command`]) for
    /// `env`'s current state; `env.goal()` is the current waypoint, `known` the planners' map.
    fn act(&mut self, env: &NavEnv, known: &World) -> Result<[f32; 2]>;

    /// Whether the follower turns the robot in place itself while the waypoint is more than
    /// `drive.turn_in_place_deg` off the heading, instead of asking the controller (default
    /// true, for the policy; see [`DriveLimits::turn_in_place_deg`]).
    fn turns_in_place(&self) -> bool {
        true
    }
}

/// A policy (one observation to one action) as a local controller.
pub struct PolicyController<P> {
    obs: Vec<f32>,
    policy: P,
}

impl<P: FnMut(&[f32]) -> Result<[f32; 2]>> PolicyController<P> {
    /// The controller of `policy`, which reads observations of `obs_dim` values.
    pub fn new(obs_dim: usize, policy: P) -> Self {
        Self { obs: vec![0.0f32; obs_dim], policy }
    }
}

impl<P: FnMut(&[f32]) -> Result<[f32; 2]>> LocalController for PolicyController<P> {
    fn act(&mut self, env: &NavEnv, _known: &World) -> Result<[f32; 2]> {
        env.observe(&mut self.obs);
        (self.policy)(&self.obs)
    }
}

/// [`drive_waypoints`] with any local controller: the same switching, line-of-sight, goal and
/// time-limit rules, so `prm-ddpg` and `prm-dwa` differ only in what drives between waypoints.
pub fn drive_waypoints_with<C: LocalController + ?Sized>(
    env: &mut NavEnv,
    known: &World,
    waypoints: &[Point],
    start: Pose,
    cfg: &NavConfig,
    limits: &DriveLimits,
    controller: &mut C,
) -> Result<WaypointDrive> {
    drive_waypoints_replanning(env, known, waypoints, start, cfg, limits, controller, None)
}

/// [`drive_waypoints_with`] that, with `nav.replan` on and a `replanner`, plans a new route
/// when the robot is stuck (see [`NavConfig::replan`]). From the first replan on, the map the
/// follower checks line of sight on holds the lidar hits too.
#[allow(clippy::too_many_arguments)]
pub fn drive_waypoints_replanning<C: LocalController + ?Sized>(
    env: &mut NavEnv,
    known: &World,
    waypoints: &[Point],
    start: Pose,
    cfg: &NavConfig,
    limits: &DriveLimits,
    controller: &mut C,
    mut replanner: Option<Replanner>,
) -> Result<WaypointDrive> {
    let goal = waypoints.last().copied().unwrap_or(start.position());
    let mut wps: Vec<Point> = if waypoints.is_empty() { vec![goal] } else { waypoints.to_vec() };
    let radius = env.robot().radius();
    let dt = env.robot().config.dt;
    let replanning = cfg.replan && replanner.is_some();
    let patience = (cfg.replan_after_s / dt).ceil() as usize;
    let mut switches = Vec::new();
    let mut seen = SeenHits::default();
    let mut seen_map: Option<World> = None;
    let rule = cfg.waypoint_rule();
    let mut k = rule.select(known, radius, &wps, 0, &start.position(), |waypoint, reason| {
        switches.push(Switch { step: 0, waypoint, reason })
    });
    env.reset(start, wps[k]);
    let (mut turn_steps, mut replans) = (0, 0);
    // Whether the last step turned in place (`drive.turn_in_place_exit_deg` holds a turn).
    let mut turning = false;
    // Closest the robot came to its current waypoint, and the step it last came closer.
    let (mut closest, mut since) = ((wps[k] - start.position()).norm(), 0usize);
    let start_free = env.world().is_free(&start.position(), radius);
    let drive = run_loop(start, goal, start_free, dt, limits, |step, pose| {
        let here = pose.position();
        if replanning {
            seen.add_scan(env);
        }
        if replanning && replans < cfg.max_replans && step >= since + patience {
            since = step;
            replans += 1;
            let clear = replanner.as_ref().map_or(radius, |r| r.start_clearance);
            let map = seen.map_with_hits(known, &here, clear)?;
            if let Some(replanner) = replanner.as_mut()
                && let Some(route) = (replanner.plan)(&map, &here, &goal, replans)?.filter(|r| !r.is_empty())
            {
                wps = route;
                k = 0;
                env.set_goal(wps[k]);
                closest = (wps[k] - here).norm();
            }
            seen_map = Some(map);
        }
        let sight = seen_map.as_ref().unwrap_or(known);
        let next = rule
            .select(sight, radius, &wps, k, &here, |waypoint, reason| switches.push(Switch { step, waypoint, reason }));
        if next != k {
            k = next;
            env.set_goal(wps[k]);
            (closest, since) = ((wps[k] - here).norm(), step);
        }
        let d = (wps[k] - here).norm();
        if d < closest - cfg.replan_progress {
            (closest, since) = (d, step);
        }
        let to = wps[k] - here;
        let off = wrap_angle(to.y.atan2(to.x) - pose.theta);
        // Asked each step: a shield that hands over to DWA changes its answer mid-drive.
        turning = controller.turns_in_place() && limits.keeps_turning(off, turning);
        let action = if turning {
            // Zero speed (the action's -1) and the full turn rate toward the waypoint.
            turn_steps += 1;
            [-1.0, if off > 0.0 { 1.0 } else { -1.0 }]
        } else {
            controller.act(env, sight)?
        };
        let result = env.step(action);
        Ok(Stepped {
            pose: env.pose(),
            distance: env.state().prev_cmd.0 * dt,
            collided: result.outcome == Some(Outcome::Collided),
        })
    })?;
    Ok(WaypointDrive { drive, switches, turn_steps, replans })
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;

    /// The default drive limits.
    const LIMITS: DriveLimits = DriveLimits {
        goal_tolerance: 0.2,
        time_limit_s: 300.0,
        turn_in_place_deg: 90.0,
        turn_in_place_exit_deg: None,
        time_per_metre_s: 0.0,
    };
    use crate::env::{EnvConfig, RewardConfig};
    use crate::sim::lidar::{Lidar, LidarConfig};
    use crate::sim::robot::{DiffDrive, RobotConfig};
    use crate::sim::world::Obstacle;

    fn env_on(world: &World) -> NavEnv {
        env_sensing(world, LidarConfig::default())
    }

    fn env_sensing(world: &World, lidar: LidarConfig) -> NavEnv {
        NavEnv::new(
            Arc::new(world.clone()),
            DiffDrive::new(RobotConfig::default()),
            Lidar::new(lidar),
            EnvConfig { max_steps: 5, ..EnvConfig::default() },
            RewardConfig::default(),
            crate::rng::stream(0, "test", 0),
        )
        .unwrap()
    }

    /// A scripted policy: turn toward the goal, drive at full speed when roughly facing it.
    fn steer(obs: &[f32]) -> Result<[f32; 2]> {
        let angle = obs[obs.len() - 3];
        let w = (4.0 * angle).clamp(-1.0, 1.0);
        Ok([if angle.abs() < 0.1 { 1.0 } else { -1.0 }, w])
    }

    fn open() -> World {
        World::new("open", 10.0, 10.0, vec![]).unwrap()
    }

    #[test]
    fn switches_within_the_radius_without_line_of_sight() {
        let world = open();
        let cfg = NavConfig { line_of_sight: false, ..NavConfig::default() };
        let wps = [Point::new(4.0, 2.0), Point::new(4.0, 5.0), Point::new(7.0, 5.0)];
        let out =
            drive_waypoints(&mut env_on(&world), &world, &wps, Pose::new(1.0, 2.0, 0.0), &cfg, &LIMITS, steer).unwrap();
        assert_eq!(out.drive.outcome, Outcome::Arrived, "{:?}", out.drive.time_s);
        let taken: Vec<usize> = out.switches.iter().map(|s| s.waypoint).collect();
        assert_eq!(taken, vec![1, 2]);
        assert!(out.switches.iter().all(|s| s.reason == SwitchReason::Reached));
        // Each switch happened within the radius of the waypoint left behind, not closer than
        // a step short of it (the robot moves at most 3 cm a step).
        for s in &out.switches {
            let p = out.drive.trajectory[s.step].position();
            let d = (p - wps[s.waypoint - 1]).norm();
            assert!(d <= 0.5 && d > 0.5 - 0.031, "switch to {} at {d} m", s.waypoint);
        }
        // The robot turned the corner near (4, 2): it came within 0.5 m of it.
        assert!(out.drive.trajectory.iter().any(|p| (p.position() - wps[0]).norm() <= 0.5));
    }

    #[test]
    fn line_of_sight_skips_visible_waypoints_and_not_hidden_ones() {
        // A wall between the start and the last waypoint: the middle one can be skipped only
        // once it is visible, the last only from past the wall's end.
        let wall = Obstacle::Rect { min: [4.0, 3.0], max: [5.0, 10.0] };
        let world = World::new("wall", 10.0, 10.0, vec![wall]).unwrap();
        let wps = [Point::new(2.0, 5.0), Point::new(3.0, 1.5), Point::new(6.0, 1.5), Point::new(8.0, 6.0)];
        let start = Pose::new(1.0, 8.0, -std::f64::consts::FRAC_PI_2);
        let out =
            drive_waypoints(&mut env_on(&world), &world, &wps, start, &NavConfig::default(), &LIMITS, steer).unwrap();
        assert_eq!(out.drive.outcome, Outcome::Arrived);
        // From the start, (3, 1.5) is visible past (2, 5): skipped at step 0.
        assert_eq!(out.switches[0], Switch { step: 0, waypoint: 1, reason: SwitchReason::LineOfSight });
        // Every line-of-sight switch was made with the new waypoint really visible.
        for s in out.switches.iter().filter(|s| s.reason == SwitchReason::LineOfSight) {
            let p = out.drive.trajectory[s.step].position();
            // The robot's radius plus the default sight margin.
            assert!(world.segment_free(&p, &wps[s.waypoint], 0.4), "switch {s:?} from {p:?}");
        }
        // The goal behind the wall was never aimed at before the robot was below the wall.
        let to_goal = out.switches.iter().find(|s| s.waypoint == 3).unwrap();
        assert!(out.drive.trajectory[to_goal.step].position().y < 3.0);
        // Skipping made the drive shorter than visiting every waypoint.
        let cfg = NavConfig { line_of_sight: false, ..NavConfig::default() };
        let all = drive_waypoints(&mut env_on(&world), &world, &wps, start, &cfg, &LIMITS, steer).unwrap();
        assert_eq!(all.drive.outcome, Outcome::Arrived);
        assert!(out.drive.length < all.drive.length - 0.5, "{} vs {}", out.drive.length, all.drive.length);
    }

    /// [`steer`], standing still while the middle beam sees something within 0.45 m.
    fn careful(obs: &[f32]) -> Result<[f32; 2]> {
        let front = LidarConfig::default().max_range * (Real::from(obs[3]) + 1.0) / 2.0;
        if front < 0.45 {
            let angle = obs[obs.len() - 3];
            return Ok([-1.0, if angle.abs() < 0.05 { 0.0 } else { angle.signum() }]);
        }
        steer(obs)
    }

    #[test]
    fn a_stuck_follower_replans_around_what_its_lidar_saw() {
        // The map shows nothing; the world has a wall across the straight way from (1, 2) to
        // (9, 2), open above y = 7.
        let known = open();
        // A thin wall: what the lidar sees of its face is the whole of it.
        let wall = Obstacle::Rect { min: [5.0, 0.0], max: [5.05, 7.0] };
        let world = World::new("walled", 10.0, 10.0, vec![wall]).unwrap();
        let (start, goal) = (Pose::new(1.0, 2.0, 0.0), Point::new(9.0, 2.0));
        // The scripted controller only stops for what is straight ahead, so it follows the
        // waypoints one by one, closely, instead of cutting corners by line of sight.
        let cfg = NavConfig {
            replan: true,
            replan_after_s: 3.0,
            line_of_sight: false,
            switch_radius: 0.2,
            ..NavConfig::default()
        };
        let mut asked = Vec::new();
        let mut planner = |map: &World, from: &Point, to: &Point, n: usize| {
            asked.push(n);
            let plan = crate::planning::reference_path(map, 0.3, from, to, &Default::default())?;
            Ok(plan.path.map(|p| p.points))
        };
        let drive = |cfg: &NavConfig, replanner: Option<Replanner>| {
            let mut policy = PolicyController::new(env_on(&world).obs_dim(), careful);
            drive_waypoints_replanning(
                &mut env_on(&world),
                &known,
                &[goal],
                start,
                cfg,
                &LIMITS,
                &mut policy,
                replanner,
            )
            .unwrap()
        };
        let stuck = drive(&NavConfig { replan: false, ..cfg.clone() }, None);
        assert_eq!((stuck.drive.outcome, stuck.replans), (Outcome::TimedOut, 0));
        // Replanning asked for, but nobody to ask: the same drive.
        assert_eq!(drive(&cfg, None), stuck);
        let out = drive(&cfg, Some(Replanner { plan: &mut planner, start_clearance: 0.3 }));
        let ends: Vec<_> = out.drive.trajectory.iter().step_by(30).map(|p| (p.x, p.y)).collect();
        assert_eq!(out.drive.outcome, Outcome::Arrived, "after {} replans: {ends:.2?}", out.replans);
        assert!(out.replans >= 1 && out.replans <= cfg.max_replans);
        assert_eq!(asked, (1..=out.replans).collect::<Vec<_>>());
        assert!(out.drive.trajectory.iter().any(|p| p.y > 7.0), "went round the wall's open end");
        // Leaving out every hit within 0.7 m of a robot that stopped 0.45 m from the wall
        // opens a hole in the wall wider than the planner's disc: each new route runs through
        // it again, and the follower spends its replans at the wall.
        let mut blind_planner = |map: &World, from: &Point, to: &Point, _n: usize| {
            let plan = crate::planning::reference_path(map, 0.3, from, to, &Default::default())?;
            Ok(plan.path.map(|p| p.points))
        };
        let blind = drive(&cfg, Some(Replanner { plan: &mut blind_planner, start_clearance: 0.7 }));
        assert_eq!((blind.drive.outcome, blind.replans), (Outcome::TimedOut, cfg.max_replans));
        assert!(blind.drive.trajectory.iter().all(|p| p.y < 7.0));
    }

    #[test]
    fn seen_hits_join_the_map_where_they_were_measured_and_keep_a_gap_open() {
        // Two boxes the map does not show, 0.46 m apart: a 0.4 m robot fits between them
        // with 3 cm to spare on each side.
        let boxes = vec![
            Obstacle::Rect { min: [5.0, 2.0], max: [5.5, 4.77] },
            Obstacle::Rect { min: [5.0, 5.23], max: [5.5, 8.0] },
        ];
        let world = World::new("gap", 10.0, 10.0, boxes).unwrap();
        let lidar = LidarConfig { beams: 181, half_angle: std::f64::consts::FRAC_PI_2, ..LidarConfig::default() };
        let mut env = env_sensing(&world, lidar);
        let mut seen = SeenHits::default();
        for y in [4.0, 5.0, 6.0] {
            env.reset(Pose::new(3.5, y, 0.0), Point::new(9.0, 5.0));
            seen.add_scan(&env);
        }
        let map = seen.map_with_hits(&open(), &Point::new(3.5, 5.0), 0.3).unwrap();
        let discs = map.obstacles().len();
        assert!(discs > 20, "{discs} hits kept");
        // Every disc is centred on a surface the lidar hit.
        for o in map.obstacles() {
            let Obstacle::Circle { center, radius } = o else { panic!("{o:?}") };
            assert_eq!(*radius, HIT_RADIUS);
            let c = Point::new(center[0], center[1]);
            assert!(world.clearance(&c) < 1e-6, "disc at {c:?} off every surface");
        }
        // The seen map keeps the gap open for the robot's disc, and closes the box faces.
        assert!(map.is_free(&Point::new(5.0, 5.0), 0.21) && map.is_free(&Point::new(5.25, 5.0), 0.21));
        assert!(!map.segment_free(&Point::new(4.0, 3.0), &Point::new(6.0, 3.0), 0.2));
    }

    #[test]
    fn time_limit_ends_the_drive() {
        let world = open();
        let cfg = NavConfig::default();
        let lim = DriveLimits { time_limit_s: 2.0, ..DriveLimits::default() };
        let wps = [Point::new(8.0, 8.0)];
        let out =
            drive_waypoints(&mut env_on(&world), &world, &wps, Pose::new(1.0, 1.0, 0.0), &cfg, &lim, steer).unwrap();
        assert_eq!(out.drive.outcome, Outcome::TimedOut);
        assert_eq!(out.drive.trajectory.len(), 21);
        assert!((out.drive.time_s - 2.0).abs() < 1e-9);
        // The environment's own 5-step limit did not cut the drive short.
        assert!(out.drive.length > 0.1);
    }

    #[test]
    fn a_waypoint_behind_is_turned_to_in_place_without_the_policy() {
        let world = open();
        let wps = [Point::new(2.0, 5.0)];
        // The steering policy, which must never be asked while the goal is behind.
        let mut asked = 0;
        let watched = |obs: &[f32]| {
            asked += 1;
            assert!(obs[obs.len() - 3].abs() <= 0.5 + 1e-6, "asked with the goal behind: {obs:?}");
            steer(obs)
        };
        let start = Pose::new(5.0, 5.0, 0.0);
        let out =
            drive_waypoints(&mut env_on(&world), &world, &wps, start, &NavConfig::default(), &LIMITS, watched).unwrap();
        assert_eq!(out.drive.outcome, Outcome::Arrived);
        // From facing away (180 degrees off) to 90 degrees off at 1 rad/s, 0.1 s a step; then
        // the policy turns the rest of the way itself.
        let expected = ((180.0f64 - 90.0).to_radians() / 0.1).ceil() as usize;
        assert!(out.turn_steps.abs_diff(expected) <= 1, "{} vs {expected}", out.turn_steps);
        assert!(asked > 0);
        // Turning in place does not move the robot.
        let p = out.drive.trajectory[out.turn_steps].position();
        assert!((p - Point::new(5.0, 5.0)).norm() < 1e-9);
        // Disabled at 180 degrees: the policy is asked from the first step.
        let cfg = NavConfig::default();
        let lim = DriveLimits { turn_in_place_deg: 180.0, time_limit_s: 1.0, ..DriveLimits::default() };
        let out = drive_waypoints(&mut env_on(&world), &world, &wps, Pose::new(5.0, 5.0, 0.0), &cfg, &lim, |_| {
            Ok([1.0, 0.0])
        })
        .unwrap();
        assert_eq!(out.turn_steps, 0);
        assert!(out.drive.length > 0.2);
    }

    #[test]
    fn a_held_turn_ends_the_standoff_with_a_policy_that_turns_back() {
        // A reluctant policy: it drives at a waypoint within 60 degrees and otherwise stands
        // and turns away from it, as a careful policy in front of a wall does. At 90 degrees
        // the follower turns it one step and it turns back the next, and it never leaves.
        let reluctant = |obs: &[f32]| {
            let angle = obs[obs.len() - 3];
            if angle.abs() < 1.0 / 3.0 { steer(obs) } else { Ok([-1.0, -angle.signum()]) }
        };
        let world = open();
        let wps = [Point::new(2.0, 5.0)];
        let start = Pose::new(5.0, 5.0, 0.0);
        let cfg = NavConfig::default();
        let lim = DriveLimits { time_limit_s: 30.0, ..DriveLimits::default() };
        let out = drive_waypoints(&mut env_on(&world), &world, &wps, start, &cfg, &lim, reluctant).unwrap();
        assert_eq!(out.drive.outcome, Outcome::TimedOut);
        assert!(out.drive.length < 1e-9, "{}", out.drive.length);
        // Held until 45 degrees off, the turn hands the policy a waypoint it drives to.
        let held = DriveLimits { turn_in_place_exit_deg: Some(45.0), ..lim };
        let out = drive_waypoints(&mut env_on(&world), &world, &wps, start, &cfg, &held, reluctant).unwrap();
        assert_eq!(out.drive.outcome, Outcome::Arrived);
        // One turn from 180 to 45 degrees off at 1 rad/s, 0.1 s a step.
        let expected = ((180.0f64 - 45.0).to_radians() / 0.1).ceil() as usize;
        assert!(out.turn_steps.abs_diff(expected) <= 1, "{} vs {expected}", out.turn_steps);
    }

    #[test]
    fn collision_in_the_driven_world_ends_the_drive() {
        // The known map is empty; the driven world has a box on the way.
        let known = open();
        let actual = World::new("box", 10.0, 10.0, vec![Obstacle::Rect { min: [4.0, 0.0], max: [5.0, 10.0] }]).unwrap();
        let wps = [Point::new(8.0, 5.0)];
        let out = drive_waypoints(
            &mut env_on(&actual),
            &known,
            &wps,
            Pose::new(1.0, 5.0, 0.0),
            &NavConfig::default(),
            &LIMITS,
            steer,
        )
        .unwrap();
        assert_eq!(out.drive.outcome, Outcome::Collided);
        let last = out.drive.trajectory.last().unwrap().position();
        assert!((3.6..=4.0).contains(&last.x), "{last:?}");
        assert!(out.drive.trajectory[0].theta.abs() < 1e-12);
    }
}
