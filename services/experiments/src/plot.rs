//! The paper's figures, drawn with plotters as PNG and SVG from a plain [`PlotData`].
//!
//! [`PlotData`] holds only numbers in seconds and metres (no core types), so it can be
//! filled from an in-process traced run ([`PlotData::from_trace`]) or from a recorded trace
//! of the five-process system. Text is drawn with DejaVu Sans embedded in this crate
//! (`assets/DejaVuSans.ttf`, Bitstream Vera licence beside it), so no system font or font
//! library is needed.
//!
//! Figures (file stems `<stem>-<name>`):
//! - `path`: the robot's path against the reference, start, target and update points
//!   (the paper's Fig. 3, 5 and 9 top);
//! - `lyapunov`: V(t) under the run's rule with its update instants, and under continuous
//!   updating when a baseline is given (Fig. 4, 6);
//! - `xy`: x(t) and y(t) of robot and reference (Fig. 9 bottom);
//! - `velocities`: commanded, reference and measured v and w (Fig. 10);
//! - `distance`: d(t) with the inter-update times (Fig. 11).
//!
//! Why this file is long: every figure of the paper and of the experiments, drawn by one set of
//! plotting helpers (axes, legends, fonts) that they share.

use anyhow::{anyhow, Context};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;
use stc_core::kinematics::wrap_angle;
use stc_core::time::to_seconds;
use stc_core::{RunReport, RunSpec, RunTrace};
use std::path::{Path, PathBuf};
use std::sync::Once;

/// DejaVu Sans, embedded so that plotting works without any system font.
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// The font family name the figures use.
const FAMILY: &str = "sans-serif";

fn ensure_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded file is a valid TrueType font; a failure here would show as missing
        // text, and is caught by the crate's tests.
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

/// One ground-truth sample for the figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlotSample {
    /// Run time (s).
    pub t_s: f64,
    /// Robot position (m).
    pub x: f64,
    /// Robot position (m).
    pub y: f64,
    /// Robot heading (rad).
    pub theta: f64,
    /// Active reference position (m): the path's start while approaching.
    pub ref_x: f64,
    /// Active reference position (m).
    pub ref_y: f64,
    /// Commanded (held) linear velocity (m/s).
    pub v_cmd: f64,
    /// Commanded (held) angular velocity (rad/s).
    pub w_cmd: f64,
    /// Reference linear velocity (m/s); 0 while approaching.
    pub v_ref: f64,
    /// Reference angular velocity (rad/s).
    pub w_ref: f64,
    /// Measured linear velocity (m/s), e.g. odometry; `None` to derive it from the poses.
    pub v_meas: Option<f64>,
    /// Measured angular velocity (rad/s); `None` to derive it from the poses.
    pub w_meas: Option<f64>,
    /// Distance to the active reference (m).
    pub distance: f64,
    /// V of the active phase, if known.
    pub lyapunov: Option<f64>,
}

/// One control update for the figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlotUpdate {
    /// Update instant (s).
    pub t_s: f64,
    /// Measured robot position at the update (m).
    pub x: f64,
    /// Measured robot position at the update (m).
    pub y: f64,
    /// V at the update.
    pub lyapunov: f64,
    /// Time until the next update (s).
    pub inter_update_s: f64,
}

/// Everything the figures draw, in plain numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct PlotData {
    /// Scenario name, for titles.
    pub scenario: String,
    /// Rule label, for titles and legends.
    pub trigger: String,
    /// Horizon (s).
    pub duration_s: f64,
    /// The whole reference path (m), from its start to its end; one point for a fixed target.
    pub reference_path: Vec<(f64, f64)>,
    /// The robot's start (m).
    pub start: (f64, f64),
    /// The path's start / the target point (m).
    pub target: (f64, f64),
    /// The path's end (m), when it differs from its start.
    pub destination: Option<(f64, f64)>,
    /// Ground truth on a regular grid, in time order.
    pub samples: Vec<PlotSample>,
    /// Every update, in time order.
    pub updates: Vec<PlotUpdate>,
    /// The switch to tracking (s), if any.
    pub switch_time_s: Option<f64>,
    /// The Lyapunov rule's level V0, drawn on the V figure when the run used it.
    pub v0: Option<f64>,
}

/// Size and formats of the figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FigureOptions {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Write PNG files.
    pub png: bool,
    /// Write SVG files.
    pub svg: bool,
}

impl Default for FigureOptions {
    fn default() -> Self {
        Self {
            width: 1024,
            height: 768,
            png: true,
            svg: true,
        }
    }
}

