//! Training killed with SIGKILL at many moments, including while it writes a checkpoint: the
//! last checkpoint on disk always loads, and `--resume` from it ends with the same checkpoint,
//! policy and logs, byte for byte, as a run that was never interrupted.
//!
//! Each test spawns the real binary on a tiny experiment that checkpoints every 10 loop
//! iterations (about every 20 ms), kills it, checks the run directory, resumes, and repeats.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use prm_ddpg::io::Bundle;

/// The experiment: the shared small one, 2,000 steps of 4 environments, a checkpoint every 40
/// steps.
fn experiment_text() -> String {
    common::small_experiment(&[
        "seed = 11",
        "env.max_steps = 150",
        "agent.buffer_capacity = 4000",
        "train.max_steps = 2000",
        "train.log_interval = 200",
        "train.eval_interval = 400",
        "train.checkpoint_interval = 40",
    ])
}

/// A bound that only a hang would exceed.
const HANG: Duration = Duration::from_secs(60);

/// Files of a finished run that must not depend on interruptions (`train.csv` is compared
/// without its last column, the measured speed).
const SAME_FILES: [&str; 5] = ["checkpoint.bin", "best.bin", "episodes.csv", "eval.csv", "final_eval.json"];

fn experiment(dir: &Path) -> PathBuf {
    common::experiment(dir, &experiment_text())
}

/// Starts `train` into `out`: a resume when `out` holds a checkpoint, else a fresh run.
fn spawn(cfg: &Path, out: &Path, log: &Path) -> Child {
    spawn_with(cfg, out, log, &[])
}

/// [`spawn`] with extra environment variables.
fn spawn_with(cfg: &Path, out: &Path, log: &Path, env: &[(&str, &str)]) -> Child {
    let resume = out.join("checkpoint.bin").exists();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_prm-ddpg"));
    cmd.envs(env.iter().copied());
    cmd.args(["train", "--config", cfg.to_str().unwrap(), "--quiet"]);
    cmd.args([if resume { "--resume" } else { "--out" }, out.to_str().unwrap()]);
    let stderr = std::fs::File::create(log).unwrap();
    cmd.stdout(Stdio::null()).stderr(Stdio::from(stderr)).spawn().expect("binary starts")
}

/// Waits for the child to exit on its own and asserts success.
fn finish(mut child: Child, log: &Path) {
    let t = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let err = std::fs::read_to_string(log).unwrap_or_default();
            assert!(status.success(), "train failed: {err}");
            return;
        }
        assert!(t.elapsed() < HANG, "train hangs");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Kills the child with SIGKILL (`Child::kill` on Unix) and reaps it. Returns false if it
/// had already exited; then it must have succeeded.
fn kill(child: &mut Child, log: &Path) -> bool {
    if let Some(status) = child.try_wait().unwrap() {
        assert!(status.success(), "train failed: {}", std::fs::read_to_string(log).unwrap_or_default());
        return false;
    }
    child.kill().unwrap();
    child.wait().unwrap();
    true
}

fn temp_files(out: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(out) else { return Vec::new() };
    entries.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.contains(".tmp-")).collect()
}

/// After a kill: whatever checkpoint and policy are on disk load completely.
fn assert_loadable(out: &Path) {
    for file in ["checkpoint.bin", "best.bin"] {
        let path = out.join(file);
        if path.exists() {
            Bundle::read(&path).unwrap_or_else(|e| panic!("{file} after a kill: {e}"));
            prm_ddpg::experiment::load_policy(&path).unwrap_or_else(|e| panic!("{file} after a kill: {e}"));
        }
    }
}

