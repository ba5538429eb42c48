//! The data of an evaluation: the methods, a run's outcome and metrics, cases, the plan of
//! what runs, and the finished evaluation.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::report::{Report, Timing};
use crate::drive::Outcome;
use crate::error::{Error, Result};
use crate::planning::{PlanStatus, Planned, PlannerKind};
use crate::rl::Algorithm;
use crate::sim::geometry::{Point, Real};
use crate::sim::robot::Pose;
use crate::sim::world::{Obstacle, World};

/// An evaluated navigation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Method {
    /// PRM waypoints driven by the policy (the paper's method).
    #[serde(rename = "prm-ddpg")]
    PrmDdpg,
    /// PRM path driven by pure pursuit.
    #[serde(rename = "prm")]
    Prm,
    /// RRT path driven by pure pursuit.
    #[serde(rename = "rrt")]
    Rrt,
    /// The policy alone, given the final goal.
    #[serde(rename = "ddpg")]
    Ddpg,
    /// PRM waypoints driven by the Dynamic Window Approach, with the follower's rules of
    /// PRM-DDPG ([`crate::drive::dwa`]).
    #[serde(rename = "prm-dwa")]
    PrmDwa,
    /// The Dynamic Window Approach following the exact shortest path on the known map.
    #[serde(rename = "dwa")]
    Dwa,
    /// PRM waypoints driven by the policy behind DWA's collision check, which drives instead
    /// wherever the policy's command would come too near a lidar hit ([`crate::drive::shield`]).
    #[serde(rename = "prm-ddpg-shield")]
    PrmDdpgShield,
    /// PRM waypoints driven by a DQN-family policy (the paper's Table II and III comparison).
    #[serde(rename = "prm-dqn")]
    PrmDqn,
    /// A DQN-family policy alone, given the final goal.
    #[serde(rename = "dqn")]
    Dqn,
}

impl Method {
    /// All methods, in the order tables list them (the paper's Table I order, then DDPG, then
    /// the classical local planner, then the shielded policy, then the DQN family's).
    pub const ALL: [Method; 9] = [
        Method::PrmDdpg,
        Method::Prm,
        Method::Rrt,
        Method::Ddpg,
        Method::PrmDwa,
        Method::Dwa,
        Method::PrmDdpgShield,
        Method::PrmDqn,
        Method::Dqn,
    ];

