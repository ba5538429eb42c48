//! The CSV logs of a run: appended row by row, synced before each checkpoint, and cut back to
//! the checkpoint's step on resume. File names and columns are [`crate::run_dir`]'s. With
//! `train.tensorboard` the same values also go to a TensorBoard event file per invocation
//! (tags as Stable-Baselines3 names them: `rollout/ep_rew_mean`, `eval/success_rate`, ...).

use crate::sim::outcome::Outcome;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::pick::PickResult;
use crate::env::EpisodeSummary;
use crate::error::{Error, Result};
use crate::experiment::EvalPoint;
use crate::io::tfevents::EventWriter;
use crate::io::write_atomic;
use crate::run_dir::{EPISODES_LOG, EVAL_LOG, LogFile, PICK_LOG, TRAIN_LOG};

/// Running means over one logging interval.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub(super) struct Interval {
    pub(super) n: u64,
    pub(super) critic: f64,
    pub(super) actor_n: u64,
    pub(super) actor: f64,
    pub(super) q: f64,
    /// Steps of shielded environments (`[train.shield]`) in the interval, and how many of
    /// them the filter vetoed (states saved before the shield read 0).
    #[serde(default)]
    pub(super) shielded: u64,
    #[serde(default)]
    pub(super) vetoed: u64,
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
    /// `pick.csv`, with `[train.pick]`.
    pick: Option<(PathBuf, std::io::BufWriter<std::fs::File>)>,
    /// The TensorBoard event file of this invocation, with `train.tensorboard`.
    tensorboard: Option<EventWriter>,
}

