//! The real binary's `train` on bad input: clear messages, non-zero exits, no panics, and a
//! short good run that writes its run directory.

mod common;

use common::{fails_with, succeeds, write};

#[test]
fn train_refuses_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    fails_with(&["train", "--config", "missing.toml"], &["missing.toml", "cannot read"]);
    let bad = write(d, "bad.toml", "[agent]\nbatch_size = 0\n");
    fails_with(&["train", "--config", &bad], &["bad.toml", "agent.batch_size = 0"]);
    let unknown = write(d, "unknown.toml", "[train]\nmax_step = 10\n");
    fails_with(&["train", "--config", &unknown], &["unknown.toml", "max_step"]);
    let nomap = write(d, "nomap.toml", "[map]\ntrain = [\"nowhere.toml\"]\n");
    fails_with(&["train", "--config", &nomap], &["nomap.toml", "map.train", "nowhere.toml", "does not exist"]);
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    fails_with(&["train", "--config", &bad, "--resume", empty.to_str().unwrap()], &["bad.toml"]);
    let ok = write(
        d,
        "ok.toml",
        "[agent]\nbatch_size = 16\n[train]\nn_envs = 2\nmax_steps = 100\nlearning_starts = 50\neval_scenarios = 2\n",
    );
    fails_with(&["train", "--config", &ok, "--resume", empty.to_str().unwrap()], &["--resume", "no checkpoint.bin"]);
}

#[test]
fn a_short_run_writes_its_directory_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = write(
        d,
        "ok.toml",
        "[agent]\nbatch_size = 16\nbuffer_capacity = 1000\n[train]\nn_envs = 2\nmax_steps = 100\nlearning_starts = 50\neval_scenarios = 2\n",
    );
    let out = d.join("run");
    let text = succeeds(&["train", "--config", &cfg, "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(text.contains("stopped (MaxSteps) after 100 steps"), "{text}");
    for f in ["config.toml", "checkpoint.bin", "best.bin", "episodes.csv", "train.csv", "eval.csv"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    fails_with(&["train", "--config", &cfg, "--out", out.to_str().unwrap()], &["already holds a run", "--resume"]);
    let longer =
        write(d, "longer.toml", &std::fs::read_to_string(&cfg).unwrap().replace("max_steps = 100", "max_steps = 200"));
    let text = succeeds(&["train", "--config", &longer, "--resume", out.to_str().unwrap(), "--quiet"]);
    assert!(text.contains("after 200 steps"), "{text}");
}
