//! What every picture shares: a method's colour and marker (the same on every page and
//! picture), font sizes, decade ticks for log axes, and legends drawn beside the plot, never
//! over it.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{drawn, ChartError};

/// Font sizes as plotters takes them: its SVG backend writes `font-size` as size / 1.24, so
/// [`TICK_FONT`] (the smallest) is drawn at 11.3 px at the picture's own width.
pub const TITLE_FONT: u32 = 20;
pub const CAPTION_FONT: u32 = 17;
pub const AXIS_FONT: u32 = 16;
pub const TICK_FONT: u32 = 14;
pub const LEGEND_FONT: u32 = 14;
/// The least `font-size` any picture may write (px), checked by the tests.
#[cfg(test)]
pub const MIN_FONT_PX: f64 = 11.0;

/// Width of the legend column to the right of a plot.
pub const LEGEND_WIDTH: u32 = 170;

pub use crate::engine::policy::{Marker, Palette};

/// A colour of the engine's tables as plotters takes it.
pub fn rgb([r, g, b]: [u8; 3]) -> RGBColor {
    RGBColor(r, g, b)
}

/// A label's colour drawn alone: a method's own, a learner's or policy's the first of its
/// [`Palette`] (pictures of several named labels colour them by the palette of all of them).
pub fn method_colour(label: &str) -> RGBColor {
    rgb(Palette::of_texts([label]).colour_of(label))
}

/// A label's marker drawn alone (see [`method_colour`]).
pub fn method_marker(label: &str) -> Marker {
    Palette::of_texts([label]).marker_of(label)
}

/// The colour as CSS (`#RRGGBB`), for pages that key tables to the pictures.
pub fn css_colour(colour: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", colour.0, colour.1, colour.2)
}

/// Draw a marker centred at a pixel position (backend coordinates).
pub fn draw_marker<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (x, y): (i32, i32),
    marker: Marker,
    colour: RGBColor,
    size: i32,
) -> Result<(), ChartError> {
    let style = colour.filled();
    match marker {
        Marker::Circle => drawn(area.draw(&Circle::new((x, y), size, style))),
        Marker::Square => drawn(area.draw(&Rectangle::new([(x - size, y - size), (x + size, y + size)], style))),
        Marker::Triangle => {
            drawn(area.draw(&Polygon::new(
                vec![(x, y - size - 1), (x - size - 1, y + size), (x + size + 1, y + size)],
                style,
            )))
        }
        Marker::Diamond => drawn(area.draw(&Polygon::new(
            vec![(x, y - size - 1), (x + size + 1, y), (x, y + size + 1), (x - size - 1, y)],
            style,
        ))),
        Marker::Cross => {
            let stroke = colour.stroke_width(2);
            drawn(area.draw(&PathElement::new(vec![(x - size, y - size), (x + size, y + size)], stroke)))?;
            drawn(area.draw(&PathElement::new(vec![(x - size, y + size), (x + size, y - size)], stroke)))
        }
        Marker::Plus => {
            let (stroke, arm) = (colour.stroke_width(2), size + 1);
            drawn(area.draw(&PathElement::new(vec![(x - arm, y), (x + arm, y)], stroke)))?;
            drawn(area.draw(&PathElement::new(vec![(x, y - arm), (x, y + arm)], stroke)))
        }
        Marker::TriangleDown => {
            drawn(area.draw(&Polygon::new(
                vec![(x, y + size + 1), (x - size - 1, y - size), (x + size + 1, y - size)],
                style,
            )))
        }
        Marker::Star => {
            // Five points at the outer radius, five between them at 0.45 of it.
            let points: Vec<(i32, i32)> = (0..10)
                .map(|k| {
                    let r = if k % 2 == 0 { f64::from(size + 2) } else { 0.45 * f64::from(size + 2) };
                    let a = std::f64::consts::PI * (k as f64 / 5.0 - 0.5);
                    (x + (r * a.cos()).round() as i32, y + (r * a.sin()).round() as i32)
                })
                .collect();
            drawn(area.draw(&Polygon::new(points, style)))
        }
    }
}

/// One legend entry: a label, its colour, and its marker (None: a line alone).
pub struct LegendEntry {
    pub label: String,
    pub colour: RGBColor,
    pub marker: Option<Marker>,
    /// Drawn as a filled box, as the bars it names are, rather than a line.
    pub bar: bool,
}

impl LegendEntry {
    /// The entry of a method's line, in its colour and marker of `palette`.
    pub fn method(label: &str, palette: &Palette) -> Self {
        let (colour, marker) = (rgb(palette.colour_of(label)), palette.marker_of(label));
        Self { label: label.to_string(), colour, marker: Some(marker), bar: false }
    }

    pub fn line(label: impl Into<String>, colour: RGBColor) -> Self {
        Self { label: label.into(), colour, marker: None, bar: false }
    }

    /// The entry of bars filled with `colour`.
    pub fn bar(label: impl Into<String>, colour: RGBColor) -> Self {
        Self { label: label.into(), colour, marker: None, bar: true }
    }
}

/// Height of one legend row.
const LEGEND_ROW: i32 = 18;

