//! `train --set` / `--result-json` and `sweep` through the real binary: overrides checked like
//! the file, a grid times seeds into its own directories, finished runs skipped on a second
//! run, a Slurm array emitted for what is left, a report over seeds, and refusals by name.

mod common;

use common::{fails_with, succeeds, write};

const TINY: &str = "[agent]\nbatch_size = 16\nbuffer_capacity = 1000\n[train]\nn_envs = 2\nmax_steps = 100\n\
                    learning_starts = 50\neval_scenarios = 2\neval_interval = 50\n";

#[test]
fn train_takes_overrides_and_writes_its_result() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = write(d, "tiny.toml", TINY);
    let out = d.join("run");
    let result = d.join("res").join("result.json");
    let (o, r) = (out.to_str().unwrap(), result.to_str().unwrap());
    succeeds(&["train", "--config", &cfg, "--out", o, "--quiet", "--set", "train.max_steps=60", "--result-json", r]);
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&result).unwrap()).unwrap();
    assert_eq!(json["steps"], 60);
    assert!(json["last_eval"]["success"].is_number(), "{json}");
    assert!(std::fs::read_to_string(out.join("config.toml")).unwrap().contains("max_steps = 60"));
    fails_with(&["train", "--config", &cfg, "--set", "agent.actor_lrr=1e-4"], &["--set", "actor_lrr", "actor_lr"]);
    fails_with(&["train", "--config", &cfg, "--set", "agent.actor_lr=fast"], &["agent.actor_lr=fast"]);
    fails_with(&["train", "--config", &cfg, "--set", "lidar.beams=0"], &["lidar.beams"]);
    fails_with(&["train", "--config", &cfg, "--set", "nothing"], &["KEY=VALUE"]);
}

#[test]
fn a_sweep_runs_its_grid_resumes_reports_and_emits() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = write(d, "tiny.toml", TINY);
    let out = d.join("sweep");
    let o = out.to_str().unwrap();
    let args =
        ["sweep", "--config", &cfg, "--set", "agent.batch_size=16,32", "--seeds", "1-2", "--out", o, "--jobs", "2"];
    let text = succeeds(&args);
    for setting in ["agent.batch_size-16", "agent.batch_size-32"] {
        for seed in [1, 2] {
            let run = out.join(setting).join(format!("seed-{seed}"));
            assert!(run.join("result.json").is_file(), "{}: {text}", run.display());
            let saved = std::fs::read_to_string(run.join("config.toml")).unwrap();
            assert!(saved.contains(&format!("seed = {seed}")), "{saved}");
        }
    }
    for f in ["sweep.json", "report.md", "report.csv", "report.json"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("report.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    // Each setting's two seeds are listed as one ensemble, which eval drives.
    let list = std::fs::read_to_string(out.join("agent.batch_size-16").join("ensemble.toml")).unwrap();
    assert!(list.contains("seed-1/best.bin") && list.contains("seed-2/best.bin") && list.contains("critic"), "{list}");
    let (setting, e) = (out.join("agent.batch_size-16"), d.join("ens"));
    let (s, o2) = (setting.to_str().unwrap(), e.to_str().unwrap());
    let driven =
        succeeds(&["eval", "--checkpoint", s, "--map", "fe", "--methods", "ddpg", "--no-figures", "--out", o2]);
    assert!(driven.contains("ensemble (critic) of 2 policies"), "{driven}");
    // Again: every run is skipped, none trained twice.
    let again = succeeds(&args);
    assert_eq!(again.matches("skipped").count(), 4, "{again}");
    // A run interrupted after its checkpoint (no result yet) is resumed, not started over.
    let cut = out.join("agent.batch_size-32").join("seed-2");
    let checkpoint = std::fs::read(cut.join("checkpoint.bin")).unwrap();
    std::fs::remove_file(cut.join("result.json")).unwrap();
    let resumed = succeeds(&args);
    assert_eq!(resumed.matches("skipped").count(), 3, "{resumed}");
    assert!(cut.join("result.json").is_file());
    assert_eq!(std::fs::read(cut.join("checkpoint.bin")).unwrap(), checkpoint, "a resume at the end changes nothing");
    // (A fresh `train --out` there would have refused the directory and failed the sweep.)
    // A third seed: the Slurm array lists only the runs left.
    let emit = succeeds(&[
        "sweep",
        "--config",
        &cfg,
        "--set",
        "agent.batch_size=16,32",
        "--seeds",
        "1-3",
        "--out",
        o,
        "--jobs",
        "2",
        "--emit",
        "slurm",
    ]);
    assert!(emit.contains("2 runs"), "{emit}");
    let runs = std::fs::read_to_string(out.join("runs.txt")).unwrap();
    assert_eq!(runs.lines().count(), 2);
    assert!(runs.lines().all(|l| l.contains(" train ") && l.contains("--seed 3")), "{runs}");
    let sbatch = std::fs::read_to_string(out.join("sweep.sbatch")).unwrap();
    assert!(sbatch.contains("#SBATCH --array=0-1%2") && sbatch.contains("SLURM_ARRAY_TASK_ID"), "{sbatch}");
    // The report again, on its own.
    let rep = succeeds(&["sweep", "report", o]);
    assert!(rep.contains("agent.batch_size-16") && rep.contains("3"), "{rep}");
    // Another base config in the same directory is refused; so is an unknown key, before any run.
    let other = write(d, "other.toml", &TINY.replace("n_envs = 2", "n_envs = 3"));
    fails_with(&["sweep", "--config", &other, "--seeds", "1", "--out", o], &["another base config"]);
    let fresh = d.join("fresh");
    fails_with(
        &["sweep", "--config", &cfg, "--set", "agent.batch_sise=16", "--out", fresh.to_str().unwrap()],
        &["batch_sise"],
    );
    assert!(!fresh.exists());
    fails_with(&["sweep", "report", d.to_str().unwrap()], &["sweep.json"]);
}
