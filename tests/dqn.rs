//! The DQN family through the trainer, `eval` and the checkpoint checks: it learns, resumes bit
//! for bit with prioritized replay and n-step returns, and damaged or mismatched files are
//! refused like DDPG's.

use std::path::Path;
use std::sync::Arc;

use prm_ddpg::config::ExperimentConfig;
use prm_ddpg::env::{outcome_rates, rollout_scenarios};
use prm_ddpg::experiment::{eval_scenarios, load_policy, load_train_worlds, make_env};
use prm_ddpg::io::Bundle;
use prm_ddpg::rl::{Algorithm, Learner};
use prm_ddpg::train::{RunOptions, train};
use rand::{Rng, SeedableRng};

mod common;

use common::{assert_same_parts, experiment, fails_with, parts, succeeds};

/// D3QN with every option that keeps state across updates: prioritized replay, 3-step
/// returns, hard target copies, epsilon decaying within the run.
const D3QN: &str = "[agent.dqn]\ndouble = true\ndueling = true\nn_step = 3\nprioritized = true\n\
                    epsilon_decay_steps = 800\ntarget_update_interval = 50\npriority_beta_steps = 1000\n";

fn small_dqn(extra: &str) -> String {
    common::small_experiment(&["train.eval_interval = 600", "train.eval_scenarios = 8"])
        .replace("[agent]\n", "[agent]\nalgorithm = \"dqn\"\n")
        + extra
}

fn run(cfg_path: &Path, out: &Path, resume: bool, max_steps: Option<u64>) -> prm_ddpg::train::TrainSummary {
    let mut cfg = ExperimentConfig::load(cfg_path).unwrap();
    if let Some(m) = max_steps {
        cfg.train.max_steps = m;
    }
    train(cfg, cfg_path, &RunOptions { out: out.to_path_buf(), resume, quiet: true, stop: None }).unwrap()
}

#[test]
fn d3qn_resumes_bit_for_bit_and_runs_reproduce() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path(), &small_dqn(D3QN));
    let (a, b, c) = (dir.path().join("a"), dir.path().join("b"), dir.path().join("c"));
    run(&cfg, &a, false, None);
    assert_eq!(run(&cfg, &b, false, Some(600)).steps, 600);
    assert_eq!(run(&cfg, &b, true, None).steps, 1200);
    let pa = assert_same_parts(&a, &b);
    let names: Vec<&str> = pa.iter().map(|p| p.0.as_str()).collect();
    for part in ["dqn.meta", "dqn.q", "dqn.q_target", "dqn.optim", "train.priorities", "train.replay"] {
        assert!(names.contains(&part), "no part {part} in {names:?}");
    }
    assert!(!names.contains(&"agent.actor"), "a DQN checkpoint holds no actor: {names:?}");
    for log in ["episodes.csv", "eval.csv"] {
        assert_eq!(std::fs::read_to_string(a.join(log)).unwrap(), std::fs::read_to_string(b.join(log)).unwrap());
    }
    run(&cfg, &c, false, None);
    assert_eq!(std::fs::read(a.join("checkpoint.bin")).unwrap(), std::fs::read(c.join("checkpoint.bin")).unwrap());
    // The options took part: plain DQN trains other weights from the same seed.
    let plain = experiment(&subdir(dir.path(), "plain-cfg"), &small_dqn(""));
    let d = dir.path().join("d");
    run(&plain, &d, false, None);
    let q = |p: &[(String, Vec<u8>)]| p.iter().find(|x| x.0 == "dqn.q").unwrap().1.clone();
    assert_ne!(q(&pa), q(&parts(&d)));
    // The policy file is a DQN policy that drives.
    let (learner, cfg) = load_policy(&a.join("best.bin")).unwrap();
    assert_eq!((learner.algorithm(), cfg.agent.algorithm), (Algorithm::Dqn, Algorithm::Dqn));
    let actions = learner.act(&[0.0; 11], 1).unwrap();
    assert!(cfg.agent.dqn.actions.iter().any(|p| p[0] as f32 == actions[0] && p[1] as f32 == actions[1]));
}

