//! Pictures of maps, scans, roadmaps and paths, as SVG or PNG (by the file extension).
//!
//! Algorithms return data; this module is the only one that draws. A [`Scene`] is a map plus
//! layers drawn in order; [`render`] writes one scene, [`render_panels`] several side by side
//! (as the paper's Figures 9 and 10 compare methods). Drawing uses the plotters crate; text in
//! PNG files uses the Ubuntu Light font shipped by `epaint_default_fonts`, so no system fonts
//! are needed.

pub mod curves;

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::sim::geometry::Point;
use crate::sim::world::{Obstacle, World};

/// Pixels per metre of the drawing, capped by [`MAX_PANEL_PX`].
const PX_PER_METRE: f64 = 48.0;
/// Largest panel side in pixels, so a 500 m map does not make a 24,000 px image.
const MAX_PANEL_PX: f64 = 1400.0;
/// Smallest panel side in pixels, so a 2 m map is still readable.
const MIN_PANEL_PX: f64 = 360.0;
/// Vertices used to draw a circle obstacle.
const CIRCLE_SEGMENTS: usize = 72;
/// Font family name registered with plotters.
const FONT: &str = "sans-serif";

/// An sRGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// Obstacle fill.
    pub const OBSTACLE: Rgb = Rgb(90, 90, 100);
    /// Start marker.
    pub const START: Rgb = Rgb(20, 150, 60);
    /// Goal marker.
    pub const GOAL: Rgb = Rgb(210, 40, 40);
    /// Lidar beams.
    pub const LIDAR: Rgb = Rgb(240, 150, 0);
    /// Roadmap / tree edges.
    pub const GRAPH: Rgb = Rgb(170, 190, 230);
    /// A palette for methods, in order.
    pub const PALETTE: [Rgb; 7] = [
        Rgb(31, 119, 180),
        Rgb(214, 39, 40),
        Rgb(44, 160, 44),
        Rgb(148, 103, 189),
        Rgb(255, 127, 14),
        Rgb(23, 190, 207),
        Rgb(140, 86, 75),
    ];

    fn color(self) -> RGBColor {
        RGBColor(self.0, self.1, self.2)
    }
}

/// One thing drawn on a map.
#[derive(Debug, Clone)]
pub enum Layer {
    /// A polyline (a path or a trajectory), optionally named in the legend.
    Polyline {
        /// Vertices, metres.
        points: Vec<Point>,
        /// Colour.
        color: Rgb,
        /// Line width in pixels.
        width: u32,
        /// Legend entry.
        label: Option<String>,
    },
    /// Loose segments (roadmap or tree edges).
    Segments {
        /// Segment end points, metres.
        segments: Vec<(Point, Point)>,
        /// Colour.
        color: Rgb,
    },
    /// Dots (roadmap nodes, waypoints).
    Points {
        /// Positions, metres.
        points: Vec<Point>,
        /// Colour.
        color: Rgb,
        /// Radius in pixels.
        size: u32,
        /// Legend entry.
        label: Option<String>,
    },
    /// A lidar scan: beams from `origin` to each end point.
    Scan {
        /// Sensor position.
        origin: Point,
        /// Beam end points (hit or maximum range).
        ends: Vec<Point>,
    },
    /// Extra obstacles drawn in a different colour (for example unseen ones).
    Obstacles {
        /// The obstacles.
        obstacles: Vec<Obstacle>,
        /// Fill colour.
        color: Rgb,
        /// Legend entry.
        label: Option<String>,
    },
}

/// A map with a title and layers.
#[derive(Debug, Clone)]
pub struct Scene<'a> {
    /// The map drawn underneath.
    pub world: &'a World,
    /// Caption above the panel.
    pub title: String,
    /// Start marker.
    pub start: Option<Point>,
    /// Goal marker.
    pub goal: Option<Point>,
    /// Layers, drawn in order.
    pub layers: Vec<Layer>,
    /// Draw the legend box (off for a contact sheet's small panels, which it would cover).
    pub legend: bool,
}

impl<'a> Scene<'a> {
    /// A scene of `world` with no layers, with a legend.
    pub fn new(world: &'a World, title: impl Into<String>) -> Self {
        Self { world, title: title.into(), start: None, goal: None, layers: Vec::new(), legend: true }
    }
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TTF shipped by the crate; failure would only lose text.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT);
    });
}

/// Pixel size of one panel for `world`, keeping one metre the same length on both axes and
/// the longest side between `min_px` and `max_px` pixels.
fn panel_size(world: &World, min_px: f64, max_px: f64) -> (u32, u32) {
    let (w, h) = (world.width(), world.height());
    let mut scale = PX_PER_METRE;
    let longest = w.max(h);
    if longest * scale > max_px {
        scale = max_px / longest;
    }
    if longest * scale < min_px {
        scale = min_px / longest;
    }
    // Margins for the axes and the caption.
    ((w * scale) as u32 + 70, (h * scale) as u32 + 80)
}

/// Writes one scene to `path` (`.svg` or `.png`).
pub fn render(scene: &Scene, path: &Path) -> Result<()> {
    render_panels(std::slice::from_ref(scene), path)
}

