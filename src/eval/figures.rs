//! Pictures of an evaluation, like the paper's Figures 9 and 10: one panel per method with the
//! roadmap or tree, the planned path and the driven trajectory, and a last panel with every
//! method's trajectory over the shortest path.

use std::path::Path;

use super::{Evaluation, FailedRun, Method, Run};
use crate::error::Result;
use crate::plot::{Layer, Rgb, Scene, render_grid, render_sheet};

/// Colour of unseen obstacles: they are not on the map the planners read.
pub const UNSEEN: Rgb = Rgb(230, 120, 20);
/// Colour of the shortest path.
pub const SHORTEST: Rgb = Rgb(120, 120, 120);
/// Panels per row.
const COLUMNS: usize = 3;
/// Panels per row of a contact sheet.
const SHEET_COLUMNS: usize = 6;
/// Longest side of a contact sheet's map, pixels.
const SHEET_PANEL_PX: u32 = 300;

/// The colour a method is drawn in, the same in every figure.
pub fn method_color(m: Method) -> Rgb {
    let k = Method::ALL.iter().position(|&x| x == m).unwrap_or(0);
    Rgb::PALETTE[k % Rgb::PALETTE.len()]
}

fn title(run: &Run) -> String {
    let r = &run.record;
    let what = match r.outcome {
        super::RunOutcome::Success => format!("{:.2} m, {:.1} s", r.driven_length, r.time_s),
        super::RunOutcome::NoPlan => "no path planned".to_string(),
        o => format!("{} after {:.2} m", o.as_str(), r.driven_length),
    };
    format!("{}: {what}", r.method.label())
}

/// Writes the figure of the shown case's first run of each method to `path` (`.svg`/`.png`).
pub fn draw_paths(eval: &Evaluation, path: &Path) -> Result<()> {
    let Some(case) = eval.report.cases.get(eval.shown_case) else {
        return Err(crate::error::Error::internal(format!("no case {} to draw", eval.shown_case)));
    };
    let base = |t: String| {
        let mut scene = Scene::new(&eval.known, t);
        scene.start = Some(case.start.position());
        scene.goal = Some(case.goal);
        if !case.unseen.is_empty() {
            scene.layers.push(Layer::Obstacles {
                obstacles: case.unseen.clone(),
                color: UNSEEN,
                label: Some("unseen obstacle".into()),
            });
        }
        scene
    };
    let mut scenes = Vec::with_capacity(eval.shown.len() + 1);
    for run in &eval.shown {
        let mut scene = base(title(run));
        let color = method_color(run.record.method);
        if let Some(p) = &run.planned {
            if !p.graph.is_empty() {
                scene.layers.push(Layer::Segments { segments: p.graph.clone(), color: Rgb::GRAPH });
            }
            if let Some(planned) = &p.plan.path {
                scene.layers.push(Layer::Polyline {
                    points: planned.points.clone(),
                    color: Rgb(60, 60, 60),
                    width: 1,
                    label: Some(format!("{} path", p.kind.name().to_uppercase())),
                });
                if run.record.method.follows_waypoints() {
                    scene.layers.push(Layer::Points {
                        points: planned.points.clone(),
                        color: Rgb(60, 60, 60),
                        size: 3,
                        label: Some("waypoints".into()),
                    });
                }
            }
        }
        scene.layers.push(Layer::Polyline {
            points: run.trajectory.iter().map(|p| p.position()).collect(),
            color,
            width: 3,
            label: Some("driven".into()),
        });
        scenes.push(scene);
    }
    let mut all = if eval.report.is_query() {
        let run = eval.shown.first().map_or(0, |r| r.record.run);
        base(format!("All methods on {}, run {run}", eval.report.map))
    } else {
        base(format!("All methods on {}, case {}", eval.report.map, eval.shown_case))
    };
    all.layers.push(Layer::Polyline {
        points: case.reference_path.clone(),
        color: SHORTEST,
        width: 1,
        label: Some(format!("shortest ({:.2} m)", case.reference_length)),
    });
    for run in &eval.shown {
        all.layers.push(Layer::Polyline {
            points: run.trajectory.iter().map(|p| p.position()).collect(),
            color: method_color(run.record.method),
            width: 2,
            label: Some(run.record.method.label().to_string()),
        });
    }
    scenes.push(all);
    render_grid(&scenes, COLUMNS.min(scenes.len()), path)
}

/// Writes the contact sheet of failed runs to `path`: one small panel per run with the map,
/// its unseen obstacles, the planned path and the driven trajectory, titled with the map, the
/// method, the case and how it ended, so a user sees at a glance where and how methods fail.
pub fn draw_failures(failures: &[FailedRun], path: &Path) -> Result<()> {
    let scenes: Vec<Scene> = failures
        .iter()
        .map(|f| {
            let r = &f.run.record;
            let end = match r.outcome {
                super::RunOutcome::NoPlan => "no plan".to_string(),
                o => format!("{} {:.1} m", o.as_str(), r.driven_length),
            };
            // The file name without its ending keeps the caption within a small panel.
            let map = Path::new(&f.map).file_stem().map_or(f.map.clone(), |s| s.to_string_lossy().into_owned());
            let mut scene = Scene::new(&f.known, format!("{map} {} c{} r{}: {end}", r.method.label(), r.case, r.run));
            scene.legend = false;
            scene.start = Some(f.case.start.position());
            scene.goal = Some(f.case.goal);
            if !f.case.unseen.is_empty() {
                scene.layers.push(Layer::Obstacles { obstacles: f.case.unseen.clone(), color: UNSEEN, label: None });
            }
            if let Some(planned) = f.run.planned.as_ref().and_then(|p| p.plan.path.as_ref()) {
                scene.layers.push(Layer::Polyline {
                    points: planned.points.clone(),
                    color: Rgb(60, 60, 60),
                    width: 1,
                    label: None,
                });
            }
            scene.layers.push(Layer::Polyline {
                points: f.run.trajectory.iter().map(|p| p.position()).collect(),
                color: method_color(r.method),
                width: 2,
                label: None,
            });
            scene
        })
        .collect();
    render_sheet(&scenes, SHEET_COLUMNS.min(scenes.len()), SHEET_PANEL_PX, path)
}
