//! Planners on the paper's maps and on hand-made worlds: paths are collision-free under an
//! independent check, seeded success rates, lengths against the reference, failure statuses,
//! corner counting and pure pursuit.

use std::path::Path as FsPath;
use std::time::{Duration, Instant};

use prm_ddpg::drive::{DriveLimits, Outcome, PursuitConfig, pursue};
use prm_ddpg::planning::*;
use prm_ddpg::sim::geometry::{Point, Real};
use prm_ddpg::sim::maps::{Map, load_map};
use prm_ddpg::sim::robot::{DiffDrive, Pose, RobotConfig};
use prm_ddpg::sim::world::{Obstacle, World};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const R: Real = 0.2;
/// Sampling step of the independent collision check, metres.
const CHECK_STEP: Real = 0.005;
/// Seeds of the statistical tests.
const SEEDS: u64 = 50;
/// A bound that only a hang would exceed (termination, not speed: speed lives in benches).
const TERMINATES_WITHIN: Duration = Duration::from_secs(30);

fn map(name: &str) -> Map {
    load_map(FsPath::new(name)).expect("built-in map")
}

fn query(m: &Map) -> (Point, Point) {
    (m.start.expect("start"), m.goal.expect("goal"))
}

/// Independent check: the path starts and ends at the query and every point sampled every
/// `CHECK_STEP` along it has clearance at least the radius (tangency within 1e-9 allowed).
fn assert_valid(world: &World, path: &Path, start: &Point, goal: &Point, what: &str) {
    assert_eq!(path.start().as_ref(), Some(start), "{what}: path does not start at the start");
    assert_eq!(path.end().as_ref(), Some(goal), "{what}: path does not end at the goal");
    for w in path.points.windows(2) {
        let n = ((w[1] - w[0]).norm() / CHECK_STEP).ceil().max(1.0) as usize;
        for k in 0..=n {
            let p = w[0] + (w[1] - w[0]) * (k as Real / n as Real);
            let c = world.clearance(&p);
            assert!(c >= R - 1e-9, "{what}: point {p:?} has clearance {c} < {R}");
        }
    }
}