/// The figures [`write_figures`] draws, by file-stem suffix.
pub const FIGURES: [&str; 5] = ["path", "lyapunov", "xy", "velocities", "distance"];

impl PlotData {
    /// The figure data of an in-process traced run (see [`stc_core::simulate_traced`]).
    pub fn from_trace(spec: &RunSpec, report: &RunReport, trace: &RunTrace) -> Self {
        let plan = &spec.plan;
        let step = stc_core::time::NANOS_PER_SECOND / 20;
        let mut reference_path = Vec::new();
        let mut t = 0;
        while t < plan.duration() {
            let p = plan.state_at(t).pose;
            reference_path.push((p.x, p.y));
            t += step;
        }
        let end = plan.end();
        reference_path.push((end.x, end.y));
        let start = plan.start();
        let destination = ((end.x - start.x).hypot(end.y - start.y) > 1e-9).then_some((end.x, end.y));
        let samples = trace
            .samples
            .iter()
            .map(|s| PlotSample {
                t_s: to_seconds(s.t),
                x: s.pose.x,
                y: s.pose.y,
                theta: s.pose.theta,
                ref_x: s.reference.pose.x,
                ref_y: s.reference.pose.y,
                v_cmd: s.u.v,
                w_cmd: s.u.w,
                v_ref: s.reference.velocity.v,
                w_ref: s.reference.velocity.w,
                v_meas: None,
                w_meas: None,
                distance: s.distance,
                lyapunov: Some(s.lyapunov),
            })
            .collect();
        let updates = trace
            .updates
            .iter()
            .map(|u| PlotUpdate {
                t_s: to_seconds(u.record.t),
                x: u.measured.x,
                y: u.measured.y,
                lyapunov: u.record.lyapunov,
                inter_update_s: to_seconds(u.record.next - u.record.t),
            })
            .collect();
        let v0 = spec.trigger.rule.v0();
        Self {
            scenario: spec.name.clone(),
            trigger: report.trigger.clone(),
            duration_s: report.duration_s,
            reference_path,
            start: (spec.start.x, spec.start.y),
            target: (start.x, start.y),
            destination,
            samples,
            updates,
            switch_time_s: report.switch_time_s,
            v0,
        }
    }

    /// Measured velocities: the samples' own, or finite differences of the sampled poses
    /// (what odometry would report), one per sample.
    pub fn measured_velocities(&self) -> Vec<(f64, f64, f64)> {
        let n = self.samples.len();
        (0..n)
            .map(|i| {
                let s = &self.samples[i];
                if let (Some(v), Some(w)) = (s.v_meas, s.w_meas) {
                    return (s.t_s, v, w);
                }
                if n < 2 {
                    return (s.t_s, s.v_cmd, s.w_cmd);
                }
                let (a, b) = if i + 1 < n {
                    (&self.samples[i], &self.samples[i + 1])
                } else {
                    (&self.samples[i - 1], &self.samples[i])
                };
                let dt = b.t_s - a.t_s;
                if dt <= 0.0 {
                    return (s.t_s, s.v_cmd, s.w_cmd);
                }
                let mid = a.theta + 0.5 * wrap_angle(b.theta - a.theta);
                let v = ((b.x - a.x) * mid.cos() + (b.y - a.y) * mid.sin()) / dt;
                let w = wrap_angle(b.theta - a.theta) / dt;
                (s.t_s, v, w)
            })
            .collect()
    }
}

/// At most `max` evenly spread items of `items` (first and last kept).
pub fn thin<T: Copy>(items: &[T], max: usize) -> Vec<T> {
    if items.len() <= max || max < 2 {
        return items.to_vec();
    }
    let step = (items.len() - 1) as f64 / (max - 1) as f64;
    (0..max)
        .map(|i| items[((i as f64 * step).round() as usize).min(items.len() - 1)])
        .collect()
}

/// Points per line series: plenty for 1024 px, small enough for SVG files.
const LINE_POINTS: usize = 3000;
/// Above this many updates, update markers are drawn thinned.
const MAX_MARKERS: usize = 400;

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e}")
}

/// Tick labels with as many decimals as the axis' span needs, and no "-0".
fn tick_formatter(lo: f64, hi: f64) -> impl Fn(&f64) -> String {
    let step = ((hi - lo).abs() / 10.0).max(1e-12);
    let decimals = (-step.log10().floor()).clamp(0.0, 6.0) as usize;
    move |v: &f64| {
        let s = format!("{v:.decimals$}");
        if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
            "0".to_string()
        } else {
            s
        }
    }
}

fn font(size: u32) -> TextStyle<'static> {
    (FAMILY, size).into_font().into()
}

