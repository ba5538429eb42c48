//! Unseen obstacles: small circles and boxes on or near a planned route that exist in the world
//! the robot drives and senses but not in the map its planner reads. This is the situation a
//! learned local planner is for, and the one the paper claims but does not measure.
//!
//! Placement is seeded and checked: no obstacle comes near the start or the goal, obstacles do
//! not overlap each other, and the shortest-path reference must still find a collision-free
//! way through the perturbed world, so every failure to arrive is the method's.

use rand::Rng;

use super::DistanceField;
use crate::error::{Error, Result};
use crate::planning::astar::OccupancyGrid;
use crate::planning::{Path, ReferenceConfig, reference_path};
use crate::sim::geometry::{CONTACT_TOLERANCE, Point, Real, Vector};
use crate::sim::world::{Obstacle, World};

/// Circle radii and box half-sides are drawn from this range, metres: a chair leg to a box,
/// about the robot's own size.
pub const SIZE_RANGE: (Real, Real) = (0.15, 0.3);
/// Largest sideways offset from the route, metres: "on or near" it.
pub const MAX_OFFSET: Real = 0.4;
/// Free distance kept between an obstacle and the start or goal, beyond the robot's radius,
/// metres, so the robot neither starts nor ends touching one.
pub const ENDPOINT_KEEPOUT: Real = 0.5;
/// Arc length ahead of a drawn point used for the route's direction there, metres.
const DIRECTION_STEP: Real = 0.05;
/// Draws per obstacle before a set is abandoned.
const DRAWS_PER_OBSTACLE: usize = 200;
/// Whole sets tried before giving up (a set fails when it closes every way through).
const SETS: usize = 100;
/// Most unseen obstacles one case accepts.
pub const MAX_UNSEEN: usize = 1_000;

/// The world the robot drives and senses: `known` plus the unseen obstacles.
pub fn driven_world(known: &World, unseen: &[Obstacle]) -> Result<World> {
    known
        .with_extra_obstacles(unseen)
        .map_err(|e| Error::Usage(format!("unseen obstacles on map {}: {e}", known.name())))
}

/// Places `n` obstacles along `route` (start to goal, on `known`) for a robot of `radius`,
/// leaving a collision-free way through; errors when no such set is found.
pub fn place<R: Rng + ?Sized>(
    known: &World,
    radius: Real,
    route: &Path,
    n: usize,
    reference: &ReferenceConfig,
    rng: &mut R,
) -> Result<Vec<Obstacle>> {
    if n > MAX_UNSEEN {
        return Err(Error::Usage(format!("--unseen {n}: at most {MAX_UNSEEN} unseen obstacles per case")));
    }
    let (Some(start), Some(goal)) = (route.start(), route.end()) else {
        return Err(Error::Usage("unseen obstacles need a route with a start and a goal".into()));
    };
    if let Some(set) = first_set(known, radius, route, n, SETS, rng, reference_check(radius, &start, &goal, reference))?
    {
        return Ok(set);
    }
    Err(Error::Usage(format!(
        "map {}: could not place {n} unseen obstacles near the route from ({:.2}, {:.2}) to ({:.2}, {:.2}) \
         while leaving a collision-free way through ({SETS} tries): ask for fewer",
        known.name(),
        start.x,
        start.y,
        goal.x,
        goal.y
    )))
}

/// Grid cell side of the way-through check of training's unseen obstacles, metres.
pub const TRAINING_GRID: Real = 0.1;
/// Candidate sets training tries for each number of obstacles before trying one fewer.
const TRAINING_SETS: usize = 10;

/// How a training or validation episode draws its unseen obstacles (`[scenario]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeDraw<'a> {
    /// Fewest obstacles an episode with them asks for (`scenario.unseen_min`, capped at `most`).
    pub least: usize,
    /// Most obstacles (`scenario.unseen`, or the curriculum's count by now); 0: none.
    pub most: usize,
    /// Fraction of episodes with obstacles (`scenario.unseen_share`).
    pub share: Real,
    /// The reference planner that routes and checks (`scenario.unseen_check = "exact"`), or
    /// `None` for the grid.
    pub exact: Option<&'a ReferenceConfig>,
}