fn reference_length(m: &Map) -> Real {
    let (s, g) = query(m);
    let plan = reference_path(&m.world, R, &s, &g, &ReferenceConfig::default()).expect("reference");
    plan.path.expect("reference solves").length()
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

#[test]
fn reference_lengths_match_independent_values() {
    // Computed independently (exact to 1 cm): FE 17.08 m, SE 13.76 m; circumscribing polygons
    // land a little above, never below.
    let fe = reference_length(&map("fe"));
    let se = reference_length(&map("se"));
    assert!((17.075..=17.095).contains(&fe), "FE reference {fe}");
    assert!((13.755..=13.775).contains(&se), "SE reference {se}");
    // Finer polygons converge from above: 32 sides is longer than 128, by under 1 cm.
    for name in ["fe", "se"] {
        let m = map(name);
        let (s, g) = query(&m);
        let coarse = reference_path(&m.world, R, &s, &g, &ReferenceConfig { sides: 32 }).unwrap();
        let coarse = coarse.path.unwrap();
        let fine = reference_length(&m);
        assert!(
            coarse.length() >= fine - 1e-9 && coarse.length() - fine < 0.01,
            "{name}: {} vs {fine}",
            coarse.length()
        );
        assert_valid(&m.world, &coarse, &s, &g, "reference 32");
    }
}

#[test]
fn reference_path_is_valid_and_touches_obstacles() {
    for name in ["fe", "se"] {
        let m = map(name);
        let (s, g) = query(&m);
        let plan = reference_path(&m.world, R, &s, &g, &ReferenceConfig::default()).unwrap();
        assert_eq!(plan.status, PlanStatus::Solved);
        let path = plan.path.unwrap();
        assert_valid(&m.world, &path, &s, &g, "reference");
        // A shortest path is taut: it wraps obstacles, so its exact clearance is the radius
        // up to the polygon approximation (vertices lie at most rho (sec(pi/N) - 1) outside).
        let c = path.min_clearance(&m.world);
        assert!((R - 1e-9..R + 1e-3).contains(&c), "{name}: clearance {c}");
    }
}

#[test]
fn prm_solves_98_percent_over_50_seeds() {
    for name in ["fe", "se"] {
        let m = map(name);
        let (s, g) = query(&m);
        let best = reference_length(&m);
        let mut solved = 0;
        for seed in 0..SEEDS {
            let mut rng = rng(seed);
            let mut prm = Prm::build(&m.world, R, &PrmConfig::default(), &mut rng);
            let plan = prm.query(&s, &g, &mut rng);
            if let Some(path) = &plan.path {
                solved += 1;
                assert_valid(&m.world, path, &s, &g, &format!("prm {name} seed {seed}"));
                assert!(path.length() >= best, "prm {name} seed {seed}: {} < reference {best}", path.length());
            }
        }
        assert!(solved * 100 >= 98 * SEEDS, "prm {name}: {solved}/{SEEDS}");
    }
}

#[test]
fn rrt_solves_98_percent_over_50_seeds() {
    for name in ["fe", "se"] {
        let m = map(name);
        let (s, g) = query(&m);
        let best = reference_length(&m);
        let mut solved = 0;
        for seed in 0..SEEDS {
            let out = rrt(&m.world, R, &s, &g, &RrtConfig::default(), &mut rng(seed));
            if let Some(path) = &out.plan.path {
                solved += 1;
                assert_valid(&m.world, path, &s, &g, &format!("rrt {name} seed {seed}"));
                assert!(path.length() >= best, "rrt {name} seed {seed}: {} < {best}", path.length());
                // Every tree edge is a collision-free motion too.
                assert!(out.tree.edges().iter().all(|(a, b)| m.world.segment_free(a, b, R)));
            }
        }
        assert!(solved * 100 >= 98 * SEEDS, "rrt {name}: {solved}/{SEEDS}");
    }
}

#[test]
fn astar_always_solves_with_8_and_16_neighbours() {
    for name in ["fe", "se"] {
        let m = map(name);
        let (s, g) = query(&m);
        let best = reference_length(&m);
        let mut lengths = Vec::new();
        for connectivity in [8, 16] {
            let astar = GridAstar::new(&m.world, R, &AstarConfig { connectivity, ..AstarConfig::default() }).unwrap();
            let plan = astar.plan(&s, &g);
            let path = plan.path.unwrap_or_else(|| panic!("astar {connectivity} on {name}: {}", plan.status));
            assert_valid(&m.world, &path, &s, &g, &format!("astar {connectivity} {name}"));
            assert!(path.length() >= best);
            lengths.push(path.length());
        }
        // Knight moves cut the 8-connected staircase.
        assert!(lengths[1] < lengths[0], "{name}: {lengths:?}");
    }
}

#[test]
fn occupancy_grid_equals_one_clearance_query_per_cell() {
    let m = map("se");
    let grid = OccupancyGrid::new(&m.world, R, 0.1).unwrap();
    let (nx, ny) = grid.dims();
    for j in 0..ny {
        for i in 0..nx {
            let want = m.world.is_free(&grid.center(i, j), R);
            assert_eq!(grid.is_free(i as i64, j as i64), want, "cell ({i}, {j})");
        }
    }
    assert!(grid.queries() < nx * ny / 2, "{} queries for {} cells", grid.queries(), nx * ny);
}

#[test]
fn smoothed_paths_are_valid_and_not_below_the_reference() {
    let mut config = PlannerConfig::default();
    config.smoothing.enabled = true;
    for name in ["fe", "se"] {
        let m = map(name);
        let (s, g) = query(&m);
        let best = reference_length(&m);
        for kind in [PlannerKind::Prm, PlannerKind::Rrt, PlannerKind::Astar] {
            for seed in 0..5 {
                let out = plan_once(kind, &m.world, R, &config, &s, &g, &mut rng(seed)).unwrap();
                let Some(path) = &out.plan.path else { continue };
                assert_valid(&m.world, path, &s, &g, &format!("smoothed {kind} {name}"));
                assert!(path.length() <= out.raw_length.unwrap() + 1e-12);
                // A valid path can undercut the polygon reference only by its error bound.
                assert!(path.length() >= best - 2e-3, "smoothed {kind} {name}: {} < {best}", path.length());
            }
        }
    }
}

#[test]
fn prm_query_leaves_the_roadmap_as_it_was() {
    let m = map("fe");
    let (s, g) = query(&m);
    // Seed 1 solves without growth (checked below by the node count).
    let mut r = rng(1);
    let mut prm = Prm::build(&m.world, R, &PrmConfig::default(), &mut r);
    let (nodes, edges) = (prm.nodes().to_vec(), prm.edges());
    let first = prm.query(&s, &g, &mut r);
    assert!(first.status.is_solved());
    assert_eq!(prm.nodes(), nodes.as_slice(), "query must not grow a roadmap that already solves");
    assert_eq!(prm.edges(), edges);
    // Many queries on one roadmap, with the same answer for the same query.
    let second = prm.query(&s, &g, &mut r);
    assert_eq!(first.path, second.path);
    let other = prm.query(&Point::new(18.0, 2.0), &Point::new(2.0, 13.0), &mut r);
    if let Some(p) = &other.path {
        assert_valid(&m.world, p, &Point::new(18.0, 2.0), &Point::new(2.0, 13.0), "second query");
    }
}

#[test]
fn prm_variants_and_rrt_star_solve() {
    let m = map("fe");
    let (s, g) = query(&m);
    let variants = [
        PrmConfig { k_nearest: 10, connection_distance: 6.0, ..PrmConfig::default() },
        PrmConfig { star: true, ..PrmConfig::default() },
    ];
    for cfg in &variants {
        for seed in 0..5 {
            let mut r = rng(seed);
            let mut prm = Prm::build(&m.world, R, cfg, &mut r);
            let plan = prm.query(&s, &g, &mut r);
            let path = plan.path.unwrap_or_else(|| panic!("{cfg:?} seed {seed}: {}", plan.status));
            assert_valid(&m.world, &path, &s, &g, "prm variant");
        }
    }
    // RRT* improves on RRT: compare medians over a few seeds.
    let star = RrtConfig { star: true, max_iterations: 3000, ..RrtConfig::default() };
    let (mut plain, mut better) = (Vec::new(), Vec::new());
    for seed in 0..7 {
        let a = rrt(&m.world, R, &s, &g, &RrtConfig::default(), &mut rng(seed)).plan.path.unwrap();
        let b = rrt(&m.world, R, &s, &g, &star, &mut rng(seed)).plan.path.unwrap();
        assert_valid(&m.world, &b, &s, &g, "rrt*");
        plain.push(a.length());
        better.push(b.length());
    }
    plain.sort_by(Real::total_cmp);
    better.sort_by(Real::total_cmp);
    assert!(better[3] < plain[3], "rrt* median {} vs rrt {}", better[3], plain[3]);
}

#[test]
fn same_seed_same_path() {
    let m = map("se");
    let (s, g) = query(&m);
    let config = PlannerConfig::default();
    for kind in PlannerKind::ALL {
        let a = plan_once(kind, &m.world, R, &config, &s, &g, &mut rng(7)).unwrap();
        let b = plan_once(kind, &m.world, R, &config, &s, &g, &mut rng(7)).unwrap();
        assert_eq!(a.plan.path, b.plan.path, "{kind}");
    }
}

/// A 10 m x 10 m world whose goal (8, 8) is boxed in by four thin walls.
fn walled_in() -> World {
    let rect = |a: [Real; 2], b: [Real; 2]| Obstacle::Rect { min: a, max: b };
    World::new(
        "walled",
        10.0,
        10.0,
        vec![
            rect([7.0, 7.0], [9.0, 7.2]),
            rect([7.0, 8.8], [9.0, 9.0]),
            rect([7.0, 7.0], [7.2, 9.0]),
            rect([8.8, 7.0], [9.0, 9.0]),
        ],
    )
    .unwrap()
}

/// Runs every planner on one query and returns the statuses, checking each ends in time.
fn statuses(world: &World, s: &Point, g: &Point) -> Vec<(PlannerKind, PlanStatus)> {
    let config = PlannerConfig::default();
    PlannerKind::ALL
        .iter()
        .map(|&kind| {
            let t = Instant::now();
            let out = plan_once(kind, world, R, &config, s, g, &mut rng(0)).unwrap();
            assert!(t.elapsed() < TERMINATES_WITHIN, "{kind} took {:?}", t.elapsed());
            (kind, out.plan.status)
        })
        .collect()
}

#[test]
fn bad_queries_get_their_status_promptly() {
    let m = map("fe");
    let (s, g) = query(&m);
    // Start inside the first rectangle, goal outside the map, goal too near a wall.
    for (kind, st) in statuses(&m.world, &Point::new(4.0, 4.0), &g) {
        assert_eq!(st, PlanStatus::StartInvalid, "{kind}");
    }
    for (kind, st) in statuses(&m.world, &s, &Point::new(25.0, 4.0)) {
        assert_eq!(st, PlanStatus::GoalInvalid, "{kind}");
    }
    for (kind, st) in statuses(&m.world, &s, &Point::new(19.9, 4.0)) {
        assert_eq!(st, PlanStatus::GoalInvalid, "{kind}");
    }
    for (kind, st) in statuses(&m.world, &Point::new(f64::NAN, 1.0), &g) {
        assert_eq!(st, PlanStatus::StartInvalid, "{kind}");
    }
    // A walled-in goal: exhaustive planners prove it, sampling planners run out of budget.
    let w = walled_in();
    for (kind, st) in statuses(&w, &Point::new(1.0, 1.0), &Point::new(8.0, 8.0)) {
        let want = if kind.proves_no_path() { PlanStatus::NoPath } else { PlanStatus::BudgetExhausted };
        assert_eq!(st, want, "{kind}");
    }
}

#[test]
fn a_world_with_nothing_free_terminates() {
    let w = World::new("full", 5.0, 5.0, vec![Obstacle::Rect { min: [-1.0, -1.0], max: [6.0, 6.0] }]).unwrap();
    let t = Instant::now();
    let prm = Prm::build(&w, R, &PrmConfig::default(), &mut rng(0));
    assert!(prm.nodes().is_empty());
    let grid = OccupancyGrid::new(&w, R, 0.05).unwrap();
    assert_eq!(grid.free_cells(), 0);
    for (kind, st) in statuses(&w, &Point::new(1.0, 1.0), &Point::new(4.0, 4.0)) {
        assert_eq!(st, PlanStatus::StartInvalid, "{kind}");
    }
    // A map narrower than the robot: also nothing free, without any obstacle.
    let thin = World::new("thin", 5.0, 0.3, vec![]).unwrap();
    assert!(Prm::build(&thin, R, &PrmConfig::default(), &mut rng(0)).nodes().is_empty());
    assert!(t.elapsed() < TERMINATES_WITHIN);
}

/// Regression: RRT with the start already at the goal grew its tree 0.5 m away and back,
/// returning a path of 1 m for a query of length 0.
#[test]
fn a_start_at_the_goal_gives_a_path_of_length_zero() {
    let m = map("fe");
    let s = m.start.unwrap();
    let config = PlannerConfig::default();
    for kind in PlannerKind::ALL {
        let out = plan_once(kind, &m.world, R, &config, &s, &s, &mut rng(3)).unwrap();
        assert_eq!(out.plan.status, PlanStatus::Solved, "{kind}");
        let path = out.plan.path.unwrap();
        assert!(path.length() < 1e-9 && path.points.len() >= 2, "{kind}: {path:?}");
        assert!(path.length().is_sign_positive(), "{kind}: length {}", path.length());
    }
}

fn pts(v: &[(Real, Real)]) -> Vec<Point> {
    v.iter().map(|&(x, y)| Point::new(x, y)).collect()
}

#[test]
fn corners_of_hand_made_polylines() {
    let c = CornerConfig::default();
    // Straight, with wiggles below the 0.1 m tolerance: none.
    assert_eq!(count_corners(&pts(&[(0.0, 0.0), (1.0, 0.04), (2.0, -0.03), (3.0, 0.0)]), &c), 0);
    // One right angle.
    assert_eq!(count_corners(&pts(&[(0.0, 0.0), (3.0, 0.0), (3.0, 3.0)]), &c), 1);
    // A zigzag of three turns, with a repeated point (a robot standing still).
    let zig = pts(&[(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (2.0, 2.0), (4.0, 2.0), (4.0, 4.0)]);
    assert_eq!(count_corners(&zig, &c), 3);
    // 10 degrees is not a corner, 20 degrees is.
    let turn = |deg: Real| {
        let a = deg.to_radians();
        pts(&[(0.0, 0.0), (5.0, 0.0), (5.0 + 5.0 * a.cos(), 5.0 * a.sin())])
    };
    assert_eq!(count_corners(&turn(10.0), &c), 0);
    assert_eq!(count_corners(&turn(20.0), &c), 1);
    // The threshold is configurable.
    assert_eq!(count_corners(&turn(10.0), &CornerConfig { angle_deg: 5.0, ..c.clone() }), 1);
    // Degenerate inputs.
    assert_eq!(count_corners(&[], &c), 0);
    assert_eq!(count_corners(&pts(&[(1.0, 1.0)]), &c), 0);
}

#[test]
fn corners_of_a_sampled_circle_arc() {
    let c = CornerConfig::default();
    let arc = |radius: Real, degrees: Real| -> Vec<Point> {
        (0..=2000)
            .map(|k| {
                let a = (k as Real / 2000.0) * degrees.to_radians();
                Point::new(radius * a.cos(), radius * a.sin())
            })
            .collect()
    };
    // RDP halves the arc while a chord's sagitta exceeds 0.1 m. Radius 2 m, 90 degrees:
    // 45-degree chords have sagitta 2 (1 - cos 22.5) = 0.152 m, 22.5-degree chords 0.038 m:
    // 4 chords, 3 vertices turning 22.5 degrees each.
    assert_eq!(count_corners(&arc(2.0, 90.0), &c), 3);
    // Radius 1 m: 45-degree chords already fit (sagitta 0.076 m): one vertex turning 45.
    assert_eq!(count_corners(&arc(1.0, 90.0), &c), 1);
    // A gentle quarter circle of radius 50 m: chords of 5.6 degrees, turning below the
    // 15 degree threshold: no corners, however many samples it has.
    assert_eq!(count_corners(&arc(50.0, 90.0), &c), 0);
    // A tight U-turn of radius 0.3 m: one chord pair, 1 corner.
    let u = count_corners(&arc(0.3, 180.0), &c);
    assert!((1..=2).contains(&u), "{u}");
}

fn open_world() -> World {
    World::new("open", 10.0, 10.0, vec![]).unwrap()
}

fn robot() -> DiffDrive {
    DiffDrive::new(RobotConfig::default())
}

#[test]
fn pursuit_drives_a_straight_path_to_the_goal() {
    let w = open_world();
    let path = Path::new(pts(&[(1.0, 5.0), (9.0, 5.0)]));
    let d = pursue(&w, &robot(), &path, path.start_pose().unwrap(), &PursuitConfig::default(), &DriveLimits::default());
    assert_eq!(d.outcome, Outcome::Arrived);
    // It stops at the goal tolerance: 8 m - 0.2 m at 0.3 m/s, within one step.
    assert!((d.length - 7.8).abs() <= 0.03 + 1e-9, "{}", d.length);
    let t = d.arrival_time().unwrap();
    assert!((t - d.length / 0.3).abs() < 1e-9, "{t}");
    assert!(d.trajectory.iter().all(|p| (p.y - 5.0).abs() < 1e-9));
    assert_eq!(d.path().corners(&CornerConfig::default()), 0);
}

#[test]
fn pursuit_drives_an_l_past_an_obstacle_without_collision() {
    // An obstacle fills the inside of the L, 1.2 m from both legs.
    let w = World::new("l", 10.0, 10.0, vec![Obstacle::Rect { min: [0.0, 2.2], max: [6.8, 10.0] }]).unwrap();
    let path = Path::new(pts(&[(1.0, 1.0), (8.0, 1.0), (8.0, 9.0)]));
    let d = pursue(&w, &robot(), &path, path.start_pose().unwrap(), &PursuitConfig::default(), &DriveLimits::default());
    assert_eq!(d.outcome, Outcome::Arrived, "ended at {:?}", d.trajectory.last());
    assert!(!d.collided());
    let driven = d.path();
    assert!(driven.min_clearance(&w) >= R);
    // Cutting the corner makes the drive shorter than the path, but not by much.
    assert!(d.length < path.length() && d.length > path.length() - 1.5, "{}", d.length);
    // The smooth turn counts as 1 to 3 corners depending on its radius (see the arc test).
    let corners = driven.corners(&CornerConfig::default());
    assert!((1..=3).contains(&corners), "{corners}");
}

#[test]
fn pursuit_reports_collision_and_time_out() {
    // A path straight through a wall: the robot stops at the first colliding step.
    let w = World::new("wall", 10.0, 10.0, vec![Obstacle::Rect { min: [4.0, 0.0], max: [5.0, 10.0] }]).unwrap();
    let path = Path::new(pts(&[(1.0, 5.0), (9.0, 5.0)]));
    let d = pursue(&w, &robot(), &path, path.start_pose().unwrap(), &PursuitConfig::default(), &DriveLimits::default());
    assert_eq!(d.outcome, Outcome::Collided);
    let last = d.trajectory.last().unwrap();
    assert!(last.x > 3.7 && last.x < 3.9, "{last:?}");
    // Too little time.
    let short = DriveLimits { time_limit_s: 5.0, ..DriveLimits::default() };
    let d = pursue(&open_world(), &robot(), &path, path.start_pose().unwrap(), &PursuitConfig::default(), &short);
    assert_eq!(d.outcome, Outcome::TimedOut);
    assert!((d.time_s - 5.0).abs() < 1e-9);
    // Starting backwards: it turns round and still arrives.
    let d = pursue(
        &open_world(),
        &robot(),
        &path,
        Pose::new(1.0, 5.0, std::f64::consts::PI),
        &PursuitConfig::default(),
        &DriveLimits::default(),
    );
    assert_eq!(d.outcome, Outcome::Arrived);
}

#[test]
fn planner_config_rejects_bad_values() {
    use prm_ddpg::validate::Validate;
    assert!(PlannerConfig::default().validate().is_ok());
    let mut c = PlannerConfig::default();
    c.astar.connectivity = 6;
    assert!(c.validate().unwrap_err().to_string().contains("planner.astar.connectivity"));
    let mut c = PlannerConfig::default();
    c.prm.nodes = 5000;
    assert!(c.validate().unwrap_err().to_string().contains("planner.prm.nodes"));
    let mut c = PlannerConfig::default();
    c.reference.sides = 30;
    assert!(c.validate().is_err());
    let toml = "[prm]\nnodes = 50\n";
    let c: PlannerConfig = toml::from_str(toml).unwrap();
    assert_eq!((c.prm.nodes, c.prm.connection_distance), (50, 3.0));
    assert!(toml::from_str::<PlannerConfig>("[prm]\nnodez = 50\n").is_err());
    let mut c = PlannerConfig::default();
    c.ga.tournament = c.ga.population + 1;
    assert!(c.validate().unwrap_err().to_string().contains("planner.ga.tournament"));
    let mut c = PlannerConfig::default();
    c.aco.tau_min = c.aco.tau_max * 2.0;
    assert!(c.validate().unwrap_err().to_string().contains("planner.aco.tau_min"));
    assert!(toml::from_str::<PlannerConfig>("[aco]\nant = 5\n").is_err());
    // Fallback margins must shrink below the margin, largest first, and stay few.
    for bad in [vec![0.15], vec![0.0, 0.05], vec![-0.1], vec![0.1; 9]] {
        let c = PlannerConfig { fallback_margins: bad.clone(), ..PlannerConfig::default() };
        let e = c.validate().expect_err(&format!("{bad:?} accepted")).to_string();
        assert!(e.contains("planner.fallback_margins"), "{e}");
    }
    let c = PlannerConfig { fallback_margins: vec![0.05, 0.0], ..PlannerConfig::default() };
    assert!(c.validate().is_ok());
    assert_eq!(c.margins().collect::<Vec<_>>(), vec![0.15, 0.05, 0.0]);
    assert_eq!(c.smallest_margin(), 0.0);
}

/// A wall across a 6 m x 4 m room with one gap 0.56 m wide: room for the robot's 0.4 m disc,
/// none for it plus a margin of 0.1 m or more.
fn narrow_gap() -> World {
    let rect = |a: [Real; 2], b: [Real; 2]| Obstacle::Rect { min: a, max: b };
    World::new("gap", 6.0, 4.0, vec![rect([2.9, 0.0], [3.1, 1.72]), rect([2.9, 2.28], [3.1, 4.0])]).unwrap()
}

/// With fallback margins a query the margin closes is planned with the largest fallback that
/// opens it, is timed over both attempts, and keeps a valid path for the robot itself; a
/// query the margin leaves open keeps the margin; without fallbacks the gap stays closed.
#[test]
fn fallback_margins_open_a_gap_only_the_robot_fits() {
    let world = narrow_gap();
    let (s, g) = (Point::new(1.0, 2.0), Point::new(5.0, 2.0));
    let strict = PlannerConfig::default();
    let relaxed = PlannerConfig { fallback_margins: vec![0.1, 0.0], ..PlannerConfig::default() };
    for kind in [PlannerKind::Prm, PlannerKind::Rrt, PlannerKind::Astar] {
        let mut attempts = Vec::new();
        let out = plan_relaxing(kind, &relaxed, R, |radius| {
            attempts.push(radius);
            plan_once(kind, &world, radius, &relaxed, &s, &g, &mut rng(1))
        })
        .unwrap();
        let path = out.plan.path.as_ref().unwrap_or_else(|| panic!("{kind}: {}", out.plan.status));
        assert_valid(&world, path, &s, &g, &format!("{kind} relaxed"));
        assert_eq!(out.margin, Some(0.0), "{kind}: attempts {attempts:?}");
        assert_eq!(attempts.len(), 3, "{kind}: {attempts:?}");
        assert!((attempts[0] - (R + 0.15)).abs() < 1e-12 && (attempts[2] - R).abs() < 1e-12);
        let strict_out =
            plan_relaxing(kind, &strict, R, |radius| plan_once(kind, &world, radius, &strict, &s, &g, &mut rng(1)))
                .unwrap();
        assert!(!strict_out.plan.status.is_solved(), "{kind} planned through a gap narrower than its margin");
        assert_eq!(strict_out.margin, Some(0.15));
    }
    // Timing sums the attempts: a planner that takes a known time per attempt.
    let mut calls = 0;
    let timed = plan_relaxing(PlannerKind::Prm, &relaxed, R, |radius| {
        calls += 1;
        let mut p = plan_once(PlannerKind::Prm, &world, radius, &relaxed, &s, &g, &mut rng(1))?;
        p.setup_time_s = 1.0;
        p.plan.planning_time_s = 2.0;
        Ok(p)
    })
    .unwrap();
    assert_eq!((calls, timed.setup_time_s, timed.plan.planning_time_s), (3, 3.0, 6.0));
    // Open room: the first attempt, with the full margin.
    let open = World::new("open", 6.0, 4.0, Vec::new()).unwrap();
    let mut calls = 0;
    let out = plan_relaxing(PlannerKind::Prm, &relaxed, R, |radius| {
        calls += 1;
        plan_once(PlannerKind::Prm, &open, radius, &relaxed, &s, &g, &mut rng(1))
    })
    .unwrap();
    assert_eq!((calls, out.margin), (1, Some(0.15)));
    // The reference plans for the robot itself: once, margin 0.
    let reference = plan_relaxing(PlannerKind::Reference, &relaxed, R, |radius| {
        plan_once(PlannerKind::Reference, &world, radius, &relaxed, &s, &g, &mut rng(1))
    })
    .unwrap();
    assert_eq!(reference.margin, Some(0.0));
    assert!(reference.plan.status.is_solved());
}

/// GA and ACO search the 8-connected grid A* searches: on an open map and on FE their paths
/// are valid, never shorter than A*'s on the same grid (its optimum there, up to the links to
/// start and goal), and not far above it.
#[test]
fn ga_and_aco_solve_on_the_grid_a_star_searches() {
    let open = World::new("open", 10.0, 10.0, vec![]).unwrap();
    let fe = map("fe");
    let cases =
        [(&open, Point::new(1.0, 1.0), Point::new(9.0, 7.5), 1.05), (&fe.world, query(&fe).0, query(&fe).1, 1.6)];
    let mut config = PlannerConfig::default();
    config.astar.resolution = config.ga.resolution;
    assert_eq!(config.ga.resolution, config.aco.resolution, "both search one grid");
    for (world, s, g, slack) in cases {
        let best = plan_once(PlannerKind::Astar, world, R, &config, &s, &g, &mut rng(0)).unwrap();
        let best = best.plan.path.unwrap().length();
        for kind in [PlannerKind::Ga, PlannerKind::Aco] {
            for seed in 0..3 {
                let out = plan_once(kind, world, R, &config, &s, &g, &mut rng(seed)).unwrap();
                let path = out.plan.path.unwrap_or_else(|| panic!("{kind} seed {seed}: {}", out.plan.status));
                assert_valid(world, &path, &s, &g, &format!("{kind} seed {seed}"));
                let len = path.length();
                // The links to start and goal may differ from A*'s by at most a cell diagonal.
                let cell = config.ga.resolution * std::f64::consts::SQRT_2;
                assert!(len >= best - cell, "{kind} seed {seed}: {len} below A*'s {best}");
                assert!(len <= slack * best, "{kind} seed {seed}: {len} vs A*'s {best}");
            }
        }
    }
}

#[test]
fn exact_min_clearance_agrees_with_dense_sampling() {
    let m = map("se");
    let (s, g) = query(&m);
    for seed in 0..5 {
        let path = rrt(&m.world, R, &s, &g, &RrtConfig::default(), &mut rng(seed)).plan.path.unwrap();
        let exact = path.min_clearance(&m.world);
        let mut sampled = Real::INFINITY;
        for w in path.points.windows(2) {
            let n = ((w[1] - w[0]).norm() / 1e-3).ceil() as usize;
            for k in 0..=n {
                sampled = sampled.min(m.world.clearance(&(w[0] + (w[1] - w[0]) * (k as Real / n as Real))));
            }
        }
        // Sampling can only miss the minimum, by at most half a step.
        assert!(exact <= sampled + 1e-12 && exact >= sampled - 5e-4, "seed {seed}: {exact} vs {sampled}");
    }
}

#[test]
fn reference_handles_polygons_and_obstacles_on_the_wall() {
    let w = World::new(
        "poly",
        12.0,
        8.0,
        vec![
            // Clockwise input is fine.
            Obstacle::Polygon { points: vec![[4.0, 1.0], [5.0, 6.0], [6.0, 1.5]] },
            Obstacle::Rect { min: [8.0, 0.0], max: [9.0, 5.0] },
            Obstacle::Circle { center: [2.5, 6.0], radius: 0.8 },
        ],
    )
    .unwrap();
    let (s, g) = (Point::new(1.0, 1.0), Point::new(11.0, 1.0));
    let plan = reference_path(&w, R, &s, &g, &ReferenceConfig::default()).unwrap();
    let path = plan.path.expect("solves");
    assert_valid(&w, &path, &s, &g, "reference on polygons");
    let astar = GridAstar::new(&w, R, &AstarConfig { connectivity: 16, ..AstarConfig::default() }).unwrap();
    let grid_path = astar.plan(&s, &g).path.expect("astar solves");
    assert!(path.length() <= grid_path.length(), "{} > {}", path.length(), grid_path.length());
    // And no shortcut of it exists.
    assert!(shortcut(&w, R, &path, 10_000).length() >= path.length() - 1e-9);
}

/// PRM-RL's roadmap check (`Prm::query_drivable`): a path keeps only edges the local planner
/// drives, each edge is asked at most once, and a planner that drives nothing ends the query
/// within its check budget.
#[test]
fn drivable_prm_drops_the_edges_the_local_planner_fails() {
    let m = load_map(FsPath::new("configs/maps/fe.toml")).unwrap();
    let (s, g) = query(&m);
    // A local planner that cannot drive any edge with an end point in a band across FE, 2 m
    // wide: narrower than the 3 m connection distance, so edges can jump it.
    let fails = |p: &Point| (9.0..11.0).contains(&p.x);
    let mut asked = std::collections::HashSet::new();
    let mut repeats = 0;
    let mut r = rng(3);
    let mut prm = Prm::build(&m.world, R, &PrmConfig::default(), &mut r);
    let (plan, checks) = prm.query_drivable(&s, &g, &mut r, 1000, |a, b| {
        if !asked.insert([a.x.to_bits(), a.y.to_bits(), b.x.to_bits(), b.y.to_bits()]) {
            repeats += 1;
        }
        !(fails(a) || fails(b))
    });
    assert_eq!(repeats, 0, "an edge was driven twice");
    assert_eq!(checks.checked, asked.len());
    let path = plan.path.as_ref().unwrap_or_else(|| panic!("{} after {checks:?}", plan.status));
    assert_valid(&m.world, path, &s, &g, "drivable prm");
    assert!(path.points.iter().all(|p| !fails(p)), "a refused node is on the path: {:?}", path.points);
    assert!(checks.dropped > 0, "the plain shortest route crosses the band: {checks:?}");
    // The same roadmap without the check plans through the band.
    let mut plain = Prm::build(&m.world, R, &PrmConfig::default(), &mut rng(3));
    let through = plain.query(&s, &g, &mut rng(3)).path.expect("plain PRM solves FE");
    assert!(through.points.iter().any(fails));
    // Nothing drivable: the query gives up within its budget, as budget_exhausted.
    let mut prm = Prm::build(&m.world, R, &PrmConfig::default(), &mut rng(3));
    let (plan, checks) = prm.query_drivable(&s, &g, &mut rng(3), 25, |_, _| false);
    assert_eq!(plan.status, PlanStatus::BudgetExhausted);
    assert!(checks.checked <= 25, "{checks:?}");
}

/// The widest disc with a way through the narrow gap is the gap's half-width, found to within
/// the bisection's step below it; a wall without a gap has no way; an open room reaches the
/// span's end.
#[test]
fn widest_radius_measures_the_room_the_best_way_leaves() {
    let cfg = ReferenceConfig::default();
    let (s, g) = (Point::new(1.0, 2.0), Point::new(5.0, 2.0));
    let widest = widest_radius(&narrow_gap(), R, &s, &g, &cfg, 0.2).unwrap().unwrap();
    assert!((0.28 - 0.2 / 128.0 - 1e-9..=0.28 + 1e-9).contains(&widest), "{widest}");
    let closed = World::new("wall", 6.0, 4.0, vec![Obstacle::Rect { min: [2.9, 0.0], max: [3.1, 4.0] }]).unwrap();
    assert_eq!(widest_radius(&closed, R, &s, &g, &cfg, 0.2).unwrap(), None);
    let open = World::new("open", 6.0, 4.0, vec![]).unwrap();
    assert_eq!(widest_radius(&open, R, &s, &g, &cfg, 0.2).unwrap(), Some(R + 0.2));
    // Told that the robot's disc has a way, widen_way gives the same answers.
    assert_eq!(widen_way(&narrow_gap(), R, &s, &g, &cfg, 0.2).unwrap(), widest);
    assert_eq!(widen_way(&open, R, &s, &g, &cfg, 0.2).unwrap(), R + 0.2);
}
