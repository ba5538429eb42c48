//! Training on a distribution of worlds (issue 15): folders of maps, generated families,
//! validation worlds held out, unseen obstacles in training episodes; and `map generate
//! --count`, which writes the same worlds as files.

use std::path::Path;

use prm_ddpg::config::ExperimentConfig;
use prm_ddpg::experiment::{load_train_worlds, load_validation_worlds, map_fingerprints};
use prm_ddpg::io::Bundle;
use prm_ddpg::train::{RunOptions, train};

mod common;

use common::{assert_same_parts, experiment, fails_with, succeeds};

/// The small experiment on a folder of two maps and three generated forests, picking best.bin
/// on two generated rooms worlds (half its cases following PRM routes), with unseen obstacles,
/// route episodes, random map order and two stacked scans (so a resume must restore the
/// earlier scans).
fn many_worlds(dir: &Path) -> std::path::PathBuf {
    let maps = dir.join("maps");
    std::fs::create_dir_all(&maps).unwrap();
    std::fs::write(maps.join("a.toml"), "name = \"a\"\nwidth = 10.0\nheight = 10.0\n").unwrap();
    std::fs::write(
        maps.join("b.toml"),
        "name = \"b\"\nwidth = 10.0\nheight = 8.0\n[[obstacles]]\ncircle = { center = [5.0, 4.0], radius = 1.0 }\n",
    )
    .unwrap();
    std::fs::write(maps.join("README.md"), "not a map").unwrap();
    let body = common::small_experiment(&["train.eval_interval = 600", "train.eval_scenarios = 8"])
        .replace("eval_scenarios = 8", "eval_scenarios = 8\neval_route_share = 0.5")
        .replace(
            "train = [\"open.toml\"]",
            "train = [\"maps\"]\n\
             generate = [{ kind = \"forest\", seeds = [0, 3], width = 10.0, height = 10.0 }]\n\
             validation_generate = [{ kind = \"rooms\", seeds = [100, 102], width = 12.0, height = 10.0 }]",
        )
        .replace("[env]", "unseen = 2\nunseen_share = 0.8\nmap_order = \"random\"\nroute_share = 0.5\n[env]\nscan_stack = 2\nscan_stack_every = 3");
    experiment(dir, &body)
}

fn run(cfg_path: &Path, out: &Path, resume: bool, edit: impl FnOnce(&mut ExperimentConfig)) {
    let mut cfg = ExperimentConfig::load(cfg_path).unwrap();
    edit(&mut cfg);
    train(cfg, cfg_path, &RunOptions { out: out.to_path_buf(), resume, quiet: true, stop: None }).unwrap();
}

fn actor(dir: &Path) -> Vec<u8> {
    Bundle::read(&dir.join("checkpoint.bin")).unwrap().get("agent.actor").unwrap().to_vec()
}

