//! Figures drawn with `plotters`, as SVG text and as PNG files: panels of
//! grouped bars ([`bar_panels`]) and panels of lines ([`line_panels`]), in
//! the Okabe–Ito colour-blind-safe palette ([`PALETTE`]). Layer 0 of
//! `docs/architecture.md`: plain numbers in, a [`Figure`] out, which draws
//! itself as SVG ([`Figure::svg`]) or PNG ([`Figure::png`]); it knows
//! nothing of sessions or protocols (the report, `crate::dataset::report`,
//! and `smg protocol plan --figures` compute what is drawn).
//!
//! The text of both is laid out with one bundled font (DejaVu Sans,
//! `assets/fonts/`, compiled in), so a PNG has its text on a machine with
//! no fonts at all and nothing asks fontconfig; an SVG names "sans-serif"
//! and its viewer renders it. Legends are text in the series' colour
//! (`■ name`), never filled shapes, so the only filled rectangles of a bar
//! figure are its background and its bars (tests measure the bars).
//!
//! Not responsible for choosing what to draw, nor for writing files.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Okabe–Ito: distinguishable with the common colour-vision deficiencies.
/// Black is last: it is the target / template colour of line figures.
pub const PALETTE: [(u8, u8, u8); 8] = [
    (0xE6, 0x9F, 0x00), // orange
    (0x56, 0xB4, 0xE9), // sky blue
    (0x00, 0x9E, 0x73), // bluish green
    (0xD5, 0x5E, 0x00), // vermillion
    (0x00, 0x72, 0xB2), // blue
    (0xCC, 0x79, 0xA7), // reddish purple
    (0xF0, 0xE4, 0x42), // yellow
    (0x00, 0x00, 0x00), // black
];

/// The colour index of grey (outlines such as the reachable square).
pub const GREY: usize = usize::MAX;

/// The palette's colour `i` (wrapping); [`GREY`] is grey.
pub fn colour(i: usize) -> RGBColor {
    if i == GREY {
        return RGBColor(0x99, 0x99, 0x99);
    }
    let (r, g, b) = PALETTE[i % PALETTE.len()];
    RGBColor(r, g, b)
}

/// The palette's colour `i` as `#rrggbb`, for HTML legends.
pub fn colour_hex(i: usize) -> String {
    let (r, g, b) = PALETTE[i % PALETTE.len()];
    format!("#{r:02x}{g:02x}{b:02x}")
}

/// One category on the x axis of a bar panel: one value per series
/// (`None`: no bar, e.g. a not-viable combination).
#[derive(Debug, Clone, PartialEq)]
pub struct BarGroup {
    pub label: String,
    pub values: Vec<Option<f64>>,
}

/// One panel of grouped bars.
#[derive(Debug, Clone, PartialEq)]
pub struct BarPanel {
    pub title: String,
    pub groups: Vec<BarGroup>,
}

/// One line of a line panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// Index into [`PALETTE`].
    pub colour: usize,
    pub points: Vec<(f64, f64)>,
}

/// One panel of lines on fixed axes.
#[derive(Debug, Clone, PartialEq)]
pub struct LinePanel {
    pub title: String,
    pub x: (f64, f64),
    pub y: (f64, f64),
    pub x_label: String,
    pub y_label: String,
    pub lines: Vec<Line>,
    /// An outline drawn first in grey (e.g. the reachable square).
    pub outline: Vec<(f64, f64)>,
}

/// A figure described, not yet drawn: [`Figure::svg`] and [`Figure::png`]
/// draw the same picture, pixel for pixel the same layout.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    title: String,
    /// Width and height in pixels.
    size: (u32, u32),
    cols: usize,
    rows: usize,
    kind: Kind,
}

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Bars {
        y_label: String,
        series: Vec<String>,
        panels: Vec<BarPanel>,
        y_max: f64,
    },
    Lines {
        series: Vec<(usize, String)>,
        panels: Vec<LinePanel>,
    },
}

/// The header's height above the panels (title and legend).
const HEADER_PX: u32 = 60;

/// Where the title is drawn: its top-left corner and its size in pixels
/// (tests look for its ink there).
pub const TITLE_AT: (i32, i32) = (10, 6);
pub const TITLE_PX: u32 = 18;