/// Seconds since 1970, TensorBoard's wall time (not part of any result).
fn wall_time() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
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
    /// Opens the logs of `dir` (`pick.csv` too with `pick`); the event file (with
    /// `tensorboard`) starts at `start_step`, the first step this invocation logs (TensorBoard
    /// drops earlier files' events from there on).
    pub(super) fn open(dir: &Path, tensorboard: bool, pick: bool, start_step: u64) -> Result<Self> {
        Ok(Self {
            episodes: append(dir.join(EPISODES_LOG.name))?,
            train: append(dir.join(TRAIN_LOG.name))?,
            eval: append(dir.join(EVAL_LOG.name))?,
            pick: if pick { Some(append(dir.join(PICK_LOG.name))?) } else { None },
            tensorboard: if tensorboard { Some(EventWriter::create(dir, wall_time(), start_step)?) } else { None },
        })
    }

    /// Writes `values` at `step` to the event file, when there is one.
    fn scalars(&mut self, step: u64, values: &[(&str, f64)]) -> Result<()> {
        if let Some(tb) = &mut self.tensorboard {
            let t = wall_time();
            for (tag, v) in values {
                tb.scalar(tag, step, *v as f32, t)?;
            }
        }
        Ok(())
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
                episode_outcome(ep.outcome),
                ep.map
            ),
        )?;
        self.scalars(
            step,
            &[("rollout/ep_rew", ep.reward), ("rollout/ep_rew_mean", mean), ("rollout/ep_len", ep.length as f64)],
        )
    }

    pub(super) fn interval(&mut self, step: u64, updates: u64, i: &Interval, noise_std: f64, rate: f64) -> Result<()> {
        let n = i.n.max(1) as f64;
        let actor = if i.actor_n > 0 { format!("{:.6}", i.actor / i.actor_n as f64) } else { String::new() };
        write_row(
            &mut self.train,
            format_args!("{step},{updates},{:.6},{actor},{:.6},{noise_std:.6},{rate:.1}", i.critic / n, i.q / n),
        )?;
        let mut values = vec![("train/critic_loss", i.critic / n), ("train/mean_q", i.q / n)];
        if i.actor_n > 0 {
            values.push(("train/actor_loss", i.actor / i.actor_n as f64));
        }
        if i.shielded > 0 {
            values.push(("train/shield_veto_share", i.vetoed as f64 / i.shielded as f64));
        }
        values.extend([
            ("train/noise_std", noise_std),
            ("time/steps_per_sec", rate),
            ("train/updates", updates as f64),
        ]);
        self.scalars(step, &values)
    }

    pub(super) fn eval(&mut self, e: &EvalPoint) -> Result<()> {
        write_row(
            &mut self.eval,
            format_args!("{},{:.4},{:.4},{:.4},{:.4}", e.step, e.success, e.collision, e.timeout, e.mean_reward),
        )?;
        self.scalars(
            e.step,
            &[
                ("eval/success_rate", e.success),
                ("eval/collision_rate", e.collision),
                ("eval/timeout_rate", e.timeout),
                ("eval/mean_reward", e.mean_reward),
            ],
        )
    }

    /// The pick's rows of one evaluation (`pick.csv`), and its pooled rates to TensorBoard.
    pub(super) fn pick(&mut self, r: &PickResult) -> Result<()> {
        let Some(log) = &mut self.pick else {
            return Err(crate::error::Error::internal("a pick result without pick.csv open"));
        };
        let fraction = |n: usize, of: usize| n as f64 / of.max(1) as f64;
        for row in &r.rows {
            write_row(
                log,
                format_args!(
                    "{},{},{},{},{:.4},{:.4},{:.4}",
                    r.point.step,
                    row.map.replace(',', " "),
                    row.unseen,
                    row.runs,
                    fraction(row.successes, row.runs),
                    fraction(row.collisions, row.runs),
                    fraction(row.timeouts, row.runs)
                ),
            )?;
        }
        let p = &r.point;
        self.scalars(
            p.step,
            &[("pick/success_rate", p.success), ("pick/collision_rate", p.collision), ("pick/timeout_rate", p.timeout)],
        )
    }

    /// Writes out and syncs every log. Called before each checkpoint, so that the rows a
    /// checkpoint counts on are on disk before it is, even across a power loss (a resume
    /// drops rows beyond the checkpoint, but cannot bring back missing ones).
    pub(super) fn flush(&mut self) -> Result<()> {
        for log in [&mut self.episodes, &mut self.train, &mut self.eval].into_iter().chain(self.pick.as_mut()) {
            log.1.flush().map_err(|e| Error::io(&log.0, "cannot write log", e))?;
            log.1.get_ref().sync_data().map_err(|e| Error::io(&log.0, "cannot sync log", e))?;
        }
        if let Some(tb) = &mut self.tensorboard {
            tb.flush()?;
        }
        Ok(())
    }
}

/// Drops rows of the run's `logs` written after the checkpoint a resume starts from, so the
/// logs read as if the run had never stopped.
pub(super) fn truncate_logs(dir: &Path, steps: u64, logs: &[LogFile]) -> Result<Vec<String>> {
    let mut repairs = Vec::new();
    for log in logs {
        let path = dir.join(log.name);
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                // Started again with its header, so `plot` can read it; the earlier rows are gone.
                write_atomic(&path, format!("{}\n", log.header()).as_bytes())?;
                repairs.push(format!(
                    "{} was missing: started again with its header (its rows up to step {steps} are lost)",
                    path.display()
                ));
                continue;
            }
            Err(e) => return Err(Error::io(&path, "cannot read log", e)),
        };
        let (kept, damaged) = rows_up_to(&text, log, steps).map_err(|problem| {
            Error::parse(
                &path,
                format!("{problem}: this is not the {} log of a run; move it away to start it again", log.name),
            )
        })?;
        if damaged > 0 {
            repairs.push(format!("{}: dropped {damaged} damaged row(s)", path.display()));
        }
        write_atomic(&path, kept.as_bytes())?;
    }
    Ok(repairs)
}

