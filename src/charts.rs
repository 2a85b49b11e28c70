//! Pictures as pure functions from data to SVG text (plotters' SVG backend; the viewer draws
//! the text, so no font is needed). The server's SVG endpoints and the command line's `--svg`
//! flags draw the same pictures from the same functions.
//!
//! Colours hold in greyscale: pursuers are a dark red, the evader a light green drawn thicker,
//! the target black; outcome bars are dark, mid and light.

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::bench::DecisionTiming;
use crate::engine::dynamics::Outcome;
use crate::engine::episode::Trajectory;
use crate::engine::stats::MethodStats;

/// A picture could not be drawn (plotters' error, as text).
#[derive(Debug, thiserror::Error)]
#[error("cannot draw the picture: {0}")]
pub struct ChartError(String);

fn drawn<T, E: std::fmt::Debug>(result: Result<T, E>) -> Result<T, ChartError> {
    result.map_err(|e| ChartError(format!("{e:?}")))
}

const PURSUER: RGBColor = RGBColor(178, 24, 43);
const EVADER: RGBColor = RGBColor(77, 175, 74);
/// Fill of the captured, reached and timeout bars: dark, mid and light in greyscale too.
pub const OUTCOME_FILLS: [RGBColor; 3] = [RGBColor(178, 24, 43), RGBColor(90, 174, 97), RGBColor(200, 200, 200)];
/// Stroke width of the active pursuer's stretch of path (others are drawn 1 wide).
const ACTIVE_STROKE: u32 = 3;

/// Capture disks drawn along a trajectory (and one at the end).
const DISKS_ALONG: usize = 8;
/// Smallest radius a capture disk is drawn with, in pixels: the paper's disks (ell = 0.01 in an
/// arena of 10) would be invisible, so markers are enlarged, as in its figures.
const MIN_DISK_PX: f64 = 3.0;

