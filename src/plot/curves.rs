//! Training curves from a run directory's CSV logs: episode reward with its moving average
//! (the paper's Figure 3), evaluation success and collision rates, critic loss and mean Q.
//!
//! The logs are read by column name, so a log with extra columns still plots, and a damaged
//! log is reported with its file, line and column rather than plotted as garbage.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::plot::{Chart, Rgb, Series, render_charts};

/// Most points drawn per series: longer logs are thinned evenly (the moving average is
/// already smooth, and an SVG of 100,000 points helps nobody).
pub const MAX_POINTS: usize = 4_000;

/// A CSV log: its header and numeric columns on demand.
struct Log {
    path: PathBuf,
    header: Vec<String>,
    /// Rows with their line numbers in the file (from 1).
    rows: Vec<(usize, Vec<String>)>,
}

impl Log {
    fn read(path: &Path) -> Result<Self> {
        let text = crate::io::read_text(path)?;
        // A running or killed `train` may leave a last row without its newline: not yet a row.
        let complete = match text.rfind('\n') {
            Some(end) if !text.ends_with('\n') => &text[..=end],
            _ => text.as_str(),
        };
        let mut lines = complete.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let header: Vec<String> = match lines.next() {
            Some((_, h)) => h.split(',').map(|s| s.trim().to_string()).collect(),
            None => return Err(Error::parse(path, "empty log: no header line")),
        };
        let rows = lines.map(|(i, l)| (i + 1, l.split(',').map(|s| s.trim().to_string()).collect())).collect();
        Ok(Self { path: path.to_path_buf(), header, rows })
    }

    /// Column `name` as numbers.
    fn column(&self, name: &str) -> Result<Vec<f64>> {
        let k = self.header.iter().position(|h| h == name).ok_or_else(|| {
            Error::parse(
                &self.path,
                format!("no column {name:?} (columns: {}): is this a log of `train`?", self.header.join(", ")),
            )
        })?;
        self.rows
            .iter()
            .map(|(line, row)| {
                let cell = row.get(k).map(String::as_str).unwrap_or("");
                cell.parse::<f64>().map_err(|_| {
                    Error::parse(&self.path, format!("line {line}: column {name} holds {cell:?}, not a number"))
                })
            })
            .collect()
    }

    fn xy(&self, x: &str, y: &str) -> Result<Vec<(f64, f64)>> {
        Ok(thin(self.column(x)?.into_iter().zip(self.column(y)?).collect()))
    }
}

/// Columns `x` and `y` of the CSV log at `path` as points (thinned to [`MAX_POINTS`]), with
/// errors naming the file, line and column of a damaged cell.
pub fn log_points(path: &Path, x: &str, y: &str) -> Result<Vec<(f64, f64)>> {
    Log::read(path)?.xy(x, y)
}

/// Keeps at most [`MAX_POINTS`] evenly spaced points, always the last.
fn thin(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= MAX_POINTS {
        return points;
    }
    let stride = points.len().div_ceil(MAX_POINTS);
    let last = points[points.len() - 1];
    let mut out: Vec<(f64, f64)> = points.into_iter().step_by(stride).collect();
    if out.last() != Some(&last) {
        out.push(last);
    }
    out
}

fn series(label: &str, points: Vec<(f64, f64)>, color: Rgb, width: u32) -> Series {
    Series { label: label.to_string(), points, color, width }
}

/// The charts of the run in `dir` (`episodes.csv`, `eval.csv`, `train.csv`).
pub fn training_charts(dir: &Path) -> Result<Vec<Chart>> {
    let episodes = Log::read(&dir.join("episodes.csv"))?;
    let eval = Log::read(&dir.join("eval.csv"))?;
    let train = Log::read(&dir.join("train.csv"))?;
    let p = Rgb::PALETTE;
    let chart = |title: &str, x: &str, y: &str, series: Vec<Series>| Chart {
        title: title.to_string(),
        x_label: x.to_string(),
        y_label: y.to_string(),
        series,
    };
    let scale = |v: Vec<(f64, f64)>, k: f64| v.into_iter().map(|(x, y)| (x, k * y)).collect::<Vec<_>>();
    Ok(vec![
        chart(
            "Episode reward",
            "episode",
            "reward",
            vec![
                series("episode reward", episodes.xy("episode", "reward")?, Rgb(170, 190, 230), 1),
                series("moving average", episodes.xy("episode", "mean_reward")?, p[0], 2),
            ],
        ),
        chart(
            "Evaluation (deterministic policy)",
            "step",
            "% of scenarios",
            vec![
                series("success", scale(eval.xy("step", "success")?, 100.0), p[2], 2),
                series("collision", scale(eval.xy("step", "collision")?, 100.0), p[1], 2),
            ],
        ),
        chart(
            "Critic loss",
            "step",
            "mean squared TD error",
            vec![series("critic loss", train.xy("step", "critic_loss")?, p[3], 2)],
        ),
        chart(
            "Mean Q",
            "step",
            "Q(s, a) on replay batches",
            vec![series("mean Q", train.xy("step", "mean_q")?, p[4], 2)],
        ),
    ])
}

