//! A training run's curves from its log.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::*;
use crate::engine::dynamics::Outcome;
use crate::engine::training::STEP_SIZE_FLOOR;
use plotters::coord::types::RangedCoordf64;

/// The moving average of `values` over `window` (shorter at the start).
pub(super) fn moving_average(values: &[f64], window: usize) -> Vec<f64> {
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

pub(super) fn panel_builder<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, Shift>,
) -> ChartBuilder<'a, 'b, SVGBackend<'b>> {
    let mut b = ChartBuilder::on(area);
    b.margin(8).margin_right(16).x_label_area_size(32).y_label_area_size(64);
    b
}

/// A panel's area split into its plot and, to the right, its legend's column.
fn with_legend<'b>(
    area: &DrawingArea<SVGBackend<'b>, Shift>,
) -> (DrawingArea<SVGBackend<'b>, Shift>, DrawingArea<SVGBackend<'b>, Shift>) {
    let (width, _) = area.dim_in_pixel();
    let (plot, legend) = area.split_horizontally(width - LEGEND_WIDTH);
    (plot, legend.margin(10, 0, 0, 4))
}

/// Range of `values` for an axis, widened when it is a single value (or empty).
pub(super) fn value_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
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

/// Colour of the mark where the step size vanished.
const VANISHED_COLOUR: RGBColor = RGBColor(230, 97, 1);

/// A vertical mark at episode `x` over a panel's whole height.
fn mark_episode<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
    x: f64,
    (lo, hi): (f64, f64),
) -> Result<(), ChartError> {
    drawn(chart.draw_series(LineSeries::new([(x, lo), (x, hi)], VANISHED_COLOUR.stroke_width(2))))?;
    Ok(())
}

/// A panel of a training picture: episodes against a linear axis (log panels draw log10).
pub(super) type PanelChart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A panel's mesh: integer episode ticks, the fonts, `y_labels` labels formatted by
/// `y_format`, and the x title when it is the `last` panel.
pub(super) fn draw_mesh(
    chart: &mut PanelChart<'_, '_>,
    last: bool,
    y_desc: &str,
    y_format: &dyn Fn(&f64) -> String,
    y_labels: usize,
) -> Result<(), ChartError> {
    drawn(
        chart
            .configure_mesh()
            // A light grid at the ticks alone: no minor lines to read as hatching.
            .max_light_lines(0)
            .bold_line_style(GRID.stroke_width(1))
            .x_labels(6)
            .x_label_formatter(&integer_label)
            .y_labels(y_labels)
            .y_label_formatter(y_format)
            .x_label_style(("sans-serif", TICK_FONT))
            .y_label_style(("sans-serif", TICK_FONT))
            .axis_desc_style(("sans-serif", AXIS_FONT))
            .x_desc(if last { "episode" } else { "" })
            .y_desc(y_desc)
            .draw(),
    )
}

/// A log panel's y axis: log10 of the values over whole decades, labelled with the powers of
/// ten alone.
pub(super) fn decade_axis(values: impl Iterator<Item = f64>) -> (i32, i32) {
    let (lo, hi) = values
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo.is_finite() {
        decades(lo, hi)
    } else {
        (-12, 0)
    }
}

