//! A study's outcome rate over two varied parameters: a heatmap panel per method, with a
//! colour bar that reads a fill back as a rate.

use std::collections::BTreeMap;

use plotters::prelude::*;
use serde_json::Value;

use super::study::rate_of;
use super::*;
use crate::domain::study::CellResult;
use crate::engine::dynamics::Outcome;
use crate::engine::policy::Palette;

/// One method's rates over a grid of two varied parameters, for [`study_heatmap_svg`].
#[derive(Clone, Debug)]
pub struct Heatmap {
    pub label: String,
    /// `rates[yi][xi]`: the rate at the xi-th x value and yi-th y value (None: not run yet).
    pub rates: Vec<Vec<Option<f64>>>,
}

/// Fill of a rate in 0..=1: light to dark on one hue, so the order holds in greyscale.
pub(super) fn rate_fill(rate: f64) -> RGBColor {
    let t = rate.clamp(0.0, 1.0);
    let mix = |light: f64, dark: f64| (light + (dark - light) * t).round() as u8;
    RGBColor(mix(247.0, 103.0), mix(251.0, 0.0), mix(255.0, 13.0))
}

/// Width of the colour bar's column to the right of the panels.
const COLOUR_BAR_WIDTH: u32 = 110;

/// Bands the colour bar is drawn in (each a `rect` of [`rate_fill`] at its middle).
pub(super) const COLOUR_BAR_BANDS: usize = 50;

/// The colour bar: the fill of every rate from 0% (bottom) to 100% (top), framed, with its
/// ticks every 25%, so a cell's shade reads as a rate even where its text is cut.
fn draw_colour_bar<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>) -> Result<(), ChartError> {
    let mut chart = drawn(
        ChartBuilder::on(area)
            .y_label_area_size(0)
            .right_y_label_area_size(46)
            .build_cartesian_2d(0.0..1.0, Ticked::new(0.0..1.0, vec![0.0, 0.25, 0.5, 0.75, 1.0])),
    )?;
    let bands = (0..COLOUR_BAR_BANDS).map(|k| {
        let (lo, hi) = (k as f64 / COLOUR_BAR_BANDS as f64, (k + 1) as f64 / COLOUR_BAR_BANDS as f64);
        // Each band reaches into the next, which covers it, so no seam shows between them.
        let top = (hi + 1.0 / COLOUR_BAR_BANDS as f64).min(1.0);
        Rectangle::new([(0.0, lo), (1.0, top)], rate_fill((lo + hi) / 2.0).filled())
    });
    drawn(chart.draw_series(bands))?;
    drawn(chart.draw_series(std::iter::once(Rectangle::new([(0.0, 0.0), (1.0, 1.0)], BLACK.stroke_width(1)))))?;
    drawn(
        chart
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_label_formatter(&|v| format!("{:.0}%", v * 100.0))
            .y_label_style(("sans-serif", TICK_FONT))
            .draw(),
    )?;
    Ok(())
}

