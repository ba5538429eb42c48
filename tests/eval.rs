//! `eval` and `plot` end to end: the shipped policy on the paper's queries, the files written,
//! determinism, scenarios with unseen obstacles, and every refusal the issue lists.

mod common;

use common::{fails_with, succeeds, write};

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/checkpoints/ddpg-fe");

fn read(dir: &std::path::Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn json(dir: &std::path::Path, name: &str) -> serde_json::Value {
    serde_json::from_str(&read(dir, name)).unwrap_or_else(|e| panic!("{name} does not parse: {e}"))
}

#[test]
fn shipped_policy_reaches_the_goal_on_both_paper_queries() {
    for map in ["fe", "se"] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().to_str().unwrap();
        let args = ["eval", "--checkpoint", SHIPPED, "--map", map, "--methods", "prm-ddpg", "--runs", "1"];
        let text = succeeds(&[&args[..], &["--out", out, "--no-figures"]].concat());
        assert!(text.contains("| PRM-DDPG | 1/1 |"), "{map}: {text}");
        let doc = json(dir.path(), "results.json");
        let rec = &doc["records"][0];
        assert_eq!(rec["outcome"], "success", "{map}: {rec}");
        // It drove, it reached within the tolerance, and it was never closer than touching.
        let driven = rec["driven_length"].as_f64().unwrap();
        let shortest = doc["cases"][0]["reference_length"].as_f64().unwrap();
        assert!(driven >= shortest - 0.2 && driven < 2.0 * shortest, "{map}: {driven} vs {shortest}");
        assert!(rec["min_clearance"].as_f64().unwrap() > 0.0);
    }
}

#[test]
fn writes_tables_json_and_figures_and_repeats_exactly() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let args = |out: &str| {
        ["eval", "--checkpoint", SHIPPED, "--map", "fe", "--runs", "3", "--seed", "4", "--out", out]
            .map(String::from)
            .to_vec()
    };
    let first = args(a.path().to_str().unwrap());
    let text = succeeds(&first.iter().map(String::as_str).collect::<Vec<_>>());
    for method in ["PRM-DDPG", "PRM", "RRT", "DDPG", "PRM-DWA", "DWA"] {
        assert!(text.contains(&format!("| {method} |")), "{text}");
    }
    assert!(text.contains("shortest path 17.085 m"), "{text}");
    let csv = read(a.path(), "table.csv");
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 7, "{csv}");
    assert!(rows.iter().all(|r| r.split(',').count() == rows[0].split(',').count()));
    let doc = json(a.path(), "results.json");
    // Three seeds for each sampled method, one run of the deterministic policy alone and of
    // DWA on the shortest path.
    assert_eq!(doc["records"].as_array().unwrap().len(), 4 * 3 + 2);
    assert_eq!(doc["methods"].as_array().unwrap().len(), 6);
    // PRM and PRM-DDPG drive the same roadmap's path in each run.
    let recs = doc["records"].as_array().unwrap();
    for run in 0..3 {
        let planned =
            |m: &str| recs.iter().find(|r| r["method"] == m && r["run"] == run).unwrap()["planned_length"].clone();
        assert_eq!(planned("prm"), planned("prm-ddpg"));
        assert_eq!(planned("prm"), planned("prm-dwa"));
    }
    assert!(json(a.path(), "timing.json").as_array().unwrap().len() == 5);
    assert_eq!(json(a.path(), "paths.json").as_array().unwrap().len(), 6);
    assert_eq!(&std::fs::read(a.path().join("paths.png")).unwrap()[1..4], b"PNG");
    assert!(read(a.path(), "paths.svg").contains("<svg"));

    let second = args(b.path().to_str().unwrap());
    succeeds(&second.iter().map(String::as_str).collect::<Vec<_>>());
    for f in ["table.md", "table.csv", "results.json", "paths.json"] {
        assert_eq!(read(a.path(), f), read(b.path(), f), "{f} differs between two identical runs");
    }
}