    /// Command-line and file name.
    pub fn name(self) -> &'static str {
        match self {
            Method::PrmDdpg => "prm-ddpg",
            Method::Prm => "prm",
            Method::Rrt => "rrt",
            Method::Ddpg => "ddpg",
            Method::PrmDwa => "prm-dwa",
            Method::Dwa => "dwa",
            Method::PrmDdpgShield => "prm-ddpg-shield",
            Method::PrmDqn => "prm-dqn",
            Method::Dqn => "dqn",
        }
    }

    /// Name in tables and figures.
    pub fn label(self) -> &'static str {
        match self {
            Method::PrmDdpg => "PRM-DDPG",
            Method::Prm => "PRM",
            Method::Rrt => "RRT",
            Method::Ddpg => "DDPG",
            Method::PrmDwa => "PRM-DWA",
            Method::Dwa => "DWA",
            Method::PrmDdpgShield => "PRM-DDPG+shield",
            Method::PrmDqn => "PRM-DQN",
            Method::Dqn => "DQN",
        }
    }

    /// Whether the method drives with the learned policy.
    pub fn uses_policy(self) -> bool {
        matches!(self, Method::PrmDdpg | Method::Ddpg | Method::PrmDdpgShield | Method::PrmDqn | Method::Dqn)
    }

    /// Whether the policy drives alone toward the final goal (no planner).
    pub fn policy_alone(self) -> bool {
        matches!(self, Method::Ddpg | Method::Dqn)
    }

    /// The method as it runs with a policy of `algorithm`: the DDPG names stand for the DQN
    /// ones with a DQN-family policy (so the default method list fits either), and a method
    /// of one family refuses a policy of the other.
    pub fn for_policy(self, algorithm: Algorithm) -> Result<Method> {
        match (self, algorithm) {
            (Method::PrmDdpg, Algorithm::Dqn) => Ok(Method::PrmDqn),
            (Method::Ddpg, Algorithm::Dqn) => Ok(Method::Dqn),
            (Method::PrmDdpgShield, Algorithm::Dqn) => Err(Error::Usage(
                "--methods prm-ddpg-shield: the shield drives DDPG policies; this checkpoint holds a DQN-family \
                 policy (use prm-dqn)"
                    .into(),
            )),
            (Method::PrmDqn | Method::Dqn, Algorithm::Ddpg) => Err(Error::Usage(format!(
                "--methods {self}: this checkpoint holds a DDPG policy, not a DQN-family one: use prm-ddpg or ddpg"
            ))),
            _ => Ok(self),
        }
    }

    /// Whether the method hands PRM's waypoints to a local controller through the follower
    /// (rather than pursuing a path or aiming at the goal).
    pub fn follows_waypoints(self) -> bool {
        matches!(self, Method::PrmDdpg | Method::PrmDwa | Method::PrmDdpgShield | Method::PrmDqn)
    }

    /// The global planner the method starts with, if any.
    pub fn planner(self) -> Option<PlannerKind> {
        match self {
            Method::PrmDdpg | Method::Prm | Method::PrmDwa | Method::PrmDdpgShield | Method::PrmDqn => {
                Some(PlannerKind::Prm)
            }
            Method::Rrt => Some(PlannerKind::Rrt),
            Method::Dwa => Some(PlannerKind::Reference),
            Method::Ddpg | Method::Dqn => None,
        }
    }

    /// Whether the method draws nothing at random, so the query runs it once, not once per
    /// planner seed.
    pub fn deterministic(self) -> bool {
        matches!(self, Method::Ddpg | Method::Dwa | Method::Dqn)
    }

    /// Parses a comma-separated list (`prm,rrt,prm-ddpg,ddpg`), keeping table order and
    /// dropping repeats.
    pub fn parse_list(text: &str) -> Result<Vec<Method>> {
        let mut wanted = Vec::new();
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            wanted.push(part.parse::<Method>().map_err(Error::Usage)?);
        }
        if wanted.is_empty() {
            return Err(Error::Usage(format!("--methods {text:?}: name at least one of {}", Self::names())));
        }
        Ok(Method::ALL.into_iter().filter(|m| wanted.contains(m)).collect())
    }

    pub(super) fn names() -> String {
        Method::ALL.iter().map(|m| m.name()).collect::<Vec<_>>().join(", ")
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Method {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Method::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| format!("unknown method {s:?}: use one of {}", Method::names()))
    }
}

/// How one run ended: a drive's [`Outcome`] (in the words of results.json), or no plan to drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunOutcome {
    /// Arrived within the goal tolerance without touching anything.
    Success,
    /// The robot's disc touched an obstacle or the border.
    Collision,
    /// The time limit passed first.
    Timeout,
    /// The global planner found no path, so nothing was driven.
    NoPlan,
}

impl RunOutcome {
    /// Lower-case name, as in the JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            RunOutcome::Success => "success",
            RunOutcome::Collision => "collision",
            RunOutcome::Timeout => "timeout",
            RunOutcome::NoPlan => "no_plan",
        }
    }
}

/// A drive's ending as a run's: every run that drove ends as its drive did.
impl From<Outcome> for RunOutcome {
    fn from(outcome: Outcome) -> Self {
        match outcome {
            Outcome::Arrived => RunOutcome::Success,
            Outcome::Collided => RunOutcome::Collision,
            Outcome::TimedOut => RunOutcome::Timeout,
        }
    }
}

