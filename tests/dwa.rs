//! The Dynamic Window Approach on the paper's maps and on hand-made worlds: it drives FE's and
//! SE's queries to the goal, it does not drive into an obstacle the map lacks, its config is
//! checked key by key, and it is deterministic.

use std::path::Path as FsPath;
use std::sync::Arc;

use prm_ddpg::config::ExperimentConfig;
use prm_ddpg::drive::DriveLimits;
use prm_ddpg::drive::Outcome;
use prm_ddpg::drive::dwa::{Dwa, DwaConfig};
use prm_ddpg::drive::follower::{WaypointDrive, drive_waypoints_with};
use prm_ddpg::planning::{Prm, PrmConfig, ReferenceConfig, reference_path};
use prm_ddpg::sim::geometry::{Point, Real};
use prm_ddpg::sim::maps::load_map;
use prm_ddpg::sim::robot::{DiffDrive, Pose};
use prm_ddpg::sim::world::{Obstacle, World};
use prm_ddpg::validate::Validate;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Drives with DWA from `start` in `actual`, planning on `known`: along `route` (a carrot on it)
/// when given, else through `waypoints` with the follower's rules.
fn drive(
    known: &World,
    actual: &World,
    start: Pose,
    waypoints: &[Point],
    route: Option<&[Point]>,
    dwa_cfg: &DwaConfig,
    limits: &DriveLimits,
) -> (WaypointDrive, usize) {
    let cfg = ExperimentConfig { dwa: dwa_cfg.clone(), drive: limits.clone(), ..ExperimentConfig::default() };
    let mut env = prm_ddpg::experiment::make_env(&cfg, Arc::new(actual.clone())).expect("env");
    let robot = DiffDrive::new(cfg.robot.clone());
    let dwa = Dwa::new(&cfg.dwa, &robot, &cfg.lidar);
    let mut dwa = match route {
        Some(r) => dwa.with_route(r),
        None => dwa,
    };
    let out = drive_waypoints_with(&mut env, known, waypoints, start, &cfg.nav, &cfg.drive, &mut dwa).expect("drive");
    (out, dwa.escapes())
}

fn shortest(world: &World, start: Point, goal: Point) -> Vec<Point> {
    let plan = reference_path(world, 0.2, &start, &goal, &ReferenceConfig::default()).expect("reference");
    plan.path.expect("a path").points
}

/// The smallest gap between the robot's disc and anything in `world` along the trajectory.
fn min_gap(world: &World, out: &WaypointDrive) -> Real {
    out.drive.trajectory.iter().map(|p| world.clearance(&p.position()) - 0.2).fold(Real::INFINITY, Real::min)
}

#[test]
fn dwa_drives_the_paper_queries_to_the_goal() {
    for name in ["fe", "se"] {
        let map = load_map(FsPath::new(name)).expect("built-in map");
        let (start, goal) = (map.start.expect("start"), map.goal.expect("goal"));
        let route = shortest(&map.world, start, goal);
        let heading = (route[1] - route[0]).y.atan2((route[1] - route[0]).x);
        let pose = Pose::new(start.x, start.y, heading);
        let nav = DriveLimits::default();
        // On the shortest path, as the `dwa` method.
        let (out, _) = drive(&map.world, &map.world, pose, &[goal], Some(&route), &DwaConfig::default(), &nav);
        assert_eq!(out.drive.outcome, Outcome::Arrived, "{name}: dwa after {} s", out.drive.time_s);
        assert!(min_gap(&map.world, &out) >= 0.0, "{name}");
        // Through PRM waypoints, as `prm-dwa` (the planners' 0.15 m margin).
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut prm = Prm::build(&map.world, 0.35, &PrmConfig::default(), &mut rng);
        let plan = prm.query(&start, &goal, &mut rng);
        let wps = plan.path.expect("PRM solves the query").points;
        let (out, _) = drive(&map.world, &map.world, pose, &wps, None, &DwaConfig::default(), &nav);
        assert_eq!(out.drive.outcome, Outcome::Arrived, "{name}: prm-dwa after {} s", out.drive.time_s);
        assert!(!out.switches.is_empty());
    }
}