/// `dir/name`, created.
fn subdir(dir: &Path, name: &str) -> std::path::PathBuf {
    let d = dir.join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn dqn_learns_to_beat_a_random_policy_on_an_open_map() {
    let dir = tempfile::tempdir().unwrap();
    let body = r#"
seed = 7
[map]
train = ["open.toml"]
[scenario]
min_distance = 1.0
max_distance = 4.0
[env]
max_steps = 200
[reward]
progress = 20.0
[agent]
algorithm = "dqn"
buffer_capacity = 50000
warmup_steps = 2000
[agent.dqn]
epsilon_decay_steps = 8000
[train]
n_envs = 8
max_steps = 16000
learning_starts = 2000
eval_interval = 0
eval_scenarios = 50
"#;
    let cfg_path = experiment(dir.path(), body);
    let out = dir.path().join("run");
    let trained = run(&cfg_path, &out, false, None).last_eval.unwrap().success;
    let cfg = ExperimentConfig::load(&cfg_path).unwrap();
    let worlds = load_train_worlds(&cfg, &cfg_path).unwrap();
    let scenarios: Vec<_> = eval_scenarios(&cfg, &worlds).unwrap().into_iter().map(|c| c.scenario).collect();
    // Uniformly random actions of the same table on the same scenarios.
    let table = cfg.agent.dqn.actions.clone();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let rollouts = rollout_scenarios(
        &make_env(&cfg, Arc::clone(&worlds[0])).unwrap(),
        &scenarios,
        cfg.env.max_steps,
        false,
        |_, n| {
            Ok((0..n)
                .flat_map(|_| {
                    let a = table[rng.random_range(0..table.len())];
                    [a[0] as f32, a[1] as f32]
                })
                .collect())
        },
    )
    .unwrap();
    let random = outcome_rates(&rollouts).0;
    // Reloaded from the checkpoint, the policy gives the same figure.
    let bundle = Bundle::read(&out.join("checkpoint.bin")).unwrap();
    let learner = Learner::load_parts(11, 7, &cfg.agent, &bundle, &out).unwrap();
    let cases = eval_scenarios(&cfg, &worlds).unwrap();
    let reloaded = prm_ddpg::experiment::evaluate(&learner, &cfg, &worlds, &cases, 0).unwrap().success;
    assert_eq!(reloaded, trained);
    assert!(trained >= 0.6 && trained >= random + 0.4, "trained {trained} vs random {random}");
}

#[test]
fn dqn_files_that_are_damaged_or_of_the_other_kind_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path(), &small_dqn(D3QN));
    let out = dir.path().join("run");
    run(&cfg, &out, false, Some(400));
    let ckpt = out.join("checkpoint.bin");
    let good = std::fs::read(&ckpt).unwrap();
    // A flipped byte inside the Q-network's part is named.
    let bundle = Bundle::read(&ckpt).unwrap();
    let q = bundle.get("dqn.q").unwrap().to_vec();
    let at = good.windows(q.len()).position(|w| w == q.as_slice()).unwrap() + q.len() / 2;
    let mut bad = good.clone();
    bad[at] ^= 0x10;
    std::fs::write(&ckpt, &bad).unwrap();
    let mut c = ExperimentConfig::load(&cfg).unwrap();
    let e = train(c.clone(), &cfg, &RunOptions { out: out.clone(), resume: true, quiet: true, stop: None })
        .unwrap_err()
        .to_string();
    assert!(e.contains("checkpoint.bin") && e.contains("dqn.q"), "{e}");
    std::fs::write(&ckpt, &good).unwrap();
    // Truncated.
    std::fs::write(&ckpt, &good[..good.len() / 2]).unwrap();
    let e = train(c.clone(), &cfg, &RunOptions { out: out.clone(), resume: true, quiet: true, stop: None })
        .unwrap_err()
        .to_string();
    assert!(e.contains("checkpoint.bin") && e.contains("truncated"), "{e}");
    std::fs::write(&ckpt, &good).unwrap();
    // A config of the other algorithm.
    c.agent.algorithm = Algorithm::Ddpg;
    let e = train(c, &cfg, &RunOptions { out: out.clone(), resume: true, quiet: true, stop: None })
        .unwrap_err()
        .to_string();
    assert!(e.contains("agent.algorithm"), "{e}");
    // Loading the parts with the other kind's config says what the file holds.
    let ddpg_cfg = prm_ddpg::rl::AgentConfig::default();
    let e = Learner::load_parts(11, 7, &ddpg_cfg, &bundle, &ckpt).unwrap_err().to_string();
    assert!(e.contains("DQN-family") && e.contains("checkpoint.bin"), "{e}");
    assert_eq!(std::fs::read(&ckpt).unwrap(), good, "a refused resume changed the checkpoint");
    // Escape exploration has no discrete actions: refused up front, naming the key.
    let esc = experiment(&subdir(dir.path(), "esc"), &(small_dqn("") + "[train.escape]\nwindow = 20\n"));
    let e = ExperimentConfig::load(&esc).unwrap_err().to_string();
    assert!(e.contains("esc/exp.toml"), "{e}");
    assert!(e.contains("train.escape.window") && e.contains("dqn"), "{e}");
}