/// Writes several scenes side by side to `path` (`.svg` or `.png`).
pub fn render_panels(scenes: &[Scene], path: &Path) -> Result<()> {
    render_grid(scenes, scenes.len(), path)
}

/// Writes scenes in rows of `columns` panels to `path` (`.svg` or `.png`).
pub fn render_grid(scenes: &[Scene], columns: usize, path: &Path) -> Result<()> {
    if scenes.is_empty() {
        return Err(Error::internal("nothing to draw"));
    }
    let (pw, ph) = scenes
        .iter()
        .map(|s| panel_size(s.world, MIN_PANEL_PX, MAX_PANEL_PX))
        .fold((0, 0), |(a, b), (w, h)| (a.max(w), b.max(h)));
    write_figure(&Figure::Maps(scenes), columns, (pw, ph), path)
}

/// Writes scenes as a contact sheet: rows of `columns` small panels, each map drawn with its
/// longest side `panel_px` pixels, so dozens of runs fit one picture (`.svg` or `.png`).
pub fn render_sheet(scenes: &[Scene], columns: usize, panel_px: u32, path: &Path) -> Result<()> {
    if scenes.is_empty() {
        return Err(Error::internal("nothing to draw"));
    }
    let px = f64::from(panel_px);
    let (pw, ph) =
        scenes.iter().map(|s| panel_size(s.world, px, px)).fold((0, 0), |(a, b), (w, h)| (a.max(w), b.max(h)));
    write_figure(&Figure::Maps(scenes), columns, (pw, ph), path)
}

/// One series of a line chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend entry.
    pub label: String,
    /// Points `(x, y)`, in order of x.
    pub points: Vec<(f64, f64)>,
    /// Colour.
    pub color: Rgb,
    /// Line width in pixels.
    pub width: u32,
}

/// A line chart: axes fitted to its series.
#[derive(Debug, Clone)]
pub struct Chart {
    /// Caption.
    pub title: String,
    /// x axis name.
    pub x_label: String,
    /// y axis name.
    pub y_label: String,
    /// The lines drawn.
    pub series: Vec<Series>,
}

/// Pixel size of one chart panel.
const CHART_PX: (u32, u32) = (760, 420);

/// Writes line charts in rows of `columns` panels to `path` (`.svg` or `.png`).
pub fn render_charts(charts: &[Chart], columns: usize, path: &Path) -> Result<()> {
    if charts.is_empty() {
        return Err(Error::internal("nothing to draw"));
    }
    write_figure(&Figure::Charts(charts), columns, CHART_PX, path)
}

/// What a figure holds: map panels or chart panels.
enum Figure<'a> {
    Maps(&'a [Scene<'a>]),
    Charts(&'a [Chart]),
}

impl Figure<'_> {
    fn len(&self) -> usize {
        match self {
            Figure::Maps(s) => s.len(),
            Figure::Charts(c) => c.len(),
        }
    }
}

/// Lays out a figure of `panel`-sized panels and writes it in the format `path` names.
fn write_figure(figure: &Figure, columns: usize, panel: (u32, u32), path: &Path) -> Result<()> {
    register_font();
    let columns = columns.clamp(1, figure.len());
    let rows = figure.len().div_ceil(columns);
    let size = (panel.0 * columns as u32, panel.1 * rows as u32);
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let draw_err = |e: String| Error::internal(format!("{}: cannot draw: {e}", path.display()));
    match ext.as_deref() {
        Some("svg") => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            draw_all(&root, figure, (rows, columns)).map_err(draw_err)?;
            root.present().map_err(|e| draw_err(e.to_string()))
        }
        Some("png") => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            draw_all(&root, figure, (rows, columns)).map_err(draw_err)?;
            root.present().map_err(|e| draw_err(e.to_string()))
        }
        _ => Err(Error::Usage(format!("{}: unknown picture format: use a .svg or .png file name", path.display()))),
    }
}

fn draw_all<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    figure: &Figure,
    grid: (usize, usize),
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let panels = root.split_evenly(grid);
    match figure {
        Figure::Maps(scenes) => {
            for (area, scene) in panels.iter().zip(scenes.iter()) {
                draw_scene(area, scene).map_err(|e| e.to_string())?;
            }
        }
        Figure::Charts(charts) => {
            for (area, chart) in panels.iter().zip(charts.iter()) {
                draw_chart(area, chart).map_err(|e| e.to_string())?;
            }
        }
    }
    Ok(())
}

/// The range spanned by `values`, widened a little (and made non-empty) so lines do not sit
/// on the frame.
fn padded_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = if hi > lo { 0.04 * (hi - lo) } else { 0.5 * lo.abs().max(1.0) };
    (lo - pad)..(hi + pad)
}

/// Decimals that tick labels over `range` need: none for a span of 10 or more.
fn tick_digits(range: &std::ops::Range<f64>) -> usize {
    let span = range.end - range.start;
    if span >= 10.0 {
        0
    } else if span >= 1.0 {
        1
    } else {
        3
    }
}

