//! A study's outcome rates against its varied parameters: lines, and heatmaps over two.

use std::collections::BTreeMap;

use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::Value;

use super::*;
use crate::domain::study::CellResult;
use crate::engine::dynamics::Outcome;
use crate::engine::policy::Palette;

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

/// The most values of a numeric axis that each get a tick of their own.
const VALUE_TICKS: usize = 12;

/// How far apart methods' points at one category are set (in steps between categories), so
/// their intervals do not hide each other.
const DODGE: f64 = 0.09;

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
    palette: &Palette,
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
    let points = || facets.iter().flat_map(|f| &f.lines).flat_map(|l| &l.points);
    let x_range = axis.range(points().map(|p| p.0));
    let scale = FacetScale {
        x_range,
        x_ticks: axis.key_points(x_range, points().map(|p| p.0)),
        rates: RateAxis::fitting(points().flat_map(|p| p.2)),
    };
    let texts = FacetTexts { x_label, y_label: format!("{outcome} (95% interval)") };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let titled = drawn(root.titled(title, ("sans-serif", TITLE_FONT)))?;
        let (plots, legend) = titled.split_horizontally(width - LEGEND_WIDTH);
        let areas = plots.split_evenly((rows, columns));
        for (area, facet) in areas.iter().zip(facets) {
            draw_facet(&root, area, facet, axis, &scale, &texts, (&methods, palette))?;
        }
        let entries: Vec<LegendEntry> = methods.iter().map(|m| LegendEntry::method(m, palette)).collect();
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

/// The axes every facet of a study plot shares, so panels read against each other.
struct FacetScale {
    x_range: (f64, f64),
    /// Where x ticks and grid lines go: at the values where there are few.
    x_ticks: Vec<f64>,
    rates: RateAxis,
}

/// A rate axis that fits the intervals drawn (captured rates of 1-13% are not drawn on
/// 0-100%): from 0, or from below the lowest interval where every one lies in the upper half,
/// to the first tick above the highest, with ticks a 1-2-5 step apart.
#[derive(Clone, Debug, PartialEq)]
pub struct RateAxis {
    pub lo: f64,
    pub hi: f64,
    pub step: f64,
}

/// The most ticks a rate axis asks for.
const RATE_TICKS: f64 = 8.0;