/// A range `[lo, hi]` widened by `pad` of its span (or by 1 if empty).
fn padded(lo: f64, hi: f64, pad: f64) -> (f64, f64) {
    let span = hi - lo;
    if !(span.is_finite()) || span <= 1e-12 {
        let c = if lo.is_finite() { lo } else { 0.0 };
        let half = (c.abs() * 0.1).max(1.0);
        return (c - half, c + half);
    }
    (lo - pad * span, hi + pad * span)
}

fn bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

fn title(data: &PlotData, what: &str) -> String {
    format!("{what} - {} - {}", data.scenario, data.trigger)
}

const ROBOT: RGBColor = RGBColor(31, 90, 200);
const REFERENCE: RGBColor = RGBColor(215, 40, 40);
const UPDATES: RGBColor = RGBColor(20, 150, 60);
const ORANGE: RGBColor = RGBColor(240, 140, 0);

/// The corner of the plot whose quarter-sized box holds the fewest of `points`: where the
/// legend hides the least data.
fn quiet_corner(points: &[(f64, f64)], x: (f64, f64), y: (f64, f64), log_y: bool) -> SeriesLabelPosition {
    let ty = |v: f64| if log_y { v.max(1e-300).log10() } else { v };
    let (y0, y1) = (ty(y.0), ty(y.1));
    let count = |right: bool, top: bool| {
        points
            .iter()
            .filter(|p| {
                let fx = (p.0 - x.0) / (x.1 - x.0);
                let fy = (ty(p.1) - y0) / (y1 - y0);
                let inx = if right { fx >= 0.55 } else { fx <= 0.45 };
                let iny = if top { fy >= 0.6 } else { fy <= 0.4 };
                inx && iny
            })
            .count()
    };
    let corners = [
        (SeriesLabelPosition::UpperRight, count(true, true)),
        (SeriesLabelPosition::UpperLeft, count(false, true)),
        (SeriesLabelPosition::LowerRight, count(true, false)),
        (SeriesLabelPosition::LowerLeft, count(false, false)),
    ];
    let best = corners.iter().map(|c| c.1).min().unwrap_or(0);
    corners
        .into_iter()
        .find(|c| c.1 == best)
        .map(|c| c.0)
        .unwrap_or(SeriesLabelPosition::UpperRight)
}

fn legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font(font(17))
        .draw()
        .map_err(err)
}