#[test]
fn scenarios_with_unseen_obstacles() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let text = succeeds(&[
        "eval",
        "--checkpoint",
        SHIPPED,
        "--map",
        "se",
        "--scenarios",
        "6",
        "--unseen",
        "2",
        "--out",
        out,
        "--no-figures",
    ]);
    assert!(text.contains("Success % [95% CI]") && text.contains("2 unseen obstacles per case"), "{text}");
    let doc = json(dir.path(), "results.json");
    let cases = doc["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 6);
    for c in cases {
        assert_eq!(c["unseen"].as_array().unwrap().len(), 2);
        let (s, g) = (&c["start"], &c["goal"]);
        let d = ((g[0].as_f64().unwrap() - s["x"].as_f64().unwrap()).powi(2)
            + (g[1].as_f64().unwrap() - s["y"].as_f64().unwrap()).powi(2))
        .sqrt();
        assert!(d >= 5.0, "start-goal distance {d}");
        // How much room the widest way leaves, measured and within the span measured.
        let spare = c["way_spare"].as_f64().unwrap_or_else(|| panic!("no way_spare: {c}"));
        assert!((0.0..=0.1 + 1e-9).contains(&spare), "{spare}");
    }
    // The table counts the squeezes among the measured cases.
    assert!(text.contains(" of 6 cases leave less than 2.5 cm a side"), "{text}");
    assert_eq!(doc["records"].as_array().unwrap().len(), 6 * 6);
    for m in doc["methods"].as_array().unwrap() {
        let (lo, hi) = (m["success_ci95"][0].as_f64().unwrap(), m["success_ci95"][1].as_f64().unwrap());
        let rate = m["success_rate"].as_f64().unwrap();
        assert!(lo <= rate && rate <= hi, "{m}");
    }
}

#[test]
fn a_ros_map_the_user_brings_works_the_same_way() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let map = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/maps/ros-example.yaml");
    let text = succeeds(&[
        "eval",
        "--checkpoint",
        SHIPPED,
        "--map",
        map,
        "--scenarios",
        "3",
        "--min-distance",
        "3",
        "--out",
        out,
        "--trajectories",
    ]);
    assert!(text.contains("Map ros-example: 3 random start-goal pairs"), "{text}");
    // Without unseen obstacles no case measures its room, and the table says nothing of it.
    assert!(!text.contains("Squeezes"), "{text}");
    // Every run's trajectory, starting at its case's start.
    let doc = json(dir.path(), "results.json");
    let traj = json(dir.path(), "trajectories.json");
    let traj = traj.as_array().unwrap();
    assert_eq!(traj.len(), doc["records"].as_array().unwrap().len());
    for t in traj {
        let case = &doc["cases"][t["case"].as_u64().unwrap() as usize]["start"];
        assert_eq!(t["poses"][0], *case);
    }
    assert_eq!(&std::fs::read(dir.path().join("paths.png")).unwrap()[1..4], b"PNG");
}

#[test]
fn planners_alone_need_no_checkpoint_but_the_policy_does() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let text = succeeds(&["eval", "--map", "fe", "--methods", "prm,rrt", "--runs", "2", "--out", out, "--no-figures"]);
    assert!(text.contains("| PRM |") && !text.contains("PRM-DDPG"), "{text}");
    fails_with(
        &["eval", "--map", "fe", "--methods", "ddpg", "--out", out],
        &["method ddpg drives with a policy", "--checkpoint"],
    );
}

