//! The reward: the paper's three shaping terms plus the goal-directed terms a waypoint
//! follower needs.
//!
//! Paper (eq. 2, as MathWorks' model behind it computes it), per step:
//! `clearance * d_min^2 + speed * v^2 - turn * w^2`, with `d_min` the nearest lidar range (m)
//! and `(v, w)` the command just applied. Alone these terms teach obstacle avoidance and fast,
//! straight driving but say nothing about where to go, so we add: `progress` per metre the
//! distance to the goal shrank this step, `goal_bonus` on arrival, `collision_penalty` on a
//! crash, and an optional constant `step_penalty`.

use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::validate::{self, Validate};

/// `[reward]`: weights of every term.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// Paper: weight of `d_min^2`, the squared nearest lidar range (m^2). Default 0.015.
    pub clearance: f64,
    /// Paper: weight of `v^2` (m^2/s^2). Default 2.
    pub speed: f64,
    /// Paper: weight of the penalty `w^2` (rad^2/s^2). Default 0.3.
    pub turn: f64,
    /// Added: reward per metre of progress toward the goal in one step. Default 10.
    pub progress: f64,
    /// Added: the progress term is `progress * (d_before - progress_gamma * d_after)`. At the
    /// default 1 it is the plain difference; set to the agent's discount (`agent.gamma`) it is
    /// potential-based shaping (Ng, Harada and Russell 1999), which leaves the best policy as
    /// it is. The plain difference adds `(1 - gamma) * progress * d` of pull toward the goal
    /// every step, which makes a wall between robot and goal a place to stay.
    pub progress_gamma: f64,
    /// Added: one-off reward for reaching the goal. Default 50.
    pub goal_bonus: f64,
    /// Added: one-off penalty (subtracted) for a collision. Default 50: with the step penalty
    /// a crash must cost more than wandering until the time limit, or the agent learns to crash.
    pub collision_penalty: f64,
    /// Added: constant penalty per step. Default 0.4, just above the largest sum of the paper's
    /// terms (0.135 + 0.18), so that driving around never pays: without it the agent learns
    /// to collect the speed and clearance terms until the time limit instead of arriving.
    pub step_penalty: f64,
    /// Added: penalty per step for standing still, scaled by how still the command was:
    /// `idle_penalty * (1 - v / v_max) * (1 - |w| / w_max)`. A memoryless deterministic policy
    /// that stops in front of a wall stays there for good; this makes stopping cost more than
    /// turning. Default 0.
    pub idle_penalty: f64,
    /// The goal counts as reached within this distance of the robot centre, m. Default 0.2.
    pub goal_tolerance: f64,
    /// Added: how `progress` measures the distance to the goal: `"euclidean"` (straight
    /// line) or `"geodesic"` (shortest collision-free path on a grid, which rewards the way
    /// around a wall instead of punishing it). Default euclidean.
    pub progress_metric: ProgressMetric,
    /// Cell size of the geodesic grid, m. Default 0.1.
    pub geodesic_resolution: f64,
    /// Geodesic progress only: clearance beyond the robot's radius, m, below which path length
    /// costs `geodesic_margin_weight` times its length, so the paid way around an obstacle keeps
    /// this much room instead of grazing it. Default 0 (shortest paths graze obstacles).
    pub geodesic_margin: f64,
    /// Geodesic progress only: how many times path length within `geodesic_margin` of an
    /// obstacle counts. Default 3.
    pub geodesic_margin_weight: f64,
}

/// How the progress term measures distance to the goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ProgressMetric {
    /// Straight-line distance.
    #[default]
    Euclidean,
    /// Shortest collision-free path length on an occupancy grid.
    Geodesic,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            clearance: 0.015,
            speed: 2.0,
            turn: 0.3,
            progress: 10.0,
            progress_gamma: 1.0,
            goal_bonus: 50.0,
            collision_penalty: 50.0,
            step_penalty: 0.4,
            idle_penalty: 0.0,
            goal_tolerance: 0.2,
            progress_metric: ProgressMetric::Euclidean,
            geodesic_resolution: 0.1,
            geodesic_margin: 0.0,
            geodesic_margin_weight: 3.0,
        }
    }
}

impl Validate for RewardConfig {
    fn validate(&self) -> Result<(), FieldError> {
        for (key, v) in [
            ("reward.clearance", self.clearance),
            ("reward.speed", self.speed),
            ("reward.turn", self.turn),
            ("reward.progress", self.progress),
            ("reward.goal_bonus", self.goal_bonus),
            ("reward.collision_penalty", self.collision_penalty),
            ("reward.step_penalty", self.step_penalty),
            ("reward.idle_penalty", self.idle_penalty),
        ] {
            validate::in_range(key, v, -1e6, 1e6)?;
        }
        validate::in_range("reward.progress_gamma", self.progress_gamma, 0.0, 1.0)?;
        validate::in_range("reward.goal_tolerance", self.goal_tolerance, 1e-3, 100.0)?;
        validate::in_range("reward.geodesic_resolution", self.geodesic_resolution, 0.01, 10.0)?;
        validate::in_range("reward.geodesic_margin", self.geodesic_margin, 0.0, 10.0)?;
        validate::in_range("reward.geodesic_margin_weight", self.geodesic_margin_weight, 1.0, 100.0)
    }
}

