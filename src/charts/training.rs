//! A training run's curves from its log.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::*;
use crate::engine::dynamics::Outcome;
use crate::engine::training::STEP_SIZE_FLOOR;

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

/// Colour of the mark where the step size vanished.
const VANISHED_COLOUR: RGBColor = RGBColor(230, 97, 1);

/// A vertical mark at episode `x` over a panel's whole height, in its legend as `label`.
fn mark_episode<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
    x: f64,
    (lo, hi): (f64, f64),
    label: &str,
) -> Result<(), ChartError> {
    let style = VANISHED_COLOUR.stroke_width(2);
    drawn(chart.draw_series(LineSeries::new([(x, lo), (x, hi)], style)))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
    Ok(())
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
    let weighted: Vec<(f64, [f64; 4])> = log.iter().filter_map(|e| e.weights.map(|w| (e.episode as f64, w))).collect();
    let losses: Vec<(f64, f64)> = log.iter().filter_map(|e| e.loss.map(|l| (e.episode as f64, l))).collect();
    let panels = 3 + u32::from(!weighted.is_empty()) + u32::from(!losses.is_empty()) + u32::from(schedule.is_some());
    let vanished = schedule.and_then(|s| {
        let episodes = log.last().map_or(0, |e| e.episode + 1);
        s.first_below(STEP_SIZE_FLOOR, episodes)
            .map(|n| (n as f64, format!("alpha < {STEP_SIZE_FLOOR:e} from episode {n}")))
    });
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

        if !losses.is_empty() {
            let area = next_area();
            let floor = 1e-12;
            let smooth = moving_average(&losses.iter().map(|l| l.1.max(floor)).collect::<Vec<_>>(), CURVE_WINDOW);
            let top = smooth.iter().copied().fold(floor * 10.0, f64::max) * 2.0;
            let least = smooth.iter().copied().fold(top / 10.0, f64::min).max(floor) / 2.0;
            let mut chart = drawn(panel_builder(&area).build_cartesian_2d(x_axis.clone(), (least..top).log_scale()))?;
            drawn(chart.configure_mesh().y_desc(format!("loss ({CURVE_WINDOW}-ep. mean)")).draw())?;
            let series = losses.iter().zip(smooth).map(|(l, v)| (l.0, v));
            drawn(chart.draw_series(LineSeries::new(series, RGBColor(33, 102, 172).stroke_width(2))))?;
        }

        let floor = 1e-12;
        let deltas: Vec<(f64, f64)> = log.iter().map(|e| (e.episode as f64, e.delta_w.max(floor))).collect();
        let top_delta = deltas.iter().map(|d| d.1).fold(floor * 10.0, f64::max) * 2.0;
        let area = next_area();
        let mut chart = drawn(panel_builder(&area).build_cartesian_2d(x_axis.clone(), (floor..top_delta).log_scale()))?;
        let last_desc = if schedule.is_some() { "" } else { "episode" };
        drawn(chart.configure_mesh().x_desc(last_desc).y_desc("|delta w|").draw())?;
        drawn(chart.draw_series(LineSeries::new(deltas, BLACK.stroke_width(1))))?;
        if let Some((x, label)) = &vanished {
            mark_episode(&mut chart, *x, (floor, top_delta), label)?;
            drawn(chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw())?;
        }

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
            if let Some((x, label)) = &vanished {
                mark_episode(&mut chart, *x, (floor, 1.0), label)?;
            }
            drawn(chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw())?;
        }
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}