/// A training run from its log, in panels sharing the episode axis: the return and the
/// captured and reached shares (moving averages over [`CURVE_WINDOW`] episodes), the four
/// weights after each episode (where the log has them), the loss (where the log has it: every
/// learner but the paper's), |delta w| (log scale), and the learning rate alpha and
/// exploration probability beta of each episode from `schedule`. The episode from which
/// alpha is below [`STEP_SIZE_FLOOR`] is marked on the |delta w| and alpha panels: past it,
/// a small |delta w| says only that the step size vanished.
pub fn training_curve_svg(
    title: &str,
    log: &[crate::engine::training::EpisodeLog],
    schedule: Option<&crate::engine::training::Schedule>,
) -> Result<String, ChartError> {
    const PANEL_HEIGHT: u32 = 190;
    const WIDTH: u32 = 640 + LEGEND_WIDTH;
    let weighted: Vec<(f64, [f64; 4])> = log.iter().filter_map(|e| e.weights.map(|w| (e.episode as f64, w))).collect();
    let losses: Vec<(f64, f64)> = log.iter().filter_map(|e| e.loss.map(|l| (e.episode as f64, l))).collect();
    let panels =
        3 + u32::from(!weighted.is_empty()) + u32::from(!losses.is_empty()) + 2 * u32::from(schedule.is_some());
    let vanished = schedule.and_then(|s| {
        let episodes = log.last().map_or(0, |e| e.episode + 1);
        s.first_below(STEP_SIZE_FLOOR, episodes)
            .map(|n| (n as f64, format!("alpha < {STEP_SIZE_FLOOR:e}\nfrom episode {n}")))
    });
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 40 + PANEL_HEIGHT * panels)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let root = drawn(root.titled(title, ("sans-serif", TITLE_FONT)))?;
        let areas = root.split_evenly((panels as usize, 1));
        let episodes = log.last().map_or(2.0, |e| (e.episode + 1).max(2) as f64);
        let mut stack = Stack { areas: areas.into_iter(), x_axis: 0.0..episodes };
        return_panel(&mut stack, log)?;
        outcome_panel(&mut stack, log)?;
        if !weighted.is_empty() {
            weights_panel(&mut stack, &weighted)?;
        }
        if !losses.is_empty() {
            let (area, _, last) = stack.next();
            let smooth = moving_average(&losses.iter().map(|l| l.1).collect::<Vec<_>>(), CURVE_WINDOW);
            let decades = decade_axis(smooth.iter().copied());
            let mut chart = log_panel(&area, &stack.x_axis, decades, last, &format!("loss ({CURVE_WINDOW}-ep. mean)"))?;
            let series = losses.iter().zip(smooth).map(|(l, v)| (l.0, log10_clamped(v, decades)));
            drawn(chart.draw_series(LineSeries::new(series, RGBColor(33, 102, 172).stroke_width(2))))?;
        }
        delta_panel(&mut stack, log, vanished.as_ref())?;
        if let Some(schedule) = schedule {
            rates_panels(&mut stack, log, schedule, vanished.as_ref())?;
        }
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

/// The panels of a training picture, top to bottom over one episode axis.
struct Stack<'b> {
    areas: std::vec::IntoIter<DrawingArea<SVGBackend<'b>, Shift>>,
    x_axis: std::ops::Range<f64>,
}

impl<'b> Stack<'b> {
    /// The next panel's plot and legend column, and whether it is the last (which carries the
    /// x title).
    fn next(&mut self) -> (DrawingArea<SVGBackend<'b>, Shift>, DrawingArea<SVGBackend<'b>, Shift>, bool) {
        let area = self.areas.next().expect("one area per panel");
        let (plot, legend) = with_legend(&area);
        (plot, legend, self.areas.len() == 0)
    }
}