#[test]
fn many_worlds_with_unseen_obstacles_train_reproducibly_and_resume_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let cfg_path = many_worlds(dir.path());
    let cfg = ExperimentConfig::load(&cfg_path).unwrap();
    let worlds = load_train_worlds(&cfg, &cfg_path).unwrap();
    // The folder's two maps (not its README), then the three forests.
    let names: Vec<&str> = worlds.iter().map(|w| w.name()).collect();
    assert_eq!(names, ["a", "b", "forest-0", "forest-1", "forest-2"]);
    let val = load_validation_worlds(&cfg, &cfg_path, &worlds).unwrap();
    assert_eq!(val.iter().map(|w| w.name()).collect::<Vec<_>>(), ["rooms-100", "rooms-101"]);

    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run(&cfg_path, &a, false, |_| {});
    run(&cfg_path, &b, false, |c| c.train.max_steps = 600);
    run(&cfg_path, &b, true, |_| {});
    assert_same_parts(&a, &b);
    for log in ["episodes.csv", "eval.csv"] {
        let (x, y) = (std::fs::read_to_string(a.join(log)).unwrap(), std::fs::read_to_string(b.join(log)).unwrap());
        assert_eq!(x, y, "{log}");
    }
    // Random order is not the turn order: the maps of the episodes differ.
    let maps = |d: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(d.join("episodes.csv")).unwrap();
        let col = text.lines().next().unwrap().split(',').position(|c| c == "map").unwrap();
        text.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().to_string()).collect()
    };
    let t = dir.path().join("t");
    run(&cfg_path, &t, false, |c| c.scenario.map_order = prm_ddpg::env::MapOrder::Turn);
    assert_ne!(maps(&a), maps(&t));
    let visited: std::collections::BTreeSet<String> = maps(&a).into_iter().collect();
    assert!(visited.len() >= 4, "random order visited only maps {visited:?}");
    // The unseen obstacles and the order took part: without them the same seed learns other
    // weights.
    let c = dir.path().join("c");
    run(&cfg_path, &c, false, |c| c.scenario.unseen = 0);
    assert_ne!(actor(&a), actor(&c));
    // So did the route episodes.
    let r = dir.path().join("r");
    run(&cfg_path, &r, false, |c| c.scenario.route_share = 0.0);
    assert_ne!(actor(&a), actor(&r));
    // The evaluation's route cases changed what was measured, not what was learned.
    let e = dir.path().join("e");
    run(&cfg_path, &e, false, |c| c.train.eval_route_share = 0.0);
    assert_eq!(actor(&a), actor(&e));
    let eval_log = |d: &Path| std::fs::read_to_string(d.join("eval.csv")).unwrap();
    assert_ne!(eval_log(&a), eval_log(&e));
    // A resume whose validation worlds changed is refused.
    let e = train(
        {
            let mut c = ExperimentConfig::load(&cfg_path).unwrap();
            c.map.validation_generate[0].seeds = [200, 202];
            c
        },
        &cfg_path,
        &RunOptions { out: b.clone(), resume: true, quiet: true, stop: None },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("map.validation_generate"), "{e}");
}

/// Turns toward the goal and drives at full speed when roughly facing it (the observation's
/// goal angle is its third value from the end).
fn steer(obs: &[f32]) -> prm_ddpg::Result<[f32; 2]> {
    let angle = obs[obs.len() - 3];
    Ok([if angle.abs() < 0.1 { 1.0 } else { -1.0 }, (4.0 * angle).clamp(-1.0, 1.0)])
}

#[test]
fn route_episodes_give_the_policy_the_waypoints_eval_s_follower_gives() {
    use std::sync::Arc;

    use prm_ddpg::drive::{DriveLimits, NavConfig, drive_waypoints};
    use prm_ddpg::env::route::Following;
    use prm_ddpg::env::{EnvConfig, NavEnv, RewardConfig, RouteTraining, ScenarioConfig, VecEnv, rollout_following};
    use prm_ddpg::planning::PlannerConfig;
    use prm_ddpg::sim::lidar::{Lidar, LidarConfig};
    use prm_ddpg::sim::robot::{DiffDrive, RobotConfig};

    let world = Arc::new(prm_ddpg::sim::maps::load_map(Path::new("fe")).unwrap().world);
    let nav = NavConfig::default();
    let (robot, lidar) = (DiffDrive::new(RobotConfig::default()), Lidar::new(LidarConfig::default()));
    let routes = RouteTraining { share: 1.0, rule: nav.waypoint_rule(), planner: PlannerConfig::default() };
    let mut v = VecEnv::new(
        vec![world.clone()],
        robot.clone(),
        lidar.clone(),
        EnvConfig::default(),
        RewardConfig::default(),
        ScenarioConfig::default(),
        1,
        5,
    )
    .unwrap()
    .with_routes(routes)
    .unwrap();
    // Eval's follower with the same limits, never turning in place (training does not).
    let limits =
        DriveLimits { goal_tolerance: 0.2, time_limit_s: 60.0, turn_in_place_deg: 180.0, ..DriveLimits::default() };
    let (mut results, mut finished) = (Vec::new(), Vec::new());
    let (mut compared, mut switched) = (0, 0);
    for _ in 0..40 {
        let (start, route) = (v.envs()[0].pose(), v.route(0).to_vec());
        assert!(!route.is_empty(), "PRM plans a route on FE");
        let mut poses = vec![start];
        let mut goals = vec![v.envs()[0].goal()];
        let mut obs = v.observations().to_vec();
        loop {
            let a = steer(&obs).unwrap();
            v.step(&a, &mut results, &mut finished).unwrap();
            if !finished.is_empty() {
                break; // The environment has already moved on to its next episode.
            }
            poses.push(v.envs()[0].pose());
            goals.push(v.envs()[0].goal());
            obs = v.observations().to_vec();
        }
        let outcome = finished[0].outcome;
        let mut env = NavEnv::new(
            world.clone(),
            robot.clone(),
            lidar.clone(),
            EnvConfig::default(),
            RewardConfig::default(),
            prm_ddpg::rng::stream(0, "t", 0),
        )
        .unwrap();
        let mut fresh = env.clone();
        let drive = drive_waypoints(&mut env, &world, &route, start, &nav, &limits, steer).unwrap();
        // The follower's trajectory also holds the last pose, which the reset replaced.
        assert_eq!(drive.drive.trajectory.len(), finished[0].length + 1);
        assert_eq!(drive.drive.trajectory[..poses.len()], poses[..], "the route episode drove as eval's follower does");
        assert_eq!(drive.drive.outcome, outcome);
        // A route case of training's evaluation (`train.eval_route_share`) drives it so too.
        fresh.reset(start, *route.last().unwrap());
        let following = Following::new(nav.waypoint_rule(), world.clone(), route.clone());
        let case = rollout_following(vec![(fresh, following)], 600, true, |o, _| steer(o).map(|a| a.to_vec())).unwrap();
        assert_eq!(case[0].trajectory, drive.drive.trajectory, "the evaluation case drove as eval's follower does");
        assert_eq!(case[0].outcome, outcome);
        // Every goal the policy saw is a waypoint of the route, taken up in order.
        let index = |g: &prm_ddpg::sim::geometry::Point| route.iter().position(|w| w == g).unwrap();
        assert!(goals.windows(2).all(|w| index(&w[0]) <= index(&w[1])), "{goals:?} along {route:?}");
        switched += usize::from(goals.first() != goals.last());
        compared += 1;
    }
    assert!(compared == 40 && switched >= 5, "{switched} of {compared} episodes moved on to another waypoint");
}