/// What happened in one step, as the reward needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepFacts {
    /// Nearest lidar range after the step, m.
    pub d_min: f64,
    /// Applied linear velocity, m/s.
    pub v: f64,
    /// Applied angular velocity, rad/s.
    pub w: f64,
    /// Distance to the goal before the step, m.
    pub goal_before: f64,
    /// Distance to the goal after the step, m.
    pub goal_after: f64,
    /// The robot reached the goal.
    pub reached: bool,
    /// The robot collided.
    pub collided: bool,
    /// How still the command was: `(1 - v / v_max) * (1 - |w| / w_max)`, 1 standing still,
    /// 0 at full speed or full turn.
    pub stillness: f64,
}

impl RewardConfig {
    /// The paper's three terms alone.
    pub fn paper_terms(&self, f: &StepFacts) -> f64 {
        self.clearance * f.d_min * f.d_min + self.speed * f.v * f.v - self.turn * f.w * f.w
    }

    /// The full reward of one step.
    pub fn reward(&self, f: &StepFacts) -> f64 {
        let progress = self.progress * (f.goal_before - self.progress_gamma * f.goal_after);
        let mut r = self.paper_terms(f) + progress - self.step_penalty - self.idle_penalty * f.stillness;
        if f.collided {
            r -= self.collision_penalty;
        } else if f.reached {
            r += self.goal_bonus;
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn facts() -> StepFacts {
        StepFacts {
            d_min: 2.0,
            v: 0.3,
            w: -0.5,
            goal_before: 5.0,
            goal_after: 4.97,
            reached: false,
            collided: false,
            stillness: 0.0,
        }
    }

    #[test]
    fn paper_terms_by_hand() {
        let r =
            RewardConfig { step_penalty: 0.0, goal_bonus: 10.0, collision_penalty: 10.0, ..RewardConfig::default() };
        // 0.015 * 4 + 2 * 0.09 - 0.3 * 0.25 = 0.06 + 0.18 - 0.075 = 0.165
        assert!((r.paper_terms(&facts()) - 0.165).abs() < 1e-12);
        // plus progress 10 * 0.03 = 0.3
        assert!((r.reward(&facts()) - 0.465).abs() < 1e-12);
        // The default step penalty 0.4 comes off every step.
        assert!((RewardConfig::default().reward(&facts()) - 0.065).abs() < 1e-12);
    }

    #[test]
    fn discounted_progress_is_potential_based() {
        let r = RewardConfig { progress_gamma: 0.99, ..RewardConfig::default() };
        let plain = RewardConfig::default();
        // 10 * (5 - 0.99 * 4.97) = 10 * 0.0797 = 0.797 against the plain 0.3.
        let extra = r.reward(&facts()) - plain.reward(&facts());
        assert!((extra - 10.0 * 0.01 * 4.97).abs() < 1e-12, "{extra}");
        // Summed with discount over any path, the shaping telescopes to
        // progress * (d_0 - gamma^T d_T): it depends on the ends only, not on the way.
        let path = [6.0, 6.5, 7.2, 5.0, 3.1, 0.15];
        let shaped: f64 = path
            .windows(2)
            .enumerate()
            .map(|(t, w)| {
                let f = StepFacts { goal_before: w[0], goal_after: w[1], ..facts() };
                0.99f64.powi(t as i32) * (r.reward(&f) - r.paper_terms(&f) + r.step_penalty)
            })
            .sum();
        let ends = 10.0 * (6.0 - 0.99f64.powi(5) * 0.15);
        assert!((shaped - ends).abs() < 1e-9, "{shaped} vs {ends}");
    }

    #[test]
    fn standing_still_costs_the_idle_penalty() {
        let r = RewardConfig { idle_penalty: 0.5, ..RewardConfig::default() };
        let plain = RewardConfig::default();
        let still = StepFacts { v: 0.0, w: 0.0, goal_after: 5.0, stillness: 1.0, ..facts() };
        assert!((plain.reward(&still) - r.reward(&still) - 0.5).abs() < 1e-12);
        // Half speed, half turn: a quarter of it.
        let slow = StepFacts { stillness: 0.25, ..facts() };
        assert!((plain.reward(&slow) - r.reward(&slow) - 0.125).abs() < 1e-12);
        assert_eq!(plain.reward(&facts()), r.reward(&facts()));
    }

    #[test]
    fn goal_and_collision_terms() {
        let r =
            RewardConfig { step_penalty: 0.0, goal_bonus: 10.0, collision_penalty: 10.0, ..RewardConfig::default() };
        let reached = StepFacts { reached: true, ..facts() };
        assert!((r.reward(&reached) - (0.465 + 10.0)).abs() < 1e-12);
        // A collision cancels the bonus even if the goal was also touched.
        let crashed = StepFacts { collided: true, reached: true, ..facts() };
        assert!((r.reward(&crashed) - (0.465 - 10.0)).abs() < 1e-12);
        let slow = RewardConfig { step_penalty: 0.05, ..r };
        assert!((slow.reward(&facts()) - 0.415).abs() < 1e-12);
    }
}
