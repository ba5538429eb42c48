//! The Dynamic Window Approach (Fox, Burgard and Thrun 1997), the local planner ROS users know
//! from move_base's `dwa_local_planner` and Nav2's DWB: every control period,
//!
//! 1. **sense**: turn the lidar's hits into points in the map frame and remember them for
//!    `memory_s` seconds (a costmap's obstacle layer with decay); optionally add the known map
//!    as a static layer;
//! 2. **window**: sample commands `(v, w)` the robot can reach within one control period under
//!    the acceleration limits `acc_v`, `acc_w` (and within `v_max`, `w_max`);
//! 3. **simulate** each for `horizon_s` at constant `(v, w)` with the robot's exact arc
//!    kinematics, and drop those whose disc would come within `inflation` of a remembered
//!    point;
//! 4. **score** the rest (lower is better): progress toward the target along a local
//!    wavefront that goes around sensed points (DWB's GoalDist), heading at the end,
//!    distance from the global path, clearance and speed, and drive the best;
//! 5. **recover**: when the robot has stayed within `stuck_distance` of one point for
//!    `stuck_window_s`, rotate in place toward the more open side, then drive for clearance
//!    alone for a while (move_base's rotate recovery; the robot cannot back up: its speed is
//!    never negative).
//!
//! The target is either the follower's current waypoint ([`crate::drive::follower`], for `prm-dwa`) or,
//! given a global route ([`Dwa::with_route`], for `dwa` on the shortest path), a carrot
//! `lookahead` metres ahead of the robot's progress along it, as DWB's local goal.
//!
//! What it senses: by default exactly the policy's lidar reading (the environment's scan, its
//! beams and noise), so the comparison with the learned policy is like for like; `beams > 0`
//! gives it its own lidar (for example 360 beams over 360 degrees) casting in the driven world.
//! `map_layer = true` also reads the known map (the planners' map, without unseen obstacles)
//! by ray casts around the robot, as a costmap's static layer. Off by default: the policy does
//! not read the map either.
//!
//! Everything is deterministic: no random numbers, and remembered points live in an ordered
//! map, so the same inputs give the same commands.

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};

use serde::{Deserialize, Serialize};

use crate::drive::follower::LocalController;
use crate::env::NavEnv;
use crate::error::{Error, FieldError, Result};
use crate::sim::geometry::{CONTACT_TOLERANCE, Point, Real};
use crate::sim::lidar::{Lidar, LidarConfig};
use crate::sim::robot::{DiffDrive, Pose, integrate, wrap_angle};
use crate::sim::world::World;
use crate::validate::{self, Validate};

/// Seconds of rounding allowed when forgetting hits: a hit exactly `memory_s` old is kept.
const MEMORY_TIME_TOLERANCE: Real = 1e-9;
/// Largest number of remembered points; beyond it the oldest are dropped first. 360 beams for
/// 15 s at 10 Hz would be 54,000 points, but the memory is a grid of `memory_cell` cells, so
/// this bounds only pathological configs (a 0.005 m cell on a large map).
const MAX_MEMORY_POINTS: usize = 200_000;
/// Slack on the admissibility test of a robot that is already closer than the inflation to a
/// point: a trajectory may not bring it closer than now by more than this, metres.
const NO_CLOSER_SLACK: Real = 1e-6;
/// Cell of the local goal-distance field, metres: a tenth of the robot's diameter-scale gaps.
const FIELD_CELL: Real = 0.1;
/// Extra half-width of the field's square beyond the carrot's distance, metres: room to go
/// around an obstacle between the robot and the carrot.
const FIELD_MARGIN: Real = 1.5;
/// Cost factor of crossing a cell within the inflated radius of a sensed point: high enough
/// that the field goes around what was seen, finite so a carrot inside it still has a field.
const BLOCKED_CELL_FACTOR: Real = 20.0;
/// Scale of field distances when stored as integers for the priority queue (micrometres).
const FIELD_FIXED_POINT: Real = 1e6;