#[test]
fn an_unmapped_box_on_the_way_is_steered_around_or_stopped_at() {
    let known = World::new("open", 10.0, 10.0, vec![]).expect("world");
    let start = Pose::new(1.0, 5.0, 0.0);
    let goal = Point::new(8.0, 5.0);
    let nav = DriveLimits { time_limit_s: 60.0, ..DriveLimits::default() };
    // A box across the straight line: DWA goes around it.
    let boxed = known.with_extra_obstacles(&[Obstacle::Rect { min: [4.5, 4.4], max: [5.0, 5.6] }]).expect("world");
    let route = [start.position(), goal];
    for route in [Some(&route[..]), None] {
        let (out, _) = drive(&known, &boxed, start, &[goal], route, &DwaConfig::default(), &nav);
        assert_eq!(out.drive.outcome, Outcome::Arrived, "route {route:?}");
        assert!(min_gap(&boxed, &out) > 0.0);
        // It did leave the straight line to pass the box.
        assert!(out.drive.trajectory.iter().any(|p| (p.y - 5.0).abs() > 0.6 + 0.2));
    }
    // A wall from border to border: nothing gets through, and DWA stops short without touching.
    let walled = known.with_extra_obstacles(&[Obstacle::Rect { min: [4.5, 0.0], max: [5.0, 10.0] }]).expect("world");
    let nav = DriveLimits { time_limit_s: 40.0, ..DriveLimits::default() };
    let (out, escapes) = drive(&known, &walled, start, &[goal], Some(&route), &DwaConfig::default(), &nav);
    assert_eq!(out.drive.outcome, Outcome::TimedOut);
    assert!(min_gap(&walled, &out) > 0.0);
    assert!(out.drive.trajectory.iter().all(|p| p.x < 4.5 - 0.2));
    // Stuck before the wall, it tried to recover.
    assert!(escapes >= 1);
    // With recovery off it still never touches the wall.
    let still = DwaConfig { stuck_window_s: 0.0, ..DwaConfig::default() };
    let (out, escapes) = drive(&known, &walled, start, &[goal], Some(&route), &still, &nav);
    assert_eq!((out.drive.outcome, escapes), (Outcome::TimedOut, 0));
    assert!(min_gap(&walled, &out) > 0.0);
}

#[test]
fn the_map_layer_and_a_dense_lidar_see_what_seven_beams_miss() {
    // A thin post just off the straight line, beside the robot's path: both options work.
    let known =
        World::new("post", 10.0, 10.0, vec![Obstacle::Circle { center: [5.0, 5.3], radius: 0.15 }]).expect("world");
    let start = Pose::new(1.0, 5.0, 0.0);
    let goal = Point::new(8.0, 5.0);
    let route = shortest(&known, start.position(), goal);
    let nav = DriveLimits { time_limit_s: 60.0, ..DriveLimits::default() };
    for cfg in [
        DwaConfig::default(),
        DwaConfig { map_layer: true, ..DwaConfig::default() },
        DwaConfig { beams: 360, ..DwaConfig::default() },
    ] {
        let (out, _) = drive(&known, &known, start, &[goal], Some(&route), &cfg, &nav);
        assert_eq!(out.drive.outcome, Outcome::Arrived, "{cfg:?}");
        assert!(min_gap(&known, &out) > 0.0);
    }
}

#[test]
fn a_fine_memory_passes_a_slot_the_default_one_stops_at() {
    // An unmapped wall across the way with a slot leaving 1.5 cm a side: below the default
    // inflation (2 cm), above the fine memory's 7.5 mm. 36 beams all round, as the generalist.
    let known = World::new("open", 10.0, 10.0, vec![]).expect("world");
    let half_slot = 0.2 + 0.015;
    let walled = known
        .with_extra_obstacles(&[
            Obstacle::Rect { min: [4.5, 0.0], max: [4.7, 5.0 - half_slot] },
            Obstacle::Rect { min: [4.5, 5.0 + half_slot], max: [4.7, 10.0] },
        ])
        .expect("world");
    let start = Pose::new(1.0, 4.8, 0.0);
    let goal = Point::new(8.0, 5.0);
    // The carrot runs through the slot (planned on the driven world), so the two drives differ
    // only in what DWA remembers and how close it may pass.
    let route = shortest(&walled, start.position(), goal);
    let nav = DriveLimits { time_limit_s: 60.0, ..DriveLimits::default() };
    let coarse = DwaConfig { beams: 36, ..DwaConfig::default() };
    let fine = DwaConfig { memory_cell: 0.005, inflation: 0.0075, ..coarse.clone() };
    let (out, _) = drive(&known, &walled, start, &[goal], Some(&route), &fine, &nav);
    assert_eq!(out.drive.outcome, Outcome::Arrived, "fine memory after {} s", out.drive.time_s);
    assert!(min_gap(&walled, &out) > 0.0);
    let (out, _) = drive(&known, &walled, start, &[goal], Some(&route), &coarse, &nav);
    assert_eq!(out.drive.outcome, Outcome::TimedOut);
    assert!(min_gap(&walled, &out) > 0.0);
    assert!(out.drive.trajectory.iter().all(|p| p.x < 4.5));
}

