//! Training episodes that follow a planned route (`scenario.route_share`).
//!
//! PRM-DDPG hands its policy one waypoint at a time ([`crate::drive::drive_waypoints`]): the
//! farthest waypoint of a PRM path that is in sight on the known map, or the next one once the
//! robot is within the switch radius of the current one. A route episode trains exactly that
//! task: its start and goal are drawn as for any episode, PRM plans a path between them on the
//! known map, and the policy's goal is the waypoint the follower's rule picks, moving on as the
//! robot drives, while the world it senses may hold obstacles the map does not show. The
//! episode ends at the route's last waypoint; the progress term measures progress to the
//! current waypoint, and a switch happens between steps, so it pays no jump in distance.
//!
//! [`WaypointRule`] is the one place the switching rule lives: the follower of `eval` and the
//! training episodes both call it, so the policy meets in training the waypoints it is given.

use std::sync::Arc;

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::planning::{PlannerConfig, PlannerKind, plan_once, plan_relaxing};
use crate::sim::geometry::{Point, Real};
use crate::sim::world::World;

/// Why a follower moved on to another waypoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SwitchReason {
    /// Within the switch radius of the current waypoint.
    Reached,
    /// A later waypoint is in clear line of sight.
    LineOfSight,
}

/// How a follower picks its waypoint (the switching keys of `[nav]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaypointRule {
    /// Move on when the robot's centre is this close to the current waypoint, m.
    pub switch_radius: Real,
    /// Also jump to the farthest later waypoint in clear line of sight on the known map.
    pub line_of_sight: bool,
    /// Free margin beyond the robot's radius a line-of-sight jump demands, m.
    pub sight_margin: Real,
    /// Never jump to a waypoint farther than this, m.
    pub max_skip_distance: Real,
}

impl WaypointRule {
    /// The waypoint to aim at from `pos`, starting at `current`, calling `switched` for each
    /// move with the new index and why.
    ///
    /// First moves on while the current waypoint is within the switch radius; then, with line
    /// of sight enabled, jumps to the farthest later waypoint that is visible on `known` for a
    /// disc of `radius` plus the sight margin and within the skip distance, so one call can cut
    /// several corners of a zig-zag roadmap path. The final waypoint is never left.
    pub fn select(
        &self,
        known: &World,
        radius: Real,
        waypoints: &[Point],
        current: usize,
        pos: &Point,
        mut switched: impl FnMut(usize, SwitchReason),
    ) -> usize {
        let mut k = current;
        while k + 1 < waypoints.len() && (waypoints[k] - pos).norm() <= self.switch_radius {
            k += 1;
            switched(k, SwitchReason::Reached);
        }
        if self.line_of_sight
            && let Some(j) = (k + 1..waypoints.len()).rev().find(|&j| {
                (waypoints[j] - pos).norm() <= self.max_skip_distance
                    && known.segment_free(pos, &waypoints[j], radius + self.sight_margin)
            })
        {
            k = j;
            switched(k, SwitchReason::LineOfSight);
        }
        k
    }
}

/// What route episodes need: how often they happen, the follower's rule, and the planners'
/// settings PRM plans with (the experiment's `[planner]`, as `eval` plans PRM-DDPG's routes).
#[derive(Debug, Clone, PartialEq)]
pub struct RouteTraining {
    /// Fraction of episodes that follow a route, in [0, 1].
    pub share: Real,
    /// The follower's switching rule.
    pub rule: WaypointRule,
    /// PRM's settings, margins included.
    pub planner: PlannerConfig,
}

impl RouteTraining {
    /// The waypoints from `start` to `goal` on `known` (the start left out, the goal last) that
    /// PRM plans for a robot of `radius` with the planners' margins as `eval` relaxes them, or
    /// `None` when it finds no path. Errors only where PRM cannot be set up on the map.
    pub fn plan<R: Rng + ?Sized>(
        &self,
        known: &World,
        radius: Real,
        start: &Point,
        goal: &Point,
        rng: &mut R,
    ) -> Result<Option<Vec<Point>>> {
        let planned = plan_relaxing(PlannerKind::Prm, &self.planner, radius, |r| {
            plan_once(PlannerKind::Prm, known, r, &self.planner, start, goal, rng)
        })?;
        Ok(planned.plan.path.map(|p| p.points.into_iter().skip(1).collect::<Vec<_>>()).filter(|w| !w.is_empty()))
    }
}