/// `[dwa]`: the Dynamic Window Approach's sensing, window, simulation, scoring and recovery.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DwaConfig {
    /// Beams of DWA's own lidar (0, the default: use the policy's lidar reading as it is, the
    /// like-for-like comparison). With beams > 0 it casts its own scan in the driven world,
    /// spread evenly over `fov_deg`, with the policy lidar's range limits. Range 0 to 1,024.
    pub beams: usize,
    /// Field of view of its own lidar, degrees (default 360; used only when `beams > 0`).
    /// Range 1 to 360.
    pub fov_deg: Real,
    /// Also read the known map as a static layer (default false: the policy does not read it).
    pub map_layer: bool,
    /// Rays cast over 360 degrees into the known map each step for the static layer (default
    /// 180, 2 degrees apart: 3.5 cm between hits at 1 m). Range 8 to 4,096.
    pub map_rays: usize,
    /// How long each sampled command is simulated, seconds (default 2: 0.6 m at 0.3 m/s, as
    /// DWB's `sim_time` 1.5 to 3 s). Range 0.2 to 10.
    pub horizon_s: Real,
    /// Simulation step along a trajectory, seconds (default 0.1, the control period: 3 cm at
    /// 0.3 m/s, covered by the inflation). Range 0.01 to 1.
    pub sim_step_s: Real,
    /// Forward speeds sampled in the window (default 6). Range 2 to 64.
    pub v_samples: usize,
    /// Turn rates sampled in the window (default 21, odd so straight ahead is one). Range 3
    /// to 256.
    pub w_samples: usize,
    /// Linear acceleration limit of the window, m/s^2 (default 1: full speed from rest in
    /// 0.3 s, 3 cm of braking). The simulated robot itself has none; the window is DWA's
    /// own. Range 0.01 to 1,000.
    pub acc_v: Real,
    /// Angular acceleration limit of the window, rad/s^2 (default 3.2, ROS's `acc_lim_theta`).
    /// Range 0.01 to 1,000.
    pub acc_w: Real,
    /// A trajectory is dropped when the robot's disc comes closer than this to a sensed point,
    /// metres (default 0.02, tuned on validation scenarios: 0.05 and 0.03 left the robot stuck
    /// before gaps it fits through, without fewer collisions). Range 0 to 1.
    pub inflation: Real,
    /// Beyond the inflation, clearance up to this much more still costs (linearly less),
    /// metres (default 0.3). Range 0.001 to 10.
    pub clearance_range: Real,
    /// Weight of progress toward the target: the change of the goal field's distance (a
    /// wavefront around sensed points on a 0.1 m grid) at the trajectory's closest approach,
    /// per `v_max * horizon_s` (default 1). Range 0 to 1,000.
    pub goal_weight: Real,
    /// Weight of the angle between the end heading and the target's direction, per pi
    /// (default 0.3, Fox et al.'s heading term). Range 0 to 1,000.
    pub heading_weight: Real,
    /// Weight of the end pose's distance from the global route, per `v_max * horizon_s`
    /// (default 0.3; only with a route, as DWB's PathDist). Range 0 to 1,000.
    pub path_weight: Real,
    /// Weight of the clearance cost, from 1 at the inflation to 0 at `clearance_range`
    /// beyond it (default 0.4). Range 0 to 1,000.
    pub clearance_weight: Real,
    /// Weight of `1 - v / v_max` (default 0.2, Fox et al.'s velocity term). Range 0 to 1,000.
    pub speed_weight: Real,
    /// Distance of the carrot ahead of the robot's progress along the route, metres (default
    /// 1). Range 0.05 to 100.
    pub lookahead: Real,
    /// How long a lidar hit is remembered, seconds (default 15; 0 keeps only the current
    /// scan). Range 0 to 3,600.
    pub memory_s: Real,
    /// Cell of the memory grid: one point (the latest hit) is kept per cell, metres (default
    /// 0.03). Range 0.005 to 1.
    pub memory_cell: Real,
    /// Seconds within `stuck_distance` of one point that count as stuck (default 6; 0 turns
    /// recovery off). Range 0 to 3,600.
    pub stuck_window_s: Real,
    /// Radius of "not moving", metres (default 0.15). Range 0.001 to 10.
    pub stuck_distance: Real,
    /// Recovery first turns in place toward the more open side for this long, seconds
    /// (default 2). Range 0 to 600.
    pub escape_turn_s: Real,
    /// Then drives scoring clearance and speed only, for this long, seconds (default 3).
    /// Range 0 to 600.
    pub escape_drive_s: Real,
}

impl Default for DwaConfig {
    fn default() -> Self {
        Self {
            beams: 0,
            fov_deg: 360.0,
            map_layer: false,
            map_rays: 180,
            horizon_s: 2.0,
            sim_step_s: 0.1,
            v_samples: 6,
            w_samples: 21,
            acc_v: 1.0,
            acc_w: 3.2,
            inflation: 0.02,
            clearance_range: 0.3,
            goal_weight: 1.0,
            heading_weight: 0.3,
            path_weight: 0.3,
            clearance_weight: 0.4,
            speed_weight: 0.2,
            lookahead: 1.0,
            memory_s: 15.0,
            memory_cell: 0.03,
            stuck_window_s: 6.0,
            stuck_distance: 0.15,
            escape_turn_s: 2.0,
            escape_drive_s: 3.0,
        }
    }
}

