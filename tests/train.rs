//! Training: learning happens, resume is exact, runs are reproducible, misuse is refused.

use std::path::Path;
use std::sync::Arc;

use prm_ddpg::config::ExperimentConfig;
use prm_ddpg::env::{outcome_rates, rollout_scenarios};
use prm_ddpg::experiment::{eval_scenarios, load_train_worlds, make_env};
use prm_ddpg::io::Bundle;
use prm_ddpg::rl::ddpg::Agent;
use prm_ddpg::train::{RunOptions, train};
use rand::{Rng, SeedableRng};

mod common;

use common::{assert_same_parts, bundle_parts, experiment, parts};

/// The shared small experiment with this file's settings.
fn small() -> String {
    common::small_experiment(&["train.eval_interval = 600", "train.eval_scenarios = 8"])
}

fn run(
    cfg_path: &Path,
    out: &Path,
    resume: bool,
    edit: impl FnOnce(&mut ExperimentConfig),
) -> prm_ddpg::Result<prm_ddpg::train::TrainSummary> {
    let mut cfg = ExperimentConfig::load(cfg_path)?;
    edit(&mut cfg);
    train(cfg, cfg_path, &RunOptions { out: out.to_path_buf(), resume, quiet: true, stop: None })
}

/// SMALL with the training curricula that carry state across steps or depend on the step
/// count: failed episodes retried, escape exploration, and unseen obstacles whose most per
/// episode climbs from 1 to 3 over 1,000 steps (so across a resume at 600).
fn small_with_curricula() -> String {
    small().replace("[env]", "retry_failed = 0.5\nunseen = 3\nunseen_ramp_steps = 1000\n[env]")
        + "[train.escape]\nwindow = 20\nsteps = 10\n"
}

#[test]
fn resume_continues_bit_for_bit_and_runs_reproduce() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path(), &small_with_curricula());
    let (a, b, c) = (dir.path().join("a"), dir.path().join("b"), dir.path().join("c"));
    // N + M in one go.
    run(&cfg, &a, false, |_| {}).unwrap();
    // N, then resume to N + M.
    let first = run(&cfg, &b, false, |c| c.train.max_steps = 600).unwrap();
    assert_eq!(first.steps, 600);
    let second = run(&cfg, &b, true, |_| {}).unwrap();
    assert_eq!(second.steps, 1200);
    let pa = assert_same_parts(&a, &b);
    // The logs read as one run.
    for log in ["episodes.csv", "eval.csv"] {
        assert_eq!(
            std::fs::read_to_string(a.join(log)).unwrap(),
            std::fs::read_to_string(b.join(log)).unwrap(),
            "{log}"
        );
    }
    // Same seed, same config: byte-identical checkpoint.
    run(&cfg, &c, false, |_| {}).unwrap();
    assert_eq!(std::fs::read(a.join("checkpoint.bin")).unwrap(), std::fs::read(c.join("checkpoint.bin")).unwrap());
    // Another seed: different weights.
    let d = dir.path().join("d");
    run(&cfg, &d, false, |c| c.seed = 8).unwrap();
    let pd = parts(&d);
    let actor = |p: &[(String, Vec<u8>)]| p.iter().find(|x| x.0 == "agent.actor").unwrap().1.clone();
    assert_ne!(actor(&pa), actor(&pd));
    // The curricula took part: without them the same seed trains other weights.
    let e = dir.path().join("e");
    run(&cfg, &e, false, |c| {
        c.scenario.retry_failed = 0.0;
        c.scenario.unseen_ramp_steps = 0;
        c.train.escape.window = 0;
    })
    .unwrap();
    assert_ne!(actor(&pa), actor(&parts(&e)));
}