#[test]
fn refusals_name_what_to_fix() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let out = out.to_str().unwrap();
    // A missing checkpoint.
    fails_with(&["eval", "--checkpoint", "no/such/run", "--map", "fe", "--out", out], &["no/such/run", "no such file"]);
    let empty = tempfile::tempdir().unwrap();
    fails_with(
        &["eval", "--checkpoint", empty.path().to_str().unwrap(), "--map", "fe", "--out", out],
        &["holds none of policy.bin, best.bin, checkpoint.bin"],
    );
    // A policy of another network shape: its config says 9 beams, its weights have 7.
    let shipped = std::path::Path::new(SHIPPED).join("policy.bin");
    let mut bundle = prm_ddpg::io::Bundle::read(&shipped).unwrap();
    let config = String::from_utf8(bundle.get("train.config").unwrap().to_vec()).unwrap();
    assert!(config.contains("beams = 7"));
    bundle.insert("train.config", config.replace("beams = 7", "beams = 9").into_bytes());
    let wrong = dir.path().join("wrong.bin");
    bundle.write(&wrong).unwrap();
    fails_with(
        &["eval", "--checkpoint", wrong.to_str().unwrap(), "--map", "fe", "--out", out],
        &["wrong.bin", "restore the file from a copy, or train again"],
    );
    // A truncated policy file.
    let bytes = std::fs::read(&shipped).unwrap();
    let cut = dir.path().join("cut.bin");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    fails_with(&["eval", "--checkpoint", cut.to_str().unwrap(), "--map", "fe", "--out", out], &["cut.bin"]);
    // A map whose goal is walled in.
    let walled = write(
        dir.path(),
        "walled.toml",
        "width = 10.0\nheight = 10.0\nstart = [1.0, 1.0]\ngoal = [8.0, 8.0]\n\
         [[obstacles]]\nrect = { min = [6.0, 6.0], max = [10.0, 6.5] }\n\
         [[obstacles]]\nrect = { min = [6.0, 6.0], max = [6.5, 10.0] }\n",
    );
    fails_with(
        &["eval", "--checkpoint", SHIPPED, "--map", &walled, "--out", out],
        &["no collision-free path", "walled in"],
    );
    // A start inside an obstacle.
    fails_with(
        &["eval", "--checkpoint", SHIPPED, "--map", "fe", "--start", "4,4", "--out", out],
        &["start (4, 4)", "inside obstacles[0]", "move it into free space"],
    );
    // An unknown method.
    fails_with(
        &["eval", "--checkpoint", SHIPPED, "--map", "fe", "--methods", "prm,dwb"],
        &["unknown method \"dwb\"", "prm-ddpg"],
    );
    // A start the robot fits but the planners' margin does not.
    fails_with(
        &["eval", "--map", "fe", "--methods", "prm", "--start", "0.3,2", "--out", out],
        &["start (0.3, 2)", "planner.margin 0.15 m", "move it, or lower planner.margin"],
    );
    // Options that do not go together.
    fails_with(&["eval", "--map", "fe", "--methods", "prm", "--scenarios", "3", "--runs", "2"], &["--runs"]);
    fails_with(&["eval", "--map", "fe", "--methods", "prm", "--min-distance", "3"], &["--scenarios"]);
    fails_with(&["eval", "--map", "fe", "--methods", "prm", "--runs", "0", "--out", out], &["--runs 0", "between 1"]);
    // A run to show that is not run.
    fails_with(
        &["eval", "--map", "fe", "--methods", "prm", "--runs", "3", "--show", "3", "--out", out],
        &["--show 3", "3 runs"],
    );
    // Too many unseen obstacles to leave a way through a tiny map.
    let tiny = write(dir.path(), "tiny.toml", "width = 3.0\nheight = 3.0\nstart = [0.5, 0.5]\ngoal = [2.5, 2.5]\n");
    fails_with(
        &["eval", "--map", &tiny, "--methods", "prm", "--unseen", "40", "--out", out],
        &["could not place 40 unseen obstacles", "ask for fewer"],
    );
    assert!(!std::path::Path::new(out).join("results.json").exists(), "a refused evaluation wrote results");
}

#[test]
fn plot_draws_the_training_curves_of_a_run() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("curves.png");
    let text = succeeds(&["plot", "--run", SHIPPED, "--out", png.to_str().unwrap()]);
    assert!(text.contains("wrote"), "{text}");
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    fails_with(&["plot", "--run", dir.path().to_str().unwrap()], &["episodes.csv"]);
}

/// Random cases come from the settings, not from the scenarios a policy trained on: a policy
/// trained with other clearances and goals in sight meets exactly the cases the shipped one
/// meets, so their tables compare.
#[test]
fn every_policy_meets_the_same_random_cases() {
    let dir = tempfile::tempdir().unwrap();
    let body = common::small_experiment(&["train.max_steps = 400", "scenario.min_distance = 0.5"])
        .replace("[env]", "start_clearance = 0.3\ngoal_clearance = 0.3\nin_sight = 1.0\n[env]");
    let cfg = common::experiment(dir.path(), &body);
    let run = dir.path().join("run");
    succeeds(&["train", "--config", cfg.to_str().unwrap(), "--out", run.to_str().unwrap(), "--quiet"]);
    let cases = |policy: &str, out: &str| {
        let out = dir.path().join(out);
        let o = out.to_str().unwrap();
        let args = ["eval", "--checkpoint", policy, "--map", "fe", "--scenarios", "5", "--methods", "prm"];
        succeeds(&[&args[..], &["--seed", "4", "--no-figures", "--out", o]].concat());
        json(&out, "results.json")["cases"].clone()
    };
    assert_eq!(cases(run.to_str().unwrap(), "trained"), cases(SHIPPED, "shipped"));
}