/// The header and the complete, well-formed rows of a log up to `steps`, and how many rows were
/// damaged (wrong column count or an unreadable step); `Err` when the header is not the log's.
///
/// Only complete lines count: a process killed while appending can leave a partial last row
/// whose cut-off step number would otherwise pass for an early one.
fn rows_up_to(text: &str, log: &LogFile, steps: u64) -> std::result::Result<(String, usize), String> {
    let header = log.header();
    let mut lines = text.split_inclusive('\n').filter(|l| l.ends_with('\n')).map(|l| l.trim_end_matches(['\n', '\r']));
    match lines.next() {
        Some(h) if h == header => {}
        Some(h) => return Err(format!("its header is {:?}, not {header:?}", crate::io::shorten(h))),
        None => return Err("it has no header line".to_string()),
    }
    let mut kept = format!("{header}\n");
    let mut damaged = 0;
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        match cells.get(log.step_column).and_then(|s| s.parse::<u64>().ok()) {
            Some(step) if cells.len() == log.columns.len() => {
                if step <= steps {
                    kept.push_str(line);
                    kept.push('\n');
                }
            }
            _ => damaged += 1,
        }
    }
    Ok((kept, damaged))
}

/// The word `episodes.csv` writes for how an episode ended (`goal`, `collision`, `timeout`:
/// the log's words since its first version, which plots and users' scripts read).
pub fn episode_outcome(outcome: Outcome) -> &'static str {
    match outcome {
        Outcome::Arrived => "goal",
        Outcome::Collided => "collision",
        Outcome::TimedOut => "timeout",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_dir::LOGS;

    /// Regression: a partial last row (the process was killed while appending) whose cut-off
    /// step number was small was kept by a resume as if it were an early row.
    #[test]
    fn truncate_logs_drops_later_rows_and_a_partial_last_row() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("train.csv");
        let h = TRAIN_LOG.header();
        std::fs::write(&p, format!("{h}\n400,10,1,1,1,1,1\n800,20,1,1,1,1,1\n1200,30,1,1,1,1,1\n1")).unwrap();
        truncate_logs(dir.path(), 800, &LOGS).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), format!("{h}\n400,10,1,1,1,1,1\n800,20,1,1,1,1,1\n"));
        let e = EPISODES_LOG.header();
        std::fs::write(dir.path().join("episodes.csv"), format!("{e}\n1,100,0,0,1,goal,0\n2,900,0,0,1,goal,0\n3,9"))
            .unwrap();
        truncate_logs(dir.path(), 800, &LOGS).unwrap();
        assert_eq!(
            std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap(),
            format!("{e}\n1,100,0,0,1,goal,0\n")
        );
    }

    /// Regression: a deleted log was recreated without its header (`plot` then failed), and
    /// garbage rows in the middle were kept.
    #[test]
    fn resume_restores_a_missing_header_drops_garbage_and_refuses_a_foreign_log() {
        let dir = tempfile::tempdir().unwrap();
        let h = TRAIN_LOG.header();
        std::fs::write(dir.path().join("train.csv"), format!("{h}\n400,10,1,1,1,1,1\ngarbage\n800,20,1\n")).unwrap();
        std::fs::write(dir.path().join("eval.csv"), format!("{}\n", EVAL_LOG.header())).unwrap();
        let repairs = truncate_logs(dir.path(), 800, &LOGS).unwrap();
        // episodes.csv was missing: back with its header.
        assert_eq!(
            std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap(),
            format!("{}\n", EPISODES_LOG.header())
        );
        assert_eq!(std::fs::read_to_string(dir.path().join("train.csv")).unwrap(), format!("{h}\n400,10,1,1,1,1,1\n"));
        assert!(repairs.iter().any(|r| r.contains("episodes.csv was missing")), "{repairs:?}");
        assert!(repairs.iter().any(|r| r.contains("dropped 2 damaged row(s)")), "{repairs:?}");
        std::fs::write(dir.path().join("eval.csv"), "name,value\n1,2\n").unwrap();
        let e = truncate_logs(dir.path(), 800, &LOGS).unwrap_err().to_string();
        assert!(e.contains("eval.csv") && e.contains("not the eval.csv log"), "{e}");
    }
}