/// `train.keep_policies` keeps the policy of every periodic evaluation: one file a step, the
/// one `best.bin` holds among them byte for byte, each loading at its own step; the run is the
/// same as without the key, and a resumed run keeps the same policies.
#[test]
fn kept_policies_are_every_evaluated_policy_and_change_nothing_else() {
    use prm_ddpg::run_dir::{POLICIES_DIR, kept_policy_file};
    let dir = tempfile::tempdir().unwrap();
    let body = common::small_experiment(&["train.eval_interval = 300", "train.eval_scenarios = 8"]);
    let cfg = experiment(dir.path(), &body);
    let (plain, kept, resumed) = (dir.path().join("plain"), dir.path().join("kept"), dir.path().join("resumed"));
    run(&cfg, &plain, false, |_| {}).unwrap();
    let summary = run(&cfg, &kept, false, |c| c.train.keep_policies = true).unwrap();
    assert!(!plain.join(POLICIES_DIR).exists(), "kept only when asked");
    assert_same_parts(&plain, &kept);
    let mut names: Vec<String> = std::fs::read_dir(kept.join(POLICIES_DIR))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let steps = [300u64, 600, 900, 1200];
    assert_eq!(names, steps.map(kept_policy_file).to_vec());
    let best = summary.best_eval.expect("periodic evaluations ran").step;
    assert_eq!(
        std::fs::read(kept.join("best.bin")).unwrap(),
        std::fs::read(kept.join(POLICIES_DIR).join(kept_policy_file(best))).unwrap(),
        "best.bin is the policy evaluated at step {best}"
    );
    for step in steps {
        let (_, _, at) =
            prm_ddpg::experiment::load_policy_at(&kept.join(POLICIES_DIR).join(kept_policy_file(step))).unwrap();
        assert_eq!(at, Some(step));
    }
    let actor = |step: u64| {
        bundle_parts(&kept.join(POLICIES_DIR).join(kept_policy_file(step))).into_iter().find(|p| p.0 == "agent.actor")
    };
    assert_ne!(actor(300), actor(1200), "each file holds the policy of its own step");
    run(&cfg, &resumed, false, |c| {
        c.train.keep_policies = true;
        c.train.max_steps = 600;
    })
    .unwrap();
    run(&cfg, &resumed, true, |c| c.train.keep_policies = true).unwrap();
    for step in steps {
        let name = kept_policy_file(step);
        assert!(
            bundle_parts(&kept.join(POLICIES_DIR).join(&name)) == bundle_parts(&resumed.join(POLICIES_DIR).join(&name)),
            "{name} differs between the straight run and the resumed one"
        );
    }
}

/// Episodes of a run's `episodes.csv` that ended in a collision.
fn collisions(dir: &Path) -> usize {
    let text = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    text.lines().skip(1).filter(|l| l.split(',').nth(5) == Some("collision")).count()
}

/// SMALL on three 10 m forests, every environment behind the training shield from the first
/// (random) step, 2,400 steps, with `extra` lines in `[train.shield]`.
fn shielded_forests(extra: &str) -> String {
    small().replace("max_steps = 1200", "max_steps = 2400").replace(
        "train = [\"open.toml\"]",
        "train = [\"open.toml\"]\ngenerate = [{ kind = \"forest\", seeds = [0, 3], width = 10.0, height = 10.0 }]",
    ) + "[train.shield]\nenvs = 4\n"
        + extra
}

#[test]
fn a_shielded_run_collides_less_learns_from_its_proposals_and_resumes_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path(), &shielded_forests(""));
    let (a, b, u) = (dir.path().join("a"), dir.path().join("b"), dir.path().join("u"));
    run(&cfg, &a, false, |_| {}).unwrap();
    run(&cfg, &b, false, |c| c.train.max_steps = 600).unwrap();
    run(&cfg, &b, true, |_| {}).unwrap();
    assert_same_parts(&a, &b);
    assert_eq!(
        std::fs::read_to_string(a.join("episodes.csv")).unwrap(),
        std::fs::read_to_string(b.join("episodes.csv")).unwrap()
    );
    run(&cfg, &u, false, |c| c.train.shield.envs = 0).unwrap();
    let (shielded, unshielded) = (collisions(&a), collisions(&u));
    assert!(unshielded >= 8, "the unshielded run collided only {unshielded} times: the test shows nothing");
    assert!(shielded * 4 <= unshielded, "shielded {shielded} collisions against {unshielded} without");
    // TensorBoard gets the share of shielded steps the filter vetoed at every log row, only
    // when shielded.
    let veto_shares = |d: &Path| -> Vec<f32> {
        let file = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.file_name().unwrap().to_string_lossy().starts_with("events.out.tfevents."))
            .unwrap();
        let scalars = prm_ddpg::io::tfevents::read_scalars(&file).unwrap();
        scalars.iter().filter(|s| s.0 == "train/shield_veto_share").map(|s| s.2).collect()
    };
    let shares = veto_shares(&a);
    let rows = std::fs::read_to_string(a.join("train.csv")).unwrap().lines().count() - 1;
    assert_eq!(shares.len(), rows, "{shares:?}");
    assert!(shares.iter().all(|s| (0.0..=1.0).contains(s)) && shares.iter().any(|s| *s > 0.0), "{shares:?}");
    assert!(veto_shares(&u).is_empty());
    // The penalty is part of what is learned: without it the same proposals train other
    // weights.
    let p = dir.path().join("p");
    run(&cfg, &p, false, |c| c.train.shield.penalty = 0.0).unwrap();
    let actor = |d: &Path| parts(d).into_iter().find(|x| x.0 == "agent.actor").unwrap().1;
    assert_ne!(actor(&a), actor(&p));
}

