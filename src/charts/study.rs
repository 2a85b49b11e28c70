//! A study's outcome rates against its varied parameters: lines, and heatmaps over two.

use std::collections::BTreeMap;

use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use super::*;
use crate::domain::study::CellResult;
use crate::engine::dynamics::Outcome;

/// One line of a study plot: a method's rate at each value of the x parameter.
#[derive(Clone, Debug)]
pub struct StudyLine {
    /// The method's label (`m2`, `m1:net`, ...): it picks the colour and marker.
    pub method: String,
    /// (x, rate, 95% interval) per cell, in x order; x is the value, or for categories its
    /// place in the list.
    pub points: Vec<(f64, f64, [f64; 2])>,
}

/// One small multiple: the cells that share a setting of the other varied parameters.
#[derive(Clone, Debug)]
pub struct StudyFacet {
    /// That setting ("evader_speed = 0.9, pursuit = relay"; empty when nothing else varies).
    pub title: String,
    pub lines: Vec<StudyLine>,
}

/// What the x parameter's values are: numbers at their value (integers get integer ticks),
/// or categories, one tick each with its name.
#[derive(Clone, Debug, PartialEq)]
pub enum StudyAxis {
    Numbers,
    Integers,
    Categories(Vec<String>),
}

/// Facets a row holds.
const FACET_COLUMNS: usize = 3;

/// A number for a tick label: at most three decimals, no trailing zeros ("0.9", "2000").
fn number_label(v: &f64) -> String {
    let text = format!("{v:.3}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    if text == "-0" {
        "0".into()
    } else {
        text.to_string()
    }
}

/// An outcome rate against a varied parameter with its 95% intervals: a panel (facet) per
/// setting of the other varied parameters, a line per method in the method's colour and
/// marker, the legend in a column of its own to the right.
pub fn study_plot_svg(
    title: &str,
    x_label: &str,
    axis: &StudyAxis,
    outcome: &str,
    facets: &[StudyFacet],
) -> Result<String, ChartError> {
    let columns = match facets.len() {
        0 => 1,
        4 => 2,
        n => n.min(FACET_COLUMNS),
    };
    let rows = facets.len().max(1).div_ceil(columns);
    let panel: (u32, u32) = if facets.len() <= 1 { (520, 380) } else { (340, 280) };
    let width = panel.0 * columns as u32 + LEGEND_WIDTH;
    let height = 40 + panel.1 * rows as u32;
    let mut methods: Vec<&str> = Vec::new();
    for line in facets.iter().flat_map(|f| &f.lines) {
        if !methods.contains(&line.method.as_str()) {
            methods.push(&line.method);
        }
    }
    let x_range = axis.range(facets.iter().flat_map(|f| &f.lines).flat_map(|l| l.points.iter().map(|p| p.0)));
    let texts = FacetTexts { x_label, y_label: format!("{outcome} (95% interval)") };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let titled = drawn(root.titled(title, ("sans-serif", TITLE_FONT)))?;
        let (plots, legend) = titled.split_horizontally(width - LEGEND_WIDTH);
        let areas = plots.split_evenly((rows, columns));
        for (area, facet) in areas.iter().zip(facets) {
            draw_facet(&root, area, facet, axis, x_range, &texts)?;
        }
        let entries: Vec<LegendEntry> = methods.iter().map(|m| LegendEntry::method(m)).collect();
        draw_legend(&legend.margin(40, 0, 6, 6), &entries)?;
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

/// The axis titles every facet of a study plot shares.
struct FacetTexts<'a> {
    x_label: &'a str,
    y_label: String,
}

impl StudyAxis {
    /// The x range that shows every value of `xs`: categories at 0, 1, ... with half a step
    /// either side, numbers padded by 5% (integers by at least half a step).
    fn range(&self, xs: impl Iterator<Item = f64>) -> (f64, f64) {
        let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
        match self {
            StudyAxis::Categories(names) => (-0.5, names.len().max(1) as f64 - 0.5),
            _ if x0.is_finite() && x1 > x0 => {
                let pad = if *self == StudyAxis::Integers { 0.5_f64.max(0.05 * (x1 - x0)) } else { 0.05 * (x1 - x0) };
                (x0 - pad, x1 + pad)
            }
            _ if x0.is_finite() => (x0 - 1.0, x1 + 1.0),
            _ => (0.0, 1.0),
        }
    }