/// The generalist policy (36 beams all round, `docs/generalist.md`) loads with its own lidar
/// and drives SE's query through the same evaluator.
#[test]
fn the_generalist_policy_drives_with_its_own_lidar() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let policy = concat!(env!("CARGO_MANIFEST_DIR"), "/checkpoints/generalist");
    let args = ["eval", "--checkpoint", policy, "--map", "se", "--methods", "prm-ddpg", "--runs", "1"];
    let text = succeeds(&[&args[..], &["--out", out, "--no-figures"]].concat());
    assert!(text.contains("| PRM-DDPG | 1/1 |"), "{text}");
    let (_, cfg) = prm_ddpg::experiment::load_policy(&std::path::Path::new(policy).join("best.bin")).unwrap();
    assert_eq!(cfg.lidar.beams, 36);
}

/// `nav.drivable_roadmap` (PRM-RL): the policy's methods plan on the same roadmap with the
/// edges it fails dropped, the other methods keep the roadmap whole, and it repeats exactly.
#[test]
fn drivable_roadmaps_change_only_the_policy_methods_plans() {
    let dir = tempfile::tempdir().unwrap();
    let checked = write(dir.path(), "drivable.toml", "[nav]\ndrivable_roadmap = true\ndrivable_rollouts = 2\n");
    let run = |name: &str, config: Option<&str>| {
        let out = dir.path().join(name);
        let mut args = vec!["eval", "--checkpoint", SHIPPED, "--map", "se", "--scenarios", "4", "--seed", "5"];
        args.extend(["--methods", "prm-ddpg,prm", "--no-figures", "--out", out.to_str().unwrap()]);
        if let Some(c) = config {
            args.extend(["--config", c]);
        }
        succeeds(&args);
        let doc = json(&out, "results.json");
        let records = doc["records"].as_array().unwrap().clone();
        let pick = |m: &str, key: &str| -> Vec<serde_json::Value> {
            records.iter().filter(|r| r["method"] == m).map(|r| r[key].clone()).collect()
        };
        assert!(pick("prm", "edges_checked").iter().all(|c| c.is_null()));
        let checked = pick("prm-ddpg", "edges_checked");
        match config {
            None => assert!(checked.iter().all(|c| c.is_null())),
            Some(_) => assert!(checked.iter().all(|c| c.as_u64().is_some_and(|n| n > 0)), "{checked:?}"),
        }
        (pick("prm", "planned_length"), pick("prm-ddpg", "planned_length"), pick("prm-ddpg", "driven_length"))
    };
    let (prm_plain, _, _) = run("plain", None);
    let (prm_checked, policy_a, driven_a) = run("checked-a", Some(&checked));
    let (_, policy_b, driven_b) = run("checked-b", Some(&checked));
    assert_eq!(prm_plain, prm_checked, "pure pursuit's PRM must not see the policy's check");
    assert_eq!(policy_a.len(), 4);
    assert!(policy_a.iter().all(|l| l.as_f64().is_some()), "every case planned: {policy_a:?}");
    assert_eq!((policy_a, driven_a), (policy_b, driven_b), "the same eval must repeat exactly");
}