/// Mean squared distance from `policy`'s actions to the recorded replacements of `guide`.
fn imitation_gap(policy: &Path, guide: &prm_ddpg::rl::ReplayBuffer) -> f64 {
    let (agent, _) = prm_ddpg::experiment::load_policy(policy).unwrap();
    let rows: Vec<_> = (0..guide.len()).map(|i| guide.get(i).unwrap()).collect();
    let obs: Vec<f32> = rows.iter().flat_map(|t| t.obs.iter().copied()).collect();
    let acts = agent.act(&obs, rows.len()).unwrap();
    let sum: f64 = rows
        .iter()
        .enumerate()
        .map(|(i, t)| (0..2).map(|k| f64::from(acts[2 * i + k] - t.action[k]).powi(2)).sum::<f64>())
        .sum();
    sum / rows.len() as f64
}

#[test]
fn an_imitating_run_learns_the_shields_replacements_and_resumes_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path(), &shielded_forests("imitation = 20.0\n"));
    let (a, b, p) = (dir.path().join("a"), dir.path().join("b"), dir.path().join("p"));
    run(&cfg, &a, false, |_| {}).unwrap();
    run(&cfg, &b, false, |c| c.train.max_steps = 600).unwrap();
    run(&cfg, &b, true, |_| {}).unwrap();
    let pa = assert_same_parts(&a, &b);
    assert!(pa.iter().any(|x| x.0 == "train.guide"), "the checkpoint keeps the replacements");
    // The same shielded run without imitation: its actor stays further from what the filter
    // drove in the imitating run's vetoed states.
    run(&cfg, &p, false, |c| c.train.shield.imitation = 0.0).unwrap();
    assert!(!parts(&p).iter().any(|x| x.0 == "train.guide"));
    let bytes = pa.iter().find(|x| x.0 == "train.guide").unwrap().1.clone();
    let guide = prm_ddpg::rl::ReplayBuffer::from_bytes(&bytes, Path::new("train.guide")).unwrap();
    assert!(guide.len() >= 30, "only {} vetoed steps recorded: the test shows nothing", guide.len());
    let (with, without) =
        (imitation_gap(&a.join("checkpoint.bin"), &guide), imitation_gap(&p.join("checkpoint.bin"), &guide));
    assert!(with * 2.0 < without, "imitating: {with:.4}, not imitating: {without:.4}");
    // A checkpoint trained without imitation does not resume with it (nothing was recorded).
    let e = run(&cfg, &p, true, |c| c.train.max_steps = 3000).unwrap_err().to_string();
    assert!(e.contains("train.shield.imitation") && e.contains("checkpoint.bin"), "{e}");
}

#[test]
fn misuse_is_refused_without_touching_the_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path(), &small());
    let out = dir.path().join("run");
    run(&cfg, &out, false, |c| c.train.max_steps = 400).unwrap();
    let before = std::fs::read(out.join("checkpoint.bin")).unwrap();
    // A fresh run into a directory that holds one.
    let e = run(&cfg, &out, false, |_| {}).unwrap_err().to_string();
    assert!(e.contains("already holds a run") && e.contains("--resume"), "{e}");
    // A resume with another config.
    let e = run(&cfg, &out, true, |c| c.agent.actor_lr = 1e-3).unwrap_err().to_string();
    assert!(e.contains("checkpoint.bin") && e.contains("agent.actor_lr"), "{e}");
    // A damaged checkpoint.
    let mut bad = before.clone();
    let mid = bad.len() / 2;
    bad[mid] ^= 0xFF;
    std::fs::write(out.join("checkpoint.bin"), &bad).unwrap();
    let e = run(&cfg, &out, true, |_| {}).unwrap_err().to_string();
    assert!(e.contains("checkpoint.bin"), "{e}");
    std::fs::write(out.join("checkpoint.bin"), &before).unwrap();
    // learning_starts below the batch size.
    let e = run(&cfg, &dir.path().join("x"), false, |c| c.train.learning_starts = 10).unwrap_err().to_string();
    assert!(e.contains("train.learning_starts"), "{e}");
    assert_eq!(std::fs::read(out.join("checkpoint.bin")).unwrap(), before);
}

