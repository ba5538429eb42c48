//! Escape exploration: when a training robot has stayed in place for a while, it holds one
//! random action for a few steps.
//!
//! A policy that drives straight at its goal learns to stop in front of a wall between it and
//! the goal, and small action noise (the OU noise at its floor) only jitters it there: the
//! replay buffer fills with standing still and holds few ways around. Holding a random
//! command (a random arc or a turn in place) for a couple of seconds moves the robot into
//! states the policy would not reach. The learner is off-policy, so it learns from these
//! steps like from any other; evaluation never uses them.
//!
//! Off by default (`train.escape.window = 0`); when off, no random number is drawn, so a
//! config without it keeps its exact exploration stream.

use rand::Rng;
use serde::{Deserialize, Serialize};

pub use crate::config::EscapeConfig;
use crate::sim::geometry::Point;

/// One environment's escape bookkeeping (saved in checkpoints).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EscapeSlot {
    /// Where the robot was when it last moved `distance` away.
    anchor: Point,
    /// Steps since then.
    still: usize,
    /// Steps of the held action left.
    left: usize,
    /// The held action.
    action: [f32; 2],
}

/// Escape exploration for `n` environments.
#[derive(Debug, Clone, PartialEq)]
pub struct Escape {
    cfg: EscapeConfig,
    slots: Vec<EscapeSlot>,
}

impl Escape {
    /// Bookkeeping for robots starting at `starts`.
    pub fn new(cfg: &EscapeConfig, starts: &[Point]) -> Self {
        let slots = starts.iter().map(|p| EscapeSlot { anchor: *p, still: 0, left: 0, action: [0.0; 2] }).collect();
        Self { cfg: cfg.clone(), slots }
    }

    /// Restores saved slots; `None` if their number does not fit `n`.
    pub fn from_slots(cfg: &EscapeConfig, slots: Vec<EscapeSlot>, n: usize) -> Option<Self> {
        (slots.len() == n).then(|| Self { cfg: cfg.clone(), slots })
    }

    /// The per-environment state, for checkpoints.
    pub fn slots(&self) -> &[EscapeSlot] {
        &self.slots
    }

    /// Is escaping configured at all?
    pub fn enabled(&self) -> bool {
        self.cfg.window > 0
    }

    /// The held action of environment `i` while it escapes, else `None`.
    pub fn action(&self, i: usize) -> Option<[f32; 2]> {
        self.slots.get(i).filter(|s| s.left > 0).map(|s| s.action)
    }

    /// After a step that left environment `i` at `position`: counts the held step, notices a
    /// robot that has stayed in place for `window` steps and draws its escape action from
    /// `rng` (the only draw). `new_episode` forgets the history.
    pub fn after_step<R: Rng + ?Sized>(&mut self, i: usize, position: Point, new_episode: bool, rng: &mut R) {
        if !self.enabled() {
            return;
        }
        let Some(s) = self.slots.get_mut(i) else { return };
        if new_episode {
            *s = EscapeSlot { anchor: position, still: 0, left: 0, action: [0.0; 2] };
            return;
        }
        s.left = s.left.saturating_sub(1);
        if (position - s.anchor).norm() > self.cfg.distance {
            s.anchor = position;
            s.still = 0;
            return;
        }
        s.still += 1;
        if s.still >= self.cfg.window && s.left == 0 {
            s.action = [rng.random_range(-1.0f32..=1.0), rng.random_range(-1.0f32..=1.0)];
            s.left = self.cfg.steps;
            s.still = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::Real;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn cfg() -> EscapeConfig {
        EscapeConfig { window: 5, distance: 0.1, steps: 3 }
    }

    #[test]
    fn a_robot_in_place_escapes_for_the_configured_steps() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let p = Point::new(1.0, 1.0);
        let mut e = Escape::new(&cfg(), &[p]);
        for _ in 0..4 {
            e.after_step(0, p, false, &mut rng);
            assert_eq!(e.action(0), None);
        }
        e.after_step(0, p, false, &mut rng);
        let held = e.action(0).expect("stuck for 5 steps");
        assert!(held.iter().all(|a| (-1.0..=1.0).contains(a)));
        // Held for 3 steps in all, then the policy drives again.
        e.after_step(0, p, false, &mut rng);
        e.after_step(0, p, false, &mut rng);
        assert_eq!(e.action(0), Some(held));
        e.after_step(0, p, false, &mut rng);
        assert_eq!(e.action(0), None);
    }

    #[test]
    fn moving_robots_new_episodes_and_a_zero_window_never_escape() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut e = Escape::new(&cfg(), &[Point::origin()]);
        for k in 0..50 {
            e.after_step(0, Point::new(0.2 * k as Real, 0.0), false, &mut rng);
            assert_eq!(e.action(0), None);
        }
        for k in 0..50 {
            e.after_step(0, Point::origin(), k % 4 == 0, &mut rng);
            assert_eq!(e.action(0), None);
        }
        let mut off = Escape::new(&EscapeConfig::default(), &[Point::origin()]);
        let before = rng.clone();
        for _ in 0..50 {
            off.after_step(0, Point::origin(), false, &mut rng);
            assert_eq!(off.action(0), None);
        }
        assert_eq!(rng, before, "switched off, it draws nothing");
    }
}