/// The unseen obstacles of one training or validation episode from `start` to `goal` on
/// `known` as `draw` asks: none with probability `1 - share`, else `least` to `most` of them
/// (uniform), placed as [`place`] places them along a way from start to goal. Where that many
/// leave no way through, fewer; where start and goal are not joined, none. Draws nothing from
/// `rng` when `most` is 0, so configs without unseen obstacles keep their scenario streams.
///
/// With `exact` `None` (`scenario.unseen_check = "grid"`), unlike [`place`], the route and
/// the check that a way is left come from a [`TRAINING_GRID`] grid, not the exact shortest
/// path: cheap, but a gap that leaves the robot under a few centimetres a side seldom shows
/// on a 0.1 m grid, so such sets are redrawn; and a rare set the grid lets pass but the exact
/// geometry closes makes one episode a robot cannot finish. With `exact` the reference
/// planner routes and checks, as [`place`] does. With the defaults (1 to 3 obstacles, the
/// grid) training meets fewer squeezes than `eval --unseen 3` places: under 5 cm a side in
/// 20 and 15 of 100 draws on validation mazes and mixed worlds, against 36 and 24
/// (`examples/unseen_spare.rs` counts them; docs/generalist.md has the table).
pub fn draw_for_episode<R: Rng + ?Sized>(
    known: &World,
    radius: Real,
    start: &Point,
    goal: &Point,
    draw: &EpisodeDraw,
    rng: &mut R,
) -> Result<Vec<Obstacle>> {
    if draw.most == 0 || rng.random::<Real>() >= draw.share {
        return Ok(Vec::new());
    }
    let n = rng.random_range(draw.least.clamp(1, draw.most)..=draw.most);
    if let Some(reference) = draw.exact {
        return draw_exact(known, radius, start, goal, n, reference, rng);
    }
    let field = |world: &World| -> Result<DistanceField> {
        Ok(DistanceField::new(&OccupancyGrid::new(world, radius, TRAINING_GRID)?.into(), goal))
    };
    let Some(points) = field(known)?.descend(start, goal) else { return Ok(Vec::new()) };
    let route = Path::new(points);
    fewer_until_placed(known, radius, &route, n, TRAINING_SETS, rng, |w| Ok(field(w)?.reaches(start)))
}

/// [`draw_for_episode`] with the exact reference planner: `n` obstacles along the shortest
/// path on `known`, else fewer, else none (also where start and goal are not joined). Each
/// count gets as many candidate sets as [`place`] gives (`SETS`): the sets that survive many
/// tries are the ones that barely leave a way, so fewer tries would place fewer squeezes
/// than `eval` does.
fn draw_exact<R: Rng + ?Sized>(
    known: &World,
    radius: Real,
    start: &Point,
    goal: &Point,
    n: usize,
    reference: &ReferenceConfig,
    rng: &mut R,
) -> Result<Vec<Obstacle>> {
    let plan = reference_path(known, radius, start, goal, reference)?;
    let Some(route) = plan.path.filter(|_| plan.status.is_solved()) else { return Ok(Vec::new()) };
    fewer_until_placed(known, radius, &route, n, SETS, rng, reference_check(radius, start, goal, reference))
}

/// The way-through check `eval --unseen` places by: the exact reference planner still joins
/// `start` and `goal` for a disc of `radius` in the driven world.
fn reference_check<'a>(
    radius: Real,
    start: &'a Point,
    goal: &'a Point,
    reference: &'a ReferenceConfig,
) -> impl FnMut(&World) -> Result<bool> + 'a {
    move |world| Ok(reference_path(world, radius, start, goal, reference)?.status.is_solved())
}

/// The first accepted set of `n` obstacles ([`first_set`], `tries` candidates), else of one
/// fewer, and so on; none when not even one obstacle finds a place: training's episodes take
/// the crowd that fits rather than fail.
fn fewer_until_placed<R: Rng + ?Sized>(
    known: &World,
    radius: Real,
    route: &Path,
    n: usize,
    tries: usize,
    rng: &mut R,
    mut leaves_a_way: impl FnMut(&World) -> Result<bool>,
) -> Result<Vec<Obstacle>> {
    for k in (1..=n).rev() {
        if let Some(set) = first_set(known, radius, route, k, tries, rng, &mut leaves_a_way)? {
            return Ok(set);
        }
    }
    Ok(Vec::new())
}

/// The first of at most `tries` candidate sets of `n` obstacles along `route` whose world
/// `leaves_a_way` accepts (the exact planner for `eval --unseen`, a grid for training), or
/// `None`.
fn first_set<R: Rng + ?Sized>(
    known: &World,
    radius: Real,
    route: &Path,
    n: usize,
    tries: usize,
    rng: &mut R,
    mut leaves_a_way: impl FnMut(&World) -> Result<bool>,
) -> Result<Option<Vec<Obstacle>>> {
    for _ in 0..tries {
        let Some(set) = draw_set(known, radius, route, n, rng) else { continue };
        if leaves_a_way(&driven_world(known, &set)?)? {
            return Ok(Some(set));
        }
    }
    Ok(None)
}