#[test]
fn learning_beats_a_random_policy_on_an_open_map() {
    let dir = tempfile::tempdir().unwrap();
    // The default reward with a stronger progress term, which learns fastest on an open map.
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
buffer_capacity = 50000
warmup_steps = 2000
[train]
n_envs = 8
max_steps = 12000
learning_starts = 2000
eval_interval = 0
eval_scenarios = 50
"#;
    let cfg_path = experiment(dir.path(), body);
    let out = dir.path().join("run");
    let summary = run(&cfg_path, &out, false, |_| {}).unwrap();
    let trained = summary.last_eval.unwrap().success;
    // The random policy on the same fixed scenarios.
    let cfg = ExperimentConfig::load(&cfg_path).unwrap();
    let worlds = load_train_worlds(&cfg, &cfg_path).unwrap();
    let scenarios: Vec<_> = eval_scenarios(&cfg, &worlds).unwrap().into_iter().map(|c| c.scenario).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let rollouts = rollout_scenarios(
        &make_env(&cfg, Arc::clone(&worlds[0])).unwrap(),
        &scenarios,
        cfg.env.max_steps,
        false,
        |_, n| Ok((0..2 * n).map(|_| rng.random_range(-1.0f32..=1.0)).collect()),
    )
    .unwrap();
    let random = outcome_rates(&rollouts).0;
    // The trained policy, reloaded from its checkpoint, gives the same number.
    let bundle = Bundle::read(&out.join("checkpoint.bin")).unwrap();
    let agent = prm_ddpg::rl::Learner::Ddpg(Agent::load_parts(11, &cfg.agent, &bundle, &out).unwrap());
    let reloaded = prm_ddpg::experiment::evaluate(&agent, &cfg, &worlds, &eval_scenarios(&cfg, &worlds).unwrap(), 0)
        .unwrap()
        .success;
    assert_eq!(reloaded, trained);
    assert!(trained >= 0.6 && trained >= random + 0.4, "trained {trained} vs random {random}");
}

#[test]
fn shipped_policies_load_and_drive() {
    // Every policy under checkpoints/ must stay loadable by this build and keep driving.
    for file in ["ddpg-fe/policy.bin", "ddpg-fe/best.bin", "ddpg-fe-geodesic/best.bin"] {
        shipped_policy_drives(&Path::new("checkpoints").join(file), 7);
    }
    // The generalists sense all round; the shielded one was trained behind the filter and
    // drives here without it.
    for file in ["generalist/best.bin", "generalist-shielded/best.bin", "generalist-careful/best.bin"] {
        shipped_policy_drives(&Path::new("checkpoints").join(file), 36);
    }
    // The arcs ensemble's seeds also observe 9 arc clearances (`env.arcs`).
    for seed in 1..=3 {
        let path = Path::new("checkpoints/generalist-arcs").join(format!("seed-{seed}.bin"));
        shipped_policy_drives(&path, 36);
        let (_, cfg) = prm_ddpg::experiment::load_policy(&path).unwrap();
        assert_eq!((cfg.env.arcs, cfg.train.shield.penalty), (9, 5.0));
    }
    // The default generalist's members: the same recipe behind a training shield that keeps
    // less room (`train.shield.inflation` below the 5 cm default), listed by its ensemble file.
    let list =
        prm_ddpg::experiment::EnsembleFile::read(Path::new("checkpoints/generalist-tight/ensemble.toml")).unwrap();
    assert!(list.members.len() >= 3, "{:?}", list.members);
    for path in &list.members {
        shipped_policy_drives(path, 36);
        let (_, cfg) = prm_ddpg::experiment::load_policy(path).unwrap();
        assert_eq!((cfg.env.arcs, cfg.train.shield.penalty), (9, 5.0), "{}", path.display());
        assert!(cfg.train.shield.inflation < 0.05, "{}: {}", path.display(), cfg.train.shield.inflation);
    }
    for (dir, penalty) in [("generalist-shielded", 1.0), ("generalist-careful", 5.0)] {
        let (_, cfg) = prm_ddpg::experiment::load_policy(&Path::new("checkpoints").join(dir).join("best.bin")).unwrap();
        assert_eq!((cfg.train.shield.envs, cfg.train.shield.penalty), (4, penalty), "{dir}");
    }
}

