//! The per-stage decision cost of each method against the number of pursuers.

use plotters::prelude::*;

use super::*;
use crate::bench::DecisionTiming;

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
