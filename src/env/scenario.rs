//! Training and evaluation scenarios: a start pose and a goal point in free space.
//!
//! As in MathWorks' example behind the paper, starts keep a clearance from obstacles (0.5 m by
//! default) and take a uniform random heading; goals are free points at a distance drawn
//! uniformly from a range (1 to 8 m by default) around the start.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::config::{self, Validate};
use crate::error::{Error, FieldError, Result};
use crate::geometry::{Point, Real, Vector};
use crate::robot::Pose;
use crate::world::World;

/// Samples tried for one scenario before the map is declared unsuitable.
pub const MAX_SCENARIO_TRIES: usize = 100_000;

/// `[scenario]`: how random start/goal pairs are drawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Smallest clearance of a start position, m (MathWorks: 0.5).
    pub start_clearance: Real,
    /// Smallest clearance of a goal position, m.
    pub goal_clearance: Real,
    /// Smallest start-goal distance, m.
    pub min_distance: Real,
    /// Largest start-goal distance, m.
    pub max_distance: Real,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self { start_clearance: 0.5, goal_clearance: 0.5, min_distance: 1.0, max_distance: 8.0 }
    }
}

impl Validate for ScenarioConfig {
    fn validate(&self) -> Result<(), FieldError> {
        config::in_range("scenario.start_clearance", self.start_clearance, 0.0, 100.0)?;
        config::in_range("scenario.goal_clearance", self.goal_clearance, 0.0, 100.0)?;
        config::in_range("scenario.min_distance", self.min_distance, 0.0, 1e5)?;
        config::in_range("scenario.max_distance", self.max_distance, 1e-3, 1e5)?;
        if self.max_distance < self.min_distance {
            return Err(FieldError::new(
                "scenario.max_distance",
                self.max_distance,
                format!("must be at least scenario.min_distance ({})", self.min_distance),
            ));
        }
        Ok(())
    }
}

/// One start-goal query.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// Start pose.
    pub start: Pose,
    /// Goal position.
    pub goal: Point,
}

impl ScenarioConfig {
    /// Draws a scenario on `world` for a robot of `radius`; the clearances are at least the
    /// radius. Fails (instead of looping) when no such pair is found within
    /// [`MAX_SCENARIO_TRIES`] samples.
    pub fn sample<R: Rng + ?Sized>(&self, world: &World, radius: Real, rng: &mut R) -> Result<Scenario> {
        let start_clear = self.start_clearance.max(radius);
        let goal_clear = self.goal_clearance.max(radius);
        for _ in 0..MAX_SCENARIO_TRIES {
            let s = Point::new(rng.random::<Real>() * world.width(), rng.random::<Real>() * world.height());
            if world.clearance(&s) < start_clear {
                continue;
            }
            let d = self.min_distance + rng.random::<Real>() * (self.max_distance - self.min_distance);
            let a = rng.random::<Real>() * std::f64::consts::TAU;
            let g = s + Vector::new(a.cos(), a.sin()) * d;
            if !world.contains(&g) || world.clearance(&g) < goal_clear {
                continue;
            }
            let heading = rng.random::<Real>() * std::f64::consts::TAU;
            return Ok(Scenario { start: Pose::new(s.x, s.y, heading), goal: g });
        }
        Err(Error::Usage(format!(
            "map {}: found no start with clearance {start_clear} m and goal with clearance {goal_clear} m \
             {}-{} m away in {MAX_SCENARIO_TRIES} tries: lower scenario clearances or distances, or use a map with more free space",
            world.name(),
            self.min_distance,
            self.max_distance
        )))
    }

    /// `n` scenarios from one generator, for a fixed evaluation set.
    pub fn sample_many<R: Rng + ?Sized>(
        &self,
        world: &World,
        radius: Real,
        n: usize,
        rng: &mut R,
    ) -> Result<Vec<Scenario>> {
        (0..n).map(|_| self.sample(world, radius, rng)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn scenarios_respect_clearance_and_distance() {
        let map = crate::maps::load_map(std::path::Path::new("fe")).unwrap();
        let cfg = ScenarioConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for s in cfg.sample_many(&map.world, 0.2, 200, &mut rng).unwrap() {
            let d = (s.goal - s.start.position()).norm();
            assert!((1.0..=8.0).contains(&d), "{d}");
            assert!(map.world.clearance(&s.start.position()) >= 0.5);
            assert!(map.world.clearance(&s.goal) >= 0.5);
        }
    }

    #[test]
    fn impossible_scenarios_fail_instead_of_looping() {
        let full =
            World::new("full", 2.0, 2.0, vec![crate::world::Obstacle::Rect { min: [0.0, 0.0], max: [2.0, 2.0] }])
                .unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        assert!(ScenarioConfig::default().sample(&full, 0.2, &mut rng).is_err());
    }
}