fn draw_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    chart: &Chart,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let xs = padded_range(chart.series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let ys = padded_range(chart.series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    let (x_digits, y_digits) = (tick_digits(&xs), tick_digits(&ys));
    let x_fmt = move |v: &f64| format!("{v:.x_digits$}");
    let y_fmt = move |v: &f64| format!("{v:.y_digits$}");
    let mut c = ChartBuilder::on(area)
        .caption(&chart.title, (FONT, 18))
        .margin(12)
        .x_label_area_size(34)
        .y_label_area_size(56)
        .build_cartesian_2d(xs, ys)?;
    c.configure_mesh()
        .light_line_style(RGBColor(235, 235, 235))
        .label_style((FONT, 12))
        .x_desc(chart.x_label.as_str())
        .y_desc(chart.y_label.as_str())
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .draw()?;
    for s in &chart.series {
        let style = s.color.color().stroke_width(s.width);
        let drawn = c.draw_series(LineSeries::new(
            s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()),
            style,
        ))?;
        // A series without a label (the second of a pair) stays out of the legend.
        if !s.label.is_empty() {
            drawn.label(s.label.as_str()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
        }
    }
    if !chart.series.is_empty() {
        c.configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 12))
            .position(SeriesLabelPosition::LowerRight)
            .draw()?;
    }
    Ok(())
}

fn circle_points(c: [f64; 2], r: f64) -> Vec<(f64, f64)> {
    (0..CIRCLE_SEGMENTS)
        .map(|i| {
            let a = i as f64 / CIRCLE_SEGMENTS as f64 * std::f64::consts::TAU;
            (c[0] + r * a.cos(), c[1] + r * a.sin())
        })
        .collect()
}

fn obstacle_outline(o: &Obstacle) -> Vec<(f64, f64)> {
    match o {
        Obstacle::Rect { min, max } => vec![(min[0], min[1]), (max[0], min[1]), (max[0], max[1]), (min[0], max[1])],
        Obstacle::Circle { center, radius } => circle_points(*center, *radius),
        Obstacle::Polygon { points } => points.iter().map(|p| (p[0], p[1])).collect(),
    }
}

fn xy(p: &Point) -> (f64, f64) {
    (p.x, p.y)
}

fn draw_scene<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scene: &Scene,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let w = scene.world;
    let mut chart = ChartBuilder::on(area)
        .caption(&scene.title, (FONT, 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(35)
        .build_cartesian_2d(0.0..w.width(), 0.0..w.height())?;
    chart.configure_mesh().light_line_style(WHITE).label_style((FONT, 12)).x_desc("x (m)").y_desc("y (m)").draw()?;
    let fill = Rgb::OBSTACLE.color().filled();
    chart.draw_series(w.obstacles().iter().map(|o| Polygon::new(obstacle_outline(o), fill)))?;
    // The border wall.
    chart.draw_series(std::iter::once(PathElement::new(
        vec![(0.0, 0.0), (w.width(), 0.0), (w.width(), w.height()), (0.0, w.height()), (0.0, 0.0)],
        BLACK.stroke_width(2),
    )))?;
    let mut has_legend = false;
    for layer in &scene.layers {
        match layer {
            Layer::Polyline { points, color, width, label } => {
                let style = color.color().stroke_width(*width);
                let s = chart.draw_series(LineSeries::new(points.iter().map(xy), style))?;
                if let Some(l) = label {
                    has_legend = true;
                    s.label(l).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
                }
            }
            Layer::Segments { segments, color } => {
                let style = color.color().stroke_width(1);
                chart.draw_series(segments.iter().map(|(a, b)| PathElement::new(vec![xy(a), xy(b)], style)))?;
            }
            Layer::Points { points, color, size, label } => {
                let style = color.color().filled();
                let r = *size;
                let s = chart.draw_series(points.iter().map(|p| Circle::new(xy(p), r, style)))?;
                if let Some(l) = label {
                    has_legend = true;
                    s.label(l).legend(move |(x, y)| Circle::new((x + 9, y), r, style));
                }
            }
            Layer::Scan { origin, ends } => {
                let style = Rgb::LIDAR.color().stroke_width(1);
                chart.draw_series(ends.iter().map(|e| PathElement::new(vec![xy(origin), xy(e)], style)))?;
                chart.draw_series(ends.iter().map(|e| Circle::new(xy(e), 3, Rgb::LIDAR.color().filled())))?;
            }
            Layer::Obstacles { obstacles, color, label } => {
                let style = color.color().filled();
                let s = chart.draw_series(obstacles.iter().map(|o| Polygon::new(obstacle_outline(o), style)))?;
                if let Some(l) = label {
                    has_legend = true;
                    s.label(l).legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], style));
                }
            }
        }
    }
    for (p, color, name) in [(scene.start, Rgb::START, "start"), (scene.goal, Rgb::GOAL, "goal")] {
        if let Some(p) = p {
            let style = color.color().filled();
            has_legend = true;
            chart
                .draw_series(std::iter::once(Circle::new(xy(&p), 6, style)))?
                .label(name)
                .legend(move |(x, y)| Circle::new((x + 9, y), 5, style));
        }
    }
    if has_legend && scene.legend {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 12))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(())
}