/// The metrics of one run: what a row of the paper's Table I reports, and more.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The method.
    pub method: Method,
    /// Index of the case (start, goal, unseen obstacles) in the report.
    pub case: usize,
    /// Index of the planner seed within the case.
    pub run: usize,
    /// How it ended.
    pub outcome: RunOutcome,
    /// Distance driven, metres.
    pub driven_length: Real,
    /// Simulated time driven, seconds (the arrival time when the outcome is success).
    pub time_s: Real,
    /// Corners of the driven trajectory (the shared definition, `[planner.corners]`).
    pub corners: usize,
    /// Smallest gap between the robot's disc and any obstacle or wall along the trajectory,
    /// metres (0 when it collided).
    pub min_clearance: Real,
    /// Driven length over the case's shortest collision-free path, on success.
    pub length_ratio: Option<Real>,
    /// The global planner's outcome, for planned methods.
    pub plan_status: Option<PlanStatus>,
    /// The planned path's length, metres.
    pub planned_length: Option<Real>,
    /// Waypoints handed to the policy (PRM-DDPG) or path vertices (pure pursuit).
    pub waypoints: Option<usize>,
    /// Waypoint switches made by PRM-DDPG.
    pub switches: Option<usize>,
    /// Steps the follower turned in place instead of asking the policy (`nav.turn_in_place_deg`).
    pub turn_steps: Option<usize>,
    /// Stuck recoveries DWA started (`dwa.stuck_window_s`), for the DWA methods.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub escapes: Option<usize>,
    /// Steps DWA drove instead of the policy (`prm-ddpg-shield`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub overrides: Option<usize>,
    /// Whether DWA drove the end of the drive alone (`shield.handover_after_escapes`), for
    /// `prm-ddpg-shield` with a handover set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub handed_over: Option<bool>,
    /// Routes planned again when stuck (`nav.replan`), for the waypoint followers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replans: Option<usize>,
    /// Roadmap edges the policy drove to check them, and of those the ones it failed and PRM
    /// dropped (`nav.drivable_roadmap`), for the policy's PRM methods.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges_checked: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges_dropped: Option<usize>,
    /// The margin beyond the robot's radius the global plan kept, metres: `planner.margin`,
    /// or the fallback margin that found the path (`planner.fallback_margins`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan_margin: Option<Real>,
    /// Planner wall-clock time, seconds (roadmap build included). Not part of the
    /// deterministic report: written to `timing.json`.
    #[serde(skip)]
    pub planning_time_s: Option<Real>,
}

/// One run with what a figure of it needs.
#[derive(Debug, Clone)]
pub struct Run {
    /// Its metrics.
    pub record: RunRecord,
    /// The global plan, with the roadmap or tree.
    pub planned: Option<Arc<Planned>>,
    /// Poses driven, from the start.
    pub trajectory: Vec<Pose>,
}

/// The poses one run drove (`trajectories.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// The method.
    pub method: Method,
    /// The case.
    pub case: usize,
    /// The planner seed within the case.
    pub run: usize,
    /// Poses from the start, one per control period.
    pub poses: Vec<Pose>,
}

/// One start-goal pair and the world driven there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Case {
    /// Start pose (for the paper's query: heading along the shortest path's first segment).
    pub start: Pose,
    /// Goal position.
    pub goal: Point,
    /// Obstacles in the driven world that the planners' map lacks.
    pub unseen: Vec<Obstacle>,
    /// Length of the shortest collision-free path in the driven world, metres.
    pub reference_length: Real,
    /// That path's vertices.
    pub reference_path: Vec<Point>,
    /// With unseen obstacles: the room a side the widest way through the driven world leaves
    /// the robot, metres, to within 1 mm below, at most [`WAY_SPARE_SPAN`] (see
    /// [`crate::planning::widest_radius`]). Unseen obstacles are placed to leave a way for
    /// the robot's disc, however tight; this says how tight.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub way_spare: Option<Real>,
}

/// The most room a side [`Case::way_spare`] measures, metres: beyond it nothing is a squeeze.
pub const WAY_SPARE_SPAN: Real = 0.1;

/// What an evaluation runs.
#[derive(Debug, Clone)]
pub struct EvalPlan {
    /// Methods, in table order.
    pub methods: Vec<Method>,
    /// Master seed of the planners, scenarios and unseen obstacles.
    pub seed: u64,
    /// Planner seeds per case (the policy alone is deterministic and runs once).
    pub runs: usize,
    /// Unseen obstacles per case.
    pub unseen: usize,
    /// What the figure and `paths.json` show: this case of the scenarios, or this run (planner
    /// seed) of the query.
    pub show: usize,
}

/// A finished evaluation: the deterministic report, the wall-clock timings, and one run of
/// each method (see [`EvalPlan::show`]), for the figure.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// Tables and per-run records.
    pub report: Report,
    /// Planner wall-clock times.
    pub timing: Vec<Timing>,
    /// The shown run of each method.
    pub shown: Vec<Run>,
    /// Index of the case they ran on.
    pub shown_case: usize,
    /// Every run's trajectory, in the order of `report.records` (empty unless the evaluator
    /// keeps them, [`crate::eval::Evaluator::keep_trajectories`]).
    pub trajectories: Vec<Trajectory>,
    /// The first failed runs (collisions, time-outs, no plan), in the order of
    /// `report.records`, at most [`crate::eval::Evaluator::keep_failures`] of them: what a
    /// suite's contact sheet (`failures.png`) draws.
    pub failures: Vec<Run>,
    /// The map the planners used.
    pub known: Arc<World>,
}
