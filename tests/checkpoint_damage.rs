//! Damaged checkpoints: truncated, padded, flipped bytes anywhere, other format versions,
//! other network shapes, missing parts, garbage with a valid checksum. Each is refused by
//! `train --resume` and by `load_policy` with an error that names the file and what is wrong;
//! none is loaded, none panics.

use std::path::{Path, PathBuf};

use prm_ddpg::Error;
use prm_ddpg::config::ExperimentConfig;
use prm_ddpg::experiment::load_policy;
use prm_ddpg::io::Bundle;
use prm_ddpg::train::{RunOptions, train};
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, RngAlgorithm, TestRng, TestRunner};

mod common;

/// The shared small experiment with this file's settings.
fn small() -> String {
    common::small_experiment(&[
        "seed = 5",
        "agent.buffer_capacity = 2000",
        "agent.warmup_steps = 100",
        "train.max_steps = 240",
        "train.learning_starts = 100",
        "train.log_interval = 120",
        "train.eval_scenarios = 2",
        "train.checkpoint_interval = 120",
    ])
}

/// Every part a training checkpoint holds.
const PARTS: [&str; 10] = [
    "agent.meta",
    "agent.actor",
    "agent.actor_target",
    "agent.critics",
    "agent.critic_targets",
    "agent.actor_optim",
    "agent.critic_optim",
    "train.state",
    "train.config",
    "train.replay",
];

struct Run {
    _dir: tempfile::TempDir,
    cfg_path: PathBuf,
    out: PathBuf,
    good: Vec<u8>,
}

impl Run {
    /// Trains SMALL, edited by `edit` (the file on disk stays SMALL), for 240 steps.
    fn new(edit: impl FnOnce(&mut ExperimentConfig)) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let cfg_path = common::experiment(dir.path(), &small());
        let out = dir.path().join("run");
        let mut cfg = ExperimentConfig::load(&cfg_path).unwrap();
        edit(&mut cfg);
        train(cfg, &cfg_path, &RunOptions { out: out.clone(), resume: false, quiet: true, stop: None }).unwrap();
        let good = std::fs::read(out.join("checkpoint.bin")).unwrap();
        Run { _dir: dir, cfg_path, out, good }
    }

    fn ckpt(&self) -> PathBuf {
        self.out.join("checkpoint.bin")
    }

    /// Writes `bytes` as the checkpoint, resumes, and returns the error message; asserts that
    /// it is a checkpoint error naming the file, and restores the good checkpoint.
    fn refused(&self, bytes: &[u8], what: &str) -> String {
        std::fs::write(self.ckpt(), bytes).unwrap();
        let mut cfg = ExperimentConfig::load(&self.cfg_path).unwrap();
        cfg.train.max_steps = 480;
        let r =
            train(cfg, &self.cfg_path, &RunOptions { out: self.out.clone(), resume: true, quiet: true, stop: None });
        let msg = match r {
            Err(e @ Error::Checkpoint { .. }) => e.to_string(),
            Err(e) => panic!("{what}: wrong kind of error: {e}"),
            Ok(_) => panic!("{what}: a damaged checkpoint was resumed"),
        };
        let name = self.ckpt().display().to_string();
        assert!(msg.starts_with(&name), "{what}: the message does not name {name}: {msg}");
        std::fs::write(self.ckpt(), &self.good).unwrap();
        msg
    }

    /// Like `refused`, through `load_policy` (the path of `eval` and of shipped policies).
    fn policy_refused(&self, bytes: &[u8], what: &str) -> String {
        let path = self.out.join("policy.bin");
        std::fs::write(&path, bytes).unwrap();
        let msg = match load_policy(&path) {
            Err(e @ Error::Checkpoint { .. }) => e.to_string(),
            Err(e) => panic!("{what}: wrong kind of error: {e}"),
            Ok(_) => panic!("{what}: a damaged policy was loaded"),
        };
        assert!(msg.contains("policy.bin"), "{what}: {msg}");
        msg
    }
}