impl Validate for DwaConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::count_in_range("dwa.beams", self.beams, 0, crate::sim::lidar::MAX_BEAMS)?;
        validate::in_range("dwa.fov_deg", self.fov_deg, 1.0, 360.0)?;
        validate::count_in_range("dwa.map_rays", self.map_rays, 8, 4096)?;
        validate::in_range("dwa.horizon_s", self.horizon_s, 0.2, 10.0)?;
        validate::in_range("dwa.sim_step_s", self.sim_step_s, 0.01, 1.0)?;
        if self.sim_step_s > self.horizon_s {
            return Err(FieldError::new(
                "dwa.sim_step_s",
                self.sim_step_s,
                format!("must be at most dwa.horizon_s ({})", self.horizon_s),
            ));
        }
        validate::count_in_range("dwa.v_samples", self.v_samples, 2, 64)?;
        validate::count_in_range("dwa.w_samples", self.w_samples, 3, 256)?;
        validate::in_range("dwa.acc_v", self.acc_v, 0.01, 1000.0)?;
        validate::in_range("dwa.acc_w", self.acc_w, 0.01, 1000.0)?;
        validate::in_range("dwa.inflation", self.inflation, 0.0, 1.0)?;
        validate::in_range("dwa.clearance_range", self.clearance_range, 1e-3, 10.0)?;
        for (key, w) in [
            ("dwa.goal_weight", self.goal_weight),
            ("dwa.heading_weight", self.heading_weight),
            ("dwa.path_weight", self.path_weight),
            ("dwa.clearance_weight", self.clearance_weight),
            ("dwa.speed_weight", self.speed_weight),
        ] {
            validate::in_range(key, w, 0.0, 1000.0)?;
        }
        validate::in_range("dwa.lookahead", self.lookahead, 0.05, 100.0)?;
        validate::in_range("dwa.memory_s", self.memory_s, 0.0, 3600.0)?;
        validate::in_range("dwa.memory_cell", self.memory_cell, 0.005, 1.0)?;
        validate::in_range("dwa.stuck_window_s", self.stuck_window_s, 0.0, 3600.0)?;
        validate::in_range("dwa.stuck_distance", self.stuck_distance, 1e-3, 10.0)?;
        validate::in_range("dwa.escape_turn_s", self.escape_turn_s, 0.0, 600.0)?;
        validate::in_range("dwa.escape_drive_s", self.escape_drive_s, 0.0, 600.0)?;
        Ok(())
    }
}

impl DwaConfig {
    /// The lidar DWA reads: its own (`beams > 0`) or the policy's, `policy`.
    fn lidar(&self, policy: &LidarConfig) -> Lidar {
        if self.beams == 0 {
            return Lidar::new(policy.clone());
        }
        // Beams spread evenly; over a full circle the last beam stops one step short of the
        // first, so no direction is read twice.
        let fov = self.fov_deg.to_radians();
        let closed = self.fov_deg >= 360.0;
        let half_angle = if closed || self.beams == 1 {
            0.5 * fov * (self.beams as Real - 1.0).max(0.0) / self.beams as Real
        } else {
            0.5 * fov
        };
        Lidar::new(LidarConfig { beams: self.beams, half_angle, noise_std: 0.0, ..policy.clone() })
    }
}

/// What one control step of DWA reads.
#[derive(Debug, Clone, Copy)]
pub struct Sensed<'a> {
    /// The robot's pose, map frame.
    pub pose: Pose,
    /// The command executed in the last period `(v, w)`, m/s and rad/s: the window's centre.
    pub velocity: (Real, Real),
    /// Time since the drive began, seconds (the memory's clock).
    pub time_s: Real,
    /// Lidar ranges, metres, one per beam of the lidar DWA was built with.
    pub ranges: &'a [Real],
    /// The known map, read as a static layer when `map_layer` is on.
    pub known: Option<&'a World>,
    /// Where to go: the current waypoint (ignored when following a route).
    pub target: Point,
}

/// What DWA decided in one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// Forward speed, m/s.
    pub v: Real,
    /// Turn rate, rad/s.
    pub w: Real,
    /// How it was chosen.
    pub mode: Mode,
}

/// How a command was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The best-scoring admissible sample.
    Scored,
    /// No sample was admissible: braking while turning toward the target.
    Blocked,
    /// Stuck recovery, turning in place.
    EscapeTurn,
    /// Stuck recovery, driving for clearance only.
    EscapeDrive,
}