/// A number with at most two decimals, trailing zeros dropped.
pub(super) fn plain(v: &f64) -> String {
    let text = format!("{v:.2}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A panel whose y axis is log10 of the values over whole `decades`, its mesh drawn.
pub(super) fn log_panel<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, Shift>,
    x_axis: &std::ops::Range<f64>,
    decades: (i32, i32),
    last: bool,
    y_desc: &str,
) -> Result<PanelChart<'a, 'b>, ChartError> {
    let y_axis = f64::from(decades.0)..f64::from(decades.1);
    let mut chart = drawn(panel_builder(area).build_cartesian_2d(x_axis.clone(), y_axis))?;
    let ticks = whole_step_labels(f64::from(decades.0), f64::from(decades.1), 8);
    draw_mesh(&mut chart, last, y_desc, &decade_label, ticks)?;
    Ok(chart)
}

/// The return per episode, as its moving average.
fn return_panel(stack: &mut Stack<'_>, log: &[crate::engine::training::EpisodeLog]) -> Result<(), ChartError> {
    let returns: Vec<(f64, f64)> = log.iter().map(|e| (e.episode as f64, e.episode_return)).collect();
    let smooth = moving_average(&returns.iter().map(|r| r.1).collect::<Vec<_>>(), CURVE_WINDOW);
    let (area, _, last) = stack.next();
    let (lo, hi) = value_range(smooth.iter().copied());
    let mut chart = drawn(panel_builder(&area).build_cartesian_2d(stack.x_axis.clone(), lo..hi))?;
    draw_mesh(&mut chart, last, &format!("return ({CURVE_WINDOW}-ep. mean)"), &plain, 6)?;
    let series = returns.iter().zip(&smooth).map(|(r, &v)| (r.0, v));
    drawn(chart.draw_series(LineSeries::new(series, RGBColor(33, 102, 172).stroke_width(2))))?;
    Ok(())
}

/// The share of games captured and reached, as moving averages.
fn outcome_panel(stack: &mut Stack<'_>, log: &[crate::engine::training::EpisodeLog]) -> Result<(), ChartError> {
    let (area, legend, last) = stack.next();
    let mut chart = drawn(panel_builder(&area).build_cartesian_2d(stack.x_axis.clone(), 0.0..1.0))?;
    draw_mesh(&mut chart, last, "share of games", &|v| format!("{:.0}%", v * 100.0), 6)?;
    let mut entries = Vec::new();
    for (k, outcome) in [Outcome::Captured, Outcome::Reached].into_iter().enumerate() {
        let hits: Vec<f64> = log.iter().map(|e| f64::from(u8::from(e.outcome == outcome))).collect();
        let series = moving_average(&hits, CURVE_WINDOW).into_iter().zip(log).map(|(v, e)| (e.episode as f64, v));
        drawn(chart.draw_series(LineSeries::new(series, OUTCOME_FILLS[k].stroke_width(2))))?;
        entries.push(LegendEntry::line(outcome.as_str(), OUTCOME_FILLS[k]));
    }
    draw_legend(&legend, &entries)
}

/// The paper's four weights per episode.
fn weights_panel(stack: &mut Stack<'_>, weighted: &[(f64, [f64; 4])]) -> Result<(), ChartError> {
    let (area, legend, last) = stack.next();
    let (lo, hi) = value_range(weighted.iter().flat_map(|(_, w)| w.iter().copied()));
    let mut chart = drawn(panel_builder(&area).build_cartesian_2d(stack.x_axis.clone(), lo..hi))?;
    draw_mesh(&mut chart, last, "weights", &plain, 6)?;
    let mut entries = Vec::new();
    for (i, colour) in WEIGHT_COLOURS.into_iter().enumerate() {
        let series = weighted.iter().map(|(x, w)| (*x, w[i]));
        drawn(chart.draw_series(LineSeries::new(series, colour.stroke_width(2))))?;
        entries.push(LegendEntry::line(format!("w{}", i + 1), colour));
    }
    draw_legend(&legend, &entries)
}

/// |delta w| per episode, on a log axis of at most 12 decades; it is exactly 0 once the
/// weights stop moving, and is then drawn at the axis' floor.
fn delta_panel(
    stack: &mut Stack<'_>,
    log: &[crate::engine::training::EpisodeLog],
    vanished: Option<&(f64, String)>,
) -> Result<(), ChartError> {
    let (area, legend, last) = stack.next();
    let decades = decade_axis(log.iter().map(|e| e.delta_w));
    let decades = (decades.0.max(decades.1 - 12), decades.1);
    let mut chart = log_panel(&area, &stack.x_axis, decades, last, "|delta w|")?;
    let deltas = log.iter().map(|e| (e.episode as f64, log10_clamped(e.delta_w, decades)));
    drawn(chart.draw_series(LineSeries::new(deltas, BLACK.stroke_width(1))))?;
    let mut entries = vec![LegendEntry::line("|delta w|", BLACK)];
    if let Some((x, label)) = vanished {
        mark_episode(&mut chart, *x, (f64::from(decades.0), f64::from(decades.1)))?;
        entries.push(LegendEntry::line(label.clone(), VANISHED_COLOUR));
    }
    draw_legend(&legend, &entries)
}

/// The step size alpha and the exploration probability beta of the schedule, each in a panel
/// of its own on a log axis fitted to it: alpha decays geometrically to far below beta, so on
/// one axis beta's decay would not show. The episode where alpha vanished is marked on its.
fn rates_panels(
    stack: &mut Stack<'_>,
    log: &[crate::engine::training::EpisodeLog],
    schedule: &crate::engine::training::Schedule,
    vanished: Option<&(f64, String)>,
) -> Result<(), ChartError> {
    let alpha: Vec<(f64, f64)> = log.iter().map(|e| (e.episode as f64, schedule.alpha(e.episode))).collect();
    let beta: Vec<(f64, f64)> = log.iter().map(|e| (e.episode as f64, schedule.beta(e.episode))).collect();
    schedule_panel(stack, ("step size alpha", "alpha"), &alpha, RGBColor(33, 102, 172), vanished)?;
    schedule_panel(stack, ("exploration beta", "beta"), &beta, BLACK, None)
}

/// One schedule's panel: its values on decades that hold them strictly inside (a constant is
/// drawn mid-panel, never on the frame).
fn schedule_panel(
    stack: &mut Stack<'_>,
    (y_desc, name): (&str, &str),
    values: &[(f64, f64)],
    colour: RGBColor,
    vanished: Option<&(f64, String)>,
) -> Result<(), ChartError> {
    let (area, legend, last) = stack.next();
    let positive = || values.iter().map(|v| v.1).filter(|v| *v > 0.0 && v.is_finite());
    let (least, most) = positive().fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    let decades = if least.is_finite() && least == most {
        let at = least.log10();
        ((at.floor() as i32) - 1, (at.ceil() as i32) + 1)
    } else {
        decade_axis(positive())
    };
    let decades = (decades.0.max(decades.1 - 80), decades.1);
    let mut chart = log_panel(&area, &stack.x_axis, decades, last, y_desc)?;
    let series = values.iter().map(|v| (v.0, log10_clamped(v.1, decades)));
    drawn(chart.draw_series(LineSeries::new(series, colour.stroke_width(2))))?;
    let mut entries = vec![LegendEntry::line(name, colour)];
    if let Some((x, label)) = vanished {
        mark_episode(&mut chart, *x, (f64::from(decades.0), f64::from(decades.1)))?;
        entries.push(LegendEntry::line(label.clone(), VANISHED_COLOUR));
    }
    draw_legend(&legend, &entries)
}

/// Colours of the runs a comparison overlays (Okabe and Ito's palette, readable with every
/// common colour-vision deficiency, with its yellow darkened for a white page): none is a
/// method's, a learner's or a policy's, so a run is never read as M-2 because it is red.
pub const RUN_COLOURS: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(0, 0, 0),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(230, 159, 0),
    RGBColor(160, 140, 20),
];