fn shipped_policy_drives(path: &Path, beams: usize) {
    let (agent, cfg) = prm_ddpg::experiment::load_policy(path).unwrap();
    assert_eq!(cfg.lidar.beams, beams);
    let world = Arc::new(prm_ddpg::sim::maps::load_map(Path::new("fe")).unwrap().world);
    let mut rng = prm_ddpg::rng::stream(99, "shipped-policy-test", 0);
    let scenarios = cfg.scenario.sample_many(&world, cfg.robot.radius, 40, &mut rng).unwrap();
    let rollouts = rollout_scenarios(&make_env(&cfg, world).unwrap(), &scenarios, cfg.env.max_steps, false, |o, n| {
        agent.act(o, n)
    })
    .unwrap();
    let (success, collision, _) = outcome_rates(&rollouts);
    // score_policy measured 86.5% (ddpg-fe/policy.bin), 89% (ddpg-fe/best.bin), 91%
    // (ddpg-fe-geodesic, 60 s episodes), 91.5% (generalist), 81.5% (generalist-shielded) and
    // 89% (generalist-careful) success with at most 4% collisions on 200 FE scenarios (seed
    // 2024, docs/generalist.md); these 40, from another stream and each policy's own training
    // draw, leave room for sampling noise but not for a broken policy.
    assert!(success >= 0.7 && collision <= 0.1, "{}: success {success}, collision {collision}", path.display());
}

/// TensorBoard's event file holds the values the CSV logs hold, step for step.
#[test]
fn the_tensorboard_event_file_holds_the_csv_values() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = prm_ddpg::config::ExperimentConfig::default();
    cfg.agent.batch_size = 16;
    cfg.agent.buffer_capacity = 1000;
    cfg.train.n_envs = 2;
    cfg.train.max_steps = 120;
    cfg.train.learning_starts = 20;
    cfg.train.log_interval = 40;
    cfg.train.eval_interval = 60;
    cfg.train.eval_scenarios = 2;
    let out = dir.path().join("run");
    let opts = prm_ddpg::train::RunOptions { out: out.clone(), ..Default::default() };
    prm_ddpg::train::train(cfg, std::path::Path::new("inline.toml"), &opts).expect("train");
    let events: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("events.out.tfevents."))
        .collect();
    assert_eq!(events.len(), 1, "{events:?}");
    let scalars = prm_ddpg::io::tfevents::read_scalars(&events[0]).expect("parses");
    let tagged = |tag: &str| -> Vec<(u64, f32)> { scalars.iter().filter(|s| s.0 == tag).map(|s| (s.1, s.2)).collect() };
    let csv = |name: &str, col: usize| -> Vec<(u64, f64)> {
        std::fs::read_to_string(out.join(name))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| {
                let cells: Vec<&str> = l.split(',').collect();
                (cells[0].parse().unwrap(), cells[col].parse().unwrap())
            })
            .collect()
    };
    for (tag, file, col) in [("eval/success_rate", "eval.csv", 1), ("train/critic_loss", "train.csv", 2)] {
        let (tb, rows) = (tagged(tag), csv(file, col));
        assert!(!rows.is_empty(), "{file} has no rows");
        assert_eq!(tb.len(), rows.len(), "{tag}");
        for ((s1, v1), (s2, v2)) in tb.iter().zip(&rows) {
            assert_eq!(s1, s2, "{tag}");
            assert!((f64::from(*v1) - v2).abs() < 1e-4 * v2.abs().max(1.0), "{tag} at {s1}: {v1} against {v2}");
        }
    }
    // One episode row, one ep_rew_mean event.
    let episodes = std::fs::read_to_string(out.join("episodes.csv")).unwrap().lines().count() - 1;
    assert_eq!(tagged("rollout/ep_rew_mean").len(), episodes);
}