/// Where each part's payload starts in a bundle file, and where the header ends.
fn layout(bytes: &[u8]) -> (usize, Vec<(String, usize, usize)>) {
    let u32_at = |k: usize| u32::from_le_bytes(bytes[k..k + 4].try_into().unwrap()) as usize;
    let count = u32_at(20);
    let mut pos = 24;
    let mut table = Vec::new();
    for _ in 0..count {
        let n = u16::from_le_bytes(bytes[pos..pos + 2].try_into().unwrap()) as usize;
        let name = String::from_utf8(bytes[pos + 2..pos + 2 + n].to_vec()).unwrap();
        let len = u64::from_le_bytes(bytes[pos + 2 + n..pos + 10 + n].try_into().unwrap()) as usize;
        table.push((name, len));
        pos += 2 + n + 8 + 4;
    }
    let header_end = pos + 4;
    let mut start = header_end;
    let parts = table
        .into_iter()
        .map(|(name, len)| {
            let p = (name, start, len);
            start += len;
            p
        })
        .collect();
    (header_end, parts)
}

/// The good checkpoint with part `name` replaced by `f(old bytes)` (with a valid checksum).
fn with_part(good: &[u8], name: &str, f: impl FnOnce(&[u8]) -> Vec<u8>) -> Vec<u8> {
    let mut b = Bundle::from_bytes(good, Path::new("mem")).unwrap();
    let new = f(b.get(name).unwrap());
    b.insert(name, new);
    b.to_bytes()
}

fn without_part(good: &[u8], name: &str) -> Vec<u8> {
    let b = Bundle::from_bytes(good, Path::new("mem")).unwrap();
    let mut out = Bundle::new();
    for n in b.names().into_iter().filter(|n| *n != name) {
        out.insert(n, b.get(n).unwrap().to_vec());
    }
    out.to_bytes()
}

fn json_edit(bytes: &[u8], key: &str, value: serde_json::Value) -> Vec<u8> {
    let mut v: serde_json::Value = serde_json::from_slice(bytes).unwrap();
    v[key] = value;
    serde_json::to_vec(&v).unwrap()
}

#[test]
fn truncated_padded_and_flipped_files_are_refused() {
    let run = Run::new(|_| {});
    let good = &run.good;
    let (header_end, parts) = layout(good);
    assert_eq!(parts.iter().map(|p| p.0.as_str()).collect::<Vec<_>>(), PARTS);
    // Truncated: empty, inside the magic, inside the table, in every part, one byte short.
    let mut cuts = vec![0, 10, header_end - 2];
    cuts.extend(parts.iter().map(|p| p.1 + p.2 / 2));
    cuts.push(good.len() - 1);
    for cut in cuts {
        let m = run.refused(&good[..cut], &format!("cut at {cut}"));
        assert!(m.contains("truncated"), "cut at {cut}: {m}");
    }
    let mut padded = good.clone();
    padded.extend_from_slice(b"\0\0\0\0");
    assert!(run.refused(&padded, "padded").contains("longer than written"));
    // One flipped byte in the magic, the table, and the first, middle and last byte of every part.
    let flip = |k: usize| {
        let mut b = good.clone();
        b[k] ^= 0x10;
        b
    };
    assert!(run.refused(&flip(3), "magic").contains("bad magic"));
    assert!(run.refused(&flip(header_end - 6), "table").contains("header checksum mismatch"));
    for (name, start, len) in &parts {
        for k in [*start, start + len / 2, start + len - 1] {
            let m = run.refused(&flip(k), &format!("{name} byte {k}"));
            assert!(m.contains(&format!("part `{name}` is damaged")), "{m}");
        }
    }
    // Not a checkpoint at all, also one that never ends: refused after its first bytes.
    assert!(run.refused(b"seed = 1\n[train]\nmax_steps = 10\n", "text").contains("bad magic"));
    #[cfg(unix)]
    {
        let zero = run.out.join("zero.bin");
        std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
        let e = load_policy(&zero).unwrap_err().to_string();
        assert!(e.contains("zero.bin") && e.contains("bad magic"), "{e}");
    }
    // The same refusals through load_policy.
    assert!(run.policy_refused(&good[..good.len() / 2], "policy cut").contains("truncated"));
    assert!(run.policy_refused(&flip(parts[1].1 + 7), "policy flip").contains("`agent.actor` is damaged"));
    // The good checkpoint still resumes after all that.
    let cfg = ExperimentConfig::load(&run.cfg_path).unwrap();
    train(cfg, &run.cfg_path, &RunOptions { out: run.out.clone(), resume: true, quiet: true, stop: None }).unwrap();
}