/// A global route with the robot's progress along it.
#[derive(Debug, Clone)]
struct Route {
    pts: Vec<Point>,
    /// Arc length at each vertex.
    cum: Vec<Real>,
    /// The robot's progress, metres along the route; only moves forward.
    s: Real,
}

impl Route {
    fn new(points: &[Point]) -> Option<Self> {
        let pts = points.to_vec();
        if pts.is_empty() {
            return None;
        }
        let mut cum = vec![0.0];
        for w in pts.windows(2) {
            cum.push(cum.last().copied().unwrap_or(0.0) + (w[1] - w[0]).norm());
        }
        Some(Self { pts, cum, s: 0.0 })
    }

    fn total(&self) -> Real {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// The point at arc length `s`, clamped to the route.
    fn at(&self, s: Real) -> Point {
        let s = s.clamp(0.0, self.total());
        let k = self.cum.partition_point(|&c| c <= s).clamp(1, self.pts.len().max(2) - 1);
        if self.pts.len() < 2 {
            return self.pts[0];
        }
        let (a, b) = (self.pts[k - 1], self.pts[k]);
        let len = self.cum[k] - self.cum[k - 1];
        if len <= 0.0 { b } else { a + (b - a) * ((s - self.cum[k - 1]) / len) }
    }

    /// The nearest point of the route to `p` among arc lengths in `[from, to]`: (arc length,
    /// distance).
    fn nearest(&self, p: &Point, from: Real, to: Real) -> (Real, Real) {
        if self.pts.len() < 2 {
            return (0.0, (self.pts[0] - p).norm());
        }
        let (mut best_s, mut best_d) = (from, (self.at(from) - p).norm());
        for k in 1..self.pts.len() {
            if self.cum[k] < from {
                continue;
            }
            if self.cum[k - 1] > to {
                break;
            }
            let (a, b) = (self.pts[k - 1], self.pts[k]);
            let ab = b - a;
            let len2 = ab.norm_squared();
            let t = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let s = (self.cum[k - 1] + t * (self.cum[k] - self.cum[k - 1])).clamp(from, to);
            let d = (self.at(s) - p).norm();
            if d < best_d {
                (best_s, best_d) = (s, d);
            }
        }
        (best_s, best_d)
    }
}

/// Distances to the carrot over a square grid around the robot that go around sensed points,
/// as DWB's GoalDist critic reads a wavefront on the local costmap: straight-line progress
/// toward a carrot behind an obstacle is a local minimum; this field's is not.
#[derive(Debug, Clone)]
struct GoalField {
    origin: Point,
    n: usize,
    dist: Vec<Real>,
}

impl GoalField {
    fn new(here: &Point, target: &Point, points: &[Point], clearance: Real) -> Self {
        let half = (target - here).norm() + FIELD_MARGIN;
        let n = ((2.0 * half / FIELD_CELL).ceil() as usize).max(2);
        let origin = Point::new(here.x - half, here.y - half);
        let mut blocked = vec![false; n * n];
        let reach = (clearance / FIELD_CELL).ceil() as i64;
        let c2 = clearance * clearance;
        for p in points {
            let (ci, cj) = (((p.x - origin.x) / FIELD_CELL) as i64, ((p.y - origin.y) / FIELD_CELL) as i64);
            for j in cj - reach..=cj + reach {
                for i in ci - reach..=ci + reach {
                    if i < 0 || j < 0 || i >= n as i64 || j >= n as i64 {
                        continue;
                    }
                    let centre = Point::new(
                        origin.x + (i as Real + 0.5) * FIELD_CELL,
                        origin.y + (j as Real + 0.5) * FIELD_CELL,
                    );
                    if (centre - p).norm_squared() <= c2 {
                        blocked[j as usize * n + i as usize] = true;
                    }
                }
            }
        }
        let mut field = Self { origin, n, dist: vec![Real::INFINITY; n * n] };
        let (ti, tj) = field.cell(target);
        let mut heap = BinaryHeap::new();
        let start = tj * n + ti;
        field.dist[start] = 0.0;
        heap.push(Reverse((0u64, start)));
        let diag = std::f64::consts::SQRT_2 * FIELD_CELL;
        while let Some(Reverse((d, k))) = heap.pop() {
            let d = d as Real / FIELD_FIXED_POINT;
            if d > field.dist[k] {
                continue;
            }
            let (i, j) = ((k % n) as i64, (k / n) as i64);
            for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                let (a, b) = (i + di, j + dj);
                if a < 0 || b < 0 || a >= n as i64 || b >= n as i64 {
                    continue;
                }
                let m = b as usize * n + a as usize;
                let step = if di != 0 && dj != 0 { diag } else { FIELD_CELL };
                let factor = if blocked[m] { BLOCKED_CELL_FACTOR } else { 1.0 };
                let nd = d + step * factor;
                if nd < field.dist[m] {
                    field.dist[m] = nd;
                    heap.push(Reverse(((nd * FIELD_FIXED_POINT) as u64, m)));
                }
            }
        }
        field
    }