/// The maps of the episodes a run logged (`episodes.csv`'s `map` column).
fn episode_maps(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    let col = text.lines().next().unwrap().split(',').position(|c| c == "map").unwrap();
    text.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().to_string()).collect()
}

#[test]
fn files_share_sets_how_often_the_map_files_are_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let cfg_path = many_worlds(dir.path());
    let cfg = ExperimentConfig::load(&cfg_path).unwrap();
    let names: Vec<String> = load_train_worlds(&cfg, &cfg_path).unwrap().iter().map(|w| w.name().to_string()).collect();
    let mut seen = Vec::new();
    for share in [1.0, 0.0] {
        let out = dir.path().join(format!("share-{share}"));
        run(&cfg_path, &out, false, |c| {
            c.map.files_share = Some(share);
            c.env.max_steps = 40;
        });
        let maps = episode_maps(&out);
        let on_files = maps.iter().filter(|m| ["0", "1", "a", "b"].contains(&m.as_str())).count();
        // Environment i starts on map i % 5; every later episode is drawn.
        let first = cfg.train.n_envs;
        assert!(maps.len() >= 4 * first, "too few episodes to tell: {maps:?}");
        let off = if share == 1.0 { maps.len() - on_files } else { on_files };
        assert!(off <= first, "share {share}: episodes on {maps:?} (worlds {names:?})");
        seen.push(maps);
        // eval replaces the policy's [scenario] with its own: the share must not be refused.
        let eval_out = dir.path().join(format!("eval-{share}"));
        let map = dir.path().join("maps").join("b.toml");
        succeeds(&[
            "eval",
            "--checkpoint",
            out.to_str().unwrap(),
            "--map",
            map.to_str().unwrap(),
            "--scenarios",
            "2",
            "--min-distance",
            "1",
            "--methods",
            "prm-ddpg",
            "--no-figures",
            "--out",
            eval_out.to_str().unwrap(),
        ]);
        assert!(eval_out.join("results.json").exists());
    }
    assert_ne!(seen[0], seen[1]);
}

