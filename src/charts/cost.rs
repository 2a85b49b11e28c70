//! The per-stage decision cost of each method against the number of pursuers.

use plotters::prelude::*;

use super::*;
use serde::{Deserialize, Serialize};

use crate::engine::policy::Method;

/// One method's decision time at one N, as `pegq bench` measures it and the cost plot draws it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DecisionTiming {
    pub method: Method,
    pub pursuers: usize,
    pub median_us: f64,
    pub p90_us: f64,
}

/// The per-stage decision cost against the number of pursuers, one line per method in its
/// colour and marker, on a log axis of whole decades (the paper's Fig. "matcompare"), from
/// `pegq bench`'s timings; the legend beside the plot.
pub fn cost_svg(timings: &[DecisionTiming]) -> Result<String, ChartError> {
    let mut svg = String::new();
    {
        let width = 560 + LEGEND_WIDTH;
        let root = SVGBackend::with_string(&mut svg, (width, 400)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let titled = drawn(root.titled("Time to build and solve one stage game", ("sans-serif", TITLE_FONT)))?;
        let (plot, legend) = titled.split_horizontally(width - LEGEND_WIDTH);
        let max_n = timings.iter().map(|t| t.pursuers).max().unwrap_or(1).max(2) as f64;
        let decades = {
            let (lo, hi) =
                timings.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), t| (lo.min(t.median_us), hi.max(t.median_us)));
            if lo.is_finite() && lo > 0.0 {
                decades(lo, hi)
            } else {
                (-2, 0)
            }
        };
        let mut chart = drawn(
            ChartBuilder::on(&plot)
                .margin(12)
                .x_label_area_size(42)
                .y_label_area_size(64)
                .build_cartesian_2d(0.0..max_n * 1.05, f64::from(decades.0)..f64::from(decades.1)),
        )?;
        drawn(
            chart
                .configure_mesh()
                .x_labels(whole_step_labels(0.0, max_n, 11))
                .x_label_formatter(&integer_label)
                .y_labels(whole_step_labels(f64::from(decades.0), f64::from(decades.1), 10))
                .y_label_formatter(&decade_label)
                .x_label_style(("sans-serif", TICK_FONT))
                .y_label_style(("sans-serif", TICK_FONT))
                .axis_desc_style(("sans-serif", AXIS_FONT))
                .x_desc("pursuers N")
                .y_desc("microseconds (median, log)")
                .draw(),
        )?;
        let mut methods: Vec<_> = timings.iter().map(|t| t.method).collect();
        methods.sort();
        methods.dedup();
        let mut entries = Vec::new();
        for method in &methods {
            let (colour, marker) = (method_colour(method.as_str()), method_marker(method.as_str()));
            let mut points: Vec<(f64, f64)> = timings
                .iter()
                .filter(|t| t.method == *method)
                .map(|t| (t.pursuers as f64, log10_clamped(t.median_us, decades)))
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            drawn(chart.draw_series(LineSeries::new(points.clone(), colour.stroke_width(2))))?;
            for p in &points {
                draw_marker(&root, chart.backend_coord(p), marker, colour, 4)?;
            }
            entries.push(LegendEntry { label: method.label().to_string(), colour, marker: Some(marker), bar: false });
        }
        draw_legend(&legend.margin(20, 0, 6, 6), &entries)?;
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}
