//! The experiment file: the shipped one loads; bad files name the file, the key and the fix.

use std::path::Path;

use prm_ddpg::config::ExperimentConfig;

fn load_text(text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("exp.toml");
    std::fs::write(&p, text).unwrap();
    match ExperimentConfig::load(&p) {
        Ok(_) => String::new(),
        Err(e) => e.to_string(),
    }
}

#[test]
fn shipped_configs_load_and_resolve_maps() {
    for file in ["configs/ddpg.toml", "configs/ddpg-euclidean.toml"] {
        let path = Path::new(file);
        let cfg = ExperimentConfig::load(path).unwrap();
        assert_eq!(cfg.lidar.beams, 7);
        let maps = cfg.train_map_paths(path);
        assert_eq!(maps, vec![Path::new("configs/maps/fe.toml").to_path_buf()]);
        assert!(prm_ddpg::sim::maps::load_map(&maps[0]).is_ok());
    }
    // The generalist's: 36 beams, two known maps, generated families and held-out validation.
    let path = Path::new("configs/generalist.toml");
    let cfg = ExperimentConfig::load(path).unwrap();
    assert_eq!(cfg.lidar.beams, 36);
    assert!(cfg.map.has_validation() && cfg.scenario.unseen == 3);
    for m in cfg.train_map_paths(path) {
        assert!(prm_ddpg::sim::maps::load_map(&m).is_ok(), "{}", m.display());
    }
    // The planner settings for cluttered worlds.
    let clutter = ExperimentConfig::load(Path::new("configs/eval-clutter.toml")).unwrap();
    assert_eq!((clutter.planner.margin, clutter.planner.prm.nodes), (0.05, 300));
    // The same with roadmaps the policy can drive: only the follower differs.
    let drivable = ExperimentConfig::load(Path::new("configs/eval-clutter-drivable.toml")).unwrap();
    assert_eq!(drivable.planner, clutter.planner);
    assert!(drivable.nav.drivable_roadmap && drivable.nav.switch_radius == 0.2);
    // The finer memory of hits: the replanning config's planner and follower, DWA keeping a
    // hit per 5 mm cell and 7.5 mm from it, the shield 2 cm and handing over.
    let replan = ExperimentConfig::load(Path::new("configs/eval-clutter-replan.toml")).unwrap();
    let fine = ExperimentConfig::load(Path::new("configs/eval-clutter-fine.toml")).unwrap();
    assert_eq!((&fine.planner, &fine.nav), (&replan.planner, &replan.nav));
    assert_eq!((fine.dwa.memory_cell, fine.dwa.inflation), (0.005, 0.0075));
    assert_eq!((fine.shield.inflation, fine.shield.handover_after_escapes), (0.02, 3));
    assert!(fine.dwa.memory_cell < replan.dwa.memory_cell);
    // Every key is optional: an empty file is the defaults.
    assert_eq!(load_text(""), "");
}

