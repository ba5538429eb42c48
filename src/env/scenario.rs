//! Training and evaluation scenarios: a start pose and a goal point in free space.
//!
//! As in MathWorks' example behind the paper, starts keep a clearance from obstacles (0.5 m by
//! default) and take a uniform random heading; goals are free points at a distance drawn
//! uniformly from a range (1 to 8 m by default) around the start.
//!
//! Training may draw more goals hidden behind obstacles than that uniform draw gives
//! (`out_of_sight`, a curriculum knob): those are the queries a memoryless policy fails. Every
//! evaluation draws from [`ScenarioConfig::uniform`], so the curriculum never changes what is
//! measured.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, FieldError, Result};
use crate::planning::ReferenceConfig;
use crate::sim::geometry::{Point, Real, Vector};
use crate::sim::robot::Pose;
use crate::sim::world::World;
use crate::validate::{self, Validate};

/// Samples tried for one scenario before the map is declared unsuitable.
pub const MAX_SCENARIO_TRIES: usize = 100_000;

/// Candidates [`ScenarioConfig::check_supply`] draws at most.
pub const SUPPLY_CHECK_TRIES: usize = 200_000;
/// Accepted candidates after which the supply check stops early (the rate is then known well).
const SUPPLY_CHECK_ENOUGH: usize = 500;
/// The supply check fails when fewer than one candidate in this many is accepted: the chance
/// that one scenario then needs all [`MAX_SCENARIO_TRIES`] is below e^-100.
pub const MIN_SUPPLY_TRIES: usize = 1_000;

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
    /// Training curriculum: the fraction of scenarios redrawn until the goal is out of the
    /// robot's line of sight from the start (the straight segment is blocked for its radius).
    /// Default 0: the uniform draw, in which about 45% of FE's goals are out of sight.
    pub out_of_sight: Real,
    /// Training curriculum: the probability that an episode that failed (collision or step
    /// limit) is run again from the same start and goal, so the agent meets its hard cases
    /// more often. Default 0.
    pub retry_failed: Real,
    /// The fraction of scenarios redrawn until the goal is in the robot's line of sight from
    /// the start on the map (the straight segment free for its radius): the targets a
    /// PRM-DDPG follower gives its policy, since it skips to the farthest waypoint in sight.
    /// Part of the task rather than a curriculum, so evaluation draws keep it. At most
    /// `1 - out_of_sight`; default 0.
    pub in_sight: Real,
    /// Most unseen obstacles an episode places along the shortest path from its start to its
    /// goal, the way `eval --unseen` does ([`crate::env::unseen::place`]): present in the world
    /// the robot senses, absent from the map. An episode that has them draws their number
    /// uniformly from 1 to this. Default 0: none. Evaluation sets drawn during training get
    /// them too, so `best.bin` is picked on the task it is trained for.
    pub unseen: usize,
    /// Fewest unseen obstacles an episode that has them draws (default 1: 1 to `unseen`,
    /// uniform). `eval --unseen 3` always places 3; `unseen_min = 3` with `unseen = 3` trains
    /// on that count, capped by `unseen_ramp_steps` while its curriculum lasts.
    pub unseen_min: usize,
    /// Fraction of episodes with unseen obstacles when `unseen` > 0; the others run on the map
    /// as it is, so plain point-to-point episodes stay in the mix. Default 0.5.
    pub unseen_share: Real,
    /// Training curriculum on obstacle density: the environment steps over which the most
    /// unseen obstacles a training episode may draw grows from 1 to `unseen`, in equal stages
    /// ([`ScenarioConfig::unseen_at`]), so the policy meets crowded routes after it has learnt
    /// to pass one obstacle. Evaluation sets drawn during training keep `unseen` throughout.
    /// Default 0: `unseen` from the first step.
    pub unseen_ramp_steps: u64,
    /// How a training or validation episode checks that its unseen obstacles leave a way
    /// through: `"grid"` (a 0.1 m grid, the default, cheap) or `"exact"` (the reference
    /// planner of `[planner.reference]`, as `eval --unseen` checks). The grid refuses most
    /// gaps that leave under a few centimetres a side, so a policy trained with it meets
    /// fewer of the squeezes `eval` places (`examples/unseen_spare.rs` counts both).
    pub unseen_check: UnseenCheck,
    /// How an environment picks its next training map at a reset: `"turn"` (the next one in the
    /// list, the default) or `"random"` (a uniform draw: with hundreds of generated worlds,
    /// turns would show each environment only a stretch of the list).
    pub map_order: MapOrder,
    /// Fraction of training episodes that follow a route, as PRM-DDPG drives in `eval`
    /// ([`crate::env::route`]): PRM plans a path from the start to the goal on the known map,
    /// and the policy's goal is the waypoint `[nav]`'s switching rule picks, until the route's
    /// end. Route episodes draw their start and goal without `in_sight` and `out_of_sight`
    /// (the route decides what is in sight); where PRM finds no path the episode runs point to
    /// point. Default 0: none, and the scenario stream is the one it was before this key.
    pub route_share: Real,
}