/// Draws the path figure (Fig. 3, 5, 9 top) on `root`.
pub fn draw_path<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, data: &PlotData) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let mut xs: Vec<f64> = data.samples.iter().map(|s| s.x).collect();
    let mut ys: Vec<f64> = data.samples.iter().map(|s| s.y).collect();
    xs.extend(data.reference_path.iter().map(|p| p.0));
    ys.extend(data.reference_path.iter().map(|p| p.1));
    xs.extend([data.start.0, data.target.0]);
    ys.extend([data.start.1, data.target.1]);
    let (x0, x1) = bounds(xs.into_iter());
    let (y0, y1) = bounds(ys.into_iter());
    // Equal scales on both axes: widen the narrower range to the plot area's aspect.
    let (w, h) = root.dim_in_pixel();
    let aspect = (w as f64 - 110.0) / (h as f64 - 120.0);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let (mut sx, mut sy) = ((x1 - x0).max(1e-3) * 1.1, (y1 - y0).max(1e-3) * 1.1);
    if sx / sy > aspect {
        sy = sx / aspect;
    } else {
        sx = sy * aspect;
    }
    let mut chart = ChartBuilder::on(root)
        .caption(title(data, "Path"), font(26))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d((cx - sx / 2.0)..(cx + sx / 2.0), (cy - sy / 2.0)..(cy + sy / 2.0))
        .map_err(err)?;
    let fx = tick_formatter(cx - sx / 2.0, cx + sx / 2.0);
    let fy = tick_formatter(cy - sy / 2.0, cy + sy / 2.0);
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .x_label_formatter(&fx)
        .y_label_formatter(&fy)
        .label_style(font(16))
        .axis_desc_style(font(20))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    if data.reference_path.len() > 1 {
        chart
            .draw_series(LineSeries::new(
                thin(&data.reference_path, LINE_POINTS),
                REFERENCE.mix(0.55).stroke_width(5),
            ))
            .map_err(err)?
            .label("reference path")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], REFERENCE.mix(0.55).stroke_width(5))
            });
    }
    let path: Vec<(f64, f64)> = data.samples.iter().map(|s| (s.x, s.y)).collect();
    chart
        .draw_series(LineSeries::new(thin(&path, LINE_POINTS), ROBOT.stroke_width(2)))
        .map_err(err)?
        .label("robot")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], ROBOT.stroke_width(2)));
    let marks: Vec<(f64, f64)> = data.updates.iter().map(|u| (u.x, u.y)).collect();
    let thinned = marks.len() > MAX_MARKERS;
    let label = if thinned {
        format!("updates ({}, {MAX_MARKERS} shown)", marks.len())
    } else {
        format!("updates ({})", marks.len())
    };
    chart
        .draw_series(
            thin(&marks, MAX_MARKERS)
                .into_iter()
                .map(|p| Circle::new(p, 5, UPDATES.filled())),
        )
        .map_err(err)?
        .label(label)
        .legend(|(x, y)| Circle::new((x + 12, y), 5, UPDATES.filled()));
    let start_label = "start O";
    chart
        .draw_series(std::iter::once(TriangleMarker::new(
            data.start,
            9,
            BLACK.filled(),
        )))
        .map_err(err)?
        .label(start_label)
        .legend(|(x, y)| TriangleMarker::new((x + 12, y), 7, BLACK.filled()));
    let target_label = match (data.reference_path.len() > 1, data.destination.is_some()) {
        (false, _) => "target D",
        (true, true) => "path start O_T",
        (true, false) => "path start O_T = end D",
    };
    chart
        .draw_series(std::iter::once(Cross::new(data.target, 9, BLACK.stroke_width(3))))
        .map_err(err)?
        .label(target_label)
        .legend(|(x, y)| Cross::new((x + 12, y), 6, BLACK.stroke_width(3)));
    if let Some(d) = data.destination {
        chart
            .draw_series(std::iter::once(Circle::new(d, 8, ORANGE.stroke_width(3))))
            .map_err(err)?
            .label("path end D")
            .legend(|(x, y)| Circle::new((x + 12, y), 6, ORANGE.stroke_width(3)));
    }
    let mut all = path.clone();
    all.extend(&data.reference_path);
    all.extend([data.start, data.target]);
    let corner = quiet_corner(
        &all,
        (cx - sx / 2.0, cx + sx / 2.0),
        (cy - sy / 2.0, cy + sy / 2.0),
        false,
    );
    legend(&mut chart, corner)?;
    Ok(())
}

/// Draws the Lyapunov figure (Fig. 4, 6): V(t) of `data` with its update instants, and of
/// `baseline` (continuous updating) if given. Log scale.
pub fn draw_lyapunov<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &PlotData,
    baseline: Option<&PlotData>,
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let series = |d: &PlotData| -> Vec<(f64, f64)> {
        d.samples
            .iter()
            .filter_map(|s| s.lyapunov.map(|v| (s.t_s, v)))
            .collect()
    };
    let ours = series(data);
    let base = baseline.map(series).unwrap_or_default();
    let (lo, hi) = bounds(
        ours.iter()
            .chain(&base)
            .map(|p| p.1)
            .chain(data.updates.iter().map(|u| u.lyapunov))
            .chain(data.v0),
    );
    let floor = (hi * 1e-9).max(1e-12);
    let lo = lo.max(floor);
    let (lo, hi) = if hi > lo {
        (lo / 2.0, hi * 2.0)
    } else {
        (lo / 10.0, lo * 10.0)
    };
    let clamp = |v: f64| v.max(lo);
    let mut chart = ChartBuilder::on(root)
        .caption(title(data, "Lyapunov function"), font(26))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..data.duration_s, (lo..hi).log_scale())
        .map_err(err)?;
    let ft = tick_formatter(0.0, data.duration_s);
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("V (log scale)")
        .x_label_formatter(&ft)
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(font(16))
        .axis_desc_style(font(20))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    if let Some(b) = baseline {
        chart
            .draw_series(LineSeries::new(
                thin(&base, LINE_POINTS).into_iter().map(|(t, v)| (t, clamp(v))),
                ROBOT.stroke_width(2),
            ))
            .map_err(err)?
            .label(format!("V, {} ({} updates)", b.trigger, b.updates.len()))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], ROBOT.stroke_width(2)));
    }
    chart
        .draw_series(LineSeries::new(
            thin(&ours, LINE_POINTS).into_iter().map(|(t, v)| (t, clamp(v))),
            REFERENCE.stroke_width(2),
        ))
        .map_err(err)?
        .label(format!("V, {}", data.trigger))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], REFERENCE.stroke_width(2)));
    let marks: Vec<(f64, f64)> = data.updates.iter().map(|u| (u.t_s, clamp(u.lyapunov))).collect();
    chart
        .draw_series(
            thin(&marks, MAX_MARKERS)
                .into_iter()
                .map(|p| Circle::new(p, 5, UPDATES.filled())),
        )
        .map_err(err)?
        .label(format!("update instants ({})", data.updates.len()))
        .legend(|(x, y)| Circle::new((x + 12, y), 5, UPDATES.filled()));
    if let Some(v0) = data.v0 {
        chart
            .draw_series(LineSeries::new(
                [(0.0, v0), (data.duration_s, v0)],
                BLACK.mix(0.6).stroke_width(1),
            ))
            .map_err(err)?
            .label(format!("V0 = {v0}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.mix(0.6)));
    }
    if let Some(ts) = data.switch_time_s {
        chart
            .draw_series(LineSeries::new([(ts, lo), (ts, hi)], ORANGE.stroke_width(2)))
            .map_err(err)?
            .label(format!("switch to tracking ({ts:.2} s)"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], ORANGE.stroke_width(2)));
    }
    let mut all = thin(&ours, 500);
    all.extend(thin(&base, 500));
    let corner = quiet_corner(&all, (0.0, data.duration_s), (lo, hi), true);
    legend(&mut chart, corner)?;
    Ok(())
}

