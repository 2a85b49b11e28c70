//! A study's outcome rates against its varied parameters: lines, and heatmaps over two.

use plotters::prelude::*;

use super::*;

/// One line of a study plot: a method in the cells that share the other varied values.
#[derive(Clone, Debug)]
pub struct StudyLine {
    pub label: String,
    /// (x, rate, 95% interval) per cell, in x order.
    pub points: Vec<(f64, f64, [f64; 2])>,
}

/// An outcome rate against a varied parameter, with interval bars, one line per method (and
/// per value of the other varied parameters).
pub fn study_plot_svg(title: &str, x_label: &str, outcome: &str, lines: &[StudyLine]) -> Result<String, ChartError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 420)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let xs = lines.iter().flat_map(|l| l.points.iter().map(|p| p.0));
        let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
        let (x0, x1) = if x0.is_finite() && x1 > x0 { (x0, x1) } else { (x0.min(0.0) - 1.0, x1.max(0.0) + 1.0) };
        let pad = 0.05 * (x1 - x0);
        let mut chart = drawn(
            ChartBuilder::on(&root)
                .caption(title, ("sans-serif", 16))
                .margin(12)
                .x_label_area_size(35)
                .y_label_area_size(55)
                .build_cartesian_2d((x0 - pad)..(x1 + pad), 0.0..1.0),
        )?;
        drawn(chart.configure_mesh().x_desc(x_label).y_desc(format!("{outcome} (95% interval)")).draw())?;
        let palette = [RGBColor(33, 102, 172), PURSUER, RGBColor(27, 120, 55), BLACK, RGBColor(118, 42, 131)];
        for (i, line) in lines.iter().enumerate() {
            let color = palette[i % palette.len()];
            let points: Vec<(f64, f64)> = line.points.iter().map(|p| (p.0, p.1)).collect();
            drawn(chart.draw_series(LineSeries::new(points.clone(), color.stroke_width(2))))?
                .label(line.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2)));
            drawn(chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled()))))?;
            let whiskers =
                line.points.iter().map(|p| PathElement::new(vec![(p.0, p.2[0]), (p.0, p.2[1])], color.stroke_width(1)));
            drawn(chart.draw_series(whiskers))?;
        }
        drawn(chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw())?;
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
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
    const PANEL: (u32, u32) = (420, 400);
    let mut svg = String::new();
    {
        let width = PANEL.0 * maps.len().max(1) as u32;
        let root = SVGBackend::with_string(&mut svg, (width, PANEL.1 + 30)).into_drawing_area();
        drawn(root.fill(&WHITE))?;
        let root = drawn(root.titled(title, ("sans-serif", 16)))?;
        let (nx, ny) = (x_values.len().max(1), y_values.len().max(1));
        for (area, map) in root.split_evenly((1, maps.len().max(1))).iter().zip(maps) {
            let mut chart = drawn(
                ChartBuilder::on(area)
                    .caption(&map.label, ("sans-serif", 14))
                    .margin(10)
                    .x_label_area_size(40)
                    .y_label_area_size(60)
                    .build_cartesian_2d((0..nx).into_segmented(), (0..ny).into_segmented()),
            )?;
            let label_of = |values: &[String], v: &SegmentValue<usize>| match v {
                SegmentValue::CenterOf(i) => values.get(*i).cloned().unwrap_or_default(),
                _ => String::new(),
            };
            drawn(
                chart
                    .configure_mesh()
                    .disable_mesh()
                    .x_desc(x_label)
                    .y_desc(y_label)
                    .x_labels(nx)
                    .y_labels(ny)
                    .x_label_formatter(&|v| label_of(x_values, v))
                    .y_label_formatter(&|v| label_of(y_values, v))
                    .draw(),
            )?;
            for (yi, row) in map.rates.iter().enumerate() {
                for (xi, rate) in row.iter().enumerate() {
                    let corners = [
                        (SegmentValue::Exact(xi), SegmentValue::Exact(yi)),
                        (SegmentValue::Exact(xi + 1), SegmentValue::Exact(yi + 1)),
                    ];
                    let fill = rate.map_or(RGBColor(255, 255, 255), rate_fill);
                    drawn(chart.draw_series(std::iter::once(Rectangle::new(corners.clone(), fill.filled()))))?;
                    drawn(chart.draw_series(std::iter::once(Rectangle::new(
                        corners,
                        RGBColor(120, 120, 120).stroke_width(1),
                    ))))?;
                    let text = rate.map_or_else(|| "-".to_string(), |r| format!("{:.1}%", 100.0 * r));
                    let ink = if rate.is_some_and(|r| r > 0.55) { WHITE } else { BLACK };
                    let style = ("sans-serif", 12).into_font().color(&ink).pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ));
                    drawn(chart.draw_series(std::iter::once(Text::new(
                        text,
                        (SegmentValue::CenterOf(xi), SegmentValue::CenterOf(yi)),
                        style,
                    ))))?;
                }
            }
        }
        drawn(root.present())?;
    }
    Ok(xml_safe(svg))
}