/// How training checks that its unseen obstacles leave a way (`scenario.unseen_check`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum UnseenCheck {
    /// A [`crate::env::unseen::TRAINING_GRID`] grid: route and check on cells.
    #[default]
    Grid,
    /// The exact reference planner, as `eval --unseen`.
    Exact,
}

impl UnseenCheck {
    /// The reference planner settings a draw checks with: `reference` when exact, else none.
    pub fn reference<'a>(&self, reference: &'a ReferenceConfig) -> Option<&'a ReferenceConfig> {
        match self {
            Self::Grid => None,
            Self::Exact => Some(reference),
        }
    }
}

/// How training environments go through their maps (`scenario.map_order`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MapOrder {
    /// Each reset moves to the next map of the list.
    #[default]
    Turn,
    /// Each reset draws a map uniformly.
    Random,
}

/// Most unseen obstacles a training episode accepts (`scenario.unseen`): more would fill the
/// route rather than block parts of it.
pub const MAX_TRAINING_UNSEEN: usize = 20;

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self {
            start_clearance: 0.5,
            goal_clearance: 0.5,
            min_distance: 1.0,
            max_distance: 8.0,
            out_of_sight: 0.0,
            retry_failed: 0.0,
            in_sight: 0.0,
            unseen: 0,
            unseen_min: 1,
            unseen_share: 0.5,
            unseen_ramp_steps: 0,
            unseen_check: UnseenCheck::Grid,
            map_order: MapOrder::Turn,
            route_share: 0.0,
        }
    }
}