/// `planner.fallback_margins`: a gap the robot fits through but the margin closes gets a plan
/// with the fallback margin, which `results.json` records; without fallbacks it gets none.
#[test]
fn fallback_margins_plan_through_a_gap_the_margin_closes() {
    let dir = tempfile::tempdir().unwrap();
    // A wall across the room with a gap 0.56 m wide: the 0.4 m robot fits, the robot plus the
    // default 0.15 m margin does not.
    let map = write(
        dir.path(),
        "gap.toml",
        "width = 6.0\nheight = 4.0\nstart = [1.0, 2.0]\ngoal = [5.0, 2.0]\n\
         [[obstacles]]\nrect = { min = [2.9, 0.0], max = [3.1, 1.72] }\n\
         [[obstacles]]\nrect = { min = [2.9, 2.28], max = [3.1, 4.0] }\n",
    );
    let relaxed = write(dir.path(), "relaxed.toml", "[planner]\nfallback_margins = [0.1, 0.0]\n");
    let run = |name: &str, config: Option<&str>| {
        let out = dir.path().join(name);
        let mut args = vec!["eval", "--map", &map, "--methods", "prm,prm-dwa", "--runs", "2", "--no-figures"];
        args.extend(["--out", out.to_str().unwrap()]);
        if let Some(c) = config {
            args.extend(["--config", c]);
        }
        succeeds(&args);
        json(&out, "results.json")["records"].as_array().unwrap().clone()
    };
    let strict = run("strict", None);
    assert_eq!(strict.len(), 4);
    for r in &strict {
        assert_eq!(r["outcome"], "no_plan", "{r}");
        assert_eq!(r["plan_margin"].as_f64(), Some(0.15), "{r}");
    }
    let relaxed = run("relaxed", Some(&relaxed));
    for r in &relaxed {
        assert_eq!(r["plan_status"], "solved", "{r}");
        assert_eq!(r["plan_margin"].as_f64(), Some(0.0), "{r}");
    }
    assert!(relaxed.iter().any(|r| r["outcome"] == "success"), "{relaxed:?}");
}

/// `drive.time_per_metre_s` grows the time limit of a case with a long shortest path: a
/// limit too short for the 4 m way through the room times the robot out, and 10 s a metre of
/// the shortest path lets it arrive; the suite table says which limit it ran under.
#[test]
fn time_per_metre_lengthens_the_limit_of_long_cases() {
    let dir = tempfile::tempdir().unwrap();
    let map = write(dir.path(), "room.toml", "width = 6.0\nheight = 4.0\nstart = [1.0, 2.0]\ngoal = [5.0, 2.0]\n");
    let run = |name: &str, drive: &str| {
        let config = write(dir.path(), &format!("{name}.toml"), &format!("[drive]\ntime_limit_s = 3.0\n{drive}"));
        let out = dir.path().join(name);
        let args = ["eval", "--map", &map, "--methods", "prm", "--runs", "1", "--no-figures", "--config", &config];
        succeeds(&[&args[..], &["--out", out.to_str().unwrap()]].concat());
        json(&out, "results.json")["records"][0].clone()
    };
    let fixed = run("fixed", "");
    assert_eq!((fixed["outcome"].as_str(), fixed["time_s"].as_f64()), (Some("timeout"), Some(3.0)), "{fixed}");
    let scaled = run("scaled", "time_per_metre_s = 10.0\n");
    assert_eq!(scaled["outcome"], "success", "{scaled}");
    assert!(scaled["time_s"].as_f64().unwrap() > 3.0, "{scaled}");
    let suite = dir.path().join("suite");
    std::fs::create_dir(&suite).unwrap();
    std::fs::copy(&map, suite.join("room.toml")).unwrap();
    let config = write(dir.path(), "suite.toml", "[drive]\ntime_per_metre_s = 10.0\n");
    let out = dir.path().join("suite-out");
    let args = ["eval", "--suite", suite.to_str().unwrap(), "--methods", "prm", "--runs", "1", "--no-figures"];
    let text = succeeds(&[&args[..], &["--config", &config, "--out", out.to_str().unwrap()]].concat());
    assert!(text.contains("time limit 300 s or 10 s a metre of the shortest path, whichever is longer"), "{text}");
    let bad = write(dir.path(), "bad.toml", "[drive]\ntime_per_metre_s = -1.0\n");
    fails_with(&["eval", "--map", &map, "--methods", "prm", "--config", &bad], &["bad.toml", "drive.time_per_metre_s"]);
}