#[test]
fn the_same_inputs_give_the_same_trajectory() {
    let map = load_map(FsPath::new("fe")).expect("built-in map");
    let (start, goal) = (map.start.expect("start"), map.goal.expect("goal"));
    let route = shortest(&map.world, start, goal);
    let actual =
        map.world.with_extra_obstacles(&[Obstacle::Circle { center: [6.0, 6.0], radius: 0.25 }]).expect("world");
    let pose = Pose::new(start.x, start.y, 0.3);
    let nav = DriveLimits::default();
    let a = drive(&map.world, &actual, pose, &[goal], Some(&route), &DwaConfig::default(), &nav);
    let b = drive(&map.world, &actual, pose, &[goal], Some(&route), &DwaConfig::default(), &nav);
    assert_eq!(a.0, b.0);
    assert_eq!(a.1, b.1);
}

#[test]
fn config_values_out_of_range_are_refused_naming_the_key() {
    assert!(DwaConfig::default().validate().is_ok());
    let cases = [
        (DwaConfig { horizon_s: 0.0, ..DwaConfig::default() }, "dwa.horizon_s"),
        (DwaConfig { horizon_s: Real::NAN, ..DwaConfig::default() }, "dwa.horizon_s"),
        (DwaConfig { sim_step_s: 0.5, horizon_s: 0.3, ..DwaConfig::default() }, "dwa.sim_step_s"),
        (DwaConfig { v_samples: 1, ..DwaConfig::default() }, "dwa.v_samples"),
        (DwaConfig { w_samples: 1_000, ..DwaConfig::default() }, "dwa.w_samples"),
        (DwaConfig { acc_v: 0.0, ..DwaConfig::default() }, "dwa.acc_v"),
        (DwaConfig { beams: 5_000, ..DwaConfig::default() }, "dwa.beams"),
        (DwaConfig { fov_deg: 400.0, ..DwaConfig::default() }, "dwa.fov_deg"),
        (DwaConfig { clearance_weight: -1.0, ..DwaConfig::default() }, "dwa.clearance_weight"),
        (DwaConfig { memory_s: -1.0, ..DwaConfig::default() }, "dwa.memory_s"),
        (DwaConfig { memory_cell: 0.0, ..DwaConfig::default() }, "dwa.memory_cell"),
        (DwaConfig { stuck_distance: 0.0, ..DwaConfig::default() }, "dwa.stuck_distance"),
    ];
    for (cfg, key) in cases {
        let err = cfg.validate().expect_err(key);
        assert_eq!(err.key, key);
        assert!(err.to_string().starts_with(key), "{err}");
    }
    // In an experiment file: unknown keys are refused, left-out keys take their defaults.
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("x.toml");
    std::fs::write(&file, "[dwa]\nhorizon = 2.0\n").expect("write");
    let err = ExperimentConfig::load(&file).expect_err("unknown key").to_string();
    assert!(err.contains("horizon"), "{err}");
    std::fs::write(&file, "[dwa]\nhorizon_s = 99.0\n").expect("write");
    let err = ExperimentConfig::load(&file).expect_err("out of range").to_string();
    assert!(err.contains("dwa.horizon_s") && err.contains("between 0.2 and 10"), "{err}");
    std::fs::write(&file, "[dwa]\nbeams = 360\nmap_layer = true\n").expect("write");
    let cfg = ExperimentConfig::load(&file).expect("valid");
    assert_eq!(cfg.dwa, DwaConfig { beams: 360, map_layer: true, ..DwaConfig::default() });
}

/// `nav.replan` reaches `eval`: with it on, every `prm-dwa` run of `results.json` counts its
/// replans and the runs repeat exactly; with it off (the default) the key is absent, so older
/// results read the same.
#[test]
fn eval_counts_replans_only_when_asked_and_repeats_them() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("replan.toml");
    std::fs::write(&cfg, "[nav]\nreplan = true\nreplan_after_s = 5.0\n").unwrap();
    let run = |extra: &[&str], out: &str| {
        let out = dir.path().join(out);
        let mut args = vec!["eval", "--map", "fe", "--scenarios", "4", "--unseen", "3", "--methods", "prm-dwa"];
        args.extend_from_slice(&["--seed", "3", "--no-figures", "--out", out.to_str().unwrap()]);
        args.extend_from_slice(extra);
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_prm-ddpg")).args(&args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = std::fs::read_to_string(out.join("results.json")).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let records = v["records"].as_array().unwrap().clone();
        (text, records)
    };
    let (_, plain) = run(&[], "plain");
    assert!(plain.iter().all(|r| r.get("replans").is_none()), "{plain:?}");
    let c = cfg.to_str().unwrap();
    let (a, on) = run(&["--config", c], "a");
    assert!(on.iter().all(|r| r["replans"].as_u64().is_some_and(|n| n <= 10)), "{on:?}");
    let (b, _) = run(&["--config", c], "b");
    assert_eq!(a, b, "the same eval with replanning twice");
}