/// Draws x(t) and y(t) of robot and reference (Fig. 9 bottom).
pub fn draw_xy<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, data: &PlotData) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let (y0, y1) = bounds(data.samples.iter().flat_map(|s| [s.x, s.y, s.ref_x, s.ref_y]));
    let (y0, y1) = padded(y0, y1, 0.05);
    let mut chart = ChartBuilder::on(root)
        .caption(title(data, "Position over time"), font(26))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..data.duration_s, y0..y1)
        .map_err(err)?;
    let ft = tick_formatter(0.0, data.duration_s);
    let fy = tick_formatter(y0, y1);
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("position (m)")
        .x_label_formatter(&ft)
        .y_label_formatter(&fy)
        .label_style(font(16))
        .axis_desc_style(font(20))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    type Pick = fn(&PlotSample) -> f64;
    // References first, wide and light, so that the robot's lines stay visible on top.
    let lines: [(&str, Pick, ShapeStyle); 4] = [
        ("x reference", |s| s.ref_x, REFERENCE.mix(0.45).stroke_width(6)),
        ("y reference", |s| s.ref_y, ORANGE.mix(0.45).stroke_width(6)),
        ("x robot", |s| s.x, ROBOT.stroke_width(2)),
        ("y robot", |s| s.y, UPDATES.stroke_width(2)),
    ];
    let mut all = Vec::new();
    for (name, pick, style) in lines {
        let pts: Vec<(f64, f64)> = data.samples.iter().map(|s| (s.t_s, pick(s))).collect();
        all.extend(thin(&pts, 300));
        chart
            .draw_series(LineSeries::new(thin(&pts, LINE_POINTS), style))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
    }
    if let Some(ts) = data.switch_time_s {
        chart
            .draw_series(LineSeries::new(
                [(ts, y0), (ts, y1)],
                BLACK.mix(0.5).stroke_width(1),
            ))
            .map_err(err)?
            .label(format!("switch ({ts:.2} s)"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.mix(0.5)));
    }
    let corner = quiet_corner(&all, (0.0, data.duration_s), (y0, y1), false);
    legend(&mut chart, corner)?;
    Ok(())
}

/// A labelled line: legend text, points, style.
type Series = (String, Vec<(f64, f64)>, ShapeStyle);