/// One panel of [`trajectories_svg`]: a method's play of a game.
#[derive(Clone, Debug)]
pub struct TrajectoryPanel<'a> {
    pub title: String,
    pub trajectory: &'a Trajectory,
    pub capture_radius: f64,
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
/// and at the end, the evader green, the target black; equal aspect in every panel.
pub fn trajectories_svg(panels: &[TrajectoryPanel<'_>]) -> Result<String, ChartError> {
    const PANEL: (u32, u32) = (460, 480);
    let mut svg = String::new();
    {
        let width = PANEL.0 * panels.len().max(1) as u32;
        let root = SVGBackend::with_string(&mut svg, (width, PANEL.1)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (area, panel) in areas.iter().zip(panels) {
            trajectory_panel(area, panel, PANEL)?;
        }
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

fn trajectory_panel(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    panel: &TrajectoryPanel<'_>,
    size: (u32, u32),
) -> Result<(), ChartError> {
    let t = panel.trajectory;
    let points = t.pursuers.iter().flatten().chain(&t.evader).chain(std::iter::once(&t.target));
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for p in points {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    // Equal aspect: one data unit is as long on both axes (the plot area is square).
    let span = ((x1 - x0).max(y1 - y0) * 1.1).max(4.0 * panel.capture_radius).max(1e-9);
    let (x0, x1) = widened(x0, x1, span);
    let (y0, y1) = widened(y0, y1, span);
    let plot_px = f64::from(size.0 - 70);
    let caption = format!("{}: {} at t = {:.2}", panel.title, panel.outcome, panel.final_time);
    let mut chart = drawn(
        ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d(x0..x1, y0..y1),
    )?;
    drawn(chart.configure_mesh().x_desc("x").y_desc("y").light_line_style(WHITE).draw())?;
    let pursuers = t.pursuers.first().map_or(0, Vec::len);
    let frames = t.pursuers.len();
    for i in 0..pursuers {
        let path = t.pursuers.iter().map(|frame| (frame[i][0], frame[i][1]));
        drawn(chart.draw_series(LineSeries::new(path, PURSUER.stroke_width(1))))?;
    }
    // Stretches of frames where pursuer i is the active one (a stretch shares its end frame
    // with the next, so the thick line has no gaps).
    let is_active = |k: usize, i: usize| panel.active.get(k).copied().flatten() == Some(i);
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
            let stretch = (start..=end).map(|j| (t.pursuers[j][i][0], t.pursuers[j][i][1]));
            drawn(chart.draw_series(LineSeries::new(stretch, PURSUER.stroke_width(ACTIVE_STROKE))))?;
        }
    }
    drawn(chart.draw_series(LineSeries::new(t.evader.iter().map(|p| (p[0], p[1])), EVADER.stroke_width(3))))?;
    let radius_px = (panel.capture_radius / span * plot_px).max(MIN_DISK_PX).round() as i32;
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
    drawn(chart.draw_series(std::iter::once(Circle::new((t.target[0], t.target[1]), 4, BLACK.filled()))))?;
    Ok(())
}

/// Outcome rates per method as bars (captured, reached, timeout) with their 95% intervals.
/// Each bar is a `rect` filled with [`OUTCOME_FILLS`] and as tall as its rate.
pub fn rates_svg(title: &str, methods: &[(String, MethodStats)]) -> Result<String, ChartError> {
    let mut svg = String::new();
    {
        let width = (160 * methods.len().max(1) as u32 + 120).max(420);
        let root = SVGBackend::with_string(&mut svg, (width, 360)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let groups = methods.len().max(1) as f64;
        let mut chart = drawn(
            ChartBuilder::on(&root)
                .caption(title, ("sans-serif", 16))
                .margin(12)
                .x_label_area_size(30)
                .y_label_area_size(50)
                .build_cartesian_2d(0.0..groups, 0.0..1.0),
        )?;
        let labels: Vec<String> = methods.iter().map(|(m, _)| m.clone()).collect();
        drawn(
            chart
                .configure_mesh()
                .disable_x_mesh()
                .x_labels(methods.len() * 2 + 1)
                .x_label_formatter(&|x| {
                    let i = (x - 0.5).round();
                    if (x - 0.5 - i).abs() < 1e-6 && i >= 0.0 {
                        labels.get(i as usize).cloned().unwrap_or_default()
                    } else {
                        String::new()
                    }
                })
                .y_desc("share of games")
                .draw(),
        )?;
        for (g, (_, stats)) in methods.iter().enumerate() {
            for (k, rate) in [&stats.captured, &stats.reached, &stats.timeout].into_iter().enumerate() {
                let left = g as f64 + 0.1 + 0.27 * k as f64;
                let bar = Rectangle::new([(left, 0.0), (left + 0.24, rate.rate)], OUTCOME_FILLS[k].filled());
                drawn(chart.draw_series(std::iter::once(bar)))?;
                let mid = left + 0.12;
                let whisker = PathElement::new(vec![(mid, rate.ci95[0]), (mid, rate.ci95[1])], BLACK.stroke_width(1));
                drawn(chart.draw_series(std::iter::once(whisker)))?;
            }
        }
        for (k, name) in ["captured", "reached", "timeout"].into_iter().enumerate() {
            let fill = OUTCOME_FILLS[k];
            drawn(chart.draw_series(std::iter::empty::<Rectangle<(f64, f64)>>()))?
                .label(name)
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], fill.filled()));
        }
        drawn(chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw())?;
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

/// The per-stage decision cost against the number of pursuers, one line per method, log
/// scale (the paper's Fig. "matcompare"), from `pegq bench`'s timings.
pub fn cost_svg(timings: &[DecisionTiming]) -> Result<String, ChartError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (560, 380)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let max_n = timings.iter().map(|t| t.pursuers).max().unwrap_or(1).max(2) as f64;
        let (lo, hi) =
            timings.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), t| (lo.min(t.median_us), hi.max(t.median_us)));
        let (lo, hi) = if lo.is_finite() && lo > 0.0 { (lo / 2.0, hi * 2.0) } else { (0.01, 1.0) };
        let mut chart = drawn(
            ChartBuilder::on(&root)
                .caption("Time to build and solve one stage game", ("sans-serif", 16))
                .margin(12)
                .x_label_area_size(35)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..max_n * 1.05, (lo..hi).log_scale()),
        )?;
        drawn(chart.configure_mesh().x_desc("pursuers N").y_desc("microseconds (median)").draw())?;
        let mut methods: Vec<_> = timings.iter().map(|t| t.method).collect();
        methods.sort();
        methods.dedup();
        let palette = [RGBColor(33, 102, 172), PURSUER, RGBColor(27, 120, 55), BLACK];
        for (i, method) in methods.iter().enumerate() {
            let color = palette[i % palette.len()];
            let mut points: Vec<(f64, f64)> =
                timings.iter().filter(|t| t.method == *method).map(|t| (t.pursuers as f64, t.median_us)).collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            drawn(chart.draw_series(LineSeries::new(points.clone(), color.stroke_width(2))))?
                .label(method.label())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
            drawn(chart.draw_series(points.into_iter().map(|p| Circle::new(p, 3, color.filled()))))?;
        }
        drawn(chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw())?;
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

