//! Pictures as pure functions from data to SVG text (plotters' SVG backend; the viewer draws
//! the text, so no font is needed). The server's SVG endpoints and the command line's `--svg`
//! flags draw the same pictures from the same functions.
//!
//! Colours hold in greyscale: pursuers are a dark red, the evader a light green drawn thicker,
//! the target black; outcome bars are dark, mid and light.

mod bands;
mod cost;
mod heatmap;
mod print;
#[cfg(test)]
mod print_tests;
mod rates;
mod study;
mod style;
#[cfg(test)]
mod tests;
mod training;
mod trajectory;

pub use bands::{seed_band, training_bands_svg, SeedGroup, BAND_POINTS};
pub use cost::{cost_svg, DecisionTiming};
pub use heatmap::{study_heatmap_svg, study_rate_heatmap, Heatmap};
pub use print::{render, PictureFormat, PNG_DPI};
pub use rates::rates_svg;
pub use study::{study_plot_svg, study_rate_plot, value_text, RateAxis, StudyAxis, StudyFacet, StudyLine};
pub use style::{css_colour, method_colour, rgb, Palette};
pub use training::{training_comparison_svg, training_curve_svg, CURVE_WINDOW, RUN_COLOURS};
pub use trajectory::{trajectories_svg, TrajectoryPanel};

use plotters::prelude::*;
use style::*;

/// A picture could not be drawn (plotters' error, as text).
#[derive(Debug, thiserror::Error)]
#[error("cannot draw the picture: {0}")]
pub struct ChartError(String);

fn drawn<T, E: std::fmt::Debug>(result: Result<T, E>) -> Result<T, ChartError> {
    result.map_err(|e| ChartError(format!("{e:?}")))
}

const PURSUER: RGBColor = RGBColor(178, 24, 43);
const EVADER: RGBColor = RGBColor(77, 175, 74);
/// Fill of the captured, reached and timeout bars: dark, mid and light greys, so that no
/// outcome reads as a method (M-2 is red) and the bars print the same in black and white.
pub const OUTCOME_FILLS: [RGBColor; 3] = [RGBColor(37, 37, 37), RGBColor(136, 136, 136), RGBColor(218, 218, 218)];
/// Stroke width of the active pursuer's stretch of path (others are drawn 1 wide).
const ACTIVE_STROKE: u32 = 3;

/// Capture disks drawn along a trajectory (and one at the end).
const DISKS_ALONG: usize = 8;
/// Smallest radius a disk is drawn with, in pixels: the paper's disks (ell = 0.01 in an arena
/// of 10) are far below a pixel, and drawn as one-pixel rings, outlined.
const MIN_DISK_PX: f64 = 1.0;

/// The SVG with every character XML cannot hold removed (control characters but tab, line
/// feed and carriage return), so that text from a stored name never breaks the document;
/// plotters escapes the markup characters itself.
fn xml_safe(svg: String) -> String {
    if !svg.chars().any(is_unfit_for_xml) {
        return svg;
    }
    svg.chars().filter(|&c| !is_unfit_for_xml(c)).collect()
}

fn is_unfit_for_xml(c: char) -> bool {
    c.is_control() && !matches!(c, '\t' | '\n' | '\r')
}