/// A legend in its own area (beside the plot, so it never covers data): a line sample, the
/// marker, and the label, one entry a row from the top (a label's further lines, after
/// `\n`, on rows of their own), in a light grey frame.
pub fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[LegendEntry],
) -> Result<(), ChartError> {
    if entries.is_empty() {
        return Ok(());
    }
    let (width, _) = area.dim_in_pixel();
    let rows: usize = entries.iter().map(|e| e.label.lines().count().max(1)).sum();
    let height = 8 + LEGEND_ROW * rows as i32;
    drawn(area.draw(&Rectangle::new([(2, 2), (width as i32 - 4, height)], LEGEND_FRAME.stroke_width(1))))?;
    let font = ("sans-serif", LEGEND_FONT).into_font().color(&BLACK).pos(plotters::style::text_anchor::Pos::new(
        plotters::style::text_anchor::HPos::Left,
        plotters::style::text_anchor::VPos::Center,
    ));
    let mut row = 0;
    for entry in entries {
        let y = 4 + LEGEND_ROW / 2 + LEGEND_ROW * row;
        if entry.bar {
            let outline = RGBColor(90, 90, 90);
            drawn(area.draw(&Rectangle::new([(12, y - 6), (26, y + 6)], entry.colour.filled())))?;
            drawn(area.draw(&Rectangle::new([(12, y - 6), (26, y + 6)], outline.stroke_width(1))))?;
        } else {
            drawn(area.draw(&PathElement::new(vec![(8, y), (30, y)], entry.colour.stroke_width(2))))?;
        }
        if let Some(marker) = entry.marker {
            draw_marker(area, (19, y), marker, entry.colour, 3)?;
        }
        for line in entry.label.lines() {
            let y = 4 + LEGEND_ROW / 2 + LEGEND_ROW * row;
            drawn(area.draw(&Text::new(fit(line, width.saturating_sub(44)), (36, y), font.clone())))?;
            row += 1;
        }
    }
    Ok(())
}

/// The grid's colour: light, at the ticks only, so it guides the eye without hatching.
pub const GRID: RGBColor = RGBColor(228, 228, 228);

/// The legend's frame colour (the tests find the legend's box by it).
pub const LEGEND_FRAME: RGBColor = RGBColor(160, 160, 160);

/// A label cut to what fits in `room` pixels at the legend's font (with an ellipsis).
pub fn fit(label: &str, room: u32) -> String {
    // Sans-serif at 11.3 px averages about 6.5 px a character.
    let most = (room * 2 / 13).max(4) as usize;
    if label.chars().count() <= most {
        label.to_string()
    } else {
        let kept: String = label.chars().take(most - 1).collect();
        format!("{kept}…")
    }
}

/// The decades a log axis over (lo, hi) spans, as exponents: from the one at or below lo to
/// the one at or above hi (at least one decade).
pub fn decades(lo: f64, hi: f64) -> (i32, i32) {
    let lo = if lo > 0.0 && lo.is_finite() { lo.log10().floor() as i32 } else { -12 };
    let hi = if hi > 0.0 && hi.is_finite() { hi.log10().ceil() as i32 } else { 0 };
    (lo, hi.max(lo + 1))
}

/// A log axis is drawn as log10 of its values on a linear axis over whole decades: its tick
/// labels are the powers of ten and nothing else ("1e-6", "0.01", "1", "100").
pub fn decade_label(exponent: &f64) -> String {
    let k = exponent.round();
    if (exponent - k).abs() > 1e-9 {
        return String::new();
    }
    match k as i32 {
        -2 => "0.01".into(),
        -1 => "0.1".into(),
        0 => "1".into(),
        1 => "10".into(),
        2 => "100".into(),
        k => format!("1e{k}"),
    }
}

/// How many labels to ask for on an axis of whole steps from `lo` to `hi`, so that the ticks
/// fall on whole steps (at most `most` of them).
pub fn whole_step_labels(lo: f64, hi: f64, most: usize) -> usize {
    (((hi - lo).round() as usize) + 1).clamp(2, most)
}

/// An integer tick label ("2000", not "2000.0"); empty between integers.
pub fn integer_label(v: &f64) -> String {
    if (v - v.round()).abs() > 1e-9 {
        String::new()
    } else {
        format!("{}", v.round() as i64)
    }
}

/// log10 of a positive value, clamped to the axis' decades.
pub fn log10_clamped(v: f64, (lo, hi): (i32, i32)) -> f64 {
    if v > 0.0 && v.is_finite() {
        v.log10().clamp(f64::from(lo), f64::from(hi))
    } else {
        f64::from(lo)
    }
}

/// A number axis whose ticks and grid lines are exactly the given values and no others (no
/// light grid between them), so the grid guides the eye without reading as hatching.
pub struct Ticked {
    range: std::ops::Range<f64>,
    ticks: Vec<f64>,
}

impl Ticked {
    pub fn new(range: std::ops::Range<f64>, ticks: Vec<f64>) -> Self {
        Self { range, ticks }
    }
}

impl plotters::coord::ranged1d::Ranged for Ticked {
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        plotters::coord::types::RangedCoordf64::from(self.range.clone()).map(value, limit)
    }

    fn key_points<Hint: plotters::coord::ranged1d::KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            Vec::new()
        } else {
            self.ticks.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.range.clone()
    }
}