    fn cell(&self, p: &Point) -> (usize, usize) {
        let f = |v: Real| ((v / FIELD_CELL).floor().max(0.0) as usize).min(self.n - 1);
        (f(p.x - self.origin.x), f(p.y - self.origin.y))
    }

    /// Field distance at `p` (the nearest cell's; the square's edge outside it).
    fn at(&self, p: &Point) -> Real {
        let (i, j) = self.cell(p);
        self.dist[j * self.n + i]
    }
}

/// One remembered lidar hit.
#[derive(Debug, Clone, Copy)]
struct Hit {
    at: Point,
    time_s: Real,
}

/// Stuck detection and recovery state.
#[derive(Debug, Clone, Copy)]
struct Recovery {
    /// Where the robot was when it last moved `stuck_distance` away, and when.
    anchor: Point,
    anchor_time_s: Real,
    /// Recovery turns in place until this time, then drives for clearance until `drive_until`.
    turn_until: Real,
    drive_until: Real,
    /// +1 to turn left, -1 right.
    turn_dir: Real,
}

/// A DWA controller for one drive (it remembers what it saw: build a new one per drive).
#[derive(Debug, Clone)]
pub struct Dwa {
    cfg: DwaConfig,
    robot: DiffDrive,
    lidar: Lidar,
    /// Whether the scan comes from the environment (the policy's lidar) or is cast here.
    own_scan: bool,
    route: Option<Route>,
    /// Remembered hits, one per memory cell, keyed by cell.
    memory: BTreeMap<(i64, i64), Hit>,
    recovery: Option<Recovery>,
    /// Scratch: this step's obstacle points near the robot.
    local: Vec<Point>,
    /// Scratch: remembered points within the goal field's square.
    wide: Vec<Point>,
    /// Scratch: this step's scan when DWA casts its own.
    ranges: Vec<Real>,
    /// Recoveries started so far.
    escapes: usize,
    /// How the last step's command was chosen.
    last_mode: Option<Mode>,
}

impl Dwa {
    /// A controller for `robot`, reading the policy's lidar `policy_lidar` (or its own, see
    /// [`DwaConfig::beams`]). `cfg` must be valid ([`Validate`]).
    pub fn new(cfg: &DwaConfig, robot: &DiffDrive, policy_lidar: &LidarConfig) -> Self {
        let lidar = cfg.lidar(policy_lidar);
        Self {
            cfg: cfg.clone(),
            robot: robot.clone(),
            own_scan: cfg.beams > 0,
            ranges: vec![0.0; lidar.beams()],
            lidar,
            route: None,
            memory: BTreeMap::new(),
            recovery: None,
            local: Vec::new(),
            wide: Vec::new(),
            escapes: 0,
            last_mode: None,
        }
    }

    /// The same controller following `route` (a global path, start to goal) with a carrot
    /// `lookahead` ahead of its progress, instead of the follower's waypoint. An empty route is
    /// ignored.
    pub fn with_route(mut self, route: &[Point]) -> Self {
        self.route = Route::new(route);
        self
    }

    /// The lidar it reads: the beams `Sensed::ranges` must match.
    pub fn lidar(&self) -> &Lidar {
        &self.lidar
    }

    /// Points remembered now.
    pub fn remembered(&self) -> usize {
        self.memory.len()
    }

    /// Stuck recoveries started so far.
    pub fn escapes(&self) -> usize {
        self.escapes
    }

    /// Whether the last step's command came from a stuck recovery (turning in place or
    /// driving for clearance).
    pub fn recovering(&self) -> bool {
        matches!(self.last_mode, Some(Mode::EscapeTurn | Mode::EscapeDrive))
    }

    /// One control step: remember the scan, pick the command.
    ///
    /// Fails only when `sensed.ranges` does not have one range per beam of [`Dwa::lidar`].
    pub fn step(&mut self, sensed: &Sensed) -> Result<Decision> {
        if sensed.ranges.len() != self.lidar.beams() {
            return Err(Error::Usage(format!(
                "DWA reads a lidar of {} beams but got {} ranges: set dwa.beams to 0 to read the policy's lidar",
                self.lidar.beams(),
                sensed.ranges.len()
            )));
        }
        let pose = sensed.pose;
        let here = pose.position();
        self.sense(sensed);
        self.gather_wide(&here, sensed.target);
        let target = match &mut self.route {
            Some(route) => {
                let window = 2.0 * self.cfg.lookahead;
                let (s, _) = route.nearest(&here, route.s, route.s + window);
                route.s = s;
                route.at(s + self.cfg.lookahead)
            }
            None => sensed.target,
        };
        let decision = match self.recover(&here, sensed) {
            Some(d) => d,
            None => {
                let escaping = self.recovery.is_some_and(|r| sensed.time_s < r.drive_until);
                self.choose(&pose, sensed.velocity, &target, escaping)
            }
        };
        self.last_mode = Some(decision.mode);
        Ok(decision)
    }