/// SMALL with `[train.pick]` on its own map: six cases a set, with 0 and 1 unseen obstacles,
/// driven as `eval --methods prm-ddpg --set drive.turn_in_place_exit_deg=45` drives them.
fn picked() -> String {
    common::small_experiment(&["train.eval_interval = 300", "train.eval_scenarios = 8"])
        + "[train.pick]\nmaps = [\"open.toml\"]\nscenarios = 6\nunseen = [0, 1]\nmin_distance = 2.0\n\
           set = [\"drive.turn_in_place_exit_deg=45\"]\n"
}

/// The pick's rows of `pick.csv` in `dir`: (step, map, unseen, runs, success, collision).
fn pick_rows(dir: &Path) -> Vec<(u64, String, usize, usize, f64, f64)> {
    let text = std::fs::read_to_string(dir.join("pick.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("step,map,unseen,runs,success,collision,timeout"));
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            (
                c[0].parse().unwrap(),
                c[1].to_string(),
                c[2].parse().unwrap(),
                c[3].parse().unwrap(),
                c[4].parse().unwrap(),
                c[5].parse().unwrap(),
            )
        })
        .collect()
}

/// `[train.pick]` keeps as `best.bin` the evaluated policy that drives best as `eval` runs it:
/// the step with the most arrivals over the pick's cases (then the fewest collisions), whose
/// figures `eval`'s own evaluator measures again from `best.bin`. Training is untouched (the
/// same weights, logs and evaluation set as without the pick), and a resumed run picks the
/// same policy.
#[test]
fn the_pick_keeps_the_policy_that_drives_best_as_eval_runs_it_and_changes_no_training() {
    use prm_ddpg::config::{apply_eval_overrides, take_eval_sections};
    use prm_ddpg::eval::{EvalPlan, Evaluator, Method};
    let dir = tempfile::tempdir().unwrap();
    let cfg_path = experiment(dir.path(), &picked());
    let (plain, pick, resumed) = (dir.path().join("plain"), dir.path().join("pick"), dir.path().join("resumed"));
    run(&cfg_path, &plain, false, |c| c.train.pick.maps.clear()).unwrap();
    let summary = run(&cfg_path, &pick, false, |_| {}).unwrap();
    assert!(!plain.join("pick.csv").exists(), "pick.csv only with [train.pick]");
    let without_state = |d: &Path| parts(d).into_iter().filter(|p| p.0 != "train.state").collect::<Vec<_>>();
    assert!(without_state(&plain) == without_state(&pick), "the pick changed what was trained");
    for log in ["episodes.csv", "eval.csv"] {
        let read = |d: &Path| std::fs::read_to_string(d.join(log)).unwrap();
        assert_eq!(read(&plain), read(&pick), "{log}");
    }
    // Two rows (0 and 1 unseen) for each of the four evaluations.
    let rows = pick_rows(&pick);
    let steps: Vec<u64> = rows.iter().map(|r| r.0).collect();
    assert_eq!(steps, [300, 300, 600, 600, 900, 900, 1200, 1200]);
    assert!(rows.iter().all(|r| r.1 == "open" && r.3 == 6), "{rows:?}");
    assert_eq!(rows.iter().map(|r| r.2).collect::<Vec<_>>(), [0, 1, 0, 1, 0, 1, 0, 1]);
    // The best step by the rows alone: most arrivals, then fewest collisions, the first of ties.
    let pooled: Vec<(u64, f64, f64)> =
        rows.chunks(2).map(|c| (c[0].0, (c[0].4 + c[1].4) / 2.0, (c[0].5 + c[1].5) / 2.0)).collect();
    let mut want = pooled[0];
    for p in &pooled[1..] {
        if (p.1, -p.2) > (want.1, -want.2) {
            want = *p;
        }
    }
    let best = summary.best_eval.expect("periodic evaluations ran");
    assert_eq!(best.step, want.0, "pooled pick figures by step: {pooled:?}");
    assert!((best.success - want.1).abs() < 1e-3 && (best.collision - want.2).abs() < 1e-3, "{best:?} {want:?}");
    let (agent, policy_cfg, at) = prm_ddpg::experiment::load_policy_at(&pick.join("best.bin")).unwrap();
    assert_eq!(at, Some(best.step));
    // eval's evaluator, set up as `eval --set drive.turn_in_place_exit_deg=45` sets it up,
    // measures best.bin as the pick did at its step.
    let settings =
        apply_eval_overrides(&ExperimentConfig::default(), &["drive.turn_in_place_exit_deg=45".into()], None, "--set")
            .unwrap();
    let mut judged = policy_cfg;
    take_eval_sections(&mut judged, settings);
    let open = Arc::new(prm_ddpg::sim::maps::load_map(&dir.path().join("open.toml")).unwrap().world);
    let evaluator = Evaluator::new(judged, Some(&agent)).keep_trajectories(false);
    for (unseen, row) in [0usize, 1].into_iter().zip(rows.iter().filter(|r| r.0 == best.step)) {
        let plan = EvalPlan { methods: vec![Method::PrmDdpg], seed: 11, runs: 1, unseen, show: 0 };
        let e = evaluator.scenarios(open.clone(), 6, 2.0, &plan).unwrap();
        let s = &e.report.methods[0];
        assert_eq!((s.successes as f64 / 6.0 * 1e4).round(), (row.4 * 1e4).round(), "unseen {unseen}: {row:?}");
        assert_eq!((s.collisions as f64 / 6.0 * 1e4).round(), (row.5 * 1e4).round(), "unseen {unseen}: {row:?}");
    }
    // Stopped and resumed: the same rows and the same best.bin.
    run(&cfg_path, &resumed, false, |c| c.train.max_steps = 600).unwrap();
    run(&cfg_path, &resumed, true, |_| {}).unwrap();
    assert_eq!(pick_rows(&resumed), rows);
    assert!(bundle_parts(&resumed.join("best.bin")) == bundle_parts(&pick.join("best.bin")), "best.bin after a resume");
}