/// The learning curve of one group of runs (seeds of one setting): the mean validation
/// success (`eval.csv`) over the runs at the steps every run evaluated at, with the lowest and
/// highest run thin beside it, in `color`. Empty when the runs share no step.
pub fn spread_series(label: &str, run_dirs: &[PathBuf], color: Rgb) -> Result<Vec<Series>> {
    let mut by_step: std::collections::BTreeMap<u64, Vec<f64>> = std::collections::BTreeMap::new();
    for dir in run_dirs {
        for (step, success) in log_points(&dir.join("eval.csv"), "step", "success")? {
            by_step.entry(step as u64).or_default().push(100.0 * success);
        }
    }
    let runs = run_dirs.len();
    let full: Vec<(f64, &Vec<f64>)> =
        by_step.iter().filter(|(_, v)| v.len() == runs).map(|(s, v)| (*s as f64, v)).collect();
    if full.is_empty() {
        return Ok(Vec::new());
    }
    let mean = full.iter().map(|(s, v)| (*s, v.iter().sum::<f64>() / v.len() as f64)).collect();
    let lo = full.iter().map(|(s, v)| (*s, v.iter().copied().fold(f64::INFINITY, f64::min))).collect();
    let hi = full.iter().map(|(s, v)| (*s, v.iter().copied().fold(f64::NEG_INFINITY, f64::max))).collect();
    Ok(vec![
        Series { label: format!("{label} (mean of {runs})"), points: mean, color, width: 3 },
        Series { label: "lowest / highest run".into(), points: lo, color, width: 1 },
        Series { label: String::new(), points: hi, color, width: 1 },
    ])
}

/// The chart of validation success against steps for the groups of runs `groups` (label,
/// run directories), one colour a group.
pub fn comparison_chart(groups: &[(String, Vec<PathBuf>)]) -> Result<Chart> {
    let mut series = Vec::new();
    for (k, (label, dirs)) in groups.iter().enumerate() {
        series.extend(spread_series(label, dirs, Rgb::PALETTE[k % Rgb::PALETTE.len()])?);
    }
    Ok(Chart {
        title: "Validation success during training".into(),
        x_label: "environment steps".into(),
        y_label: "success (%)".into(),
        series,
    })
}

/// Draws the run in `dir` to `out` (`.png` or `.svg`).
pub fn draw_training(dir: &Path, out: &Path) -> Result<()> {
    render_charts(&training_charts(dir)?, 2, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_the_ends_and_the_bound() {
        let pts: Vec<(f64, f64)> = (0..10_001).map(|i| (i as f64, 0.0)).collect();
        let t = thin(pts);
        assert!(t.len() <= MAX_POINTS + 1);
        assert_eq!(t.first(), Some(&(0.0, 0.0)));
        assert_eq!(t.last(), Some(&(10_000.0, 0.0)));
    }

    #[test]
    fn a_bad_cell_names_file_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("train.csv");
        std::fs::write(&p, "step,critic_loss\n1,0.5\n2,oops\n").unwrap();
        let log = Log::read(&p).unwrap();
        let err = log.column("critic_loss").unwrap_err().to_string();
        assert!(err.contains("train.csv") && err.contains("line 3") && err.contains("oops"), "{err}");
        let err = log.column("mean_q").unwrap_err().to_string();
        assert!(err.contains("no column \"mean_q\""), "{err}");
        // A blank line does not shift the line numbers, and a last row cut by a kill is not
        // read at all.
        std::fs::write(&p, "step,critic_loss\n\n1,0.5\n2,x\n3,0.2").unwrap();
        let err = Log::read(&p).unwrap().column("critic_loss").unwrap_err().to_string();
        assert!(err.contains("line 4"), "{err}");
        std::fs::write(&p, "step,critic_loss\n1,0.5\n2,0.").unwrap();
        assert_eq!(Log::read(&p).unwrap().column("critic_loss").unwrap(), vec![0.5]);
    }
}