    /// Remembers `sensed`'s scan and gathers the points near the robot that
    /// [`Dwa::admissible`] checks, without choosing a command: what a safety filter that only
    /// vetoes needs (training's, [`crate::train`]). `sensed.ranges` must match [`Dwa::lidar`].
    pub fn sense(&mut self, sensed: &Sensed) {
        self.remember(&sensed.pose, sensed.ranges, sensed.time_s);
        let reach = self.reach();
        self.gather(&sensed.pose.position(), reach, sensed.known);
    }

    /// Forgets every remembered hit, so the next [`Dwa::sense`] or [`Dwa::step`] sees only
    /// its own scan.
    pub fn forget(&mut self) {
        self.memory.clear();
    }

    /// Whether the command `(v, w)`, held for `horizon_s` from `pose`, keeps the disc at least
    /// `inflation` from every point gathered at the last [`Dwa::step`] (or, when it is closer
    /// already, no closer than now), checked every `sim_step_s` along the exact arc. What the
    /// policy's shield ([`crate::drive::shield`]) asks; `horizon_s` and `inflation` must stay
    /// within this controller's reach (`horizon_s` and `inflation + clearance_range`).
    pub fn admissible(&self, pose: &Pose, v: Real, w: Real, horizon_s: Real, inflation: Real) -> bool {
        let limit2 = self.keep_away2(&pose.position(), inflation);
        (1..=self.sim_steps(horizon_s)).all(|k| {
            let p = integrate(*pose, v, w, k as Real * self.cfg.sim_step_s).position();
            self.local.iter().all(|q| (q - p).norm_squared() >= limit2)
        })
    }

    /// Simulation steps of a trajectory held for `horizon_s` (at least one).
    fn sim_steps(&self, horizon_s: Real) -> usize {
        (horizon_s / self.cfg.sim_step_s).round().max(1.0) as usize
    }

    /// The squared distance every pose of a trajectory from `here` must keep from each gathered
    /// point: the disc plus `inflation`, or, for a robot already closer than that, no closer
    /// than now (it may keep its distance), and never less than the disc itself.
    fn keep_away2(&self, here: &Point, inflation: Real) -> Real {
        let radius = self.robot.radius();
        let now_d2 = self.local.iter().map(|p| (p - here).norm_squared()).fold(Real::INFINITY, Real::min);
        let limit = (radius + inflation).min(now_d2.sqrt() - NO_CLOSER_SLACK).max(radius + CONTACT_TOLERANCE);
        limit * limit
    }

    /// How far from the robot a point can matter this step: the farthest a trajectory
    /// reaches, plus the disc, the inflation and the clearance range.
    fn reach(&self) -> Real {
        self.robot.config.v_max * self.cfg.horizon_s
            + self.robot.radius()
            + self.cfg.inflation
            + self.cfg.clearance_range
    }

    /// Adds the scan's hits to the memory and forgets hits older than `memory_s`.
    fn remember(&mut self, pose: &Pose, ranges: &[Real], now: Real) {
        let cell = self.cfg.memory_cell;
        for at in self.lidar.hits(pose, ranges) {
            let key = ((at.x / cell).floor() as i64, (at.y / cell).floor() as i64);
            self.memory.insert(key, Hit { at, time_s: now });
        }
        let oldest = now - self.cfg.memory_s;
        self.memory.retain(|_, h| h.time_s >= oldest - MEMORY_TIME_TOLERANCE);
        if self.memory.len() > MAX_MEMORY_POINTS {
            let mut times: Vec<Real> = self.memory.values().map(|h| h.time_s).collect();
            times.sort_by(Real::total_cmp);
            let cut = times[self.memory.len() - MAX_MEMORY_POINTS];
            self.memory.retain(|_, h| h.time_s >= cut);
        }
    }