/// Grouped bars, one panel per entry of `panels`, `cols` panels a row, all
/// on the y axis `0..y_max` labelled `y_label`; `series` names the bars of
/// each group (colour `i` for series `i`). Bars are drawn panel by panel,
/// group by group, series by series, leaving out `None`s.
pub fn bar_panels(
    title: &str,
    y_label: &str,
    series: &[String],
    panels: &[BarPanel],
    y_max: f64,
    cols: usize,
) -> Figure {
    let cols = cols.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(cols).max(1);
    let (pw, ph) = (420u32, 300u32);
    Figure {
        title: title.to_string(),
        size: (pw * cols as u32, ph * rows as u32 + HEADER_PX),
        cols,
        rows,
        kind: Kind::Bars {
            y_label: y_label.to_string(),
            series: series.to_vec(),
            panels: panels.to_vec(),
            y_max,
        },
    }
}

/// Panels of lines, `cols` a row, each `pw` x `ph` pixels; `series` names
/// the colours in the legend line (`(colour, name)`).
pub fn line_panels(
    title: &str,
    series: &[(usize, String)],
    panels: &[LinePanel],
    cols: usize,
    (pw, ph): (u32, u32),
) -> Figure {
    let cols = cols.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(cols).max(1);
    let mut legend: Vec<(usize, String)> = series.to_vec();
    legend.sort_by_key(|(c, _)| *c);
    Figure {
        title: title.to_string(),
        size: (pw * cols as u32, ph * rows as u32 + HEADER_PX),
        cols,
        rows,
        kind: Kind::Lines {
            series: legend,
            panels: panels.to_vec(),
        },
    }
}

impl Figure {
    /// Width and height in pixels.
    pub fn size(&self) -> (u32, u32) {
        self.size
    }

    /// The figure as SVG text (the viewer renders the text with its own
    /// sans-serif font; the layout was measured with the bundled one).
    pub fn svg(&self) -> Result<String, String> {
        register_font();
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, self.size).into_drawing_area();
            self.draw(&root)?;
            root.present().map_err(err)?;
        }
        Ok(svg)
    }

    /// The figure as a PNG file, its text in the bundled DejaVu Sans (no
    /// system font is looked for).
    pub fn png(&self) -> Result<Vec<u8>, String> {
        register_font();
        let (w, h) = self.size;
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, self.size).into_drawing_area();
            self.draw(&root)?;
            root.present().map_err(err)?;
        }
        encode_png(&rgb, self.size)
    }

    fn draw<DB: DrawingBackend>(&self, root: &Area<DB>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let (head, body) = root.split_vertically(HEADER_PX);
        draw_title(&head, &self.title)?;
        let areas = body.split_evenly((self.rows, self.cols));
        match &self.kind {
            Kind::Bars {
                y_label,
                series,
                panels,
                y_max,
            } => {
                let legend: Vec<(usize, String)> = series.iter().cloned().enumerate().collect();
                draw_legend(&head, &legend)?;
                for (panel, area) in panels.iter().zip(areas) {
                    draw_bars(&area, panel, y_label, series.len(), *y_max)?;
                }
            }
            Kind::Lines { series, panels } => {
                draw_legend(&head, series)?;
                for (panel, area) in panels.iter().zip(areas) {
                    draw_lines(&area, panel)?;
                }
            }
        }
        Ok(())
    }
}

type Area<DB> = DrawingArea<DB, plotters::coord::Shift>;

fn draw_bars<DB: DrawingBackend>(
    area: &Area<DB>,
    panel: &BarPanel,
    y_label: &str,
    series: usize,
    y_max: f64,
) -> Result<(), String> {
    let n = panel.groups.len().max(1);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 15))
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(52)
        .build_cartesian_2d(0f64..n as f64, 0f64..y_max)
        .map_err(err)?;
    let labels: Vec<String> = panel.groups.iter().map(|g| g.label.clone()).collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n * 2 + 1)
        .x_label_formatter(&|x| {
            let i = x.floor() as usize;
            if (x - x.floor() - 0.5).abs() < 1e-6 && i < labels.len() {
                labels[i].clone()
            } else {
                String::new()
            }
        })
        .y_desc(y_label)
        .draw()
        .map_err(err)?;
    let width = 0.8 / series.max(1) as f64;
    for (gi, g) in panel.groups.iter().enumerate() {
        for (si, v) in g.values.iter().enumerate() {
            let Some(v) = v else { continue };
            let x0 = gi as f64 + 0.1 + width * si as f64;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0, 0.0), (x0 + width, v.min(y_max))],
                    colour(si).filled(),
                )))
                .map_err(err)?;
        }
    }
    Ok(())
}