#[test]
fn other_versions_shapes_and_missing_parts_are_refused() {
    let run = Run::new(|_| {});
    let good = &run.good;
    // Other format versions: the container, the agent's parts, the trainer state, the replay buffer.
    let mut v2 = good.clone();
    v2[16..20].copy_from_slice(&2u32.to_le_bytes());
    assert!(
        run.refused(&v2, "container v2")
            .contains("newer version of prm-ddpg: checkpoint container version 2, this build reads version 1")
    );
    let b = with_part(good, "agent.meta", |m| json_edit(m, "format_version", 2.into()));
    assert!(
        run.refused(&b, "agent v2")
            .contains("newer version of prm-ddpg: agent format version 2, this build reads version 1")
    );
    assert!(run.policy_refused(&b, "policy agent v2").contains("agent format version 2"));
    let b = with_part(good, "train.state", |m| json_edit(m, "version", 9.into()));
    assert!(run.refused(&b, "state v9").contains("newer version of prm-ddpg: train.state format version 9"));
    let b = with_part(good, "train.replay", |r| {
        let mut r = r.to_vec();
        r[16..20].copy_from_slice(&3u32.to_le_bytes());
        r
    });
    assert!(run.refused(&b, "replay v3").contains("replay buffer: format version 3"));
    // Another network shape: the agent of a run with other hidden widths in this checkpoint.
    let other = Run::new(|c| c.agent.actor_hidden = [32, 16]).good;
    let other = Bundle::from_bytes(&other, Path::new("other")).unwrap();
    let mut b = Bundle::from_bytes(good, Path::new("mem")).unwrap();
    for p in PARTS.iter().filter(|p| p.starts_with("agent.")) {
        b.insert(*p, other.get(p).unwrap().to_vec());
    }
    let m = run.refused(&b.to_bytes(), "other shape");
    assert!(m.contains("actor_hidden [32, 16]") && m.contains("actor_hidden [50, 50]"), "{m}");
    assert!(run.policy_refused(&b.to_bytes(), "policy other shape").contains("differ from the configured ones"));
    // A replay buffer of another run's size.
    let beams9 = Bundle::from_bytes(&Run::new(|c| c.lidar.beams = 9).good, Path::new("x")).unwrap();
    let b = with_part(good, "train.replay", |_| beams9.get("train.replay").unwrap().to_vec());
    assert!(run.refused(&b, "replay of other shape").contains("does not fit the config"));
    // Every part missing in turn.
    for part in PARTS {
        let m = run.refused(&without_part(good, part), &format!("without {part}"));
        let expected = if part == "train.replay" {
            "holds no replay buffer".to_string()
        } else {
            format!("part `{part}` is missing")
        };
        assert!(m.contains(&expected), "without {part}: {m}");
    }
    // Garbage in a part, with a valid checksum: parsed, refused, no panic.
    for part in PARTS {
        for (k, garbage) in
            [Vec::new(), vec![0u8; 64], (0..4096u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect()]
                .into_iter()
                .enumerate()
        {
            run.refused(&with_part(good, part, |_| garbage.clone()), &format!("garbage {k} in {part}"));
        }
    }
}

/// The message reaches the user of the binary, with the path.
#[test]
fn the_binary_names_the_damaged_checkpoint() {
    let run = Run::new(|_| {});
    std::fs::write(run.ckpt(), &run.good[..run.good.len() - 100]).unwrap();
    let (cfg, out) = (run.cfg_path.to_str().unwrap(), run.out.to_str().unwrap());
    common::fails_with(&["train", "--config", cfg, "--resume", out, "--quiet"], &["checkpoint.bin", "truncated"]);
}

/// Any single damaged byte anywhere in a checkpoint is refused (CRC-32 detects every error
/// burst of up to 32 bits), and any cut or random bytes are refused without a panic.
#[test]
fn any_damaged_byte_is_detected() {
    let run = Run::new(|_| {});
    let good = run.good.clone();
    let origin = run.ckpt();
    let config =
        Config { cases: 300, failure_persistence: Some(Box::new(FileFailurePersistence::Off)), ..Config::default() };
    let mut runner = TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &[6; 32]));
    let n = good.len();
    runner
        .run(&(0..n, 1u8..=255, 0..n, proptest::collection::vec(any::<u8>(), 0..64)), |(k, mask, cut, junk)| {
            let mut b = good.clone();
            b[k] ^= mask;
            prop_assert!(Bundle::from_bytes(&b, &origin).is_err(), "byte {} ^ {:#x} was accepted", k, mask);
            prop_assert!(Bundle::from_bytes(&good[..cut], &origin).is_err());
            let mut spliced = good[..cut].to_vec();
            spliced.extend_from_slice(&junk);
            if spliced != good {
                prop_assert!(Bundle::from_bytes(&spliced, &origin).is_err());
            }
            Ok(())
        })
        .unwrap();
}