#[test]
fn bad_values_name_file_key_and_range() {
    let e = load_text("[lidar]\nbeams = 0\n");
    assert!(e.contains("exp.toml") && e.contains("lidar.beams = 0: must be at least 1"), "{e}");
    let e = load_text("[lidar]\nmin_range = 3.0\nmax_range = 2.0\n");
    assert!(e.contains("lidar.max_range = 2: must be greater than lidar.min_range"), "{e}");
    let e = load_text("[lidar]\nrays_per_beam = 0\n");
    assert!(e.contains("lidar.rays_per_beam = 0: must be at least 1"), "{e}");
    let e = load_text("[nav]\ndrivable_rollouts = 0\n");
    assert!(e.contains("nav.drivable_rollouts = 0: must be at least 1"), "{e}");
    let e = load_text("[robot]\nradius = -1\n");
    assert!(e.contains("robot.radius = -1"), "{e}");
    let e = load_text("[scenario]\nmin_distance = 5\nmax_distance = 2\n");
    assert!(e.contains("scenario.max_distance"), "{e}");
    let e = load_text("[map]\ntrain = []\n");
    assert!(e.contains("map.train"), "{e}");
    let e = load_text("[scenario]\nroute_share = 1.5\n");
    assert!(e.contains("scenario.route_share = 1.5"), "{e}");
    // A route that switches within the goal tolerance would end its episodes at a waypoint.
    let e = load_text("[scenario]\nroute_share = 0.5\n[nav]\nswitch_radius = 0.2\n");
    assert!(e.contains("nav.switch_radius = 0.2") && e.contains("scenario.route_share = 0"), "{e}");
    let e = load_text("[train]\neval_route_share = -0.5\n");
    assert!(e.contains("train.eval_route_share = -0.5"), "{e}");
    let e = load_text("[train]\neval_route_share = 1\n[nav]\nswitch_radius = 0.2\n");
    assert!(e.contains("nav.switch_radius = 0.2") && e.contains("train.eval_route_share = 0"), "{e}");
    let e = load_text("[train]\nn_envs = 4\n[train.shield]\nenvs = 5\n");
    assert!(e.contains("train.shield.envs = 5") && e.contains("train.n_envs (4)"), "{e}");
    let e = load_text("[train.shield]\npenalty = -1\n");
    assert!(e.contains("train.shield.penalty = -1"), "{e}");
    let e = load_text("[train.shield]\nimitation = 1.0\n");
    assert!(e.contains("train.shield.imitation = 1") && e.contains("train.shield.envs"), "{e}");
    let e = load_text("[train.shield]\nenvs = 2\nimitation = 500\n");
    assert!(e.contains("train.shield.imitation = 500"), "{e}");
    let e = load_text("[agent]\nalgorithm = \"dqn\"\n[train.shield]\nenvs = 2\n");
    assert!(e.contains("train.shield.envs = 2") && e.contains("dqn"), "{e}");
    let e = load_text("[env]\nscan_stack = 0\n");
    assert!(e.contains("env.scan_stack = 0") && e.contains("at least 1"), "{e}");
    let e = load_text("[env]\nscan_stack_every = 51\n");
    assert!(e.contains("env.scan_stack_every = 51") && e.contains("at most 50"), "{e}");
    let e = load_text("[env]\narcs = 65\n");
    assert!(e.contains("env.arcs = 65") && e.contains("at most 64"), "{e}");
    let e = load_text("[env]\narc_horizon_s = 0\n");
    assert!(e.contains("env.arc_horizon_s = 0") && e.contains("0.1"), "{e}");
    let e = load_text("[reward]\ngeodesic_margin = -0.1\n");
    assert!(e.contains("reward.geodesic_margin = -0.1"), "{e}");
    let e = load_text("[drive]\nturn_in_place_deg = 60\nturn_in_place_exit_deg = 75\n");
    assert!(e.contains("drive.turn_in_place_exit_deg = 75") && e.contains("drive.turn_in_place_deg (60)"), "{e}");
    assert_eq!(load_text("[drive]\nturn_in_place_exit_deg = 45\n"), "");
    let e = load_text("[reward]\ngeodesic_margin_weight = 0.5\n");
    assert!(e.contains("reward.geodesic_margin_weight = 0.5"), "{e}");
}

#[test]
fn unknown_keys_and_syntax_errors_are_refused() {
    let e = load_text("[lidar]\nbeam = 7\n");
    assert!(e.contains("exp.toml") && e.contains("unknown field `beam`"), "{e}");
    let e = load_text("[lidr]\n");
    assert!(e.contains("unknown field `lidr`"), "{e}");
    let e = load_text("seed = \n");
    assert!(e.contains("line 1"), "{e}");
    let e = load_text("[robot]\nradius = \"big\"\n");
    assert!(e.contains("radius"), "{e}");
}