impl RateAxis {
    pub fn fitting(ends: impl Iterator<Item = f64>) -> Self {
        let (least, most) =
            ends.filter(|v| v.is_finite()).fold((1.0_f64, 0.0_f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        if most < least {
            return Self { lo: 0.0, hi: 1.0, step: 0.2 };
        }
        let (least, most) = (least.clamp(0.0, 1.0), most.clamp(0.0, 1.0));
        let from = if least > 0.5 * most { least } else { 0.0 };
        let span = (most - from).max(0.001);
        let step = [0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.25]
            .into_iter()
            .find(|step| span / step <= RATE_TICKS)
            .unwrap_or(0.25);
        // Whole steps, rid of the last bit floating point adds (41 x 0.02 is 0.8200000000000001).
        let whole = |v: f64| (v * 1e9).round() / 1e9;
        let lo = whole((from / step).floor() * step);
        let hi = whole(((most / step).ceil() * step).max(lo + step));
        if hi > 1.0 {
            Self { lo: (1.0 - step).min(lo).max(0.0), hi: 1.0, step }
        } else {
            Self { lo, hi, step }
        }
    }

    /// The tick values, lo to hi.
    pub fn ticks(&self) -> Vec<f64> {
        let n = ((self.hi - self.lo) / self.step).round() as usize;
        (0..=n).map(|k| self.lo + k as f64 * self.step).collect()
    }

    /// A tick's label, as a percentage with no more digits than the step needs ("2.5%").
    pub fn label(&self, v: &f64) -> String {
        format!("{}%", number_label(&(v * 100.0)))
    }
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

    /// Where the x ticks go: every category; every value where there are at most
    /// [`VALUE_TICKS`] (a numeric axis with few values ticks at the values); else plotters'
    /// round numbers (whole ones for integers).
    fn key_points(&self, (x0, x1): (f64, f64), xs: impl Iterator<Item = f64>) -> Vec<f64> {
        if let StudyAxis::Categories(names) = self {
            return (0..names.len()).map(|k| k as f64).collect();
        }
        let mut values: Vec<f64> = xs.collect();
        values.sort_by(f64::total_cmp);
        values.dedup();
        if values.len() <= VALUE_TICKS {
            return values;
        }
        let coord: plotters::coord::types::RangedCoordf64 = (x0..x1).into();
        let round = coord.key_points(if *self == StudyAxis::Integers {
            whole_step_labels(x0.ceil(), x1.floor(), 11)
        } else {
            6
        });
        round.into_iter().filter(|v| *self != StudyAxis::Integers || v.fract() == 0.0).collect()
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

/// One facet: its light grid at the ticks, and each method's points with their intervals,
/// joined by lines along a numeric axis; at a category, the methods' points side by side.
fn draw_facet(
    root: &DrawingArea<SVGBackend<'_>, Shift>,
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    facet: &StudyFacet,
    axis: &StudyAxis,
    scale: &FacetScale,
    texts: &FacetTexts<'_>,
    (methods, palette): (&[&str], &Palette),
) -> Result<(), ChartError> {
    let mut builder = ChartBuilder::on(area);
    builder.margin(10).x_label_area_size(42).y_label_area_size(58);
    if !facet.title.is_empty() {
        builder.caption(&facet.title, ("sans-serif", CAPTION_FONT));
    }
    let (x0, x1) = scale.x_range;
    let rates = &scale.rates;
    let mut chart = drawn(builder.build_cartesian_2d(
        Ticked::new(x0..x1, scale.x_ticks.clone()),
        Ticked::new(rates.lo..rates.hi, rates.ticks()),
    ))?;
    drawn(
        chart
            .configure_mesh()
            .bold_line_style(GRID.stroke_width(1))
            .x_label_formatter(&|v| axis.label(v))
            .y_label_formatter(&|v| rates.label(v))
            .x_label_style(("sans-serif", TICK_FONT))
            .y_label_style(("sans-serif", TICK_FONT))
            .axis_desc_style(("sans-serif", AXIS_FONT))
            .x_desc(texts.x_label)
            .y_desc(&texts.y_label)
            .draw(),
    )?;
    let categorical = matches!(axis, StudyAxis::Categories(_));
    for line in &facet.lines {
        let colour = rgb(palette.colour_of(&line.method));
        let k = methods.iter().position(|m| *m == line.method).unwrap_or(0) as f64;
        let shift = if categorical { DODGE * (k - (methods.len() as f64 - 1.0) / 2.0) } else { 0.0 };
        let points: Vec<(f64, f64)> = line.points.iter().map(|p| (p.0 + shift, p.1)).collect();
        if !categorical {
            drawn(chart.draw_series(LineSeries::new(points.clone(), colour.stroke_width(2))))?;
        }
        let whiskers = line
            .points
            .iter()
            .map(|p| PathElement::new(vec![(p.0 + shift, p.2[0]), (p.0 + shift, p.2[1])], colour.stroke_width(1)));
        drawn(chart.draw_series(whiskers))?;
        for p in &points {
            draw_marker(root, chart.backend_coord(p), palette.marker_of(&line.method), colour, 4)?;
        }
    }
    Ok(())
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
        let title = crate::domain::study::setting_text(cell.setting.iter().filter(|(k, _)| *k != x));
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
    let palette = Palette::of_texts(cells.iter().flat_map(|c| c.methods.keys().map(String::as_str)));
    study_plot_svg(&title, x, &axis, outcome.as_str(), &facets, &palette)
}

pub use crate::domain::study::value_text;

/// A method's rate of `outcome` and its 95% interval, from a cell's statistics.
pub(super) fn rate_of(stats: &Value, outcome: Outcome) -> Option<(f64, f64, f64)> {
    let rate = &stats[outcome.as_str()];
    Some((rate["rate"].as_f64()?, rate["ci95"][0].as_f64()?, rate["ci95"][1].as_f64()?))
}
