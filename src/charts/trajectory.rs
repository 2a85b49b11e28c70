//! Games side by side, as in the paper's figures.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::*;
use crate::engine::dynamics::Outcome;
use crate::engine::episode::Trajectory;

/// One panel of [`trajectories_svg`]: a method's play of a game.
#[derive(Clone, Debug)]
pub struct TrajectoryPanel<'a> {
    pub title: String,
    pub trajectory: &'a Trajectory,
    pub capture_radius: f64,
    pub target_radius: f64,
    pub outcome: Outcome,
    pub final_time: f64,
    /// The active pursuer at each recorded frame (relay laws), marked on the picture: its
    /// stretch of path drawn thick and its capture disks filled. Empty: nothing marked.
    pub active: Vec<Option<usize>>,
}

impl<'a> TrajectoryPanel<'a> {
    /// A method's recorded play of an evaluation's game, its active pursuers marked.
    pub fn of_play(
        evaluator: &crate::engine::evaluation::Evaluator,
        method: crate::engine::policy::Method,
        episode: &'a crate::engine::episode::EpisodeResult,
    ) -> Self {
        let trajectory = episode.trajectory.as_ref().expect("a recorded play");
        TrajectoryPanel {
            title: method.label().to_string(),
            trajectory,
            capture_radius: evaluator.game().capture_radius(),
            target_radius: evaluator.game().target_radius(),
            outcome: episode.outcome,
            final_time: episode.final_time,
            active: trajectory.active_pursuers(evaluator.game(), evaluator.pursuit()),
        }
    }
}

/// The data range `lo..hi` widened to `span` around its centre.
fn widened(lo: f64, hi: f64, span: f64) -> (f64, f64) {
    let mid = 0.5 * (lo + hi);
    (mid - 0.5 * span, mid + 0.5 * span)
}