    /// Fills `wide` with the remembered points near enough to shape the goal field.
    fn gather_wide(&mut self, here: &Point, target: Point) {
        let target = match &self.route {
            Some(route) => route.at(route.s + self.cfg.lookahead),
            None => target,
        };
        let half = (target - here).norm() + FIELD_MARGIN;
        self.wide.clear();
        self.wide.extend(
            self.memory.values().map(|h| h.at).filter(|p| (p.x - here.x).abs() <= half && (p.y - here.y).abs() <= half),
        );
        // The static layer's hits are local; they shape the field near the robot.
        if self.cfg.map_layer {
            self.wide.extend(self.local.iter().copied());
        }
    }

    /// Fills `local` with the remembered points within `reach` of `here`, and the known map's
    /// ray hits when the static layer is on.
    fn gather(&mut self, here: &Point, reach: Real, known: Option<&World>) {
        self.local.clear();
        let reach2 = reach * reach;
        self.local.extend(self.memory.values().map(|h| h.at).filter(|p| (p - here).norm_squared() <= reach2));
        if let (true, Some(map)) = (self.cfg.map_layer, known) {
            let n = self.cfg.map_rays;
            for k in 0..n {
                let a = std::f64::consts::TAU * k as Real / n as Real;
                if let Some(r) = map.cast_ray(here, a, reach) {
                    let (s, c) = a.sin_cos();
                    self.local.push(Point::new(here.x + r * c, here.y + r * s));
                }
            }
        }
    }

    /// Stuck detection: returns the recovery's turn while one is turning.
    fn recover(&mut self, here: &Point, sensed: &Sensed) -> Option<Decision> {
        let now = sensed.time_s;
        let cfg = &self.cfg;
        let rec = self.recovery.get_or_insert(Recovery {
            anchor: *here,
            anchor_time_s: now,
            turn_until: Real::NEG_INFINITY,
            drive_until: Real::NEG_INFINITY,
            turn_dir: 1.0,
        });
        if (here - rec.anchor).norm() > cfg.stuck_distance {
            rec.anchor = *here;
            rec.anchor_time_s = now;
        }
        if cfg.stuck_window_s > 0.0 && now >= rec.drive_until && now - rec.anchor_time_s >= cfg.stuck_window_s {
            // Turn toward the side whose nearest point is farther away.
            let (mut left, mut right) = (Real::INFINITY, Real::INFINITY);
            let th = sensed.pose.theta;
            for p in &self.local {
                let d = p - here;
                let side = th.cos() * d.y - th.sin() * d.x;
                let dist = d.norm();
                if side >= 0.0 {
                    left = left.min(dist);
                } else {
                    right = right.min(dist);
                }
            }
            rec.turn_dir = if left >= right { 1.0 } else { -1.0 };
            rec.turn_until = now + cfg.escape_turn_s;
            rec.drive_until = rec.turn_until + cfg.escape_drive_s;
            rec.anchor = *here;
            rec.anchor_time_s = rec.drive_until;
            self.escapes += 1;
        }
        if now < rec.turn_until {
            let dw = cfg.acc_w * self.robot.config.dt;
            let (v0, w0) = sensed.velocity;
            let v = (v0 - cfg.acc_v * self.robot.config.dt).max(0.0);
            let w = (rec.turn_dir * self.robot.config.w_max).clamp(w0 - dw, w0 + dw);
            return Some(Decision { v, w, mode: Mode::EscapeTurn });
        }
        None
    }

