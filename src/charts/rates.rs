//! Outcome rates per method as bars with their intervals.

use plotters::prelude::*;

use super::*;
use crate::engine::stats::MethodStats;

/// Outcome rates per method as bars (captured, reached, timeout) with their 95% intervals.
/// Each bar is a `rect` filled with [`OUTCOME_FILLS`] and as tall as its rate.
pub fn rates_svg(title: &str, methods: &[(String, MethodStats)]) -> Result<String, ChartError> {
    let mut svg = String::new();
    {
        let width = (160 * methods.len().max(1) as u32 + 80).max(380) + LEGEND_WIDTH;
        let root = SVGBackend::with_string(&mut svg, (width, 360)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let titled = drawn(root.titled(title, ("sans-serif", TITLE_FONT)))?;
        let (plot, legend) = titled.split_horizontally(width - LEGEND_WIDTH);
        let groups = methods.len().max(1) as f64;
        let mut chart = drawn(
            ChartBuilder::on(&plot)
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
                .y_label_formatter(&|v| format!("{:.0}%", v * 100.0))
                .x_label_style(("sans-serif", TICK_FONT))
                .y_label_style(("sans-serif", TICK_FONT))
                .axis_desc_style(("sans-serif", AXIS_FONT))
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
        let entries: Vec<LegendEntry> = ["captured", "reached", "timeout"]
            .into_iter()
            .zip(OUTCOME_FILLS)
            .map(|(name, fill)| LegendEntry::bar(name, fill))
            .collect();
        draw_legend(&legend.margin(20, 0, 6, 6), &entries)?;
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}