/// Runs the interrupted directory to the end and compares it with the reference run.
fn resume_to_end_and_compare(cfg: &Path, out: &Path, reference: &Path) {
    let log = out.with_extension("log");
    finish(spawn(cfg, out, &log), &log);
    for file in SAME_FILES {
        let (a, b) = (std::fs::read(reference.join(file)).unwrap(), std::fs::read(out.join(file)).unwrap());
        assert!(a == b, "{file} differs from the uninterrupted run");
    }
    let without_speed = |dir: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(dir.join("train.csv")).unwrap();
        text.lines().map(|l| l.rsplit_once(',').map_or(l, |(head, _)| head).to_string()).collect()
    };
    assert_eq!(without_speed(reference), without_speed(out), "train.csv differs");
    assert_eq!(temp_files(out), Vec::<String>::new(), "partial files of killed writers were left behind");
}

fn reference(dir: &Path, cfg: &Path) -> PathBuf {
    let out = dir.join("reference");
    let log = dir.join("reference.log");
    finish(spawn(cfg, &out, &log), &log);
    out
}

#[test]
fn killed_while_writing_checkpoints_resumes_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path());
    let reference = reference(dir.path(), &cfg);
    let out = dir.path().join("killed");
    // Every checkpoint write pauses after its temporary file is complete and before the rename,
    // so each kill below lands in the middle of a write.
    let pause = [(prm_ddpg::io::PAUSE_ENV, "checkpoint.bin:3000")];
    let mut caught_mid_write = 0;
    for k in 0..4 {
        let log = dir.path().join(format!("kill-{k}.log"));
        let mut child = spawn_with(&cfg, &out, &log, &pause);
        // Wait until the child is replacing an existing checkpoint: its temporary file is
        // there next to the old checkpoint. Then kill it at once.
        let t = Instant::now();
        while !(out.join("checkpoint.bin").exists() && temp_files(&out).iter().any(|n| n.starts_with(".checkpoint"))) {
            assert!(
                child.try_wait().unwrap().is_none(),
                "attempt {k}: the run ended before a checkpoint write was seen"
            );
            assert!(t.elapsed() < HANG, "train hangs");
            std::thread::yield_now();
        }
        assert!(kill(&mut child, &log), "attempt {k}: the run ended before it was killed");
        if temp_files(&out).iter().any(|n| n.starts_with(".checkpoint")) {
            caught_mid_write += 1;
        }
        assert_loadable(&out);
    }
    assert_eq!(caught_mid_write, 4, "every kill should have left a partial checkpoint beside the old one");
    resume_to_end_and_compare(&cfg, &out, &reference);
}

#[test]
fn killed_at_seeded_random_moments_resumes_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path());
    let reference = reference(dir.path(), &cfg);
    let out = dir.path().join("killed");
    // Delays from a fixed linear congruential sequence, spread over start-up, training,
    // evaluation and the end of the run (the whole run takes about a second here).
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut kills = 0;
    for k in 0..6 {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        let delay = Duration::from_millis(20 + (state >> 33) % 500);
        let log = dir.path().join(format!("kill-{k}.log"));
        let mut child = spawn(&cfg, &out, &log);
        std::thread::sleep(delay);
        if !kill(&mut child, &log) {
            break;
        }
        kills += 1;
        assert_loadable(&out);
    }
    eprintln!("killed {kills} times");
    resume_to_end_and_compare(&cfg, &out, &reference);
}

/// A run killed before its first checkpoint leaves its config and logs but no checkpoint:
/// `--resume` says to start again, and a fresh run into the same directory works.
#[test]
fn killed_before_the_first_checkpoint_starts_again() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = experiment(dir.path());
    let out = dir.path().join("early");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("config.toml"), experiment_text()).unwrap();
    std::fs::write(out.join("episodes.csv"), "episode,step\n1,20\n2,3").unwrap();
    std::fs::write(out.join(".checkpoint.bin.tmp-4242"), b"PRMDDPG-BUNDLE\0\0partial").unwrap();
    let (c, o) = (cfg.to_str().unwrap(), out.to_str().unwrap());
    common::fails_with(&["train", "--config", c, "--resume", o], &["no checkpoint.bin", "start it again with --out"]);
    let reference = reference(dir.path(), &cfg);
    resume_to_end_and_compare(&cfg, &out, &reference);
}