    /// Samples the dynamic window, simulates, drops colliding samples and scores the rest.
    fn choose(&self, pose: &Pose, velocity: (Real, Real), target: &Point, escaping: bool) -> Decision {
        let cfg = &self.cfg;
        let rc = &self.robot.config;
        let here = pose.position();
        let (v0, w0) = self.robot.clamp(velocity.0, velocity.1);
        let (dv, dw) = (cfg.acc_v * rc.dt, cfg.acc_w * rc.dt);
        let (v_lo, v_hi) = ((v0 - dv).max(0.0), (v0 + dv).min(rc.v_max));
        let (w_lo, w_hi) = ((w0 - dw).max(-rc.w_max), (w0 + dw).min(rc.w_max));
        let steps = self.sim_steps(cfg.horizon_s);
        let radius = rc.radius;
        let limit2 = self.keep_away2(&here, cfg.inflation);
        let far2 = (radius + cfg.inflation + cfg.clearance_range).powi(2);
        let scale = (rc.v_max * cfg.horizon_s).max(CONTACT_TOLERANCE);
        let field = GoalField::new(&here, target, &self.wide, radius + cfg.inflation);
        let d_now = field.at(&here);
        let route_scored = self.route.is_some() && cfg.path_weight > 0.0 && !escaping;
        let mut best: Option<(Real, Real, Real)> = None;
        let mut poses: Vec<Pose> = Vec::with_capacity(steps);
        let mut near: Vec<Point> = Vec::with_capacity(self.local.len());
        for i in 0..cfg.v_samples {
            let v = v_lo + (v_hi - v_lo) * i as Real / (cfg.v_samples - 1) as Real;
            for j in 0..cfg.w_samples {
                let w = w_lo + (w_hi - w_lo) * j as Real / (cfg.w_samples - 1) as Real;
                let mut min_d2 = far2;
                let mut closest = d_now;
                let mut end = *pose;
                let mut ok = true;
                // The trajectory's poses, and the points near enough to its bounding box to
                // matter: a curved or slow trajectory needs far fewer than the reach circle.
                poses.clear();
                poses.extend((1..=steps).map(|k| integrate(*pose, v, w, k as Real * cfg.sim_step_s)));
                let (mut lo, mut hi) = (here, here);
                for q in &poses {
                    lo = Point::new(lo.x.min(q.x), lo.y.min(q.y));
                    hi = Point::new(hi.x.max(q.x), hi.y.max(q.y));
                }
                let far = far2.sqrt();
                near.clear();
                near.extend(
                    self.local
                        .iter()
                        .filter(|q| q.x >= lo.x - far && q.x <= hi.x + far && q.y >= lo.y - far && q.y <= hi.y + far),
                );
                for &pose_k in &poses {
                    end = pose_k;
                    let p = end.position();
                    for q in &near {
                        let d2 = (q - p).norm_squared();
                        if d2 < min_d2 {
                            min_d2 = d2;
                        }
                    }
                    if min_d2 < limit2 {
                        ok = false;
                        break;
                    }
                    closest = closest.min(field.at(&p));
                }
                if !ok {
                    continue;
                }
                let gap = min_d2.sqrt() - radius - cfg.inflation;
                let clearance = 1.0 - (gap / cfg.clearance_range).clamp(0.0, 1.0);
                let speed = 1.0 - v / rc.v_max;
                let cost = if escaping {
                    cfg.clearance_weight * clearance + cfg.speed_weight * speed
                } else {
                    let e = end.position();
                    let to = target - e;
                    let heading = if to.norm() > CONTACT_TOLERANCE {
                        wrap_angle(to.y.atan2(to.x) - end.theta).abs() / std::f64::consts::PI
                    } else {
                        0.0
                    };
                    let path = match (&self.route, route_scored) {
                        (Some(route), true) => {
                            let (_, d) = route.nearest(&e, route.s, route.s + 2.0 * cfg.lookahead + scale);
                            d / scale
                        }
                        _ => 0.0,
                    };
                    cfg.goal_weight * (closest - d_now) / scale
                        + cfg.heading_weight * heading
                        + cfg.path_weight * path
                        + cfg.clearance_weight * clearance
                        + cfg.speed_weight * speed
                };
                if best.is_none_or(|(c, _, _)| cost < c) {
                    best = Some((cost, v, w));
                }
            }
        }
        match best {
            Some((_, v, w)) => Decision { v, w, mode: if escaping { Mode::EscapeDrive } else { Mode::Scored } },
            None => {
                // Nothing admissible: brake as hard as the window allows, turning toward the
                // target (turning in place cannot bring the disc closer to anything).
                let to = target - here;
                let off = wrap_angle(to.y.atan2(to.x) - pose.theta);
                let w = (off.signum() * rc.w_max).clamp(w_lo, w_hi);
                Decision { v: v_lo, w, mode: Mode::Blocked }
            }
        }
    }
}

impl LocalController for Dwa {
    /// Reads the environment's pose, last command, step clock and (by default) its scan; aims
    /// at the environment's goal, the follower's current waypoint, unless a route was given.
    fn act(&mut self, env: &NavEnv, known: &World) -> Result<[f32; 2]> {
        let pose = env.pose();
        if self.own_scan {
            let mut ranges = std::mem::take(&mut self.ranges);
            self.lidar.scan_into(env.world(), &pose, &mut ranges);
            self.ranges = ranges;
        } else {
            self.ranges.clear();
            self.ranges.extend_from_slice(env.scan());
        }
        let ranges = std::mem::take(&mut self.ranges);
        let sensed = Sensed {
            pose,
            velocity: env.state().prev_cmd,
            time_s: env.steps() as Real * self.robot.config.dt,
            ranges: &ranges,
            known: Some(known),
            target: env.goal(),
        };
        let decision = self.step(&sensed);
        self.ranges = ranges;
        let d = decision?;
        Ok(self.robot.action_for(d.v, d.w))
    }

    /// DWA turns in place when its own scores say so; the follower's rule, a crutch for the
    /// policy's goal-angle flip behind the robot, does not apply.
    fn turns_in_place(&self) -> bool {
        false
    }
}