#[test]
fn eval_drives_a_dqn_policy_as_prm_dqn_and_refuses_mixed_methods() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path(), &small_dqn(""));
    let out = dir.path().join("run");
    run(&cfg, &out, false, Some(400));
    let map = common::write(
        dir.path(),
        "box.toml",
        "name = \"box\"\nwidth = 10.0\nheight = 10.0\nstart = [2.0, 2.0]\ngoal = [8.0, 8.0]\n",
    );
    let ev = dir.path().join("ev");
    let (run_dir, ev_dir) = (out.to_string_lossy().into_owned(), ev.to_string_lossy().into_owned());
    succeeds(&["eval", "--checkpoint", &run_dir, "--map", &map, "--runs", "1", "--out", &ev_dir, "--no-figures"]);
    let table = std::fs::read_to_string(ev.join("table.md")).unwrap();
    assert!(table.contains("| PRM-DQN |") && table.contains("| DQN |"), "{table}");
    assert!(!table.contains("PRM-DDPG"), "{table}");
    let results = std::fs::read_to_string(ev.join("results.json")).unwrap();
    assert!(results.contains("\"prm-dqn\""), "the records name the method prm-dqn");
    fails_with(
        &["eval", "--checkpoint", &run_dir, "--map", &map, "--methods", "prm-ddpg-shield", "--out", &ev_dir],
        &["prm-ddpg-shield", "DQN-family", "prm-dqn"],
    );
    fails_with(
        &["eval", "--checkpoint", "checkpoints/ddpg-fe", "--map", &map, "--methods", "prm-dqn", "--out", &ev_dir],
        &["--methods prm-dqn", "DDPG policy", "prm-ddpg"],
    );
    // Its learning curve beside another group's, on one chart.
    let png = dir.path().join("curves.png").to_string_lossy().into_owned();
    fails_with(&["plot", "--compare", &format!("DQN={run_dir}"), "--out", &png], &["--compare DQN=", "eval.csv"]);
    let longer = dir.path().join("longer");
    run(&cfg, &longer, false, Some(1200));
    let longer = longer.to_string_lossy().into_owned();
    succeeds(&[
        "plot",
        "--compare",
        &format!("DQN={longer}"),
        "--compare",
        &format!("again={longer},{longer}"),
        "--out",
        &png,
    ]);
    assert!(std::fs::metadata(&png).unwrap().len() > 1000);
    fails_with(&["plot", "--compare", "no-equals-sign", "--out", &png], &["--compare", "LABEL=DIR"]);
    let onnx = dir.path().join("q.onnx").to_string_lossy().into_owned();
    fails_with(&["export", "--checkpoint", &run_dir, "--format", "onnx", "--out", &onnx], &["DQN-family", "export"]);
}

/// The grid task with every stateful option (prioritized replay, 3-step returns) on an open
/// map: `task = "grid"` trains, resumes bit for bit, and its policy plans with
/// `plan --planner dqn`, which refuses a navigation policy.
fn grid_experiment(extra: &str) -> String {
    format!(
        r#"task = "grid"
seed = 3
[map]
train = ["open.toml"]
[planner]
margin = 0.0
[scenario]
min_distance = 1.0
max_distance = 8.0
[grid]
resolution = 0.5
patch = 5
max_steps = 60
[agent]
algorithm = "dqn"
batch_size = 64
buffer_capacity = 50000
warmup_steps = 1000
[agent.dqn]
epsilon_decay_steps = 6000
target_update_interval = 200
{extra}
[train]
n_envs = 8
max_steps = 16000
learning_starts = 1000
log_interval = 2000
eval_interval = 4000
eval_scenarios = 40
checkpoint_interval = 4000
"#
    )
}