/// Draws commanded, reference and measured v (top) and w (bottom) (Fig. 10).
pub fn draw_velocities<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &PlotData,
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(&title(data, "Velocities"), font(26)).map_err(err)?;
    let panels = root.split_evenly((2, 1));
    let measured = data.measured_velocities();
    for (k, panel) in panels.iter().enumerate() {
        let (name, unit) = if k == 0 { ("v", "m/s") } else { ("w", "rad/s") };
        let cmd: Vec<(f64, f64)> = data
            .samples
            .iter()
            .map(|s| (s.t_s, if k == 0 { s.v_cmd } else { s.w_cmd }))
            .collect();
        let reference: Vec<(f64, f64)> = data
            .samples
            .iter()
            .map(|s| (s.t_s, if k == 0 { s.v_ref } else { s.w_ref }))
            .collect();
        let meas: Vec<(f64, f64)> = measured
            .iter()
            .map(|m| (m.0, if k == 0 { m.1 } else { m.2 }))
            .collect();
        let (lo, hi) = bounds(cmd.iter().chain(&reference).chain(&meas).map(|p| p.1));
        let (lo, hi) = padded(lo, hi, 0.08);
        let mut chart = ChartBuilder::on(panel)
            .margin(10)
            .x_label_area_size(45)
            .y_label_area_size(75)
            .build_cartesian_2d(0.0..data.duration_s, lo..hi)
            .map_err(err)?;
        let ft = tick_formatter(0.0, data.duration_s);
        let fy = tick_formatter(lo, hi);
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(format!("{name} ({unit})"))
            .x_label_formatter(&ft)
            .y_label_formatter(&fy)
            .label_style(font(15))
            .axis_desc_style(font(19))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(err)?;
        let series: [Series; 3] = [
            (
                format!("{name} reference"),
                reference,
                REFERENCE.mix(0.45).stroke_width(6),
            ),
            (format!("{name} commanded"), cmd, ROBOT.stroke_width(2)),
            (
                format!("{name} measured (pose differences)"),
                meas,
                UPDATES.stroke_width(2),
            ),
        ];
        let mut all = Vec::new();
        for (i, (label, pts, style)) in series.into_iter().enumerate() {
            all.extend(thin(&pts, 300));
            if i < 2 {
                chart
                    .draw_series(LineSeries::new(thin(&pts, LINE_POINTS), style))
                    .map_err(err)?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            } else {
                // Dashed, so that the commanded line stays visible where they coincide.
                chart
                    .draw_series(DashedLineSeries::new(thin(&pts, LINE_POINTS), 7, 7, style))
                    .map_err(err)?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 8, y), (x + 16, y), (x + 24, y)], style)
                    });
            }
        }
        let corner = quiet_corner(&all, (0.0, data.duration_s), (lo, hi), false);
        legend(&mut chart, corner)?;
    }
    Ok(())
}

/// Draws d(t) with the inter-update times on a second axis (Fig. 11).
pub fn draw_distance<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    data: &PlotData,
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let d: Vec<(f64, f64)> = data.samples.iter().map(|s| (s.t_s, s.distance)).collect();
    let (_, dmax) = bounds(d.iter().map(|p| p.1));
    let dmax = if dmax.is_finite() && dmax > 0.0 {
        dmax * 1.08
    } else {
        1.0
    };
    let (_, imax) = bounds(data.updates.iter().map(|u| u.inter_update_s));
    let imax = if imax.is_finite() && imax > 0.0 {
        imax * 1.15
    } else {
        1.0
    };
    let mut chart = ChartBuilder::on(root)
        .caption(title(data, "Distance error and inter-update times"), font(26))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .right_y_label_area_size(80)
        .build_cartesian_2d(0.0..data.duration_s, 0.0..dmax)
        .map_err(err)?
        .set_secondary_coord(0.0..data.duration_s, 0.0..imax);
    let ft = tick_formatter(0.0, data.duration_s);
    let fd = tick_formatter(0.0, dmax);
    let fi = tick_formatter(0.0, imax);
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("d (m)")
        .x_label_formatter(&ft)
        .y_label_formatter(&fd)
        .label_style(font(16))
        .axis_desc_style(font(20))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(err)?;
    chart
        .configure_secondary_axes()
        .y_desc("inter-update time (s)")
        .y_label_formatter(&fi)
        .label_style(font(16))
        .axis_desc_style(font(20))
        .draw()
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(thin(&d, LINE_POINTS), ROBOT.stroke_width(2)))
        .map_err(err)?
        .label("distance d(t)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], ROBOT.stroke_width(2)));
    let stems: Vec<(f64, f64)> = data.updates.iter().map(|u| (u.t_s, u.inter_update_s)).collect();
    let stems = thin(&stems, MAX_MARKERS);
    chart
        .draw_secondary_series(
            stems
                .iter()
                .map(|&(t, dt)| PathElement::new(vec![(t, 0.0), (t, dt)], UPDATES.stroke_width(2))),
        )
        .map_err(err)?
        .label(format!(
            "time to the next update (or the end), at each update ({})",
            data.updates.len()
        ))
        .legend(|(x, y)| PathElement::new(vec![(x + 12, y - 8), (x + 12, y + 8)], UPDATES.stroke_width(2)));
    chart
        .draw_secondary_series(stems.iter().map(|&p| Circle::new(p, 4, UPDATES.filled())))
        .map_err(err)?;
    if let Some(ts) = data.switch_time_s {
        chart
            .draw_series(LineSeries::new([(ts, 0.0), (ts, dmax)], ORANGE.stroke_width(2)))
            .map_err(err)?
            .label(format!("switch to tracking ({ts:.2} s)"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], ORANGE.stroke_width(2)));
    }
    // Stems in primary units, for the legend's placement.
    let mut all = thin(&d, 500);
    all.extend(stems.iter().map(|&(t, dt)| (t, dt / imax * dmax)));
    let corner = quiet_corner(&all, (0.0, data.duration_s), (0.0, dmax), false);
    legend(&mut chart, corner)?;
    Ok(())
}