/// Games side by side as in the paper's figures: pursuers red with capture disks every so often
/// and at the end, the evader green, the target black. Every panel shows the same square of
/// the plane (the one that holds all the panels' players), at equal aspect, so the plays read
/// against each other.
pub fn trajectories_svg(panels: &[TrajectoryPanel<'_>]) -> Result<String, ChartError> {
    const PANEL: (u32, u32) = (460, 480);
    let view = shared_view(panels);
    let mut svg = String::new();
    {
        let width = PANEL.0 * panels.len().max(1) as u32;
        let root = SVGBackend::with_string(&mut svg, (width, PANEL.1)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (area, panel) in areas.iter().zip(panels) {
            trajectory_panel(area, panel, PANEL, &view)?;
        }
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

/// The square of the plane every panel shows: x and y ranges of one span.
struct View {
    x: (f64, f64),
    y: (f64, f64),
    span: f64,
}

/// The least square (with a 5% margin) that holds every player and target of every panel.
fn shared_view(panels: &[TrajectoryPanel<'_>]) -> View {
    let points = panels.iter().flat_map(|panel| {
        let t = panel.trajectory;
        t.pursuers.iter().flatten().chain(&t.evader).chain(std::iter::once(&t.target))
    });
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in points {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    if !x0.is_finite() {
        return View { x: (0.0, 1.0), y: (0.0, 1.0), span: 1.0 };
    }
    let least = panels.iter().map(|p| 4.0 * p.capture_radius).fold(1e-9, f64::max);
    // Equal aspect: one data unit is as long on both axes (the plot area is square).
    let span = ((x1 - x0).max(y1 - y0) * 1.1).max(least);
    View { x: widened(x0, x1, span), y: widened(y0, y1, span), span }
}

/// The paths of the stretches of frames in which a pursuer is the active one (a stretch
/// shares its end frame with the next, so the thick line has no gaps).
fn active_stretches(panel: &TrajectoryPanel<'_>, pursuers: usize) -> Vec<Vec<(f64, f64)>> {
    let t = panel.trajectory;
    let frames = t.pursuers.len();
    let is_active = |k: usize, i: usize| panel.active.get(k).copied().flatten() == Some(i);
    let mut stretches = Vec::new();
    for i in 0..pursuers {
        let mut k = 0;
        while k < frames {
            if !is_active(k, i) {
                k += 1;
                continue;
            }
            let start = k;
            while k < frames && is_active(k, i) {
                k += 1;
            }
            let end = k.min(frames - 1);
            stretches.push((start..=end).map(|j| (t.pursuers[j][i][0], t.pursuers[j][i][1])).collect());
        }
    }
    stretches
}

fn trajectory_panel(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    panel: &TrajectoryPanel<'_>,
    size: (u32, u32),
    view: &View,
) -> Result<(), ChartError> {
    let t = panel.trajectory;
    let (span, (x0, x1), (y0, y1)) = (view.span, view.x, view.y);
    let plot_px = f64::from(size.0 - 84);
    let caption = format!("{}: {} at t = {:.2}", panel.title, panel.outcome, panel.final_time);
    let mut chart = drawn(
        ChartBuilder::on(area)
            .caption(caption, ("sans-serif", CAPTION_FONT))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(x0..x1, y0..y1),
    )?;
    drawn(
        chart
            .configure_mesh()
            .x_desc("x")
            .y_desc("y")
            .x_label_style(("sans-serif", TICK_FONT))
            .y_label_style(("sans-serif", TICK_FONT))
            .axis_desc_style(("sans-serif", AXIS_FONT))
            .light_line_style(WHITE)
            .draw(),
    )?;
    let pursuers = t.pursuers.first().map_or(0, Vec::len);
    let frames = t.pursuers.len();
    let is_active = |k: usize, i: usize| panel.active.get(k).copied().flatten() == Some(i);
    for i in 0..pursuers {
        let path = t.pursuers.iter().map(|frame| (frame[i][0], frame[i][1]));
        drawn(chart.draw_series(LineSeries::new(path, PURSUER.stroke_width(1))))?;
    }
    for stretch in active_stretches(panel, pursuers) {
        drawn(chart.draw_series(LineSeries::new(stretch, PURSUER.stroke_width(ACTIVE_STROKE))))?;
    }
    drawn(chart.draw_series(LineSeries::new(t.evader.iter().map(|p| (p[0], p[1])), EVADER.stroke_width(3))))?;
    // Disks at their true radius; one smaller than a pixel is drawn as a pixel's ring.
    let to_px = |radius: f64| (radius / span * plot_px).max(MIN_DISK_PX).round() as i32;
    let radius_px = to_px(panel.capture_radius);
    let mut disk_frames: Vec<usize> = (0..DISKS_ALONG).map(|k| k * frames / DISKS_ALONG).collect();
    disk_frames.push(frames.saturating_sub(1));
    disk_frames.dedup();
    let disks = disk_frames.iter().filter(|&&k| k < frames).flat_map(|&k| {
        t.pursuers[k].iter().enumerate().map(move |(i, p)| {
            let style = if is_active(k, i) { PURSUER.mix(0.45).filled() } else { PURSUER.stroke_width(1) };
            Circle::new((p[0], p[1]), radius_px, style)
        })
    });
    drawn(chart.draw_series(disks))?;
    if let Some(last) = t.evader.last() {
        drawn(chart.draw_series(std::iter::once(Rectangle::new(
            [(last[0] - span / 150.0, last[1] - span / 150.0), (last[0] + span / 150.0, last[1] + span / 150.0)],
            EVADER.filled(),
        ))))?;
    }
    // The target: its disk at its true radius, outlined, and a cross that finds it at any size.
    let target = (t.target[0], t.target[1]);
    drawn(chart.draw_series(std::iter::once(Circle::new(target, to_px(panel.target_radius), BLACK.stroke_width(2)))))?;
    let arm = 6.0 * span / plot_px;
    for (dx, dy) in [(arm, 0.0), (0.0, arm)] {
        let arm = PathElement::new(
            vec![(target.0 - dx, target.1 - dy), (target.0 + dx, target.1 + dy)],
            BLACK.stroke_width(2),
        );
        drawn(chart.draw_series(std::iter::once(arm)))?;
    }
    Ok(())
}
