//! The files of a training run's directory, named once: `train` writes them, `eval` and `plot`
//! read them, and the CSV logs' columns are defined here so writer and reader cannot drift.
//!
//! | file | content |
//! |---|---|
//! | [`CONFIG_FILE`] | the resolved experiment config |
//! | [`CHECKPOINT_FILE`] | everything an exact resume needs, written atomically |
//! | [`BEST_FILE`] | the best policy so far by periodic evaluation |
//! | [`EPISODES_LOG`] | one row per finished training episode |
//! | [`TRAIN_LOG`] | one row per logging interval: losses, mean Q, noise scale, speed |
//! | [`EVAL_LOG`] | one row per periodic deterministic evaluation |
//! | [`FINAL_EVAL_FILE`] | the end-of-run evaluation |
//!
//! A shipped checkpoint directory may also hold [`POLICY_FILE`], the end-of-run policy.

/// The resolved experiment config of a run.
pub const CONFIG_FILE: &str = "config.toml";
/// The checkpoint of a run: agent, trainer state, config and (usually) the replay buffer.
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";
/// The best policy of a run by periodic evaluation: the agent's parts and the config, no
/// replay buffer or trainer state.
pub const BEST_FILE: &str = "best.bin";
/// With `train.keep_policies`, the folder of every periodically evaluated policy of a run,
/// one [`kept_policy_file`] a step.
pub const POLICIES_DIR: &str = "policies";

/// The name in [`POLICIES_DIR`] of the policy evaluated at `step`, zero-padded so the names
/// sort by step.
pub fn kept_policy_file(step: u64) -> String {
    format!("step-{step:010}.bin")
}

/// A shipped end-of-run policy (written by `examples/export_policy.rs`).
pub const POLICY_FILE: &str = "policy.bin";
/// The end-of-run evaluation of a run, JSON.
pub const FINAL_EVAL_FILE: &str = "final_eval.json";

/// Policy file names looked for in a checkpoint directory, in order: a shipped policy, the
/// best evaluated policy of a run, a run's latest checkpoint.
pub const POLICY_FILES: [&str; 3] = [POLICY_FILE, BEST_FILE, CHECKPOINT_FILE];

/// A checkpoint directory's list of policies that drive together as one ensemble
/// ([`crate::experiment::EnsembleFile`]); `eval --checkpoint DIR` reads it when present.
pub const ENSEMBLE_FILE: &str = "ensemble.toml";

/// A CSV log of a run: its file name and its columns, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogFile {
    /// File name in the run directory.
    pub name: &'static str,
    /// Column names, in the order of each row.
    pub columns: &'static [&'static str],
    /// Index of the column holding the environment step a row belongs to (a resume drops rows
    /// past its checkpoint by it).
    pub step_column: usize,
}

impl LogFile {
    /// The header line, without its newline.
    pub fn header(&self) -> String {
        self.columns.join(",")
    }
}

/// One row per finished training episode.
pub const EPISODES_LOG: LogFile = LogFile {
    name: "episodes.csv",
    columns: &["episode", "step", "reward", "mean_reward", "length", "outcome", "map"],
    step_column: 1,
};
/// One row per logging interval.
pub const TRAIN_LOG: LogFile = LogFile {
    name: "train.csv",
    columns: &["step", "updates", "critic_loss", "actor_loss", "mean_q", "noise_std", "steps_per_sec"],
    step_column: 0,
};
/// One row per periodic evaluation.
pub const EVAL_LOG: LogFile =
    LogFile { name: "eval.csv", columns: &["step", "success", "collision", "timeout", "mean_reward"], step_column: 0 };

/// Every log of a run, in the order `train` opens them.
pub const LOGS: [LogFile; 3] = [EPISODES_LOG, TRAIN_LOG, EVAL_LOG];
/// With `[train.pick]`: one row per periodic evaluation, map and unseen count, the pick's
/// figures (success, collision and time-out rates of its method over `runs` cases).
pub const PICK_LOG: LogFile = LogFile {
    name: "pick.csv",
    columns: &["step", "map", "unseen", "runs", "success", "collision", "timeout"],
    step_column: 0,
};

/// The logs of a run: [`LOGS`], and [`PICK_LOG`] when it has `[train.pick]`.
pub fn run_logs(pick: bool) -> Vec<LogFile> {
    let mut logs = LOGS.to_vec();
    if pick {
        logs.push(PICK_LOG);
    }
    logs
}