/// A pick that cannot run is refused before any run directory is written, naming the key.
#[test]
fn a_pick_that_cannot_run_is_refused_up_front_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("maps = [\"nowhere.toml\"]", "train.pick.maps names"),
        ("maps = [\"open.toml\"]\nmethod = \"prm\"", "method"),
        ("maps = [\"open.toml\"]\nset = [\"lidar.beams=24\"]", "train.pick.set"),
        ("maps = [\"open.toml\"]\nset = [\"nav.switch_radius=-1\"]", "nav.switch_radius"),
        ("maps = [\"open.toml\"]\nunseen = []", "train.pick.unseen"),
        ("maps = [\"open.toml\"]\nscenarios = 0", "train.pick.scenarios"),
        ("maps = [\"open.toml\", \"open.toml\"]", "two maps named `open`"),
        // The open map's diagonal is 14.1 m: no case can be drawn.
        ("maps = [\"open.toml\"]\nmin_distance = 20.0", "train.pick (map open, 0 unseen)"),
    ];
    for (i, (section, named)) in cases.iter().enumerate() {
        let body = small() + "[train.pick]\n" + section + "\n";
        let path = experiment(dir.path(), &body);
        let out = dir.path().join(format!("run{i}"));
        let e = ExperimentConfig::load(&path)
            .and_then(|cfg| train(cfg, &path, &RunOptions { out: out.clone(), resume: false, quiet: true, stop: None }))
            .expect_err(section);
        let text = e.to_string();
        assert!(text.contains(named), "{section}: {text}");
        assert!(!out.join("checkpoint.bin").exists() && !out.join("config.toml").exists(), "{section}: wrote a run");
    }
    // The checkpoint fingerprints the pick's maps: a resume after one was edited is refused.
    let pick_map = dir.path().join("pick-map.toml");
    std::fs::write(&pick_map, "name = \"p\"\nwidth = 10.0\nheight = 10.0\n").unwrap();
    let body = small() + "[train.pick]\nmaps = [\"pick-map.toml\"]\nscenarios = 2\nunseen = [0]\nmin_distance = 2.0\n";
    let path = experiment(dir.path(), &body);
    let out = dir.path().join("edited");
    run(&path, &out, false, |c| c.train.max_steps = 600).unwrap();
    std::fs::write(&pick_map, "name = \"p\"\nwidth = 11.0\nheight = 10.0\n").unwrap();
    let e = run(&path, &out, true, |_| {}).unwrap_err().to_string();
    assert!(e.contains("pick maps differ"), "{e}");
    // Without periodic evaluations there is nothing to pick among.
    let body = small().replace("eval_interval = 600", "eval_interval = 0") + "[train.pick]\nmaps = [\"open.toml\"]\n";
    let e = ExperimentConfig::load(&experiment(dir.path(), &body)).unwrap_err().to_string();
    assert!(e.contains("train.eval_interval") && e.contains("train.pick"), "{e}");
}
