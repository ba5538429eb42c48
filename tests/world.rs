//! World geometry, lidar and map files against hand-computed values.

use std::path::Path;

use prm_ddpg::sim::geometry::Point;
use prm_ddpg::sim::lidar::{Lidar, LidarConfig};
use prm_ddpg::sim::maps::load_map;
use prm_ddpg::sim::robot::Pose;
use prm_ddpg::sim::world::{Obstacle, World};

fn fe() -> World {
    load_map(Path::new("configs/maps/fe.toml")).expect("FE loads").world
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn ray_hits_rectangle_side_and_circle() {
    let w = fe();
    // From (2, 4.9) along +x the first thing is the left side of [3.5, 6] x [2.8, 7].
    let d = w.cast_ray(&Point::new(2.0, 4.9), 0.0, 10.0).unwrap();
    assert!(close(d, 1.5, 1e-9), "{d}");
    // From (12.2, 6) straight up the circle (12.2, 10; r 1.3) is hit at y = 8.7.
    let d = w.cast_ray(&Point::new(12.2, 6.0), std::f64::consts::FRAC_PI_2, 10.0).unwrap();
    assert!(close(d, 2.7, 1e-9), "{d}");
    // Beyond max range: no hit.
    assert_eq!(w.cast_ray(&Point::new(12.2, 6.0), std::f64::consts::FRAC_PI_2, 2.5), None);
    // The wall: from (19, 14) along +x the border is 1 m away.
    let d = w.cast_ray(&Point::new(19.0, 14.0), 0.0, 10.0).unwrap();
    assert!(close(d, 1.0, 1e-12), "{d}");
}

#[test]
fn clearance_at_chosen_points() {
    let w = fe();
    // (2, 2): nearest is the corner (3.5, 2.8) of the first rectangle: sqrt(1.5^2 + 0.8^2).
    assert!(close(w.clearance(&Point::new(2.0, 2.0)), (1.5f64.powi(2) + 0.8f64.powi(2)).sqrt(), 1e-9));
    // (12.2, 6): nearest is the corner (12.5, 5) of [12.5, 18] x [4, 5].
    assert!(close(w.clearance(&Point::new(12.2, 6.0)), (0.3f64.powi(2) + 1.0).sqrt(), 1e-9));
    // Near a wall only: (19.9, 14.0) is 0.1 m from the right border.
    assert!(close(w.clearance(&Point::new(19.9, 14.0)), 0.1, 1e-9));
    // Inside an obstacle and outside the map: 0.
    assert_eq!(w.clearance(&Point::new(4.0, 4.0)), 0.0);
    assert_eq!(w.clearance(&Point::new(-1.0, 4.0)), 0.0);
    assert!(w.is_free(&Point::new(2.0, 2.0), 0.2));
    assert!(!w.is_free(&Point::new(3.4, 4.0), 0.2));
    assert_eq!(w.obstacle_at(&Point::new(4.0, 4.0)), Some(0));
}

#[test]
fn swept_disc_grazes_and_just_misses() {
    let w = fe();
    let r = 0.2;
    // Along y = 2.6 the disc touches the rectangle bottom y = 2.8 exactly: free (tangent).
    assert!(w.segment_free(&Point::new(2.0, 2.6), &Point::new(7.0, 2.6), r));
    // 1 cm closer: overlaps.
    assert!(!w.segment_free(&Point::new(2.0, 2.61), &Point::new(7.0, 2.61), r));
    // Circle (12.5, 2.2; 0.8): passing at y = 3.2 keeps distance 1.0 = 0.8 + r: free.
    assert!(w.segment_free(&Point::new(11.5, 3.2), &Point::new(13.5, 3.2), r));
    assert!(w.segment_free(&Point::new(11.5, 3.21), &Point::new(13.5, 3.21), r));
    assert!(!w.segment_free(&Point::new(11.5, 3.19), &Point::new(13.5, 3.19), r));
    // A segment whose ends are free but whose middle crosses an obstacle.
    assert!(w.is_free(&Point::new(3.0, 5.0), r) && w.is_free(&Point::new(6.3, 4.0), r));
    assert!(!w.segment_free(&Point::new(3.0, 5.0), &Point::new(6.3, 4.0), r));
    // Walls count.
    assert!(!w.segment_free(&Point::new(19.0, 14.0), &Point::new(19.85, 14.0), r));
    assert!(w.segment_free(&Point::new(19.0, 14.0), &Point::new(19.8, 14.0), r));
}

#[test]
fn segment_free_agrees_with_dense_clearance_sampling() {
    // Independent check: sample the segment densely and use the clearance query.
    let w = load_map(Path::new("configs/maps/se.toml")).unwrap().world;
    let mut state = 12345u64;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut disagreements = 0;
    for _ in 0..400 {
        let a = Point::new(next() * 10.0, next() * 13.0);
        let b = Point::new(next() * 10.0, next() * 13.0);
        let exact = w.segment_free(&a, &b, 0.2);
        let n = 4000;
        let min_clear =
            (0..=n).map(|i| w.clearance(&(a + (b - a) * (i as f64 / n as f64)))).fold(f64::INFINITY, f64::min);
        // Sampling can miss a thin overlap but never invents one.
        if min_clear < 0.2 - 1e-6 {
            assert!(!exact, "segment {a} -> {b} touches an obstacle but was reported free");
        } else if !exact && min_clear > 0.2 + 1e-3 {
            disagreements += 1;
        }
    }
    assert_eq!(disagreements, 0);
}

#[test]
fn lidar_scan_in_fe_matches_hand_computed_ranges() {
    let w = fe();
    let lidar = Lidar::new(LidarConfig::default());
    let pose = Pose::new(2.0, 4.9, 0.0);
    let scan = lidar.scan(&w, &pose);
    // The five middle beams hit the face x = 3.5 (1.5 m ahead) at 1.5 / cos(angle); the two
    // outer beams (+-1.178 rad) would need 3.9 m and read the maximum 3.0.
    let expected: Vec<f64> = lidar.angles().iter().map(|a| if a.abs() > 1.0 { 3.0 } else { 1.5 / a.cos() }).collect();
    for (got, want) in scan.iter().zip(&expected) {
        assert!(close(*got, *want, 1e-9), "scan {scan:?} expected {expected:?}");
    }
    assert!(close(lidar.angles()[1] - lidar.angles()[0], 2.0 * 1.178 / 6.0, 1e-12));
    // Noise off: repeated scans are identical.
    assert_eq!(scan, lidar.scan(&w, &pose));
}

#[test]
fn pooled_beams_see_a_post_between_two_beams() {
    // A 0.2 m post 2 m away, 11.25 degrees left (it spans 8.4 to 14.1 degrees): between the
    // paper's beams at 0 and 22.5 degrees, so one ray a beam misses it; with five rays a beam
    // (4.5 degrees apart) beam 3's ray at 9 degrees and beam 4's at 13.5 catch it.
    let (a, d) = (11.25f64.to_radians(), 2.0);
    let post = Obstacle::Circle { center: [1.0 + d * a.cos(), 3.0 + d * a.sin()], radius: 0.1 };
    let w = World::new("post", 6.0, 6.0, vec![post]).unwrap();
    let pose = Pose::new(1.0, 3.0, 0.0);
    let single = Lidar::new(LidarConfig::default()).scan(&w, &pose);
    assert!(single.iter().all(|r| *r == 3.0), "{single:?}");
    let pooled = Lidar::new(LidarConfig { rays_per_beam: 5, ..LidarConfig::default() });
    assert_eq!(pooled.angles(), Lidar::new(LidarConfig::default()).angles());
    let scan = pooled.scan(&w, &pose);
    // Beam 3's sector [-11.25, 11.25] and beam 4's [11.25, 33.75] both reach the post, whose
    // near side is 1.9 m away; every other beam sees the 6 m wide box beyond range.
    for (i, r) in scan.iter().enumerate() {
        if i == 3 || i == 4 {
            assert!((1.89..2.0).contains(r), "beam {i}: {scan:?}");
        } else {
            assert_eq!(*r, 3.0, "beam {i}: {scan:?}");
        }
    }
}

#[test]
fn lidar_clips_to_min_range_and_noise_is_seeded() {
    let w = fe();
    let cfg = LidarConfig { noise_std: 0.05, ..LidarConfig::default() };
    let lidar = Lidar::new(cfg);
    // 0.1 m in front of the rectangle face: reading clipped up to 0.2.
    let scan = lidar.scan(&w, &Pose::new(3.4, 4.9, 0.0));
    assert!(close(scan[3], 0.2, 1e-12), "{scan:?}");
    use rand::SeedableRng;
    let noisy = |seed| {
        let mut s = scan.clone();
        lidar.add_noise(&mut s, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
        s
    };
    assert_eq!(noisy(7), noisy(7));
    assert_ne!(noisy(7), noisy(8));
    assert!(noisy(7).iter().all(|r| (0.2..=3.0).contains(r)));
}

#[test]
fn polygons_and_empty_worlds() {
    let tri = Obstacle::Polygon { points: vec![[1.0, 1.0], [2.0, 1.0], [1.5, 2.0]] };
    let w = World::new("t", 4.0, 4.0, vec![tri.clone()]).unwrap();
    assert!(close(w.cast_ray(&Point::new(1.5, 0.0), std::f64::consts::FRAC_PI_2, 5.0).unwrap(), 1.0, 1e-9));
    // Clockwise input is accepted and reversed.
    let cw = Obstacle::Polygon { points: vec![[1.5, 2.0], [2.0, 1.0], [1.0, 1.0]] };
    assert!(World::new("t", 4.0, 4.0, vec![cw]).is_ok());
    // Concave input is refused with the key named.
    let concave = Obstacle::Polygon { points: vec![[0.0, 0.0], [2.0, 0.0], [1.0, 0.5], [2.0, 2.0], [0.0, 2.0]] };
    let err = World::new("t", 4.0, 4.0, vec![concave]).unwrap_err();
    assert_eq!(err.key, "obstacles[0].polygon.points");
    let empty = World::new("e", 3.0, 2.0, vec![]).unwrap();
    assert!(close(empty.clearance(&Point::new(1.5, 1.0)), 1.0, 1e-12));
    assert!(empty.segment_free(&Point::new(0.5, 0.5), &Point::new(2.5, 1.5), 0.2));
    assert!(World::new("bad", -1.0, 2.0, vec![]).is_err());
    assert!(World::new("bad", f64::NAN, 2.0, vec![]).is_err());
}

#[test]
fn both_paper_maps_load_with_free_default_queries() {
    for (path, n, start, goal) in
        [("configs/maps/fe.toml", 12, (2.0, 2.0), (14.0, 12.0)), ("configs/maps/se.toml", 18, (1.0, 12.0), (9.0, 1.0))]
    {
        let m = load_map(Path::new(path)).unwrap();
        assert_eq!(m.world.obstacles().len(), n, "{path}");
        let (s, g) = (m.start.unwrap(), m.goal.unwrap());
        assert_eq!((s.x, s.y, g.x, g.y), (start.0, start.1, goal.0, goal.1));
        assert!(m.world.is_free(&s, 0.2) && m.world.is_free(&g, 0.2), "{path}");
    }
}

/// Regression: `clearance` (through parry's nearest-point search) panicked on a point with a
/// NaN coordinate; every query now treats a non-finite point as a collision.
#[test]
fn queries_at_non_finite_points_do_not_panic() {
    let w = fe();
    for p in [Point::new(f64::NAN, 2.0), Point::new(2.0, f64::INFINITY), Point::new(f64::NEG_INFINITY, f64::NAN)] {
        assert_eq!(w.clearance(&p), 0.0);
        assert_eq!(w.obstacle_distance(&p), 0.0);
        assert!(!w.is_free(&p, 0.2));
        assert!(w.placement_problem(&p, 0.2).is_some());
        assert_eq!(w.obstacle_at(&p), None);
        assert_eq!(w.cast_ray(&p, 0.0, 3.0), Some(0.0));
        assert!(!w.segment_free(&p, &Point::new(2.0, 2.0), 0.2));
        assert_eq!(w.segment_clearance(&p, &Point::new(2.0, 2.0)), 0.0);
    }
    assert_eq!(w.cast_ray(&Point::new(2.0, 2.0), f64::NAN, 3.0), Some(0.0));
}

/// Regression: `free_area` counted cells whose centre lies inside an obstacle as free when
/// parry's projection put them a rounding error (1e-16 m) outside it: a map covered by one
/// rectangle reported 3.35 of its 12 m^2 free.
#[test]
fn free_area_of_blocked_and_half_blocked_maps() {
    let full = World::new("full", 4.0, 3.0, vec![Obstacle::Rect { min: [-1.0, -1.0], max: [5.0, 4.0] }]).unwrap();
    assert_eq!(full.free_area().0, 0.0);
    let half = World::new("half", 4.0, 3.0, vec![Obstacle::Rect { min: [-1.0, -1.0], max: [2.0, 4.0] }]).unwrap();
    let (area, cell) = half.free_area();
    assert!((area - 6.0).abs() <= 3.0 * cell, "{area} with cells of {cell} m");
}