fn draw_lines<DB: DrawingBackend>(area: &Area<DB>, panel: &LinePanel) -> Result<(), String> {
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 13))
        .margin(6)
        .x_label_area_size(30)
        .y_label_area_size(44)
        .build_cartesian_2d(panel.x.0..panel.x.1, panel.y.0..panel.y.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_labels(5)
        .y_labels(5)
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .draw()
        .map_err(err)?;
    if !panel.outline.is_empty() {
        chart
            .draw_series(std::iter::once(PathElement::new(
                panel.outline.clone(),
                colour(GREY).stroke_width(2),
            )))
            .map_err(err)?;
    }
    for l in &panel.lines {
        chart
            .draw_series(LineSeries::new(
                l.points.iter().copied(),
                colour(l.colour).stroke_width(if l.colour == 7 { 1 } else { 2 }),
            ))
            .map_err(err)?;
    }
    Ok(())
}

fn draw_title<DB: DrawingBackend>(area: &Area<DB>, title: &str) -> Result<(), String> {
    let style = TextStyle::from(("sans-serif", TITLE_PX).into_font())
        .pos(Pos::new(HPos::Left, VPos::Top))
        .color(&BLACK);
    area.draw_text(title, &style, TITLE_AT).map_err(err)
}

/// `■ name` in each series' colour, one after another.
fn draw_legend<DB: DrawingBackend>(
    area: &Area<DB>,
    series: &[(usize, String)],
) -> Result<(), String> {
    let mut x = 10i32;
    for (c, name) in series {
        let rgb = colour(*c);
        let style = TextStyle::from(("sans-serif", 14).into_font())
            .pos(Pos::new(HPos::Left, VPos::Top))
            .color(&rgb);
        let text = format!("■ {name}");
        area.draw_text(&text, &style, (x, 34)).map_err(err)?;
        x += 30 + 8 * text.chars().count() as i32;
    }
    Ok(())
}

fn err(e: impl std::fmt::Display) -> String {
    format!("drawing a figure: {e}")
}

/// DejaVu Sans, bundled (`assets/fonts/`, its licence beside it), as the
/// one "sans-serif" every figure names: plotters' `ab_glyph` renderer
/// draws the PNGs' text with it and measures the SVGs' text with it.
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bytes are a known-good TrueType file compiled in: a failure
        // here is a broken build, which the unit tests catch.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// RGB pixels (row by row) as a PNG file, through OpenCV's encoder.
fn encode_png(rgb: &[u8], (w, h): (u32, u32)) -> Result<Vec<u8>, String> {
    use opencv::core::{Mat, Vector};
    use opencv::prelude::*;
    let e = |e: opencv::Error| format!("encoding a figure as PNG: {e}");
    let flat = Mat::from_slice(rgb).map_err(e)?;
    let img = flat.reshape(3, h as i32).map_err(e)?;
    debug_assert_eq!(img.cols(), w as i32);
    let mut bgr = Mat::default();
    opencv::imgproc::cvt_color_def(&img, &mut bgr, opencv::imgproc::COLOR_RGB2BGR).map_err(e)?;
    let mut out = Vector::<u8>::new();
    let params = Vector::from_slice(&[opencv::imgcodecs::IMWRITE_PNG_COMPRESSION, 6]);
    opencv::imgcodecs::imencode(".png", &bgr, &mut out, &params).map_err(e)?;
    Ok(out.to_vec())
}