#[test]
fn set_overrides_a_key_of_the_settings_and_refuses_what_eval_does_not_read() {
    let dir = tempfile::tempdir().unwrap();
    let map = write(dir.path(), "room.toml", "width = 6.0\nheight = 4.0\nstart = [1.0, 2.0]\ngoal = [5.0, 2.0]\n");
    let config = write(dir.path(), "long.toml", "[drive]\ntime_limit_s = 60.0\n");
    let run = |name: &str, set: &[&str]| {
        let out = dir.path().join(name);
        let args = ["eval", "--map", &map, "--methods", "prm", "--runs", "1", "--no-figures", "--config", &config];
        succeeds(&[&args[..], set, &["--out", out.to_str().unwrap()]].concat());
        json(&out, "results.json")["records"][0].clone()
    };
    assert_eq!(run("file", &[])["outcome"], "success");
    // The override wins over the file, as train's --set does.
    let cut = run("cut", &["--set", "drive.time_limit_s=3"]);
    assert_eq!((cut["outcome"].as_str(), cut["time_s"].as_f64()), (Some("timeout"), Some(3.0)), "{cut}");
    let base = ["eval", "--map", &map, "--methods", "prm", "--runs", "1", "--no-figures"];
    // The robot and lidar are the policy's: setting them would change nothing, so it is refused.
    fails_with(&[&base[..], &["--set", "lidar.beams=24"]].concat(), &["--set lidar.beams=24", "[drive]", "policy"]);
    fails_with(
        &[&base[..], &["--set", "drive.turn_in_place_exit_deg=120"]].concat(),
        &["drive.turn_in_place_exit_deg = 120", "drive.turn_in_place_deg (90)"],
    );
    fails_with(
        &[&base[..], &["--set", "drive.turn_in_plac_deg=45"]].concat(),
        &["turn_in_plac_deg", "turn_in_place_deg"],
    );
}

