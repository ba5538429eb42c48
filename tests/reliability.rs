//! Regressions from a hostile run (issue 13): each test fails on the build before its fix.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use prm_ddpg::config::ExperimentConfig;
use prm_ddpg::experiment::load_policy_at;
use prm_ddpg::io::{Bundle, DirLock};
use prm_ddpg::train::{RunOptions, train};

mod common;

use common::{assert_same_parts, experiment, small_experiment};

fn run(cfg_path: &Path, out: &Path, resume: bool, max_steps: u64) -> prm_ddpg::train::TrainSummary {
    let mut cfg = ExperimentConfig::load(cfg_path).unwrap();
    cfg.train.max_steps = max_steps;
    train(cfg, cfg_path, &RunOptions { out: out.to_path_buf(), resume, quiet: true, stop: None }).unwrap()
}

/// Regression: with `train.eval_interval = 0`, a run stopped at N and resumed to N + M kept the
/// `best.bin` of step N, which `eval` then preferred.
#[test]
fn without_periodic_evaluations_best_bin_is_the_final_policy_after_a_resume() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path(), &small_experiment(&[]));
    let out = dir.path().join("run");
    run(&cfg, &out, false, 400);
    assert_eq!(load_policy_at(&out.join("best.bin")).unwrap().2, Some(400));
    run(&cfg, &out, true, 1200);
    assert_eq!(load_policy_at(&out.join("best.bin")).unwrap().2, Some(1200));
    // eval says which file it loaded and its step.
    let text = common::succeeds(&[
        "eval",
        "--checkpoint",
        out.to_str().unwrap(),
        "--map",
        "fe",
        "--methods",
        "ddpg",
        "--no-figures",
        "--out",
        dir.path().join("eval").to_str().unwrap(),
    ]);
    assert!(text.contains("best.bin, saved at training step 1200"), "{text}");
}