impl Validate for ScenarioConfig {
    fn validate(&self) -> Result<(), FieldError> {
        validate::in_range("scenario.start_clearance", self.start_clearance, 0.0, 100.0)?;
        validate::in_range("scenario.goal_clearance", self.goal_clearance, 0.0, 100.0)?;
        validate::in_range("scenario.min_distance", self.min_distance, 0.0, 1e5)?;
        validate::in_range("scenario.max_distance", self.max_distance, 1e-3, 1e5)?;
        validate::in_range("scenario.out_of_sight", self.out_of_sight, 0.0, 1.0)?;
        validate::in_range("scenario.retry_failed", self.retry_failed, 0.0, 1.0)?;
        validate::in_range("scenario.in_sight", self.in_sight, 0.0, 1.0)?;
        if self.in_sight + self.out_of_sight > 1.0 {
            return Err(FieldError::new(
                "scenario.in_sight",
                self.in_sight,
                format!("plus scenario.out_of_sight ({}) must be at most 1", self.out_of_sight),
            ));
        }
        validate::count_in_range("scenario.unseen", self.unseen, 0, MAX_TRAINING_UNSEEN)?;
        validate::in_range("scenario.unseen_share", self.unseen_share, 0.0, 1.0)?;
        if self.unseen > 0 && !(1..=self.unseen).contains(&self.unseen_min) {
            return Err(FieldError::new(
                "scenario.unseen_min",
                self.unseen_min,
                format!("must be from 1 to scenario.unseen ({})", self.unseen),
            ));
        }
        if self.unseen_check == UnseenCheck::Exact && self.unseen == 0 {
            return Err(FieldError::new(
                "scenario.unseen_check",
                "exact",
                "checks the unseen obstacles training places, and scenario.unseen is 0: set \
                 scenario.unseen to 1 or more, or leave scenario.unseen_check out",
            ));
        }
        if self.unseen_ramp_steps > 0 && self.unseen < 2 {
            return Err(FieldError::new(
                "scenario.unseen_ramp_steps",
                self.unseen_ramp_steps,
                format!(
                    "ramps the unseen obstacle count from 1 to scenario.unseen, which is {}: set \
                     scenario.unseen to 2 or more, or the ramp to 0",
                    self.unseen
                ),
            ));
        }
        validate::in_range("scenario.route_share", self.route_share, 0.0, 1.0)?;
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
    /// The same draw without the training curriculum: what evaluations sample from.
    /// (`in_sight` stays: it defines the task, not a curriculum; routes are driven by `eval`'s
    /// own methods, so `route_share` goes.)
    pub fn uniform(&self) -> Self {
        Self { out_of_sight: 0.0, retry_failed: 0.0, route_share: 0.0, unseen_ramp_steps: 0, ..self.clone() }
    }

    /// How an episode that starts after `steps` environment steps draws its unseen
    /// obstacles, checked with `reference` when `unseen_check` is exact.
    pub fn unseen_draw<'a>(&self, steps: u64, reference: &'a ReferenceConfig) -> crate::env::unseen::EpisodeDraw<'a> {
        crate::env::unseen::EpisodeDraw {
            least: self.unseen_min,
            most: self.unseen_at(steps),
            share: self.unseen_share,
            exact: self.unseen_check.reference(reference),
        }
    }

    /// The most unseen obstacles a training episode that starts after `steps` environment
    /// steps may draw: `unseen`, or with `unseen_ramp_steps` a count that climbs from 1 in
    /// `unseen` equal stages of the ramp (1 obstacle in the first stage, `unseen` from the
    /// ramp's end on). A function of the step count alone, so a resumed run draws as the
    /// uninterrupted one.
    pub fn unseen_at(&self, steps: u64) -> usize {
        if self.unseen_ramp_steps == 0 || self.unseen == 0 || steps >= self.unseen_ramp_steps {
            return self.unseen;
        }
        let stage = (u128::from(steps) * self.unseen as u128 / u128::from(self.unseen_ramp_steps)) as usize;
        (stage + 1).min(self.unseen)
    }

    /// The draw of a route episode's start and goal: no in-sight or hidden share, since the
    /// route's waypoints decide what the policy is asked to reach.
    pub fn for_routes(&self) -> Self {
        Self { out_of_sight: 0.0, in_sight: 0.0, ..self.clone() }
    }

    /// Draws a scenario on `world` for a robot of `radius`; the clearances are at least the
    /// radius. Fails (instead of looping) when no such pair is found within
    /// [`MAX_SCENARIO_TRIES`] samples.
    pub fn sample<R: Rng + ?Sized>(&self, world: &World, radius: Real, rng: &mut R) -> Result<Scenario> {
        let start_clear = self.start_clearance.max(radius);
        let goal_clear = self.goal_clearance.max(radius);
        // Drawn only when the curriculum is on, so a config without it keeps its exact
        // scenario stream (and the shipped policy stays reproducible).
        // One draw decides hidden, in sight or either; drawn only when a share is set.
        let u = if self.out_of_sight > 0.0 || self.in_sight > 0.0 { rng.random::<Real>() } else { 1.0 };
        let hidden = u < self.out_of_sight;
        let visible = !hidden && u < self.out_of_sight + self.in_sight;
        for _ in 0..MAX_SCENARIO_TRIES {
            let Some((s, g)) = self.candidate(world, start_clear, goal_clear, rng) else { continue };
            if (hidden || visible) && world.segment_free(&s, &g, radius) != visible {
                continue;
            }
            let heading = rng.random::<Real>() * std::f64::consts::TAU;
            return Ok(Scenario { start: Pose::new(s.x, s.y, heading), goal: g });
        }
        Err(Error::Usage(format!(
            "map {}: found no start with clearance {start_clear} m and goal with clearance {goal_clear} m \
             {}-{} m away{} in {MAX_SCENARIO_TRIES} tries: lower scenario clearances or distances{}, or use a map with more free space",
            world.name(),
            self.min_distance,
            self.max_distance,
            if hidden {
                " and out of sight"
            } else if visible {
                " and in sight"
            } else {
                ""
            },
            if hidden {
                ", set scenario.out_of_sight = 0"
            } else if visible {
                ", set scenario.in_sight = 0"
            } else {
                ""
            }
        )))
    }

    /// One draw of a start and a goal the given clearances and the distance range allow, or
    /// `None`. The draws come in a fixed order (start, distance, direction), which the scenario
    /// streams of existing runs depend on.
    fn candidate<R: Rng + ?Sized>(
        &self,
        world: &World,
        start_clear: Real,
        goal_clear: Real,
        rng: &mut R,
    ) -> Option<(Point, Point)> {
        let s = Point::new(rng.random::<Real>() * world.width(), rng.random::<Real>() * world.height());
        if world.clearance(&s) < start_clear {
            return None;
        }
        let d = self.min_distance + rng.random::<Real>() * (self.max_distance - self.min_distance);
        let a = rng.random::<Real>() * std::f64::consts::TAU;
        let g = s + Vector::new(a.cos(), a.sin()) * d;
        (world.contains(&g) && world.clearance(&g) >= goal_clear).then_some((s, g))
    }

    /// Checks that `world` supplies scenarios at a useful rate before a run counts on it: draws
    /// up to [`SUPPLY_CHECK_TRIES`] candidates (as [`Self::sample`] does, from `rng`, a stream of
    /// its own) and fails, naming the keys to change, when fewer than one in
    /// [`MIN_SUPPLY_TRIES`] is accepted. Training draws a scenario per episode, and one that
    /// needs more than [`MAX_SCENARIO_TRIES`] tries stops the run; at that rate even thousands
    /// of episodes are very unlikely to meet one.
    pub fn check_supply<R: Rng + ?Sized>(&self, world: &World, radius: Real, rng: &mut R) -> Result<()> {
        let start_clear = self.start_clearance.max(radius);
        let goal_clear = self.goal_clearance.max(radius);
        let mut accepted = 0usize;
        let mut tries = 0usize;
        while tries < SUPPLY_CHECK_TRIES && accepted < SUPPLY_CHECK_ENOUGH {
            tries += 1;
            if self.candidate(world, start_clear, goal_clear, rng).is_some() {
                accepted += 1;
            }
        }
        if accepted * MIN_SUPPLY_TRIES >= tries {
            return Ok(());
        }
        Err(Error::Usage(format!(
            "map {}: only {accepted} of {tries} random start-goal draws fit scenario.start_clearance = {} m, scenario.goal_clearance = {} m and {}-{} m apart (fewer than 1 in {MIN_SUPPLY_TRIES}), so training would soon stop on a scenario it cannot draw: lower scenario.start_clearance, scenario.goal_clearance or scenario.min_distance, or train on a map with more free space",
            world.name(),
            start_clear,
            goal_clear,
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
        let map = crate::sim::maps::load_map(std::path::Path::new("fe")).unwrap();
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
    fn the_curriculum_hides_goals_and_uniform_turns_it_off() {
        let map = crate::sim::maps::load_map(std::path::Path::new("fe")).unwrap();
        let hidden_share = |cfg: &ScenarioConfig| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
            let s = cfg.sample_many(&map.world, 0.2, 400, &mut rng).unwrap();
            s.iter().filter(|s| !map.world.segment_free(&s.start.position(), &s.goal, 0.2)).count() as f64 / 400.0
        };
        let base = hidden_share(&ScenarioConfig::default());
        let all = ScenarioConfig { out_of_sight: 1.0, ..ScenarioConfig::default() };
        let half = ScenarioConfig { out_of_sight: 0.5, ..ScenarioConfig::default() };
        assert!((0.3..0.6).contains(&base), "uniform draw: {base}");
        assert_eq!(hidden_share(&all), 1.0);
        let h = hidden_share(&half);
        assert!(h > base + 0.15 && h < 1.0, "half the draws hidden: {h} against {base}");
        assert_eq!(hidden_share(&all.uniform()), base);
        // In sight: every goal visible at 1, more than the uniform share at 0.5, and kept by
        // the evaluation draw.
        let seen = ScenarioConfig { in_sight: 1.0, ..ScenarioConfig::default() };
        assert_eq!(hidden_share(&seen), 0.0);
        assert_eq!(hidden_share(&seen.uniform()), 0.0);
        let half_seen = ScenarioConfig { in_sight: 0.5, ..ScenarioConfig::default() };
        let v = hidden_share(&half_seen);
        assert!(v > 0.0 && v < base - 0.15, "half the draws in sight: {v} hidden against {base}");
        assert!(ScenarioConfig { in_sight: 0.6, out_of_sight: 0.5, ..ScenarioConfig::default() }.validate().is_err());
    }

    #[test]
    fn the_unseen_ramp_climbs_in_equal_stages_and_uniform_drops_it() {
        let flat = ScenarioConfig { unseen: 5, ..ScenarioConfig::default() };
        assert_eq!(flat.unseen_at(0), 5);
        let ramp = ScenarioConfig { unseen_ramp_steps: 500, ..flat.clone() };
        let counts: Vec<usize> = [0, 99, 100, 250, 499, 500, 10_000].iter().map(|&t| ramp.unseen_at(t)).collect();
        assert_eq!(counts, [1, 1, 2, 3, 5, 5, 5]);
        assert_eq!(ramp.uniform().unseen_at(0), 5, "evaluation draws keep the full count");
        assert!(ramp.validate().is_ok());
        let err = ScenarioConfig { unseen: 1, ..ramp }.validate().unwrap_err().to_string();
        assert!(err.contains("scenario.unseen_ramp_steps") && err.contains("scenario.unseen to 2"), "{err}");
    }

    #[test]
    fn the_unseen_count_floor_and_the_exact_check_are_validated() {
        let three = ScenarioConfig { unseen: 3, unseen_min: 3, unseen_check: UnseenCheck::Exact, ..Default::default() };
        assert!(three.validate().is_ok());
        let err = ScenarioConfig { unseen_min: 4, ..three.clone() }.validate().unwrap_err().to_string();
        assert!(err.contains("scenario.unseen_min") && err.contains("from 1 to scenario.unseen (3)"), "{err}");
        let err = ScenarioConfig { unseen_min: 0, ..three.clone() }.validate().unwrap_err().to_string();
        assert!(err.contains("scenario.unseen_min"), "{err}");
        let err = ScenarioConfig { unseen: 0, ..three }.validate().unwrap_err().to_string();
        assert!(err.contains("scenario.unseen_check") && err.contains("scenario.unseen to 1"), "{err}");
        // Without unseen obstacles the floor is not read.
        assert!(ScenarioConfig { unseen_min: 5, ..Default::default() }.validate().is_ok());
    }

    #[test]
    fn a_map_without_hidden_goals_names_the_curriculum() {
        let open = World::new("open", 10.0, 10.0, vec![]).unwrap();
        let cfg = ScenarioConfig { out_of_sight: 1.0, ..ScenarioConfig::default() };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let err = cfg.sample(&open, 0.2, &mut rng).unwrap_err().to_string();
        assert!(err.contains("scenario.out_of_sight"), "{err}");
    }

    #[test]
    fn impossible_scenarios_fail_instead_of_looping() {
        let full =
            World::new("full", 2.0, 2.0, vec![crate::sim::world::Obstacle::Rect { min: [0.0, 0.0], max: [2.0, 2.0] }])
                .unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        assert!(ScenarioConfig::default().sample(&full, 0.2, &mut rng).is_err());
    }
}