/// The layout of pictures that overlay runs or seed groups: a title over `panels` panels of
/// one episode axis, top to bottom, with a legend column beside them. `draw` fills the
/// panels and the legend's area.
pub(super) fn overlay_stack(
    title: &str,
    panels: u32,
    draw: impl FnOnce(&[DrawingArea<SVGBackend<'_>, Shift>], &DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), ChartError>,
) -> Result<String, ChartError> {
    const PANEL_HEIGHT: u32 = 200;
    const WIDTH: u32 = 640 + LEGEND_WIDTH + 40;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 40 + PANEL_HEIGHT * panels)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let root = drawn(root.titled(title, ("sans-serif", TITLE_FONT)))?;
        let (plots, legend) = root.split_horizontally(WIDTH - LEGEND_WIDTH - 40);
        draw(&plots.split_evenly((panels as usize, 1)), &legend.margin(40, 0, 6, 6))?;
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

/// Several training runs overlaid, one colour each, in panels sharing the episode axis: the
/// return and the captured share (moving averages over [`CURVE_WINDOW`] episodes), |delta w|
/// (decades), and the loss where some run logs one. The legend names the runs.
pub fn training_comparison_svg(
    title: &str,
    runs: &[(String, Vec<crate::engine::training::EpisodeLog>)],
) -> Result<String, ChartError> {
    let with_loss = runs.iter().any(|(_, log)| log.iter().any(|e| e.loss.is_some()));
    let panels = 3 + u32::from(with_loss);
    let episodes =
        runs.iter().filter_map(|(_, log)| log.last()).map(|e| e.episode + 1).max().unwrap_or(2).max(2) as f64;
    let colour = |k: usize| RUN_COLOURS[k % RUN_COLOURS.len()];
    overlay_stack(title, panels, |areas, legend| {
        let x_axis = 0.0..episodes;

        let returns: Vec<Vec<(f64, f64)>> =
            runs.iter().map(|(_, log)| smoothed(log, |e| Some(e.episode_return))).collect();
        let (lo, hi) = value_range(returns.iter().flatten().map(|p| p.1));
        let mut chart = drawn(panel_builder(&areas[0]).build_cartesian_2d(x_axis.clone(), lo..hi))?;
        draw_mesh(&mut chart, false, &format!("return ({CURVE_WINDOW}-ep. mean)"), &plain, 6)?;
        for (k, series) in returns.into_iter().enumerate() {
            drawn(chart.draw_series(LineSeries::new(series, colour(k).stroke_width(2))))?;
        }

        let mut chart = drawn(panel_builder(&areas[1]).build_cartesian_2d(x_axis.clone(), 0.0..1.0))?;
        draw_mesh(&mut chart, false, "captured share", &|v| format!("{:.0}%", v * 100.0), 6)?;
        for (k, (_, log)) in runs.iter().enumerate() {
            let series = smoothed(log, |e| Some(f64::from(u8::from(e.outcome == Outcome::Captured))));
            drawn(chart.draw_series(LineSeries::new(series, colour(k).stroke_width(2))))?;
        }

        let decades = decade_axis(runs.iter().flat_map(|(_, log)| log.iter().map(|e| e.delta_w)));
        let decades = (decades.0.max(decades.1 - 12), decades.1);
        let mut chart = log_panel(&areas[2], &x_axis, decades, !with_loss, "|delta w|")?;
        for (k, (_, log)) in runs.iter().enumerate() {
            let series = log.iter().map(|e| (e.episode as f64, log10_clamped(e.delta_w, decades)));
            drawn(chart.draw_series(LineSeries::new(series, colour(k).stroke_width(1))))?;
        }

        if with_loss {
            let losses: Vec<Vec<(f64, f64)>> = runs.iter().map(|(_, log)| smoothed(log, |e| e.loss)).collect();
            let decades = decade_axis(losses.iter().flatten().map(|p| p.1));
            let mut chart = log_panel(&areas[3], &x_axis, decades, true, &format!("loss ({CURVE_WINDOW}-ep. mean)"))?;
            for (k, series) in losses.into_iter().enumerate() {
                let series = series.into_iter().map(|(x, v)| (x, log10_clamped(v, decades)));
                drawn(chart.draw_series(LineSeries::new(series, colour(k).stroke_width(2))))?;
            }
        }
        let entries: Vec<LegendEntry> =
            runs.iter().enumerate().map(|(k, (label, _))| LegendEntry::line(label.clone(), colour(k))).collect();
        draw_legend(legend, &entries)
    })
}

/// The moving average of `value` over the episodes that have one, at their episode numbers.
pub(super) fn smoothed(
    log: &[crate::engine::training::EpisodeLog],
    value: impl Fn(&crate::engine::training::EpisodeLog) -> Option<f64>,
) -> Vec<(f64, f64)> {
    let points: Vec<(f64, f64)> = log.iter().filter_map(|e| value(e).map(|v| (e.episode as f64, v))).collect();
    let values: Vec<f64> = points.iter().map(|p| p.1).collect();
    points.iter().zip(moving_average(&values, CURVE_WINDOW)).map(|(p, v)| (p.0, v)).collect()
}