/// One candidate set, or `None` when an obstacle found no place.
fn draw_set<R: Rng + ?Sized>(
    known: &World,
    radius: Real,
    route: &Path,
    n: usize,
    rng: &mut R,
) -> Option<Vec<Obstacle>> {
    let (start, goal) = (route.start()?, route.end()?);
    let length = route.length();
    let mut set: Vec<(Obstacle, Point, Real)> = Vec::with_capacity(n);
    'next: for _ in 0..n {
        for _ in 0..DRAWS_PER_OBSTACLE {
            let s = rng.random::<Real>() * length;
            let size = SIZE_RANGE.0 + rng.random::<Real>() * (SIZE_RANGE.1 - SIZE_RANGE.0);
            let angle = rng.random::<Real>() * std::f64::consts::TAU;
            let offset = (2.0 * rng.random::<Real>() - 1.0) * MAX_OFFSET;
            let circle = rng.random::<bool>();
            let on = route.point_at(s)?;
            let ahead = route.point_at(s + DIRECTION_STEP)?;
            let dir = ahead - on;
            let normal = if dir.norm() > 0.0 {
                Vector::new(-dir.y, dir.x) / dir.norm()
            } else {
                Vector::new(angle.cos(), angle.sin())
            };
            let c = on + normal * offset;
            // Bounding radius: the circle's, or the box's half-diagonal.
            let reach = if circle { size } else { size * std::f64::consts::SQRT_2 };
            let keep = reach + radius + ENDPOINT_KEEPOUT;
            // Centred in free space: an obstacle hidden inside a known one would test nothing.
            if (c - start).norm() < keep || (c - goal).norm() < keep || known.clearance(&c) <= CONTACT_TOLERANCE {
                continue;
            }
            if c.x - reach < 0.0 || c.y - reach < 0.0 || c.x + reach > known.width() || c.y + reach > known.height() {
                continue;
            }
            if set.iter().any(|(_, p, r)| (c - p).norm() < r + reach) {
                continue;
            }
            let obstacle = if circle {
                Obstacle::Circle { center: [c.x, c.y], radius: size }
            } else {
                Obstacle::Rect { min: [c.x - size, c.y - size], max: [c.x + size, c.y + size] }
            };
            set.push((obstacle, c, reach));
            continue 'next;
        }
        return None;
    }
    Some(set.into_iter().map(|(o, _, _)| o).collect())
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::*;

    /// Grid draws of 1 to `most` obstacles in `share` of the episodes.
    fn grid(most: usize, share: Real) -> EpisodeDraw<'static> {
        EpisodeDraw { least: 1, most, share, exact: None }
    }

    #[test]
    fn obstacles_sit_on_the_route_away_from_the_ends_and_leave_a_way() {
        let map = crate::sim::maps::load_map(std::path::Path::new("fe")).unwrap();
        let (start, goal) = (map.start.unwrap(), map.goal.unwrap());
        let cfg = ReferenceConfig::default();
        let route = reference_path(&map.world, 0.2, &start, &goal, &cfg).unwrap().path.unwrap();
        for seed in 0..5 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let set = place(&map.world, 0.2, &route, 4, &cfg, &mut rng).unwrap();
            assert_eq!(set.len(), 4);
            let world = map.world.with_extra_obstacles(&set).unwrap();
            assert!(world.is_free(&start, 0.2) && world.is_free(&goal, 0.2));
            assert!(set.iter().all(|o| !map.world.obstacles().contains(o)));
            assert!(reference_path(&world, 0.2, &start, &goal, &cfg).unwrap().status.is_solved());
            // Each obstacle is within the offset plus its size of the route.
            for o in &set {
                let (lo, hi) = o.bounds();
                let c = Point::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y));
                let near = (0..=400).any(|i| {
                    let p = route.point_at(route.length() * i as Real / 400.0).unwrap();
                    (p - c).norm() <= MAX_OFFSET + 0.05
                });
                assert!(near, "{o:?}");
            }
            // The same seed gives the same set.
            let mut again = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            assert_eq!(place(&map.world, 0.2, &route, 4, &cfg, &mut again).unwrap(), set);
        }
    }

    #[test]
    fn training_draws_leave_a_way_and_draw_nothing_when_off() {
        use rand::Rng;
        let map = crate::sim::maps::load_map(std::path::Path::new("fe")).unwrap();
        let (start, goal) = (map.start.unwrap(), map.goal.unwrap());
        // Off: no obstacle and the stream untouched, so configs without them keep their draws.
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut b = a.clone();
        assert!(draw_for_episode(&map.world, 0.2, &start, &goal, &grid(0, 1.0), &mut a).unwrap().is_empty());
        assert_eq!(a.random::<u64>(), b.random::<u64>());
        let mut counts = [0usize; 4];
        for seed in 0..24 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let set = draw_for_episode(&map.world, 0.2, &start, &goal, &grid(3, 1.0), &mut rng).unwrap();
            counts[set.len()] += 1;
            let world = map.world.with_extra_obstacles(&set).unwrap();
            assert!(world.is_free(&start, 0.2) && world.is_free(&goal, 0.2), "seed {seed}: {set:?}");
            // The grid check leaves a way the exact planner finds too.
            let plan = reference_path(&world, 0.2, &start, &goal, &ReferenceConfig::default()).unwrap();
            assert!(plan.status.is_solved(), "seed {seed}: {set:?} closes the way");
            let mut again = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            assert_eq!(draw_for_episode(&map.world, 0.2, &start, &goal, &grid(3, 1.0), &mut again).unwrap(), set);
        }
        assert_eq!(counts[0], 0, "share 1 always places some: {counts:?}");
        assert!(counts[1] > 0 && counts[3] > 0, "1 to 3 obstacles: {counts:?}");
        // Share 0: none.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        assert!(draw_for_episode(&map.world, 0.2, &start, &goal, &grid(3, 0.0), &mut rng).unwrap().is_empty());
    }

    #[test]
    fn exact_training_draws_leave_a_way_for_the_reference_planner() {
        use rand::Rng;
        let map = crate::sim::maps::load_map(std::path::Path::new("se")).unwrap();
        let (start, goal) = (map.start.unwrap(), map.goal.unwrap());
        let cfg = ReferenceConfig::default();
        let exact = EpisodeDraw { least: 1, most: 3, share: 1.0, exact: Some(&cfg) };
        let mut counts = [0usize; 4];
        for seed in 0..12 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let set = draw_for_episode(&map.world, 0.2, &start, &goal, &exact, &mut rng).unwrap();
            counts[set.len()] += 1;
            let world = map.world.with_extra_obstacles(&set).unwrap();
            assert!(world.is_free(&start, 0.2) && world.is_free(&goal, 0.2), "seed {seed}: {set:?}");
            assert!(reference_path(&world, 0.2, &start, &goal, &cfg).unwrap().status.is_solved(), "seed {seed}");
            let mut again = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            assert_eq!(draw_for_episode(&map.world, 0.2, &start, &goal, &exact, &mut again).unwrap(), set);
        }
        assert!(counts[1] > 0 && counts[3] > 0, "1 to 3 obstacles: {counts:?}");
        // `least` 3: three wherever three leave a way (SE's query leaves room for them).
        let three = EpisodeDraw { least: 3, ..exact };
        for seed in 0..4 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            assert_eq!(draw_for_episode(&map.world, 0.2, &start, &goal, &three, &mut rng).unwrap().len(), 3);
        }
        // Off draws nothing from the stream, exact or not.
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut b = a.clone();
        assert!(
            draw_for_episode(&map.world, 0.2, &start, &goal, &EpisodeDraw { most: 0, ..exact }, &mut a)
                .unwrap()
                .is_empty()
        );
        assert_eq!(a.random::<u64>(), b.random::<u64>());
    }

    #[test]
    fn a_corridor_too_narrow_to_block_partly_is_refused() {
        // A 0.5 m corridor: an obstacle of at least 0.3 m centred in it leaves at most 0.35 m,
        // too little for a 0.4 m robot.
        let walls = vec![
            Obstacle::Rect { min: [0.0, 0.0], max: [10.0, 1.75] },
            Obstacle::Rect { min: [0.0, 2.25], max: [10.0, 4.0] },
        ];
        let world = World::new("corridor", 10.0, 4.0, walls).unwrap();
        let route = Path::new(vec![Point::new(0.5, 2.0), Point::new(9.5, 2.0)]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let err = place(&world, 0.2, &route, 1, &ReferenceConfig::default(), &mut rng).unwrap_err();
        assert!(err.to_string().contains("ask for fewer"), "{err}");
    }
}