#[test]
fn planner_section_is_validated() {
    let e = load_text("[planner.prm]\nnodes = 5000\n");
    assert!(e.contains("exp.toml") && e.contains("planner.prm.nodes"), "{e}");
    let e = load_text("[planner.pursuit]\nlookahed = 1.0\n");
    assert!(e.contains("lookahed"), "{e}");
    let e = load_text("[agent]\nbatch_size = 4096\n");
    assert!(e.contains("train.learning_starts"), "{e}");
}

#[test]
fn replay_memory_is_bounded() {
    let e = load_text("[lidar]\nbeams = 1024\n[agent]\nbuffer_capacity = 2000000\n");
    assert!(e.contains("agent.buffer_capacity") && e.contains("GiB"), "{e}");
    // The replay buffer alone fits (200k rows of 3,004 inputs, about 4.5 GiB); with the
    // imitation's record of as many rows beside it, it does not.
    let big = "[lidar]\nbeams = 1000\n[env]\nscan_stack = 3\n[agent]\nbuffer_capacity = 200000\n";
    assert_eq!(load_text(big), "", "the replay buffer alone fits");
    let e = load_text(&format!("{big}[train.shield]\nenvs = 2\nimitation = 1.0\n"));
    assert!(e.contains("train.shield.imitation") && e.contains("GiB") && e.contains("buffer_capacity"), "{e}");
}

/// The drive limits moved to `[drive]` and pure pursuit to `[pursuit]`: a file written before
/// still loads, to the same settings, with a warning per old key; the shipped configs use the
/// new names and load without one; a shipped checkpoint's stored config (old names) loads.
#[test]
fn old_key_names_are_read_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let old = dir.path().join("old.toml");
    std::fs::write(
        &old,
        "[planner.pursuit]\nlookahead = 0.7\ngoal_tolerance = 0.3\ntime_limit_s = 90.0\n[nav]\ntime_limit_s = 60.0\n",
    )
    .unwrap();
    let (cfg, warnings) = ExperimentConfig::load_with_warnings(&old).unwrap();
    assert_eq!((cfg.pursuit.lookahead, cfg.drive.goal_tolerance, cfg.drive.time_limit_s), (0.7, 0.3, 60.0));
    assert!(warnings.iter().all(|w| w.contains("old.toml")), "{warnings:?}");
    assert!(warnings.iter().any(|w| w.contains("`planner.pursuit.time_limit_s` = 90.0 is ignored")), "{warnings:?}");
    assert_eq!(warnings.len(), 4, "{warnings:?}");
    for file in ["configs/ddpg.toml", "configs/ddpg-euclidean.toml"] {
        let (_, warnings) = ExperimentConfig::load_with_warnings(Path::new(file)).unwrap();
        assert!(warnings.is_empty(), "{file}: {warnings:?}");
    }
    let stored = std::fs::read_to_string("checkpoints/ddpg-fe/config.toml").unwrap();
    assert!(stored.contains("[planner.pursuit]"));
    let (cfg, _) = ExperimentConfig::parse(&stored, Path::new("checkpoints/ddpg-fe/config.toml")).unwrap();
    assert_eq!((cfg.drive.time_limit_s, cfg.drive.goal_tolerance), (300.0, 0.2));
}

/// Regression: networks of 4,096 units with a batch of 65,536 passed every check and grew past
/// 7 GB; the update's memory is now estimated and refused with the keys to lower. The defaults
/// and the largest batch at the paper's widths stay allowed.
#[test]
fn an_update_too_large_for_memory_is_refused_with_its_estimate() {
    let e = load_text(
        "[agent]\nactor_hidden = [4096, 4096]\ncritic_hidden = [4096, 4096]\nbatch_size = 65536\n[train]\nlearning_starts = 65536\n",
    );
    assert!(e.contains("agent.batch_size") && e.contains("GiB (an estimate)"), "{e}");
    assert_eq!(load_text("[agent]\nbatch_size = 4096\n[train]\nlearning_starts = 4096\n"), "");
}