/// The moving average of `values` over `window` (shorter at the start).
fn moving_average(values: &[f64], window: usize) -> Vec<f64> {
    let mut sum = 0.0;
    values
        .iter()
        .enumerate()
        .map(|(i, v)| {
            sum += v;
            if i >= window {
                sum -= values[i - window];
            }
            sum / (i + 1).min(window) as f64
        })
        .collect()
}

/// Episodes a training curve averages over.
pub const CURVE_WINDOW: usize = 50;

/// Colours of the four weights: distinct in hue and in greyscale lightness.
const WEIGHT_COLOURS: [RGBColor; 4] =
    [RGBColor(33, 102, 172), RGBColor(178, 24, 43), RGBColor(0, 0, 0), RGBColor(150, 150, 150)];

fn panel_builder<'a, 'b>(area: &'a DrawingArea<SVGBackend<'b>, Shift>) -> ChartBuilder<'a, 'b, SVGBackend<'b>> {
    let mut b = ChartBuilder::on(area);
    b.margin(8).x_label_area_size(30).y_label_area_size(60);
    b
}

/// Range of `values` for an axis, widened when it is a single value (or empty).
fn value_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo.is_finite() && hi > lo {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    } else if lo.is_finite() {
        (lo - 1.0, lo + 1.0)
    } else {
        (-1.0, 1.0)
    }
}