/// A route one environment of [`super::rollout_following`] follows: the known map the rule
/// looks on, the waypoints (the start left out, the goal last) and the one aimed at, so a
/// fixed evaluation case can be driven the way a route episode of training is.
#[derive(Debug, Clone)]
pub struct Following {
    rule: WaypointRule,
    known: Arc<World>,
    waypoints: Vec<Point>,
    current: usize,
}

impl Following {
    /// Follows `waypoints` on `known` by `rule` from the first waypoint; `None` when there is
    /// no waypoint (a case that runs point to point).
    pub fn new(rule: WaypointRule, known: Arc<World>, waypoints: Vec<Point>) -> Option<Self> {
        (!waypoints.is_empty()).then_some(Self { rule, known, waypoints, current: 0 })
    }

    /// Moves on to the waypoint the rule picks for a robot of `radius` at `pos`, and returns it.
    pub fn aim(&mut self, radius: Real, pos: &Point) -> Point {
        self.current = self.rule.select(&self.known, radius, &self.waypoints, self.current, pos, |_, _| ());
        self.waypoints[self.current]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::world::Obstacle;

    const RULE: WaypointRule =
        WaypointRule { switch_radius: 0.5, line_of_sight: true, sight_margin: 0.2, max_skip_distance: 8.0 };

    #[test]
    fn the_rule_moves_on_when_close_and_jumps_to_the_farthest_waypoint_in_sight() {
        // A wall between x = 4 and 5 up to y = 8; the route goes over its top.
        let wall = Obstacle::Rect { min: [4.0, 0.0], max: [5.0, 8.0] };
        let world = World::new("w", 10.0, 10.0, vec![wall]).unwrap();
        let wps = [Point::new(3.0, 9.0), Point::new(6.0, 9.0), Point::new(8.0, 9.0)];
        let mut seen = Vec::new();
        // From (3, 2) only the first waypoint is in sight (the others lie behind the wall).
        let k = RULE.select(&world, 0.2, &wps, 0, &Point::new(3.0, 2.0), |k, r| seen.push((k, r)));
        assert_eq!((k, seen.len()), (0, 0));
        // Above the wall both later ones are in sight: the farthest is taken.
        let k = RULE.select(&world, 0.2, &wps, 0, &Point::new(3.5, 9.0), |k, r| seen.push((k, r)));
        assert_eq!((k, seen.as_slice()), (2, [(1, SwitchReason::Reached), (2, SwitchReason::LineOfSight)].as_slice()));
        // Without line of sight only the switch radius moves it on.
        let blind = WaypointRule { line_of_sight: false, ..RULE };
        assert_eq!(blind.select(&world, 0.2, &wps, 0, &Point::new(3.5, 9.0), |_, _| ()), 1);
        // The last waypoint is never left.
        assert_eq!(RULE.select(&world, 0.2, &wps, 2, &Point::new(8.0, 9.0), |_, _| ()), 2);
    }

    #[test]
    fn a_route_ends_at_the_goal_and_leaves_the_start_out() {
        let wall = Obstacle::Rect { min: [4.0, 0.0], max: [5.0, 8.0] };
        let world = World::new("w", 10.0, 10.0, vec![wall]).unwrap();
        let routes = RouteTraining { share: 1.0, rule: RULE, planner: PlannerConfig::default() };
        let (start, goal) = (Point::new(2.0, 2.0), Point::new(7.0, 2.0));
        let mut rng = crate::rng::stream(3, "test", 0);
        let wps = routes.plan(&world, 0.2, &start, &goal, &mut rng).unwrap().expect("a way over the wall");
        assert_eq!(wps.last(), Some(&goal));
        assert!(wps.iter().all(|p| *p != start), "{wps:?}");
        assert!(wps.iter().any(|p| p.y > 8.0), "the route goes over the wall: {wps:?}");
        // A goal walled in has no route.
        let shut = World::new("s", 10.0, 10.0, vec![Obstacle::Rect { min: [4.0, 0.0], max: [5.0, 10.0] }]).unwrap();
        assert_eq!(routes.plan(&shut, 0.2, &start, &goal, &mut rng).unwrap(), None);
    }
}
