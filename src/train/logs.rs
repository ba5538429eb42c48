//! The CSV logs of a run: appended row by row, synced before each checkpoint, and cut back to
//! the checkpoint's step on resume. File names and columns are [`crate::run_dir`]'s.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::env::EpisodeSummary;
use crate::error::{Error, Result};
use crate::experiment::EvalPoint;
use crate::io::write_atomic;
use crate::run_dir::{EPISODES_LOG, EVAL_LOG, LOGS, LogFile, TRAIN_LOG};

/// Running means over one logging interval.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub(super) struct Interval {
    pub(super) n: u64,
    pub(super) critic: f64,
    pub(super) actor_n: u64,
    pub(super) actor: f64,
    pub(super) q: f64,
}

impl Interval {
    pub(super) fn add(&mut self, critic: f32, actor: Option<f32>, q: f32) {
        self.n += 1;
        self.critic += f64::from(critic);
        self.q += f64::from(q);
        if let Some(a) = actor {
            self.actor_n += 1;
            self.actor += f64::from(a);
        }
    }
}

/// The CSV logs of a run, appended to.
pub(super) struct Logs {
    pub(super) episodes: (PathBuf, std::io::BufWriter<std::fs::File>),
    pub(super) train: (PathBuf, std::io::BufWriter<std::fs::File>),
    pub(super) eval: (PathBuf, std::io::BufWriter<std::fs::File>),
}

fn append(path: PathBuf) -> Result<(PathBuf, std::io::BufWriter<std::fs::File>)> {
    let f = std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(&path)
        .map_err(|e| Error::io(&path, "cannot open log", e))?;
    Ok((path, std::io::BufWriter::new(f)))
}

fn write_row(log: &mut (PathBuf, std::io::BufWriter<std::fs::File>), row: std::fmt::Arguments) -> Result<()> {
    log.1.write_fmt(row).and_then(|_| log.1.write_all(b"\n")).map_err(|e| Error::io(&log.0, "cannot write log", e))
}

impl Logs {
    pub(super) fn open(dir: &Path) -> Result<Self> {
        Ok(Self {
            episodes: append(dir.join(EPISODES_LOG.name))?,
            train: append(dir.join(TRAIN_LOG.name))?,
            eval: append(dir.join(EVAL_LOG.name))?,
        })
    }

    pub(super) fn episode(
        &mut self,
        episode: u64,
        step: u64,
        ep: &EpisodeSummary,
        (mean, _): (f64, f64),
    ) -> Result<()> {
        write_row(
            &mut self.episodes,
            format_args!(
                "{episode},{step},{:.4},{mean:.4},{},{},{}",
                ep.reward,
                ep.length,
                ep.outcome.as_str(),
                ep.map
            ),
        )
    }

    pub(super) fn interval(&mut self, step: u64, updates: u64, i: &Interval, noise_std: f64, rate: f64) -> Result<()> {
        let n = i.n.max(1) as f64;
        let actor = if i.actor_n > 0 { format!("{:.6}", i.actor / i.actor_n as f64) } else { String::new() };
        write_row(
            &mut self.train,
            format_args!("{step},{updates},{:.6},{actor},{:.6},{noise_std:.6},{rate:.1}", i.critic / n, i.q / n),
        )
    }

    pub(super) fn eval(&mut self, e: &EvalPoint) -> Result<()> {
        write_row(
            &mut self.eval,
            format_args!("{},{:.4},{:.4},{:.4},{:.4}", e.step, e.success, e.collision, e.timeout, e.mean_reward),
        )
    }

    /// Writes out and syncs every log. Called before each checkpoint, so that the rows a
    /// checkpoint counts on are on disk before it is, even across a power loss (a resume
    /// drops rows beyond the checkpoint, but cannot bring back missing ones).
    pub(super) fn flush(&mut self) -> Result<()> {
        for log in [&mut self.episodes, &mut self.train, &mut self.eval] {
            log.1.flush().map_err(|e| Error::io(&log.0, "cannot write log", e))?;
            log.1.get_ref().sync_data().map_err(|e| Error::io(&log.0, "cannot sync log", e))?;
        }
        Ok(())
    }
}

/// Drops log rows written after the checkpoint a resume starts from, so the logs read as if
/// the run had never stopped.
pub(super) fn truncate_logs(dir: &Path, steps: u64) -> Result<()> {
    for LogFile { name, step_column, .. } in LOGS {
        let path = dir.join(name);
        let Ok(text) = std::fs::read_to_string(&path) else { continue };
        let mut kept = String::with_capacity(text.len());
        // Only complete lines: a process killed while appending can leave a partial last row
        // whose cut-off step number would otherwise pass for an early one.
        for (i, line) in text.split_inclusive('\n').filter(|l| l.ends_with('\n')).enumerate() {
            let line = line.trim_end_matches(['\n', '\r']);
            let step = line.split(',').nth(step_column).and_then(|s| s.parse::<u64>().ok());
            if i == 0 || step.is_some_and(|s| s <= steps) {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        write_atomic(&path, kept.as_bytes())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: a partial last row (the process was killed while appending) whose cut-off
    /// step number was small was kept by a resume as if it were an early row.
    #[test]
    fn truncate_logs_drops_later_rows_and_a_partial_last_row() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("train.csv");
        std::fs::write(&p, "step,updates\n400,10\n800,20\n1200,30\n1").unwrap();
        truncate_logs(dir.path(), 800).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "step,updates\n400,10\n800,20\n");
        std::fs::write(dir.path().join("episodes.csv"), "episode,step\n1,100\n2,900\n3,9").unwrap();
        truncate_logs(dir.path(), 800).unwrap();
        assert_eq!(std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap(), "episode,step\n1,100\n");
    }
}