/// A "nice" axis maximum at or above `v` (1, 2 or 5 times a power of ten;
/// at least `floor`).
pub fn nice_max(v: f64, floor: f64) -> f64 {
    let v = if v.is_finite() { v.max(floor) } else { floor };
    let p = 10f64.powf(v.log10().floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * p >= v {
            return m * p;
        }
    }
    10.0 * p
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `(x, y, w, h, fill)` of every `<rect>` in an SVG.
    fn rects(svg: &str) -> Vec<(f64, f64, f64, f64, String)> {
        let attr = |tag: &str, name: &str| -> Option<String> {
            let i = tag.find(&format!(" {name}=\""))? + name.len() + 3;
            Some(tag[i..].split('"').next()?.to_string())
        };
        svg.split("<rect")
            .skip(1)
            .filter_map(|t| {
                let t = t.split("/>").next()?;
                let n = |a| attr(t, a).and_then(|v| v.parse::<f64>().ok());
                Some((
                    n("x")?,
                    n("y")?,
                    n("width")?,
                    n("height")?,
                    attr(t, "fill")?,
                ))
            })
            .collect()
    }

    #[test]
    fn bar_heights_are_proportional_to_the_values_and_missing_ones_are_not_drawn() {
        let panels = vec![BarPanel {
            title: "P1".into(),
            groups: vec![
                BarGroup {
                    label: "A".into(),
                    values: vec![Some(2.0), Some(4.0)],
                },
                BarGroup {
                    label: "B".into(),
                    values: vec![None, Some(8.0)],
                },
            ],
        }];
        let svg = bar_panels("t", "y %", &["a".into(), "b".into()], &panels, 10.0, 1)
            .svg()
            .unwrap();
        let bars: Vec<_> = rects(&svg)
            .into_iter()
            .filter(|r| r.4 != "#FFFFFF")
            .collect();
        assert_eq!(bars.len(), 3, "{svg}");
        let k = bars[2].3 / 8.0;
        for (b, v) in bars.iter().zip([2.0, 4.0, 8.0]) {
            assert!((b.3 - k * v).abs() <= 1.5, "{b:?} for {v}");
        }
        // Series colours: a, b, b.
        assert_eq!(bars[0].4.to_lowercase(), colour_hex(0));
        assert_eq!(bars[2].4.to_lowercase(), colour_hex(1));
        assert!(svg.contains("\nP1\n") && svg.contains("y %"), "{svg}");
    }

    /// Pixels darker than mid-grey in `(x0..x1, y0..y1)` of a decoded
    /// PNG (BGR).
    fn ink(img: &opencv::core::Mat, (x0, x1): (i32, i32), (y0, y1): (i32, i32)) -> usize {
        use opencv::prelude::*;
        let mut n = 0;
        for y in y0..y1.min(img.rows()) {
            for x in x0..x1.min(img.cols()) {
                let p = img.at_2d::<opencv::core::Vec3b>(y, x).unwrap();
                n += usize::from(p.iter().map(|&c| c as u32).sum::<u32>() < 3 * 128);
            }
        }
        n
    }

    #[test]
    fn png_decodes_with_the_bundled_font_s_title_where_it_is_drawn() {
        use opencv::prelude::*;
        let panel = LinePanel {
            title: "panel".into(),
            x: (0.0, 1.0),
            y: (0.0, 1.0),
            x_label: "x".into(),
            y_label: "y".into(),
            lines: vec![Line {
                colour: 4,
                points: vec![(0.0, 0.0), (1.0, 1.0)],
            }],
            outline: vec![],
        };
        let decode = |title: &str| {
            let fig = line_panels(title, &[], std::slice::from_ref(&panel), 1, (400, 300));
            let png = fig.png().unwrap();
            assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
            let img = opencv::imgcodecs::imdecode(
                &opencv::core::Vector::<u8>::from_slice(&png),
                opencv::imgcodecs::IMREAD_COLOR,
            )
            .unwrap();
            assert_eq!((img.cols(), img.rows()), (400, 360));
            img
        };
        let (x, y) = TITLE_AT;
        let band = (y, y + TITLE_PX as i32 + 4);
        let titled = decode("Mean absolute error");
        let blank = decode("");
        // The title's glyphs are ink in its band, across about its width
        // (19 characters of 18 px DejaVu Sans: 150-200 px), and nothing
        // to the right of it; without a title the band is white.
        assert_eq!(ink(&blank, (0, 400), band), 0);
        assert!(ink(&titled, (x, x + 60), band) > 40);
        assert!(ink(&titled, (x + 120, x + 150), band) > 20);
        assert_eq!(ink(&titled, (x + 220, 400), band), 0);
        // The panel below is drawn in both (axis labels are text too).
        assert!(ink(&blank, (0, 400), (60, 360)) > 200);
    }

    #[test]
    fn nice_maxima() {
        assert_eq!(nice_max(3.2, 1.0), 5.0);
        assert_eq!(nice_max(12.0, 1.0), 20.0);
        assert_eq!(nice_max(0.0, 1.0), 1.0);
        assert_eq!(nice_max(f64::NAN, 2.0), 2.0);
    }
}