/// A training run from its log, in panels sharing the episode axis: the return and the
/// captured and reached shares (moving averages over [`CURVE_WINDOW`] episodes), the four
/// weights after each episode (where the log has them), |delta w| (log scale), and the
/// learning rate alpha and exploration probability beta of each episode from `schedule`.
pub fn training_curve_svg(
    title: &str,
    log: &[crate::engine::training::EpisodeLog],
    schedule: Option<&crate::engine::training::Schedule>,
) -> Result<String, ChartError> {
    const PANEL_HEIGHT: u32 = 190;
    let weighted: Vec<(f64, [f64; 4])> = log.iter().filter_map(|e| e.weights.map(|w| (e.episode as f64, w))).collect();
    let panels = 3 + u32::from(!weighted.is_empty()) + u32::from(schedule.is_some());
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (660, 40 + PANEL_HEIGHT * panels)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let root = drawn(root.titled(title, ("sans-serif", 16)))?;
        let mut areas = root.split_evenly((panels as usize, 1)).into_iter();
        let mut next_area = || areas.next().expect("one area per panel");
        let episodes = log.last().map_or(2.0, |e| (e.episode + 1).max(2) as f64);
        let x_axis = 0.0..episodes;

        let returns: Vec<(f64, f64)> = log.iter().map(|e| (e.episode as f64, e.episode_return)).collect();
        let smooth = moving_average(&returns.iter().map(|r| r.1).collect::<Vec<_>>(), CURVE_WINDOW);
        let area = next_area();
        let mut chart = drawn(panel_builder(&area).build_cartesian_2d(x_axis.clone(), {
            let (lo, hi) = value_range(smooth.iter().copied());
            lo..hi
        }))?;
        drawn(chart.configure_mesh().y_desc(format!("return ({CURVE_WINDOW}-ep. mean)")).draw())?;
        let series = returns.iter().zip(&smooth).map(|(r, &v)| (r.0, v));
        drawn(chart.draw_series(LineSeries::new(series, RGBColor(33, 102, 172).stroke_width(2))))?;

        let area = next_area();
        let mut chart = drawn(panel_builder(&area).build_cartesian_2d(x_axis.clone(), 0.0..1.0))?;
        drawn(chart.configure_mesh().y_desc("share of games").draw())?;
        for (k, outcome) in [Outcome::Captured, Outcome::Reached].into_iter().enumerate() {
            let hits: Vec<f64> = log.iter().map(|e| f64::from(u8::from(e.outcome == outcome))).collect();
            let series = moving_average(&hits, CURVE_WINDOW).into_iter().zip(log).map(|(v, e)| (e.episode as f64, v));
            let color = OUTCOME_FILLS[k];
            drawn(chart.draw_series(LineSeries::new(series, color.stroke_width(2))))?
                .label(outcome.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
        }
        drawn(chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw())?;

        if !weighted.is_empty() {
            let area = next_area();
            let (lo, hi) = value_range(weighted.iter().flat_map(|(_, w)| w.iter().copied()));
            let mut chart = drawn(panel_builder(&area).build_cartesian_2d(x_axis.clone(), lo..hi))?;
            drawn(chart.configure_mesh().y_desc("weights").draw())?;
            for (i, color) in WEIGHT_COLOURS.into_iter().enumerate() {
                let series = weighted.iter().map(|(x, w)| (*x, w[i]));
                drawn(chart.draw_series(LineSeries::new(series, color.stroke_width(2))))?
                    .label(format!("w{}", i + 1))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
            }
            drawn(chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw())?;
        }

        let floor = 1e-12;
        let deltas: Vec<(f64, f64)> = log.iter().map(|e| (e.episode as f64, e.delta_w.max(floor))).collect();
        let top_delta = deltas.iter().map(|d| d.1).fold(floor * 10.0, f64::max) * 2.0;
        let area = next_area();
        let mut chart = drawn(panel_builder(&area).build_cartesian_2d(x_axis.clone(), (floor..top_delta).log_scale()))?;
        let last_desc = if schedule.is_some() { "" } else { "episode" };
        drawn(chart.configure_mesh().x_desc(last_desc).y_desc("|delta w|").draw())?;
        drawn(chart.draw_series(LineSeries::new(deltas, BLACK.stroke_width(1))))?;

        if let Some(schedule) = schedule {
            let area = next_area();
            let rates: Vec<(f64, f64, f64)> =
                log.iter().map(|e| (e.episode as f64, schedule.alpha(e.episode), schedule.beta(e.episode))).collect();
            // alpha decays geometrically, to far below beta: a log axis down to the least value.
            let least = rates.iter().flat_map(|r| [r.1, r.2]).filter(|v| *v > 0.0).fold(1.0, f64::min);
            let floor = (least / 2.0).max(f64::MIN_POSITIVE);
            let mut chart = drawn(panel_builder(&area).build_cartesian_2d(x_axis, (floor..1.0).log_scale()))?;
            drawn(chart.configure_mesh().x_desc("episode").y_desc("alpha, beta").draw())?;
            for (k, (name, color)) in [("alpha", RGBColor(33, 102, 172)), ("beta", BLACK)].into_iter().enumerate() {
                let series = rates.iter().map(|r| (r.0, if k == 0 { r.1 } else { r.2 }.max(floor)));
                drawn(chart.draw_series(LineSeries::new(series, color.stroke_width(2))))?
                    .label(name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
            }
            drawn(chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw())?;
        }
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

/// One line of a study plot: a method in the cells that share the other varied values.
#[derive(Clone, Debug)]
pub struct StudyLine {
    pub label: String,
    /// (x, rate, 95% interval) per cell, in x order.
    pub points: Vec<(f64, f64, [f64; 2])>,
}

/// An outcome rate against a varied parameter, with interval bars, one line per method (and
/// per value of the other varied parameters).
pub fn study_plot_svg(title: &str, x_label: &str, outcome: &str, lines: &[StudyLine]) -> Result<String, ChartError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 420)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let xs = lines.iter().flat_map(|l| l.points.iter().map(|p| p.0));
        let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
        let (x0, x1) = if x0.is_finite() && x1 > x0 { (x0, x1) } else { (x0.min(0.0) - 1.0, x1.max(0.0) + 1.0) };
        let pad = 0.05 * (x1 - x0);
        let mut chart = drawn(
            ChartBuilder::on(&root)
                .caption(title, ("sans-serif", 16))
                .margin(12)
                .x_label_area_size(35)
                .y_label_area_size(55)
                .build_cartesian_2d((x0 - pad)..(x1 + pad), 0.0..1.0),
        )?;
        drawn(chart.configure_mesh().x_desc(x_label).y_desc(format!("{outcome} (95% interval)")).draw())?;
        let palette = [RGBColor(33, 102, 172), PURSUER, RGBColor(27, 120, 55), BLACK, RGBColor(118, 42, 131)];
        for (i, line) in lines.iter().enumerate() {
            let color = palette[i % palette.len()];
            let points: Vec<(f64, f64)> = line.points.iter().map(|p| (p.0, p.1)).collect();
            drawn(chart.draw_series(LineSeries::new(points.clone(), color.stroke_width(2))))?
                .label(line.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
            drawn(chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled()))))?;
            let whiskers =
                line.points.iter().map(|p| PathElement::new(vec![(p.0, p.2[0]), (p.0, p.2[1])], color.stroke_width(1)));
            drawn(chart.draw_series(whiskers))?;
        }
        drawn(chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw())?;
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