/// An outcome rate over two varied parameters: a panel per method, a cell per pair of values
/// with its rate written in it (one `rect` per cell).
pub fn study_heatmap_svg(
    title: &str,
    (x_label, x_values): (&str, &[String]),
    (y_label, y_values): (&str, &[String]),
    maps: &[Heatmap],
    palette: &Palette,
) -> Result<String, ChartError> {
    // Two panels a row: each stays as wide as half a page, so its text reads at page width.
    const PANEL: (u32, u32) = (480, 380);
    let columns = maps.len().clamp(1, 2);
    let rows = maps.len().max(1).div_ceil(columns);
    let mut svg = String::new();
    {
        let width = PANEL.0 * columns as u32 + COLOUR_BAR_WIDTH;
        let root = SVGBackend::with_string(&mut svg, (width, PANEL.1 * rows as u32 + 36)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let root = drawn(root.titled(title, ("sans-serif", TITLE_FONT)))?;
        let (panels, bar) = root.split_horizontally(width - COLOUR_BAR_WIDTH);
        draw_colour_bar(&bar.margin(40, 60, 10, 10))?;
        let (nx, ny) = (x_values.len().max(1), y_values.len().max(1));
        for (area, map) in panels.split_evenly((rows, columns)).iter().zip(maps) {
            let colour = rgb(palette.colour_of(&map.label));
            let mut chart = drawn(
                ChartBuilder::on(area)
                    .caption(&map.label, ("sans-serif", CAPTION_FONT).into_font().color(&colour))
                    .margin(10)
                    .x_label_area_size(48)
                    .y_label_area_size(72)
                    .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64),
            )?;
            // A value's label at the centre of its row or column, nothing elsewhere.
            let label_of = |values: &[String], v: &f64| {
                let i = (v - 0.5).round();
                if (v - 0.5 - i).abs() < 1e-9 && i >= 0.0 {
                    values.get(i as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            };
            drawn(
                chart
                    .configure_mesh()
                    .disable_mesh()
                    .x_desc(x_label)
                    .y_desc(y_label)
                    .x_labels(2 * nx + 1)
                    .y_labels(2 * ny + 1)
                    .x_label_formatter(&|v| fit(&label_of(x_values, v), PANEL.0 / nx as u32))
                    .y_label_formatter(&|v| fit(&label_of(y_values, v), 60))
                    .x_label_style(("sans-serif", TICK_FONT))
                    .y_label_style(("sans-serif", TICK_FONT))
                    .axis_desc_style(("sans-serif", AXIS_FONT))
                    .draw(),
            )?;
            draw_cells(&mut chart, map)?;
        }
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

/// A study's `outcome` rate over two varied parameters `x` and `y`, from its cells: a panel
/// per method, the other varied parameters at their values in `at`. `title` names the study.
pub fn study_rate_heatmap(
    title: &str,
    vary: &BTreeMap<String, Vec<Value>>,
    cells: &[CellResult],
    (x, y): (&str, &str),
    outcome: Outcome,
    at: &BTreeMap<String, Value>,
) -> Result<String, ChartError> {
    let none = Vec::new();
    let (x_values, y_values) = (vary.get(x).unwrap_or(&none), vary.get(y).unwrap_or(&none));
    let mut maps: Vec<Heatmap> = Vec::new();
    // Coloured as in every picture of the study, whichever methods these cells show.
    let palette = Palette::of_texts(cells.iter().flat_map(|c| c.methods.keys().map(String::as_str)));
    let shown = cells.iter().filter(|c| at.iter().all(|(k, v)| c.setting.get(k) == Some(v)));
    for cell in shown {
        let (Some(xi), Some(yi)) = (
            x_values.iter().position(|v| Some(v) == cell.setting.get(x)),
            y_values.iter().position(|v| Some(v) == cell.setting.get(y)),
        ) else {
            continue;
        };
        for (method, stats) in &cell.methods {
            let map = match maps.iter().position(|m| &m.label == method) {
                Some(i) => &mut maps[i],
                None => {
                    let rates = vec![vec![None; x_values.len()]; y_values.len()];
                    maps.push(Heatmap { label: method.clone(), rates });
                    maps.last_mut().expect("just pushed")
                }
            };
            map.rates[yi][xi] = rate_of(stats, outcome).map(|r| r.0);
        }
    }
    let labels = |values: &[Value]| values.iter().map(value_text).collect::<Vec<_>>();
    let (xs, ys) = (labels(x_values), labels(y_values));
    let rest = crate::domain::study::setting_text(at);
    let title = format!(
        "{title}: {} rate{}",
        outcome.as_str(),
        if rest.is_empty() { String::new() } else { format!(" at {rest}") }
    );
    study_heatmap_svg(&title, (x, &xs), (y, &ys), &maps, &palette)
}

/// A heatmap panel's cells: each filled by its rate, outlined, its rate written in it.
fn draw_cells(
    chart: &mut ChartContext<
        '_,
        SVGBackend<'_>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    map: &Heatmap,
) -> Result<(), ChartError> {
    for (yi, row) in map.rates.iter().enumerate() {
        for (xi, rate) in row.iter().enumerate() {
            let corners = [(xi as f64, yi as f64), (xi as f64 + 1.0, yi as f64 + 1.0)];
            let fill = rate.map_or(RGBColor(255, 255, 255), rate_fill);
            drawn(chart.draw_series(std::iter::once(Rectangle::new(corners, fill.filled()))))?;
            drawn(
                chart.draw_series(std::iter::once(Rectangle::new(corners, RGBColor(120, 120, 120).stroke_width(1)))),
            )?;
            let text = rate.map_or_else(|| "-".to_string(), |r| format!("{:.1}%", 100.0 * r));
            let ink = if rate.is_some_and(|r| r > 0.55) { WHITE } else { BLACK };
            let style =
                ("sans-serif", LEGEND_FONT).into_font().color(&ink).pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Center,
                ));
            drawn(chart.draw_series(std::iter::once(Text::new(text, (xi as f64 + 0.5, yi as f64 + 0.5), style))))?;
        }
    }
    Ok(())
}