#[test]
fn the_grid_task_trains_resumes_exactly_and_plans_with_its_policy() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path(), &grid_experiment("double = true\ndueling = true\nn_step = 3\nprioritized = true"));
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let full = run(&cfg, &a, false, None);
    assert_eq!(run(&cfg, &b, false, Some(8000)).steps, 8000);
    assert_eq!(run(&cfg, &b, true, None).steps, 16000);
    let pa = assert_same_parts(&a, &b);
    let names: Vec<&str> = pa.iter().map(|p| p.0.as_str()).collect();
    assert!(names.contains(&"grid.state") && names.contains(&"train.priorities"), "{names:?}");
    assert_eq!(
        std::fs::read_to_string(a.join("eval.csv")).unwrap(),
        std::fs::read_to_string(b.join("eval.csv")).unwrap()
    );
    // It learnt: the greedy walk reaches most validation goals on an open grid.
    let success = full.last_eval.unwrap().success;
    assert!(success >= 0.8, "validation success {success}");
    // And plans with `plan`, start to goal on the grid's cells.
    std::fs::write(
        dir.path().join("q.toml"),
        "name = \"q\"\nwidth = 10.0\nheight = 10.0\nstart = [1.0, 1.0]\ngoal = [7.5, 6.0]\n",
    )
    .unwrap();
    let (map, run_dir) = (dir.path().join("q.toml"), a.to_string_lossy().into_owned());
    let map = map.to_string_lossy().into_owned();
    let json = dir.path().join("p.json").to_string_lossy().into_owned();
    let out = succeeds(&[
        "plan",
        "--map",
        &map,
        "--planner",
        "dqn",
        "--checkpoint",
        &run_dir,
        "--radius",
        "0.2",
        "--json",
        &json,
    ]);
    assert!(out.contains("dqn solved"), "{out}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("p.json")).unwrap()).unwrap();
    let len = doc["metrics"]["length"].as_f64().unwrap();
    // The 8-connected grid's shortest path is 5 sqrt 2 + 1.5 = 8.57 m (the links to the query's
    // points aside): a path of cells is at least that long, and a learnt one not much longer.
    assert!((8.0..=1.5 * 8.57).contains(&len), "path length {len} against 8.57 m on the grid");
    // Another process (other hash-map seeds) plans the same path, as it does for GA and ACO.
    for planner in ["dqn", "ga", "aco"] {
        let paths: Vec<serde_json::Value> = (0..2)
            .map(|k| {
                let j = dir.path().join(format!("{planner}-{k}.json")).to_string_lossy().into_owned();
                let mut args = vec!["plan", "--map", &map, "--planner", planner, "--radius", "0.2", "--json", &j];
                if planner == "dqn" {
                    args.extend(["--checkpoint", &run_dir]);
                }
                succeeds(&args);
                let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
                doc["points"].clone()
            })
            .collect();
        assert_eq!(paths[0], paths[1], "{planner}: two processes planned different paths");
    }
    // A walled-in goal: the flood fill before the walk proves it, with a non-zero exit.
    let walled = common::write(
        dir.path(),
        "walled.toml",
        "name = \"walled\"\nwidth = 10.0\nheight = 10.0\nstart = [1.0, 1.0]\ngoal = [8.0, 8.0]\n\
         [[obstacles]]\nrect = { min = [6.5, 6.5], max = [9.5, 6.8] }\n[[obstacles]]\nrect = { min = [6.5, 9.2], max = [9.5, 9.5] }\n\
         [[obstacles]]\nrect = { min = [6.5, 6.5], max = [6.8, 9.5] }\n[[obstacles]]\nrect = { min = [9.2, 6.5], max = [9.5, 9.5] }\n",
    );
    fails_with(&["plan", "--map", &walled, "--planner", "dqn", "--checkpoint", &run_dir], &["no_path"]);
    fails_with(&["plan", "--map", &map, "--planner", "dqn"], &["--checkpoint"]);
    fails_with(
        &["plan", "--map", &map, "--planner", "dqn", "--checkpoint", "checkpoints/ddpg-fe"],
        &["navigation task", "task = \"grid\""],
    );
    fails_with(
        &["plan", "--map", &map, "--planner", "astar", "--checkpoint", &run_dir],
        &["--checkpoint is for --planner dqn"],
    );
    // A grid task with DDPG is refused by key.
    let bad = experiment(
        &subdir(dir.path(), "bad"),
        &grid_experiment("").replace("algorithm = \"dqn\"", "algorithm = \"ddpg\""),
    );
    let e = ExperimentConfig::load(&bad).unwrap_err().to_string();
    assert!(e.contains("task") && e.contains("agent.algorithm"), "{e}");
}

/// The shipped DQN-family policies load and do their job: `checkpoints/d3qn` drives PRM's
/// waypoints on FE (99% of 100 held-out scenarios measured, docs/dqn.md), and
/// `checkpoints/d3qn-grid` plans FE's query on its grid.
#[test]
fn shipped_dqn_policies_drive_and_plan() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ev").to_string_lossy().into_owned();
    succeeds(&[
        "eval",
        "--checkpoint",
        "checkpoints/d3qn",
        "--map",
        "fe",
        "--scenarios",
        "20",
        "--seed",
        "99",
        "--methods",
        "prm-ddpg",
        "--out",
        &out,
        "--no-figures",
    ]);
    let table = std::fs::read_to_string(dir.path().join("ev/table.md")).unwrap();
    let row = table.lines().find(|l| l.starts_with("| PRM-DQN |")).unwrap_or_else(|| panic!("{table}"));
    let success: f64 = row.split('|').nth(2).unwrap().split_whitespace().next().unwrap().parse().unwrap();
    assert!(success >= 85.0, "{row}");
    let text = succeeds(&["plan", "--map", "fe", "--planner", "dqn", "--checkpoint", "checkpoints/d3qn-grid"]);
    assert!(text.contains("dqn solved"), "{text}");
}
