//! Training runs grouped over their seeds: for each group (a learner of a study, or compared
//! runs that differ only in seed), the mean over its seeds of the return, the captured share
//! and the loss (moving averages) as a line, within the band from the least to the greatest
//! seed's value, on one episode axis.

use plotters::prelude::*;

use super::training::{decade_axis, draw_mesh, log_panel, overlay_stack, panel_builder, plain, smoothed, value_range};
use super::*;
use crate::engine::dynamics::Outcome;
use crate::engine::training::EpisodeLog;

/// Runs of one learner over its seeds, drawn in one colour.
#[derive(Clone, Debug)]
pub struct SeedGroup {
    pub label: String,
    pub colour: RGBColor,
    /// One log per seed.
    pub runs: Vec<Vec<EpisodeLog>>,
}

/// Episodes a band is drawn at, at most (evenly spaced over the longest run).
pub const BAND_POINTS: usize = 400;

/// A band as drawn: (episode, mean, least, greatest) at each episode of the grid.
pub type Band = Vec<(f64, f64, f64, f64)>;

/// How opaque a band's fill is over the white page.
const BAND_OPACITY: f64 = 0.22;

/// The mean and range over seeds of one smoothed value at episode `x`: (x, mean, least,
/// greatest), over the runs whose log reaches x (a run that stopped early counts no more).
pub fn seed_band(series: &[Vec<(f64, f64)>], grid: &[f64]) -> Band {
    grid.iter()
        .filter_map(|&x| {
            let values: Vec<f64> = series
                .iter()
                .filter(|s| s.last().is_some_and(|last| last.0 >= x))
                // The value at the last logged episode at or before x.
                .filter_map(|s| s[..s.partition_point(|p| p.0 <= x)].last().map(|p| p.1))
                .collect();
            if values.is_empty() {
                return None;
            }
            let mean = values.iter().sum::<f64>() / values.len() as f64;
            let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(*v), h.max(*v)));
            Some((x, mean, lo, hi))
        })
        .collect()
}

/// The episodes a band is drawn at: 0 to the longest run's last, at most [`BAND_POINTS`].
fn band_grid(groups: &[SeedGroup]) -> Vec<f64> {
    let last = groups.iter().flat_map(|g| &g.runs).filter_map(|log| log.last()).map(|e| e.episode).max().unwrap_or(0);
    let step = last.div_ceil(BAND_POINTS as u64).max(1);
    (0..=last / step).map(|k| (k * step) as f64).collect()
}

/// Draw each group's band (a filled polygon) and mean line on `chart`; `y` maps a value to
/// the panel's axis (log10 on a log panel).
fn draw_bands(
    chart: &mut super::training::PanelChart<'_, '_>,
    bands: &[(RGBColor, Band)],
    y: impl Fn(f64) -> f64,
) -> Result<(), ChartError> {
    for (colour, band) in bands {
        let outline: Vec<(f64, f64)> =
            band.iter().map(|p| (p.0, y(p.3))).chain(band.iter().rev().map(|p| (p.0, y(p.2)))).collect();
        drawn(chart.draw_series(std::iter::once(Polygon::new(outline, colour.mix(BAND_OPACITY).filled()))))?;
        drawn(chart.draw_series(LineSeries::new(band.iter().map(|p| (p.0, y(p.1))), colour.stroke_width(2))))?;
    }
    Ok(())
}

/// Each group's curves over its seeds in panels sharing the episode axis: the return, the
/// captured share and (where a run logs one) the loss, moving averages over [`CURVE_WINDOW`]
/// episodes, each the mean over seeds within the band of least to greatest.
pub fn training_bands_svg(title: &str, groups: &[SeedGroup]) -> Result<String, ChartError> {
    let with_loss = groups.iter().flat_map(|g| &g.runs).any(|log| log.iter().any(|e| e.loss.is_some()));
    let panels = 2 + u32::from(with_loss);
    let grid = band_grid(groups);
    let x_axis = 0.0..grid.last().copied().unwrap_or(1.0).max(1.0);
    let band_of = |value: &dyn Fn(&EpisodeLog) -> Option<f64>| -> Vec<(RGBColor, Band)> {
        groups
            .iter()
            .map(|g| {
                let series: Vec<Vec<(f64, f64)>> = g.runs.iter().map(|log| smoothed(log, value)).collect();
                (g.colour, seed_band(&series, &grid))
            })
            .collect()
    };
    overlay_stack(title, panels, |areas, legend| {
        let returns = band_of(&|e| Some(e.episode_return));
        let (lo, hi) = value_range(returns.iter().flat_map(|(_, b)| b.iter().flat_map(|p| [p.2, p.3])));
        let mut chart = drawn(panel_builder(&areas[0]).build_cartesian_2d(x_axis.clone(), lo..hi))?;
        draw_mesh(&mut chart, false, &format!("return ({CURVE_WINDOW}-ep. mean)"), &plain, 6)?;
        draw_bands(&mut chart, &returns, |v| v)?;

        let captured = band_of(&|e| Some(f64::from(u8::from(e.outcome == Outcome::Captured))));
        let mut chart = drawn(panel_builder(&areas[1]).build_cartesian_2d(x_axis.clone(), 0.0..1.0))?;
        draw_mesh(&mut chart, !with_loss, "captured share", &|v| format!("{:.0}%", v * 100.0), 6)?;
        draw_bands(&mut chart, &captured, |v| v)?;

        if with_loss {
            let losses = band_of(&|e| e.loss);
            let decades = decade_axis(losses.iter().flat_map(|(_, b)| b.iter().flat_map(|p| [p.2, p.3])));
            let mut chart = log_panel(&areas[2], &x_axis, decades, true, &format!("loss ({CURVE_WINDOW}-ep. mean)"))?;
            draw_bands(&mut chart, &losses, |v| log10_clamped(v, decades))?;
        }
        let entries: Vec<LegendEntry> = groups
            .iter()
            .map(|g| {
                let seeds =
                    if g.runs.len() == 1 { "1 seed".to_string() } else { format!("{} seeds, min-max", g.runs.len()) };
                LegendEntry::bar(format!("{}\n{seeds}", g.label), g.colour)
            })
            .collect();
        draw_legend(legend, &entries)
    })
}
