//! Figures as SVG text, drawn with `plotters`: panels of grouped bars
//! ([`bar_panels`]) and panels of lines ([`line_panels`]), in the
//! Okabe–Ito colour-blind-safe palette ([`PALETTE`]). Layer 0 of
//! `docs/architecture.md`: plain numbers in, SVG text out; it knows nothing
//! of sessions or protocols (the report, `crate::dataset::report`, and
//! `smg protocol plan --figures` compute what is drawn).
//!
//! SVG, not PNG: the browser (or any SVG viewer) renders the text with its
//! own fonts, so no font needs bundling and a machine without fonts still
//! draws the figures. Legends are text in the series' colour (`■ name`),
//! never filled shapes, so the only filled rectangles of a bar figure are
//! its background and its bars (tests measure the bars).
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
) -> Result<String, String> {
    let cols = cols.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(cols).max(1);
    let (pw, ph) = (420u32, 300u32);
    let size = (pw * cols as u32, ph * rows as u32 + 60);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (head, body) = root.split_vertically(60);
        header(&head, title, series)?;
        let areas = body.split_evenly((rows, cols));
        for (panel, area) in panels.iter().zip(areas) {
            let n = panel.groups.len().max(1);
            let mut chart = ChartBuilder::on(&area)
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
            let k = series.len().max(1) as f64;
            let width = 0.8 / k;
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
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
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

/// Panels of lines, `cols` a row, each `pw` x `ph` pixels; `series` names
/// the colours in the legend line (`(colour, name)`).
pub fn line_panels(
    title: &str,
    series: &[(usize, String)],
    panels: &[LinePanel],
    cols: usize,
    (pw, ph): (u32, u32),
) -> Result<String, String> {
    let cols = cols.clamp(1, panels.len().max(1));
    let rows = panels.len().div_ceil(cols).max(1);
    let size = (pw * cols as u32, ph * rows as u32 + 60);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (head, body) = root.split_vertically(60);
        let mut legend: Vec<(usize, String)> = series.to_vec();
        legend.sort_by_key(|(c, _)| *c);
        draw_title(&head, title)?;
        draw_legend(&head, &legend)?;
        for (panel, area) in panels.iter().zip(body.split_evenly((rows, cols))) {
            let mut chart = ChartBuilder::on(&area)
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
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
}

fn header(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    title: &str,
    series: &[String],
) -> Result<(), String> {
    draw_title(area, title)?;
    let legend: Vec<(usize, String)> = series.iter().cloned().enumerate().collect();
    draw_legend(area, &legend)
}

fn draw_title(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    title: &str,
) -> Result<(), String> {
    let style = TextStyle::from(("sans-serif", 18).into_font())
        .pos(Pos::new(HPos::Left, VPos::Top))
        .color(&BLACK);
    area.draw_text(title, &style, (10, 6)).map_err(err)
}

/// `■ name` in each series' colour, one after another.
fn draw_legend(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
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
        let svg = bar_panels("t", "y %", &["a".into(), "b".into()], &panels, 10.0, 1).unwrap();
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

    #[test]
    fn nice_maxima() {
        assert_eq!(nice_max(3.2, 1.0), 5.0);
        assert_eq!(nice_max(12.0, 1.0), 20.0);
        assert_eq!(nice_max(0.0, 1.0), 1.0);
        assert_eq!(nice_max(f64::NAN, 2.0), 2.0);
    }
}
