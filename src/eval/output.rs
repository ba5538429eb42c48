//! The files an evaluation writes: tables, results, timings, paths and figures.

use serde::Serialize;

use super::figures;
use super::types::{Evaluation, Method, RunOutcome};
use crate::error::{Error, Result};
use crate::sim::geometry::Point;
use crate::sim::robot::Pose;

/// The paths of the figure's runs, as data (`paths.json`).
#[derive(Serialize)]
struct ShownPaths<'a> {
    method: Method,
    outcome: RunOutcome,
    planned: Option<&'a [Point]>,
    trajectory: Vec<Point>,
}

/// Which optional files [`write_outputs`] writes.
#[derive(Debug, Clone, Copy, Default)]
pub struct Outputs {
    /// `paths.png` and `paths.svg`.
    pub figures: bool,
    /// `trajectories.json`: every run's poses (large for many scenarios).
    pub trajectories: bool,
}

/// Writes `table.md`, `table.csv`, `results.json` (deterministic), `timing.json` (wall clock),
/// `paths.json` and the optional files of `outputs` into `dir`, creating it. Returns the
/// files written.
pub fn write_outputs(eval: &Evaluation, dir: &std::path::Path, outputs: Outputs) -> Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "cannot create directory", e))?;
    let shown: Vec<ShownPaths> = eval
        .shown
        .iter()
        .map(|r| ShownPaths {
            method: r.record.method,
            outcome: r.record.outcome,
            planned: r.planned.as_ref().and_then(|p| p.plan.path.as_ref()).map(|p| p.points.as_slice()),
            trajectory: r.trajectory.iter().map(Pose::position).collect(),
        })
        .collect();
    let files: [(&str, String); 5] = [
        ("table.md", eval.report.markdown()),
        ("table.csv", eval.report.csv()),
        ("results.json", pretty(&eval.report)?),
        ("timing.json", pretty(&eval.timing)?),
        ("paths.json", pretty(&shown)?),
    ];
    let mut written = Vec::new();
    for (name, text) in files {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| Error::io(&p, "cannot write", e))?;
        written.push(p);
    }
    if outputs.trajectories {
        let p = dir.join("trajectories.json");
        std::fs::write(&p, pretty(&eval.trajectories)?).map_err(|e| Error::io(&p, "cannot write", e))?;
        written.push(p);
    }
    if outputs.figures {
        for ext in ["png", "svg"] {
            let p = dir.join(format!("paths.{ext}"));
            figures::draw_paths(eval, &p)?;
            written.push(p);
        }
    }
    Ok(written)
}

/// Pretty JSON with a final newline.
fn pretty<T: Serialize + ?Sized>(value: &T) -> Result<String> {
    serde_json::to_string_pretty(value)
        .map(|s| s + "\n")
        .map_err(|e| Error::internal(format!("cannot encode JSON: {e}")))
}