    /// How many x labels to ask for over `(x0, x1)`.
    fn ticks(&self, (x0, x1): (f64, f64)) -> usize {
        match self {
            StudyAxis::Categories(names) => names.len().max(1),
            StudyAxis::Integers => whole_step_labels(x0.ceil(), x1.floor(), 11),
            StudyAxis::Numbers => 6,
        }
    }

    /// The label at `v`: a category's name at its whole position (none between), an integer,
    /// or a number.
    fn label(&self, v: &f64) -> String {
        match self {
            StudyAxis::Categories(names) => {
                let k = v.round();
                if (v - k).abs() < 1e-9 && k >= 0.0 {
                    names.get(k as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            }
            StudyAxis::Integers => integer_label(v),
            StudyAxis::Numbers => number_label(v),
        }
    }
}

/// One facet: its mesh, and each method's line with whiskers and markers.
fn draw_facet(
    root: &DrawingArea<SVGBackend<'_>, Shift>,
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    facet: &StudyFacet,
    axis: &StudyAxis,
    (x0, x1): (f64, f64),
    texts: &FacetTexts<'_>,
) -> Result<(), ChartError> {
    let mut builder = ChartBuilder::on(area);
    builder.margin(10).x_label_area_size(42).y_label_area_size(52);
    if !facet.title.is_empty() {
        builder.caption(&facet.title, ("sans-serif", CAPTION_FONT));
    }
    let mut chart = drawn(builder.build_cartesian_2d(x0..x1, 0.0..1.0))?;
    drawn(
        chart
            .configure_mesh()
            .x_labels(axis.ticks((x0, x1)))
            .x_label_formatter(&|v| axis.label(v))
            .y_label_formatter(&|v| format!("{:.0}%", v * 100.0))
            .x_label_style(("sans-serif", TICK_FONT))
            .y_label_style(("sans-serif", TICK_FONT))
            .axis_desc_style(("sans-serif", AXIS_FONT))
            .x_desc(texts.x_label)
            .y_desc(&texts.y_label)
            .draw(),
    )?;
    for line in &facet.lines {
        let colour = method_colour(&line.method);
        let points: Vec<(f64, f64)> = line.points.iter().map(|p| (p.0, p.1)).collect();
        drawn(chart.draw_series(LineSeries::new(points.clone(), colour.stroke_width(2))))?;
        let whiskers =
            line.points.iter().map(|p| PathElement::new(vec![(p.0, p.2[0]), (p.0, p.2[1])], colour.stroke_width(1)));
        drawn(chart.draw_series(whiskers))?;
        for p in &points {
            draw_marker(root, chart.backend_coord(p), method_marker(&line.method), colour, 4)?;
        }
    }
    Ok(())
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
    // Two panels a row: each stays as wide as half a page, so its text reads at page width.
    const PANEL: (u32, u32) = (480, 380);
    let columns = maps.len().clamp(1, 2);
    let rows = maps.len().max(1).div_ceil(columns);
    let mut svg = String::new();
    {
        let width = PANEL.0 * columns as u32;
        let root = SVGBackend::with_string(&mut svg, (width, PANEL.1 * rows as u32 + 36)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let root = drawn(root.titled(title, ("sans-serif", TITLE_FONT)))?;
        let (nx, ny) = (x_values.len().max(1), y_values.len().max(1));
        for (area, map) in root.split_evenly((rows, columns)).iter().zip(maps) {
            let mut chart = drawn(
                ChartBuilder::on(area)
                    .caption(&map.label, ("sans-serif", CAPTION_FONT).into_font().color(&method_colour(&map.label)))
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
            for (yi, row) in map.rates.iter().enumerate() {
                for (xi, rate) in row.iter().enumerate() {
                    let corners = [(xi as f64, yi as f64), (xi as f64 + 1.0, yi as f64 + 1.0)];
                    let fill = rate.map_or(RGBColor(255, 255, 255), rate_fill);
                    drawn(chart.draw_series(std::iter::once(Rectangle::new(corners, fill.filled()))))?;
                    drawn(chart.draw_series(std::iter::once(Rectangle::new(
                        corners,
                        RGBColor(120, 120, 120).stroke_width(1),
                    ))))?;
                    let text = rate.map_or_else(|| "-".to_string(), |r| format!("{:.1}%", 100.0 * r));
                    let ink = if rate.is_some_and(|r| r > 0.55) { WHITE } else { BLACK };
                    let style = ("sans-serif", LEGEND_FONT).into_font().color(&ink).pos(
                        plotters::style::text_anchor::Pos::new(
                            plotters::style::text_anchor::HPos::Center,
                            plotters::style::text_anchor::VPos::Center,
                        ),
                    );
                    drawn(chart.draw_series(std::iter::once(Text::new(
                        text,
                        (xi as f64 + 0.5, yi as f64 + 0.5),
                        style,
                    ))))?;
                }
            }
        }
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}

/// A study's `outcome` rate against its varied parameter `x`, from its cells: a facet per
/// setting of the other varied parameters (in the order of the cells), a line per method.
/// `title` names the study. The server's `plot.svg` and `pegq study --svg` draw this.
pub fn study_rate_plot(
    title: &str,
    vary: &BTreeMap<String, Vec<Value>>,
    cells: &[CellResult],
    x: &str,
    outcome: Outcome,
) -> Result<String, ChartError> {
    let values = vary.get(x).map(Vec::as_slice).unwrap_or_default();
    let axis = if values.iter().all(|v| v.as_i64().is_some() || v.as_u64().is_some()) {
        StudyAxis::Integers
    } else if values.iter().all(Value::is_number) {
        StudyAxis::Numbers
    } else {
        StudyAxis::Categories(values.iter().map(value_text).collect())
    };
    // Numbers are plotted at their value, anything else at its place in the list.
    let position = |v: &Value| match axis {
        StudyAxis::Categories(_) => values.iter().position(|w| w == v).unwrap_or(0) as f64,
        _ => v.as_f64().unwrap_or(0.0),
    };
    let mut facets: Vec<StudyFacet> = Vec::new();
    for cell in cells {
        let rest: Vec<String> =
            cell.setting.iter().filter(|(k, _)| *k != x).map(|(k, v)| format!("{k} = {}", value_text(v))).collect();
        let title = rest.join(", ");
        let facet = match facets.iter().position(|f| f.title == title) {
            Some(i) => &mut facets[i],
            None => {
                facets.push(StudyFacet { title, lines: Vec::new() });
                facets.last_mut().expect("just pushed")
            }
        };
        let at = position(&cell.setting[x]);
        for (method, stats) in &cell.methods {
            let Some((r, lo, hi)) = rate_of(stats, outcome) else { continue };
            let line = match facet.lines.iter().position(|l| &l.method == method) {
                Some(i) => &mut facet.lines[i],
                None => {
                    facet.lines.push(StudyLine { method: method.clone(), points: Vec::new() });
                    facet.lines.last_mut().expect("just pushed")
                }
            };
            line.points.push((at, r, [lo, hi]));
        }
    }
    for line in facets.iter_mut().flat_map(|f| &mut f.lines) {
        line.points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let title = format!("{title}: {} rate against {x}", outcome.as_str());
    study_plot_svg(&title, x, &axis, outcome.as_str(), &facets)
}

pub use crate::domain::study::value_text;

/// A method's rate of `outcome` and its 95% interval, from a cell's statistics.
fn rate_of(stats: &Value, outcome: Outcome) -> Option<(f64, f64, f64)> {
    let rate = &stats[outcome.as_str()];
    Some((rate["rate"].as_f64()?, rate["ci95"][0].as_f64()?, rate["ci95"][1].as_f64()?))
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
    let rest: Vec<String> = at.iter().map(|(k, v)| format!("{k} = {}", value_text(v))).collect();
    let title = format!(
        "{title}: {} rate{}",
        outcome.as_str(),
        if rest.is_empty() { String::new() } else { format!(" at {}", rest.join(", ")) }
    );
    study_heatmap_svg(&title, (x, &xs), (y, &ys), &maps)
}