fn draw_one<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    name: &str,
    data: &PlotData,
    baseline: Option<&PlotData>,
) -> anyhow::Result<()> {
    match name {
        "path" => draw_path(root, data),
        "lyapunov" => draw_lyapunov(root, data, baseline),
        "xy" => draw_xy(root, data),
        "velocities" => draw_velocities(root, data),
        "distance" => draw_distance(root, data),
        other => Err(anyhow!("unknown figure `{other}`")),
    }
}

/// Writes every figure of [`FIGURES`] for `data` into `dir` as `<stem>-<figure>.png` and/or
/// `.svg`, and returns the files written. `baseline` (continuous updating) is drawn on the
/// Lyapunov figure.
pub fn write_figures(
    dir: &Path,
    stem: &str,
    data: &PlotData,
    baseline: Option<&PlotData>,
    opts: &FigureOptions,
) -> anyhow::Result<Vec<PathBuf>> {
    ensure_font();
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut written = Vec::new();
    for name in FIGURES {
        if opts.png {
            let path = dir.join(format!("{stem}-{name}.png"));
            {
                let root = BitMapBackend::new(&path, (opts.width, opts.height)).into_drawing_area();
                draw_one(&root, name, data, baseline)?;
                root.present()
                    .map_err(err)
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            written.push(path);
        }
        if opts.svg {
            let path = dir.join(format!("{stem}-{name}.svg"));
            {
                let root = SVGBackend::new(&path, (opts.width, opts.height)).into_drawing_area();
                draw_one(&root, name, data, baseline)?;
                root.present()
                    .map_err(err)
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            written.push(path);
        }
    }
    Ok(written)
}

/// A grouped bar chart as PNG: for each category (x axis) one bar per series, the value a
/// share in percent (0–100). Used for the channel table's ablation (the share of runs that
/// lost the path with each realism term off).
pub fn write_bar_chart(
    path: &Path,
    title: &str,
    categories: &[String],
    series: &[(String, Vec<f64>)],
    (width, height): (u32, u32),
) -> anyhow::Result<()> {
    ensure_font();
    if series.iter().any(|(_, v)| v.len() != categories.len()) {
        return Err(anyhow!("every series needs one value per category"));
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let colours = [
        RGBColor(200, 60, 40),
        RGBColor(90, 90, 90),
        RGBColor(31, 90, 200),
        RGBColor(40, 150, 70),
        RGBColor(150, 80, 170),
    ];
    let top = series
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .filter(|v| v.is_finite())
        .fold(10.0f64, f64::max)
        * 1.15;
    {
        let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let n = categories.len();
        let mut chart = ChartBuilder::on(&root)
            .caption(title, font(24))
            .margin(15)
            .x_label_area_size(60)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..n as f64, 0.0..top)
            .map_err(err)?;
        let names = categories.to_vec();
        let label = move |x: &f64| {
            let i = x.floor();
            if (x - i - 0.5).abs() < 1e-9 && i >= 0.0 {
                names.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .x_labels(2 * n + 1)
            .x_label_formatter(&label)
            .y_desc("runs that lost the path (%)")
            .label_style(font(15))
            .axis_desc_style(font(18))
            .disable_x_mesh()
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(err)?;
        let k = series.len().max(1) as f64;
        let bar = 0.8 / k;
        for (j, (name, values)) in series.iter().enumerate() {
            let colour = colours[j % colours.len()];
            let x0 = |i: usize| i as f64 + 0.1 + j as f64 * bar;
            chart
                .draw_series(values.iter().enumerate().map(|(i, v)| {
                    Rectangle::new([(x0(i), 0.0), (x0(i) + bar * 0.9, v.max(0.0))], colour.filled())
                }))
                .map_err(err)?
                .label(name.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], colour.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font(font(15))
            .draw()
            .map_err(err)?;
        root.present()
            .map_err(err)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// A file-name-friendly form of a rule label or trigger argument, e.g. `lyapunov`,
/// `periodic-0.1`, `error-0.25`.
pub fn slug(text: &str) -> String {
    let mut s: String = text
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' {
                c
            } else {
                '-'
            }
        })
        .collect();
    while s.contains("--") {
        s = s.replace("--", "-");
    }
    s.trim_matches('-').to_string()
}

/// The file-name form of a rule: `continuous`, `periodic-0.1`, `error-0.25`, `lyapunov`
/// (with the paper's V0 = 0.01), `lyapunov-<V0>`, `decay-<σ>-<V0>`, `iss-<σ>-<γ>-<V0>` or `level-<ρ>-<V0>`.
pub fn rule_slug(rule: &stc_core::Rule) -> String {
    match *rule {
        stc_core::Rule::Continuous => "continuous".into(),
        stc_core::Rule::Periodic { period } => format!("periodic-{}", to_seconds(period)),
        stc_core::Rule::MeasurementError { threshold } => format!("error-{threshold}"),
        stc_core::Rule::Lyapunov { v0: 0.01 } => "lyapunov".into(),
        stc_core::Rule::Lyapunov { v0 } => format!("lyapunov-{v0}"),
        stc_core::Rule::Decay { sigma, v0 } => format!("decay-{sigma}-{v0}"),
        stc_core::Rule::Iss { sigma, gamma, v0 } => format!("iss-{sigma}-{gamma}-{v0}"),
        stc_core::Rule::Level { rho, v0 } => format!("level-{rho}-{v0}"),
    }
}

/// Simulates `spec` in process with its trace and returns the figure data.
pub fn traced_plot_data(spec: &RunSpec) -> anyhow::Result<PlotData> {
    let (report, trace) = stc_core::simulate_traced(spec)?;
    Ok(PlotData::from_trace(spec, &report, &trace))
}

/// Colours of the lines of a figure with one line per series, in order.
pub const SERIES: [RGBColor; 8] = [
    RGBColor(31, 90, 200),
    RGBColor(215, 40, 40),
    RGBColor(20, 150, 60),
    RGBColor(240, 140, 0),
    RGBColor(140, 60, 180),
    RGBColor(90, 90, 90),
    RGBColor(0, 160, 170),
    RGBColor(180, 120, 40),
];

/// One named line of [`draw_lines`].
#[derive(Clone, Debug, PartialEq)]
pub struct LineData {
    /// The legend's label.
    pub label: String,
    /// The points (x, y); non-positive or non-finite ones are left out (log axes).
    pub points: Vec<(f64, f64)>,
}

/// Draws lines with markers on log-log axes, one per series (e.g. a quantity against the
/// fleet size, one line per rule).
pub fn draw_lines<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    caption: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[LineData],
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let clean: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| {
            s.points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite() && *x > 0.0 && *y > 0.0)
                .collect()
        })
        .collect();
    let (x0, x1) = bounds(clean.iter().flatten().map(|p| p.0));
    let (y0, y1) = bounds(clean.iter().flatten().map(|p| p.1));
    let (x0, x1) = if x0.is_finite() {
        (x0 / 1.3, x1 * 1.3)
    } else {
        (1.0, 10.0)
    };
    let (y0, y1) = if y0.is_finite() {
        (y0 / 2.0, y1 * 2.0)
    } else {
        (1e-3, 1.0)
    };
    let mut chart = ChartBuilder::on(root)
        .caption(caption, font(26))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
        .map_err(err)?;
    let fmt = |v: &f64| {
        if *v >= 1.0 {
            format!("{v:.0}")
        } else {
            format!("{v:.1e}")
        }
    };
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&fmt)
        .y_label_formatter(&fmt)
        .label_style(font(16))
        .axis_desc_style(font(20))
        .draw()
        .map_err(err)?;
    for (i, (s, pts)) in series.iter().zip(&clean).enumerate() {
        let colour = SERIES[i % SERIES.len()];
        let style = colour.stroke_width(2);
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), style))
            .map_err(err)?
            .label(s.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, colour.filled())))
            .map_err(err)?;
    }
    let all: Vec<(f64, f64)> = clean
        .iter()
        .flatten()
        .map(|&(x, y)| (x.log10(), y.log10()))
        .collect();
    let corner = quiet_corner(&all, (x0.log10(), x1.log10()), (y0.log10(), y1.log10()), false);
    legend(&mut chart, corner)?;
    Ok(())
}

/// Writes [`draw_lines`] as a PNG file.
pub fn write_lines_png(
    path: &Path,
    size: (u32, u32),
    caption: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[LineData],
) -> anyhow::Result<()> {
    ensure_font();
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let root = BitMapBackend::new(path, size).into_drawing_area();
    draw_lines(&root, caption, x_desc, y_desc, series)?;
    root.present()
        .map_err(err)
        .with_context(|| format!("cannot write {}", path.display()))
}