/// One method's rates over a grid of two varied parameters, for [`study_heatmap_svg`].
#[derive(Clone, Debug)]
pub struct Heatmap {
    pub label: String,
    /// `rates[yi][xi]`: the rate at the xi-th x value and yi-th y value (None: not run yet).
    pub rates: Vec<Vec<Option<f64>>>,
}

/// Fill of a rate in 0..=1: light to dark on one hue, so the order holds in greyscale.
fn rate_fill(rate: f64) -> RGBColor {
    let t = rate.clamp(0.0, 1.0);
    let mix = |light: f64, dark: f64| (light + (dark - light) * t).round() as u8;
    RGBColor(mix(247.0, 103.0), mix(251.0, 0.0), mix(255.0, 13.0))
}

/// An outcome rate over two varied parameters: a panel per method, a cell per pair of values
/// with its rate written in it (one `rect` per cell).
pub fn study_heatmap_svg(
    title: &str,
    (x_label, x_values): (&str, &[String]),
    (y_label, y_values): (&str, &[String]),
    maps: &[Heatmap],
) -> Result<String, ChartError> {
    const PANEL: (u32, u32) = (420, 400);
    let mut svg = String::new();
    {
        let width = PANEL.0 * maps.len().max(1) as u32;
        let root = SVGBackend::with_string(&mut svg, (width, PANEL.1 + 30)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let root = drawn(root.titled(title, ("sans-serif", 16)))?;
        let (nx, ny) = (x_values.len().max(1), y_values.len().max(1));
        for (area, map) in root.split_evenly((1, maps.len().max(1))).iter().zip(maps) {
            let mut chart = drawn(
                ChartBuilder::on(area)
                    .caption(&map.label, ("sans-serif", 14))
                    .margin(10)
                    .x_label_area_size(40)
                    .y_label_area_size(60)
                    .build_cartesian_2d((0..nx).into_segmented(), (0..ny).into_segmented()),
            )?;
            let label_of = |values: &[String], v: &SegmentValue<usize>| match v {
                SegmentValue::CenterOf(i) => values.get(*i).cloned().unwrap_or_default(),
                _ => String::new(),
            };
            drawn(
                chart
                    .configure_mesh()
                    .disable_mesh()
                    .x_desc(x_label)
                    .y_desc(y_label)
                    .x_labels(nx)
                    .y_labels(ny)
                    .x_label_formatter(&|v| label_of(x_values, v))
                    .y_label_formatter(&|v| label_of(y_values, v))
                    .draw(),
            )?;
            for (yi, row) in map.rates.iter().enumerate() {
                for (xi, rate) in row.iter().enumerate() {
                    let corners = [
                        (SegmentValue::Exact(xi), SegmentValue::Exact(yi)),
                        (SegmentValue::Exact(xi + 1), SegmentValue::Exact(yi + 1)),
                    ];
                    let fill = rate.map_or(RGBColor(255, 255, 255), rate_fill);
                    drawn(chart.draw_series(std::iter::once(Rectangle::new(corners.clone(), fill.filled()))))?;
                    drawn(chart.draw_series(std::iter::once(Rectangle::new(
                        corners,
                        RGBColor(120, 120, 120).stroke_width(1),
                    ))))?;
                    let text = rate.map_or_else(|| "-".to_string(), |r| format!("{:.1}%", 100.0 * r));
                    let ink = if rate.is_some_and(|r| r > 0.55) { WHITE } else { BLACK };
                    let style = ("sans-serif", 12).into_font().color(&ink).pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ));
                    drawn(chart.draw_series(std::iter::once(Text::new(
                        text,
                        (SegmentValue::CenterOf(xi), SegmentValue::CenterOf(yi)),
                        style,
                    ))))?;
                }
            }
        }
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

/// The SVG with every character XML cannot hold removed (control characters but tab, line
/// feed and carriage return), so that text from a stored name never breaks the document;
/// plotters escapes the markup characters itself.
fn xml_safe(svg: String) -> String {
    if !svg.chars().any(is_unfit_for_xml) {
        return svg;
    }
    svg.chars().filter(|&c| !is_unfit_for_xml(c)).collect()
}

fn is_unfit_for_xml(c: char) -> bool {
    c.is_control() && !matches!(c, '\t' | '\n' | '\r')
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::stats::StatsAccumulator;

    fn stats(captured: u64, reached: u64, timeout: u64) -> MethodStats {
        let mut acc = StatsAccumulator::default();
        for (outcome, n) in [(Outcome::Captured, captured), (Outcome::Reached, reached), (Outcome::Timeout, timeout)] {
            for _ in 0..n {
                acc.add(outcome, 10, 1.0);
            }
        }
        acc.stats()
    }

    /// (fill, height) of every filled bar rectangle in an SVG.
    pub(crate) fn bars(svg: &str) -> Vec<(String, f64)> {
        let fills: Vec<String> = OUTCOME_FILLS.iter().map(|c| format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)).collect();
        svg.split("<rect")
            .skip(1)
            .filter_map(|r| {
                let attr = |name: &str| {
                    r.split(&format!("{name}=\"")).nth(1).and_then(|rest| rest.split('"').next()).map(str::to_string)
                };
                let fill = attr("fill")?;
                if !fills.contains(&fill) {
                    return None;
                }
                Some((fill, attr("height")?.parse().ok()?))
            })
            .collect()
    }

    #[test]
    fn bar_heights_are_the_rates() {
        let methods = vec![("M-2".to_string(), stats(30, 60, 10)), ("M-3".to_string(), stats(50, 50, 0))];
        let svg = rates_svg("rates", &methods).unwrap();
        let bars = bars(&svg);
        assert_eq!(bars.len(), 6 + 3, "six bars and three legend swatches: {bars:?}");
        // The three bars of a method add up to the full axis, and each is its share of it.
        let full: f64 = bars[..3].iter().map(|b| b.1).sum();
        assert!((bars[3..6].iter().map(|b| b.1).sum::<f64>() - full).abs() <= 2.0);
        for (bar, rate) in bars[..6].iter().zip([0.3, 0.6, 0.1, 0.5, 0.5, 0.0]) {
            assert!((bar.1 - rate * full).abs() <= 1.5, "{bar:?} for {rate} of {full}");
        }
    }

    #[test]
    fn a_trajectory_has_one_path_per_player_and_capture_disks() {
        let t = Trajectory {
            dt: 0.01,
            target: [5.0, 5.0],
            stride: 1,
            evader: (0..50).map(|k| [k as f64 * 0.1, 0.0]).collect(),
            pursuers: (0..50).map(|k| vec![[0.0, 1.0 + k as f64 * 0.05], [4.0, -1.0]]).collect(),
            actions: vec![2; 49],
        };
        let panel = TrajectoryPanel {
            title: "M-1".into(),
            trajectory: &t,
            capture_radius: 0.01,
            outcome: Outcome::Reached,
            final_time: 0.49,
            active: Vec::new(),
        };
        let svg = trajectories_svg(&[panel.clone(), TrajectoryPanel { title: "M-2".into(), ..panel }]).unwrap();
        // Two panels, each with two pursuer paths and one evader path.
        let paths =
            |color: &str| svg.split("<polyline").filter(|p| p.split('>').next().unwrap().contains(color)).count();
        assert_eq!((paths("#B2182B"), paths("#4DAF4A")), (4, 2), "{svg}");
        assert!(svg.contains("M-1: reached at t = 0.49") && svg.contains("M-2"));
        let disks = svg.matches("<circle").count();
        // Two pursuers x (8 along + the end) disks per panel, plus the target dot.
        assert_eq!(disks, 2 * (2 * 9 + 1));

        // Pursuer 0 active for the first 20 frames, pursuer 1 after: two thick stretches, and
        // every disk frame's active pursuer filled.
        let active: Vec<Option<usize>> = (0..50).map(|k| Some(usize::from(k >= 20))).collect();
        let marked = TrajectoryPanel { active, ..panel_of(&t) };
        let svg = trajectories_svg(&[marked]).unwrap();
        let thick = svg
            .split("<polyline")
            .map(|p| p.split('>').next().unwrap())
            .filter(|tag| tag.contains("#B2182B") && tag.contains("stroke-width=\"3\""))
            .count();
        assert_eq!(thick, 2);
        let filled = svg.split("<circle").filter(|c| c.split('>').next().unwrap().contains("fill=\"#B2182B\"")).count();
        assert_eq!(filled, 9, "one filled disk per disk frame");
    }

    fn panel_of(t: &Trajectory) -> TrajectoryPanel<'_> {
        TrajectoryPanel {
            title: "M-1".into(),
            trajectory: t,
            capture_radius: 0.01,
            outcome: Outcome::Reached,
            final_time: 0.49,
            active: Vec::new(),
        }
    }

    #[test]
    fn moving_averages_start_short() {
        assert_eq!(moving_average(&[1.0, 3.0, 5.0, 7.0], 2), vec![1.0, 2.0, 4.0, 6.0]);
    }

    #[test]
    fn curves_and_study_plots_draw() {
        use crate::engine::training::EpisodeLog;
        let log: Vec<EpisodeLog> = (0..120)
            .map(|i| EpisodeLog {
                episode: i,
                outcome: if i % 3 == 0 { Outcome::Captured } else { Outcome::Reached },
                stages: 10,
                episode_return: i as f64 * 0.01,
                delta_w: if i < 100 { 1.0 / (i + 1) as f64 } else { 0.0 },
                weights: Some([i as f64, 1.0, -1.0, 0.5]),
            })
            .collect();
        let svg = training_curve_svg("weights 1", &log, None).unwrap();
        assert!((1..=4).all(|i| svg.contains(&format!(">\nw{i}\n<"))), "a legend entry per weight");
        assert!(!svg.contains("alpha, beta"));
        let schedule = crate::engine::training::TrainingSpec::paper().schedule();
        let with_rates = training_curve_svg("weights 1", &log, Some(&schedule)).unwrap();
        assert!(with_rates.contains("alpha, beta") && with_rates.contains(">\nbeta\n<"));
        assert!(with_rates.matches("<polyline").count() > svg.matches("<polyline").count());
        let lines =
            vec![StudyLine { label: "M-2".into(), points: vec![(4.0, 0.2, [0.1, 0.3]), (5.0, 0.4, [0.3, 0.5])] }];
        let svg = study_plot_svg("study", "pursuers", "captured", &lines).unwrap();
        assert!(svg.contains("M-2") && svg.contains("pursuers"));

        let xs = ["1".to_string(), "2".to_string(), "3".to_string()];
        let ys = ["0.5".to_string(), "1".to_string()];
        let map = Heatmap { label: "M-2".into(), rates: vec![vec![Some(0.25), Some(0.5), None], vec![Some(1.0); 3]] };
        let svg = study_heatmap_svg("study", ("pursuers", &xs), ("evader_speed", &ys), &[map]).unwrap();
        assert!(svg.contains("25.0%") && svg.contains("100.0%") && svg.contains("evader_speed"));
        let darkest = format!("fill=\"#{:02X}{:02X}{:02X}\"", 103, 0, 13);
        assert_eq!(svg.matches(&darkest).count(), 3, "the three cells at 100%");
    }

    #[test]
    fn the_cost_plot_has_a_line_per_method() {
        use crate::engine::policy::Method;
        let timings: Vec<DecisionTiming> = [Method::M1, Method::M2]
            .iter()
            .flat_map(|&method| {
                [1usize, 5, 20].map(|n| DecisionTiming {
                    method,
                    pursuers: n,
                    median_us: n as f64,
                    p90_us: 2.0 * n as f64,
                })
            })
            .collect();
        let svg = cost_svg(&timings).unwrap();
        assert!(svg.matches("<polyline").count() >= 2, "{svg}");
        assert!(svg.contains("M-1") && svg.contains("M-2"));
    }

    #[test]
    fn text_with_control_characters_still_makes_valid_xml() {
        let stats: MethodStats = serde_json::from_value(serde_json::json!({
            "episodes": 10, "mean_stages": 3.0, "mean_time_to_target": null,
            "captured": {"count": 2, "rate": 0.2, "ci95": [0.05, 0.5]},
            "reached": {"count": 8, "rate": 0.8, "ci95": [0.5, 0.95]},
            "timeout": {"count": 0, "rate": 0.0, "ci95": [0.0, 0.3]}
        }))
        .unwrap();
        let svg = rates_svg("Study 1 (a\u{0}b\u{1}<c>&)", &[("m2".into(), stats)]).unwrap();
        roxmltree::Document::parse(&svg).expect("valid XML");
        assert!(svg.contains("ab&lt;c&gt;&amp;") || svg.contains("ab&lt;c>&amp;"), "{svg}");
    }
}