/// Regression: two `train` processes into one directory both ran and mixed their files.
#[test]
fn a_locked_run_directory_is_refused_with_the_holders_pid() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path(), &small_experiment(&[]));
    let out = dir.path().join("run");
    std::fs::create_dir_all(&out).unwrap();
    let lock = DirLock::acquire(&out, "train").unwrap();
    let pid = std::process::id().to_string();
    common::fails_with(
        &["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"],
        &["in use by another train", &pid],
    );
    assert!(!out.join("checkpoint.bin").exists() && !out.join("config.toml").exists());
    drop(lock);
    common::succeeds(&["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
}

/// Regression: a full standard output made `map info` exit 101 ("failed printing to stdout").
#[cfg(target_os = "linux")]
#[test]
fn a_full_stdout_is_an_error_not_a_panic() {
    let full = std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_prm-ddpg")).args(["map", "info", "fe"]).stdout(full).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("standard output") && !err.contains("panicked"), "{err}");
}

/// Regression: `eval ... | head -1` was killed by SIGPIPE before it wrote its files.
#[test]
fn eval_writes_its_files_even_when_the_reader_is_gone() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let mut child = Command::new(env!("CARGO_BIN_EXE_prm-ddpg"))
        .args(["eval", "--map", "fe", "--methods", "prm", "--runs", "1", "--no-figures", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader closes the pipe before anything is printed
    let t = Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(t.elapsed() < common::TERMINATES_WITHIN, "eval hangs");
        std::thread::sleep(Duration::from_millis(10));
    }
    for f in ["table.md", "results.json", "table.csv"] {
        assert!(out.join(f).is_file(), "{f} was not written");
    }
}

/// Regression: SIGINT ended `train` at once, without a message or a checkpoint of the steps
/// since the last one. Now it finishes the step, writes a checkpoint, says how to resume and
/// exits 130; the resumed run ends with the same weights as a run never interrupted.
#[cfg(unix)]
#[test]
fn ctrl_c_checkpoints_says_how_to_resume_and_the_resume_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let body = small_experiment(&["train.max_steps = 4000", "train.checkpoint_interval = 100000"]);
    let cfg = experiment(dir.path(), &body);
    let straight = dir.path().join("straight");
    common::succeeds(&["train", "--config", cfg.to_str().unwrap(), "--out", straight.to_str().unwrap(), "--quiet"]);
    // The same run set to last far longer, so the signal surely finds it in the loop.
    let long = common::write(dir.path(), "long.toml", &body.replace("max_steps = 4000", "max_steps = 10000000"));
    let out = dir.path().join("stopped");
    let child = Command::new(env!("CARGO_BIN_EXE_prm-ddpg"))
        .args(["train", "--config", &long, "--out", out.to_str().unwrap(), "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Its config is written just before the loop starts.
    let t = Instant::now();
    while !out.join("config.toml").exists() {
        assert!(t.elapsed() < common::TERMINATES_WITHIN, "train did not start");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(200));
    let killed = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(killed.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted at step") && err.contains("--resume"), "{err}");
    // Interrupted before the end (no checkpoint interval was due): the checkpoint is the
    // interrupt's own.
    let stopped_at = Bundle::read(&out.join("checkpoint.bin")).unwrap();
    let state: serde_json::Value = serde_json::from_slice(stopped_at.get("train.state").unwrap()).unwrap();
    let steps = state["steps"].as_u64().unwrap();
    assert!(steps > 0 && steps < 4000, "stopped at {steps}: too late to compare with the 4,000-step run");
    common::succeeds(&["train", "--config", cfg.to_str().unwrap(), "--resume", out.to_str().unwrap(), "--quiet"]);
    assert_same_parts(&straight, &out);
}

/// Regression: a run's own config.toml could not resume it (relative map paths were stored
/// unresolved), and `--resume R` without `--config` compared against configs/ddpg.toml.
#[test]
fn a_run_directory_resumes_by_itself_from_anywhere() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path(), &small_experiment(&["train.max_steps = 400"]));
    let out = dir.path().join("run");
    common::succeeds(&["train", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"]);
    let stored = std::fs::read_to_string(out.join("config.toml")).unwrap();
    let map = dir.path().join("open.toml");
    assert!(stored.contains(&std::path::absolute(&map).unwrap().to_string_lossy().into_owned()), "{stored}");
    // From another working directory, with only the run directory named.
    let elsewhere = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_prm-ddpg"))
        .current_dir(elsewhere.path())
        .args(["train", "--resume", out.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("after 400 steps"), "{text}");
    // Its own config, passed explicitly, resumes it too (with a longer run).
    let mut edited: toml::Table = toml::from_str(&stored).unwrap();
    edited["train"].as_table_mut().unwrap().insert("max_steps".into(), toml::Value::Integer(800));
    let longer = common::write(dir.path(), "longer.toml", &toml::to_string(&edited).unwrap());
    let text = common::succeeds(&["train", "--config", &longer, "--resume", out.to_str().unwrap(), "--quiet"]);
    assert!(text.contains("after 800 steps"), "{text}");
}

/// Regression: on a map with little free space training stopped after seconds ("found no
/// start ... in 100000 tries"), and the suggested fix was refused by `--resume`.
#[test]
fn a_map_that_cannot_supply_scenarios_is_refused_up_front_and_resume_takes_easier_ones() {
    let dir = tempfile::tempdir().unwrap();
    // A 10 m x 10 m map with one free strip 0.5 m high along its top.
    common::write(
        dir.path(),
        "strip.toml",
        "name = \"strip\"\nwidth = 10.0\nheight = 10.0\n[[obstacles]]\nrect = { min = [0.0, 0.0], max = [10.0, 9.5] }\n",
    );
    let body = small_experiment(&["train.max_steps = 400"]).replace("\"open.toml\"", "\"strip.toml\"");
    let cfg = common::write(dir.path(), "strip-exp.toml", &body);
    let out = dir.path().join("run");
    let t = Instant::now();
    common::fails_with(
        &["train", "--config", &cfg, "--out", out.to_str().unwrap(), "--quiet"],
        &["strip-exp.toml", "map strip", "scenario.start_clearance", "fewer than 1 in 1000"],
    );
    assert!(t.elapsed() < Duration::from_secs(20), "the check took {:?}", t.elapsed());
    assert!(!out.join("checkpoint.bin").exists());
    // A resume may change how scenarios are drawn, with a note.
    let open = experiment(dir.path(), &small_experiment(&["train.max_steps = 400"]));
    let run_dir = dir.path().join("open-run");
    common::succeeds(&["train", "--config", open.to_str().unwrap(), "--out", run_dir.to_str().unwrap(), "--quiet"]);
    let easier = common::write(
        dir.path(),
        "easier.toml",
        &small_experiment(&["train.max_steps = 800", "scenario.min_distance = 0.5"]),
    );
    let o = common::run(&["train", "--config", &easier, "--resume", run_dir.to_str().unwrap(), "--quiet"]);
    let err = common::stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("scenario.min_distance changed from 1.0 to 0.5"), "{err}");
}

/// Regression: `--checkpoint /dev/null` said "no such file".
#[cfg(unix)]
#[test]
fn a_device_as_checkpoint_is_named_for_what_it_is() {
    common::fails_with(&["eval", "--checkpoint", "/dev/null", "--map", "fe"], &["/dev/null", "not a regular file"]);
}

/// Regression: `eval --runs 10000 --trajectories` peaked at 4.6 GB and wrote a 2.4 GB file.
/// The worst case is now estimated and refused before the work; without `--trajectories` only
/// the shown runs' poses are kept.
#[test]
fn an_evaluation_that_would_hold_too_many_poses_is_refused_up_front() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let t = Instant::now();
    common::fails_with(
        &[
            "eval",
            "--map",
            "fe",
            "--methods",
            "prm,rrt,dwa,prm-dwa",
            "--scenarios",
            "10000",
            "--trajectories",
            "--out",
            out.to_str().unwrap(),
        ],
        &["--trajectories would hold up to", "GiB", "drive.time_limit_s"],
    );
    assert!(t.elapsed() < Duration::from_secs(10), "refused only after {:?}", t.elapsed());
}

/// Regression: with `drive.time_per_metre_s` a long case may run far past `drive.time_limit_s`,
/// which the up-front estimate counted alone: the cases' own limits are checked before any
/// drive (500 FE cases at least 5 m long, 1000 s a metre: over 2.4 GiB of poses).
#[test]
fn an_evaluation_whose_per_metre_limits_would_hold_too_many_poses_is_refused_before_driving() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let config = common::write(dir.path(), "long.toml", "[drive]\ntime_per_metre_s = 1000.0\n");
    let t = Instant::now();
    common::fails_with(
        &[
            "eval",
            "--map",
            "fe",
            "--config",
            &config,
            "--methods",
            "prm,rrt,dwa,prm-dwa",
            "--scenarios",
            "500",
            "--trajectories",
            "--out",
            out.to_str().unwrap(),
        ],
        &["--trajectories would hold up to", "GiB", "drive.time_per_metre_s = 1000"],
    );
    // A guard against a hang (driving these runs would take hours), not a speed measurement.
    assert!(t.elapsed() < Duration::from_secs(300), "refused only after {:?}", t.elapsed());
    assert!(!out.join("results.json").exists());
}

/// Regression: `eval --out EXISTING_FILE` failed only after the whole evaluation.
#[test]
fn eval_refuses_an_output_that_is_a_file_before_it_evaluates() {
    let dir = tempfile::tempdir().unwrap();
    let file = common::write(dir.path(), "taken", "not a directory");
    let t = Instant::now();
    common::fails_with(
        &["eval", "--map", "fe", "--methods", "prm,rrt", "--scenarios", "200", "--out", &file],
        &["--out", "is not a directory"],
    );
    assert!(t.elapsed() < Duration::from_secs(5), "refused only after {:?}", t.elapsed());
}