/// `--checkpoint` repeated drives the policies as one ensemble: a policy twice acts exactly as
/// that policy alone (their mean is its action; the critic rule picks the first of equals), two
/// different policies do not, and policies that observe differently, or `--ensemble` with one
/// policy, are refused naming what to fix.
#[test]
fn an_ensemble_of_checkpoints_drives_as_one_policy() {
    let dir = tempfile::tempdir().unwrap();
    let generalist = concat!(env!("CARGO_MANIFEST_DIR"), "/checkpoints/generalist");
    let careful = concat!(env!("CARGO_MANIFEST_DIR"), "/checkpoints/generalist-careful");
    let records = |policies: &[&str], extra: &[&str], out: &str| {
        let out = dir.path().join(out);
        let mut args = vec!["eval", "--map", "se", "--scenarios", "3", "--unseen", "1", "--methods", "prm-ddpg,ddpg"];
        for p in policies {
            args.extend(["--checkpoint", p]);
        }
        args.extend(extra);
        let text = succeeds(&[&args[..], &["--seed", "5", "--no-figures", "--out", out.to_str().unwrap()]].concat());
        (text, json(&out, "results.json")["records"].clone())
    };
    let (_, alone) = records(&[generalist], &[], "alone");
    let (text, twice) = records(&[generalist, generalist], &[], "twice");
    assert!(text.contains("ensemble (critic) of 2 policies"), "{text}");
    assert_eq!(twice, alone);
    let (_, mean) = records(&[generalist, generalist], &["--ensemble", "mean"], "mean");
    assert_eq!(mean, alone);
    // The same as a shipped directory: ensemble.toml names the members and the rule.
    let shipped = dir.path().join("shipped");
    std::fs::create_dir(&shipped).unwrap();
    std::fs::copy(format!("{generalist}/best.bin"), shipped.join("seed-1.bin")).unwrap();
    let list = format!("members = [\"seed-1.bin\", \"{generalist}/best.bin\"]\ncombine = \"mean\"\n");
    write(&shipped, "ensemble.toml", &list);
    let (text, listed) = records(&[shipped.to_str().unwrap()], &[], "listed");
    assert!(text.contains("ensemble (mean) of 2 policies") && text.contains("seed-1.bin"), "{text}");
    assert_eq!(listed, alone);
    let (_, pair) = records(&[generalist, careful], &[], "pair");
    assert_ne!(pair, alone);
    // The shipped ensemble loads from its directory and drives SE's own query to the goal.
    let ensemble = concat!(env!("CARGO_MANIFEST_DIR"), "/checkpoints/generalist-ensemble");
    let out = dir.path().join("ensemble");
    let args = ["eval", "--checkpoint", ensemble, "--map", "se", "--methods", "prm-ddpg", "--runs", "1"];
    let text = succeeds(&[&args[..], &["--no-figures", "--out", out.to_str().unwrap()]].concat());
    assert!(text.contains("ensemble (critic) of 3 policies") && text.contains("| PRM-DDPG | 1/1 |"), "{text}");
    // So does the ensemble that observes arc clearances.
    let arcs = concat!(env!("CARGO_MANIFEST_DIR"), "/checkpoints/generalist-arcs");
    let out = dir.path().join("arcs");
    let args = ["eval", "--checkpoint", arcs, "--map", "se", "--methods", "prm-ddpg", "--runs", "1"];
    let text = succeeds(&[&args[..], &["--no-figures", "--out", out.to_str().unwrap()]].concat());
    assert!(text.contains("ensemble (critic) of 3 policies") && text.contains("| PRM-DDPG | 1/1 |"), "{text}");
    // And the generalist README recommends, whatever the number of members its file lists.
    let tight = concat!(env!("CARGO_MANIFEST_DIR"), "/checkpoints/generalist-tight");
    let members = prm_ddpg::experiment::EnsembleFile::read(&std::path::Path::new(tight).join("ensemble.toml"))
        .unwrap()
        .members
        .len();
    let out = dir.path().join("tight");
    let args = ["eval", "--checkpoint", tight, "--map", "se", "--methods", "prm-ddpg", "--runs", "1"];
    let text = succeeds(&[&args[..], &["--no-figures", "--out", out.to_str().unwrap()]].concat());
    assert!(
        text.contains(&format!("ensemble (critic) of {members} policies")) && text.contains("| PRM-DDPG | 1/1 |"),
        "{text}"
    );

    let out = dir.path().join("refused");
    let o = out.to_str().unwrap();
    let base = ["--map", "fe", "--out", o];
    fails_with(
        &[&["eval", "--checkpoint", SHIPPED, "--checkpoint", generalist][..], &base].concat(),
        &["generalist", "[lidar] section differs", "other seeds"],
    );
    fails_with(
        &[&["eval", "--checkpoint", SHIPPED, "--ensemble", "critic"][..], &base].concat(),
        &["--ensemble critic", "repeat --checkpoint"],
    );
    fails_with(&[&["eval", "--checkpoint", SHIPPED, "--ensemble", "vote"][..], &base].concat(), &["mean, critic"]);
    // A broken ensemble file names itself and what to fix; other commands say it is an ensemble.
    let broken = dir.path().join("broken");
    std::fs::create_dir(&broken).unwrap();
    let ckpt = broken.to_str().unwrap();
    for (body, needles) in [
        ("memberz = [\"a.bin\"]\n", &["ensemble.toml", "memberz"][..]),
        ("members = []\n", &["ensemble.toml", "members", "at least one"][..]),
        ("members = [\"gone.bin\"]\n", &["gone.bin", "no such file"][..]),
        ("members = [\"a.bin\"]\ncombine = \"vote\"\n", &["ensemble.toml", "vote"][..]),
        (&format!("members = [{}]\n", vec!["\"a.bin\""; 33].join(", ")), &["33 policies", "at most 32"][..]),
    ] {
        write(&broken, "ensemble.toml", body);
        fails_with(&[&["eval", "--checkpoint", ckpt][..], &base].concat(), needles);
    }
    // `export` reads the same file, so it refuses the same way; `plan` takes one policy file.
    let onnx = dir.path().join("a.onnx");
    write(&broken, "ensemble.toml", "members = [\"gone.bin\"]\n");
    fails_with(&["export", "--checkpoint", ckpt, "--format", "onnx", "--out", onnx.to_str().unwrap()], &["gone.bin"]);
    assert!(!onnx.exists());
    fails_with(
        &["plan", "--map", "fe", "--planner", "dqn", "--checkpoint", ckpt],
        &["ensemble.toml", "one of the policy files"],
    );
}
