//! A picture in the forms a paper takes, from the same drawing: the SVG as it is, as a vector
//! PDF (svg2pdf) or as a 300 dpi PNG (resvg). Text is set in DejaVu Sans, which ships inside
//! the binary (`fonts/`, with its licence), so a picture prints the same on every machine whatever fonts
//! it has.

use std::str::FromStr;
use std::sync::{Arc, OnceLock};

use resvg::{tiny_skia, usvg};

use super::ChartError;

/// The font every picture's text is set in when it is printed.
const FONT: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");
const FONT_FAMILY: &str = "DejaVu Sans";

/// Dots per inch of a PNG: print resolution.
pub const PNG_DPI: f32 = 300.0;
/// The pictures' unit: a CSS pixel, 1/96 inch (so a 690 px wide picture prints 7.2 in wide).
const CSS_DPI: f32 = 96.0;

/// A picture's file format.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PictureFormat {
    #[default]
    Svg,
    Pdf,
    Png,
}

impl PictureFormat {
    pub const ALL: [PictureFormat; 3] = [PictureFormat::Svg, PictureFormat::Pdf, PictureFormat::Png];

    pub fn as_str(self) -> &'static str {
        match self {
            PictureFormat::Svg => "svg",
            PictureFormat::Pdf => "pdf",
            PictureFormat::Png => "png",
        }
    }

    pub fn content_type(self) -> &'static str {
        match self {
            PictureFormat::Svg => "image/svg+xml",
            PictureFormat::Pdf => "application/pdf",
            PictureFormat::Png => "image/png",
        }
    }
}

impl FromStr for PictureFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PictureFormat::ALL
            .into_iter()
            .find(|f| f.as_str() == s)
            .ok_or_else(|| format!("'{s}' is not a picture format (svg, pdf or png)"))
    }
}

impl std::fmt::Display for PictureFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The fonts the printed pictures use: the shipped one alone, standing in for every generic
/// family the SVG names (plotters writes `sans-serif`).
fn fonts() -> Arc<usvg::fontdb::Database> {
    static FONTS: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    FONTS
        .get_or_init(|| {
            let mut db = usvg::fontdb::Database::new();
            db.load_font_data(FONT.to_vec());
            db.set_sans_serif_family(FONT_FAMILY);
            db.set_serif_family(FONT_FAMILY);
            db.set_monospace_family(FONT_FAMILY);
            Arc::new(db)
        })
        .clone()
}

/// `svg` in `format`: the text itself, a PDF, or a PNG at [`PNG_DPI`].
pub fn render(svg: String, format: PictureFormat) -> Result<Vec<u8>, ChartError> {
    if format == PictureFormat::Svg {
        return Ok(svg.into_bytes());
    }
    let options = usvg::Options { fontdb: fonts(), font_family: FONT_FAMILY.into(), ..usvg::Options::default() };
    let tree = usvg::Tree::from_str(&svg, &options).map_err(|e| ChartError(format!("the SVG does not parse: {e}")))?;
    match format {
        PictureFormat::Svg => unreachable!("returned above"),
        PictureFormat::Pdf => {
            let page = svg2pdf::PageOptions { dpi: CSS_DPI };
            svg2pdf::to_pdf(&tree, svg2pdf::ConversionOptions::default(), page)
                .map_err(|e| ChartError(format!("cannot make the PDF: {e}")))
        }
        PictureFormat::Png => png(&tree),
    }
}

fn png(tree: &usvg::Tree) -> Result<Vec<u8>, ChartError> {
    let scale = PNG_DPI / CSS_DPI;
    let size = tree.size().to_int_size().scale_by(scale).ok_or_else(|| ChartError("an empty picture".into()))?;
    let mut pixmap = tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| ChartError(format!("a picture of {} x {} px is too large", size.width(), size.height())))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(tree, tiny_skia::Transform::from_scale(scale, scale), &mut pixmap.as_mut());
    let encoded = pixmap.encode_png().map_err(|e| ChartError(format!("cannot encode the PNG: {e}")))?;
    Ok(with_resolution(encoded, PNG_DPI))
}

/// The PNG with a `pHYs` chunk stating its resolution, right after the header chunk (as the
/// format asks: before the image data), so it prints at its size rather than at 72 dpi.
fn with_resolution(png: Vec<u8>, dpi: f32) -> Vec<u8> {
    // Signature (8 bytes), then IHDR: length (4), type (4), 13 bytes of data, CRC (4).
    const AFTER_HEADER: usize = 8 + 4 + 4 + 13 + 4;
    let per_metre = (f64::from(dpi) / 0.0254).round() as u32;
    let mut chunk = b"pHYs".to_vec();
    chunk.extend(per_metre.to_be_bytes());
    chunk.extend(per_metre.to_be_bytes());
    chunk.push(1); // the unit is the metre
    let crc = crc32fast::hash(&chunk);
    let mut out = Vec::with_capacity(png.len() + 21);
    out.extend(&png[..AFTER_HEADER]);
    out.extend(9u32.to_be_bytes());
    out.extend(chunk);
    out.extend(crc.to_be_bytes());
    out.extend(&png[AFTER_HEADER..]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const SVG: &str = r##"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="100" viewBox="0 0 200 100">
        <rect x="10" y="10" width="80" height="80" fill="#B2182B"/>
        <text x="100" y="50" font-family="sans-serif" font-size="16">captured 12%</text></svg>"##;

    #[test]
    fn a_png_is_at_300_dpi_and_says_so() {
        let png = render(SVG.into(), PictureFormat::Png).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
        let height = u32::from_be_bytes(png[20..24].try_into().unwrap());
        assert_eq!((width, height), (625, 313), "200 x 100 CSS px at 300 dpi");
        let at = png.windows(4).position(|w| w == b"pHYs").expect("a pHYs chunk");
        let per_metre = u32::from_be_bytes(png[at + 4..at + 8].try_into().unwrap());
        assert_eq!(per_metre, 11811, "300 dpi");
        let decoded = tiny_skia::Pixmap::decode_png(&png).expect("a PNG that decodes");
        // The square is drawn in its colour; text is drawn (dark pixels right of the square).
        let pixel = decoded.pixel(150, 150).unwrap();
        assert_eq!((pixel.red(), pixel.green(), pixel.blue()), (0xB2, 0x18, 0x2B));
        let inked = (313..625)
            .flat_map(|x| (0..313).map(move |y| (x, y)))
            .filter(|&(x, y)| decoded.pixel(x, y).is_some_and(|p| p.red() < 100));
        assert!(inked.count() > 200, "the text is set in the shipped font");
    }

    #[test]
    fn a_pdf_is_a_vector_page_with_the_font_embedded() {
        let pdf = render(SVG.into(), PictureFormat::Pdf).unwrap();
        assert!(pdf.starts_with(b"%PDF-"));
        let text = String::from_utf8_lossy(&pdf);
        assert!(text.contains("DejaVu"), "the font is embedded");
        // 200 x 100 CSS px is 150 x 75 pt.
        assert!(text.contains("/MediaBox [0 0 150 75]"), "{}", &text[..text.len().min(2000)]);
    }

    #[test]
    fn formats_read_back_and_refuse_others() {
        for f in PictureFormat::ALL {
            assert_eq!(f.as_str().parse::<PictureFormat>(), Ok(f));
        }
        assert!("jpeg".parse::<PictureFormat>().unwrap_err().contains("svg, pdf or png"));
        assert_eq!(render(SVG.into(), PictureFormat::Svg).unwrap(), SVG.as_bytes());
    }
}