#[test]
fn world_lists_that_cannot_be_held_out_or_read_are_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let base = common::small_experiment(&[]);
    let cases: [(&str, &[&str]); 9] = [
        ("generate = [{ kind = \"swamp\", seeds = [0, 3] }]", &["map.generate[0].kind", "swamp", "forest"]),
        ("generate = [{ kind = \"forest\", seeds = [5, 5] }]", &["map.generate[0].seeds", "first < end"]),
        ("generate = [{ kind = \"forest\", seeds = [0, 3], density = 5.0 }]", &["map.generate[0].density"]),
        (
            "generate = [{ kind = \"maze\", seeds = [0, 10] }]\nvalidation_generate = [{ kind = \"maze\", seeds = [9, 12] }]",
            &["map.validation_generate[0].seeds", "overlaps", "held out"],
        ),
        ("validation = [\"open.toml\"]", &["map.validation", "also a training map"]),
        ("generate = [{ kind = \"forest\", seeds = [0, 3], colour = 1 }]", &["colour"]),
        ("files_share = 0.5", &["map.files_share", "map.generate"]),
        ("generate = [{ kind = \"forest\", seeds = [0, 3] }]\nfiles_share = 0.5", &["map.files_share", "map_order"]),
        ("generate = [{ kind = \"forest\", seeds = [0, 3] }]\nfiles_share = 1.5", &["map.files_share", "1.5"]),
    ];
    for (i, (extra, needles)) in cases.iter().enumerate() {
        let sub = dir.path().join(format!("case{i}"));
        std::fs::create_dir_all(&sub).unwrap();
        let body = base.replace("train = [\"open.toml\"]", &format!("train = [\"open.toml\"]\n{extra}"));
        let cfg = experiment(&sub, &body);
        let out = sub.join("run");
        let mut args = vec!["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()];
        args.push("--quiet");
        fails_with(&args, needles);
        assert!(!out.exists(), "a refused run left {}", out.display());
    }
    // Nothing to train on, and a folder without maps.
    let sub = dir.path().join("empty");
    std::fs::create_dir_all(sub.join("nothing")).unwrap();
    for (list, needles) in
        [("[]", &["map.train", "at least one map"][..]), ("[\"nothing\"]", &["nothing", "holds no map"])]
    {
        let cfg = experiment(&sub, &base.replace("train = [\"open.toml\"]", &format!("train = {list}")));
        let out = sub.join("run");
        fails_with(&["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"], needles);
    }
}

#[test]
fn map_generate_count_writes_the_family_training_generates() {
    let dir = tempfile::tempdir().unwrap();
    let suite = dir.path().join("suite");
    let s = suite.to_str().unwrap();
    let said = succeeds(&["map", "generate", "--kind", "maze", "--seed", "5", "--count", "3", "--out", s]);
    assert!(said.contains("wrote 3 maze worlds"), "{said}");
    let mut files: Vec<String> =
        std::fs::read_dir(&suite).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    files.sort();
    assert_eq!(files, ["maze-5.toml", "maze-6.toml", "maze-7.toml"]);
    // Each file is what the single-world command writes under that name.
    let single = dir.path().join("single").join("maze-6.toml");
    std::fs::create_dir_all(single.parent().unwrap()).unwrap();
    succeeds(&["map", "generate", "--kind", "maze", "--seed", "6", "--out", single.to_str().unwrap()]);
    assert_eq!(std::fs::read(&single).unwrap(), std::fs::read(suite.join("maze-6.toml")).unwrap());
    // A second family into the same folder is refused and changes nothing.
    let before = std::fs::read(suite.join("maze-7.toml")).unwrap();
    fails_with(&["map", "generate", "--kind", "maze", "--seed", "7", "--count", "2", "--out", s], &["already exists"]);
    assert_eq!(std::fs::read(suite.join("maze-7.toml")).unwrap(), before);
    // Training on the folder and on the family sees the same worlds.
    let by_folder = experiment(dir.path(), &common::small_experiment(&["map.train = [\"suite\"]"]));
    let cfg = ExperimentConfig::load(&by_folder).unwrap();
    let folder = load_train_worlds(&cfg, &by_folder).unwrap();
    let family = experiment(
        dir.path(),
        &common::small_experiment(&["map.train = []"])
            .replace("train = []", "train = []\ngenerate = [{ kind = \"maze\", seeds = [5, 8] }]"),
    );
    let cfg = ExperimentConfig::load(&family).unwrap();
    let generated = load_train_worlds(&cfg, &family).unwrap();
    assert_eq!(map_fingerprints(&folder), map_fingerprints(&generated));
}
