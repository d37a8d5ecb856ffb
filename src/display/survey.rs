//! Draws a survey on the participant's screen: the question being asked
//! and its scale, with the investigator's selection highlighted as it is
//! entered. SAM items are drawn as the classic Self-Assessment Manikin
//! (Bradley & Lang): five figures with a point between each two, nine
//! positions per dimension, the figures drawn here in code (valence: the
//! mouth from frown to smile; arousal: eyes from closed to wide and a burst
//! in the chest from a dot to a large star; dominance: the figure from
//! small to large). Likert and rating items are numbered boxes with their
//! anchor words, choices and rankings numbered lists, free text the text.
//! Pure drawing on a `Mat` with the geometry of docs/display.md (Survey);
//! no window, no socket.

use opencv::core::{self, Mat, Point, Rect, Scalar};
use opencv::imgproc;

use super::layout::{self, Bgr, Screen};
use super::message::{SamDimension, SurveyItem, SurveyScale};
use super::render::{text_centred, Fitted};

/// The manikin's body.
pub const BODY: Bgr = [190, 190, 190];
/// The burst in an aroused manikin's chest.
pub const BURST: Bgr = [0, 140, 255];
/// The selection: the cursor's yellow.
pub const SELECTED: Bgr = layout::CURSOR;
/// Titles, numbers and the box outlines of unselected points.
pub const DIM: Bgr = [150, 150, 150];

fn colour(c: Bgr) -> Scalar {
    Scalar::new(c[0] as f64, c[1] as f64, c[2] as f64, 0.0)
}

fn pt(x: f64, y: f64) -> Point {
    Point::new(x.round() as i32, y.round() as i32)
}

/// Where the points of a scaled item go (docs/display.md, Survey): `n`
/// cells across the middle 90 % of the width; cell `i`'s centre x.
pub fn cell(screen: Screen, n: usize, i: usize) -> (f64, f64) {
    let w = screen.width as f64;
    let cw = 0.9 * w / n.max(1) as f64;
    (0.05 * w + (i as f64 + 0.5) * cw, cw)
}

/// SAM: the figures' feet and full height, px.
pub fn sam_figure_box(screen: Screen, n: usize) -> (f64, f64) {
    let h = screen.height as f64;
    let (_, cw) = cell(screen, n, 0);
    (0.74 * h, (0.42 * h).min(1.7 * cw))
}

/// The highlight around a selected cell: (top, bottom) px.
pub fn highlight_rows(screen: Screen) -> (f64, f64) {
    let h = screen.height as f64;
    (0.27 * h, 0.85 * h)
}

/// Draws the survey; the canvas is already cleared.
#[allow(clippy::too_many_arguments)]
pub fn draw(
    canvas: &mut Mat,
    screen: Screen,
    title: &str,
    prompt: &str,
    scale: &SurveyScale,
    items: &[SurveyItem],
    focus: Option<usize>,
) -> opencv::Result<()> {
    let u = screen.unit();
    let h = screen.height as f64;
    let n_items = items.len();
    let focus = focus.filter(|f| *f < n_items);
    let head = match (scale, focus) {
        (SurveyScale::Ranking { .. }, _) | (_, None) => title.to_string(),
        (_, Some(f)) if n_items > 1 => format!("{title}: question {} of {n_items}", f + 1),
        _ => title.to_string(),
    };
    text_centred(canvas, screen, &head, 0.07 * h, 0.035 * u, DIM)?;
    if !prompt.is_empty() {
        text_centred(canvas, screen, prompt, 0.13 * h, 0.03 * u, DIM)?;
    }
    match scale {
        SurveyScale::Ranking { never } => ranking(canvas, screen, items, focus, never.as_deref()),
        _ => {
            let Some(item) = focus.map(|f| &items[f]) else {
                return Ok(());
            };
            text_centred(canvas, screen, &item.text, 0.2 * h, 0.05 * u, layout::TEXT)?;
            match scale {
                SurveyScale::Sam => sam(canvas, screen, item),
                SurveyScale::Points => points(canvas, screen, item),
                SurveyScale::Choice => choice(canvas, screen, item),
                _ => {
                    let answer = item.selected.as_deref().unwrap_or("");
                    text_centred(canvas, screen, answer, 0.5 * h, 0.06 * u, SELECTED)
                }
            }
        }
    }
}

fn selected_point(item: &SurveyItem) -> Option<i64> {
    item.selected.as_deref().and_then(|s| s.trim().parse().ok())
}

fn highlight(canvas: &mut Mat, screen: Screen, cx: f64, cw: f64) -> opencv::Result<()> {
    let (top, bottom) = highlight_rows(screen);
    let t = (0.006 * screen.unit()).max(3.0);
    imgproc::rectangle(
        canvas,
        Rect::new(
            (cx - 0.46 * cw).round() as i32,
            top.round() as i32,
            (0.92 * cw).round() as i32,
            (bottom - top).round() as i32,
        ),
        colour(SELECTED),
        t.round() as i32,
        imgproc::LINE_8,
        0,
    )
}

/// Text left-aligned at `x` (or right-aligned ending at `x`), capital
/// height about `height`, baseline under `cy`; shrunk to `max_w`.
#[allow(clippy::too_many_arguments)]
fn text_at(
    canvas: &mut Mat,
    text: &str,
    x: f64,
    cy: f64,
    height: f64,
    max_w: f64,
    right: bool,
    c: Bgr,
) -> opencv::Result<()> {
    if text.is_empty() {
        return Ok(());
    }
    let fit = Fitted::new(text, height, max_w)?;
    let left = if right { x - fit.size.width as f64 } else { x };
    fit.put(canvas, text, pt(left, cy + fit.size.height as f64 / 2.0), c)
}

fn text_in_cell(
    canvas: &mut Mat,
    text: &str,
    cx: f64,
    cy: f64,
    height: f64,
    max_w: f64,
    c: Bgr,
) -> opencv::Result<()> {
    if text.is_empty() {
        return Ok(());
    }
    let fit = Fitted::new(text, height, max_w)?;
    let org = pt(
        cx - fit.size.width as f64 / 2.0,
        cy + fit.size.height as f64 / 2.0,
    );
    fit.put(canvas, text, org, c)
}

/// The two end anchors under the scale (or none).
fn end_anchors(canvas: &mut Mat, screen: Screen, item: &SurveyItem) -> opencv::Result<()> {
    let w = screen.width as f64;
    let (h, u) = (screen.height as f64, screen.unit());
    if let (Some(lo), Some(hi)) = (item.anchors.first(), item.anchors.last()) {
        if item.anchors.len() >= 2 {
            text_at(
                canvas,
                lo,
                0.05 * w,
                0.91 * h,
                0.04 * u,
                0.44 * w,
                false,
                layout::TEXT,
            )?;
            text_at(
                canvas,
                hi,
                0.95 * w,
                0.91 * h,
                0.04 * u,
                0.44 * w,
                true,
                layout::TEXT,
            )?;
        }
    }
    Ok(())
}

fn sam(canvas: &mut Mat, screen: Screen, item: &SurveyItem) -> opencv::Result<()> {
    let n = (item.max - item.min + 1).max(1) as usize;
    let (feet, fig_h) = sam_figure_box(screen, n);
    let (h, u) = (screen.height as f64, screen.unit());
    let selected = selected_point(item);
    let dim = item.sam.unwrap_or(SamDimension::Valence);
    for i in 0..n {
        let (cx, cw) = cell(screen, n, i);
        let value = item.min + i as i64;
        let on = selected == Some(value);
        if on {
            highlight(canvas, screen, cx, cw)?;
        }
        // Five figures (first, last and evenly between) with the points
        // between them drawn as dots, as the paper SAM is printed.
        if i % 2 == 0 || n < 5 {
            let level = if n > 1 {
                i as f64 / (n - 1) as f64
            } else {
                0.5
            };
            manikin(canvas, cx, feet, fig_h, dim, level)?;
        } else {
            imgproc::circle(
                canvas,
                pt(cx, feet - 0.45 * fig_h),
                (0.012 * u).max(3.0).round() as i32,
                colour(BODY),
                imgproc::FILLED,
                imgproc::LINE_AA,
                0,
            )?;
        }
        text_in_cell(
            canvas,
            &value.to_string(),
            cx,
            0.8 * h,
            0.035 * u,
            0.8 * cw,
            if on { SELECTED } else { DIM },
        )?;
    }
    end_anchors(canvas, screen, item)
}

/// One Self-Assessment Manikin at `level` (0 = low anchor, 1 = high) of
/// `dim`, feet at `feet`, full height `h`, centred on `cx`.
pub fn manikin(
    canvas: &mut Mat,
    cx: f64,
    feet: f64,
    h: f64,
    dim: SamDimension,
    level: f64,
) -> opencv::Result<()> {
    let t = level.clamp(0.0, 1.0);
    let hh = match dim {
        SamDimension::Dominance => h * (0.4 + 0.6 * t),
        _ => 0.85 * h,
    };
    let top = feet - hh;
    let body = colour(BODY);
    let line = |k: f64| ((k * hh).round() as i32).max(1);
    // Legs and arms first, under the body.
    for s in [-1.0, 1.0] {
        imgproc::line(
            canvas,
            pt(cx + s * 0.09 * hh, top + 0.8 * hh),
            pt(cx + s * 0.14 * hh, feet),
            body,
            line(0.07),
            imgproc::LINE_AA,
            0,
        )?;
        imgproc::line(
            canvas,
            pt(cx + s * 0.15 * hh, top + 0.48 * hh),
            pt(cx + s * 0.34 * hh, top + 0.7 * hh),
            body,
            line(0.06),
            imgproc::LINE_AA,
            0,
        )?;
    }
    imgproc::ellipse(
        canvas,
        pt(cx, top + 0.62 * hh),
        core::Size::new(line(0.2), line(0.24)),
        0.0,
        0.0,
        360.0,
        body,
        imgproc::FILLED,
        imgproc::LINE_AA,
        0,
    )?;
    imgproc::circle(
        canvas,
        pt(cx, top + 0.2 * hh),
        line(0.19),
        body,
        imgproc::FILLED,
        imgproc::LINE_AA,
        0,
    )?;
    let black = colour(layout::BACKGROUND);
    let eye_y = top + 0.16 * hh;
    // Eyes: closed lines for a calm manikin, wider dots as arousal grows.
    for s in [-1.0, 1.0] {
        let ex = cx + s * 0.07 * hh;
        if dim == SamDimension::Arousal && t < 0.3 {
            imgproc::line(
                canvas,
                pt(ex - 0.035 * hh, eye_y),
                pt(ex + 0.035 * hh, eye_y),
                black,
                line(0.015),
                imgproc::LINE_AA,
                0,
            )?;
        } else {
            let r = match dim {
                SamDimension::Arousal => 0.015 + 0.03 * t,
                _ => 0.025,
            };
            imgproc::circle(
                canvas,
                pt(ex, eye_y),
                line(r),
                black,
                imgproc::FILLED,
                imgproc::LINE_AA,
                0,
            )?;
        }
    }
    // Mouth: a frown to a smile for valence, straight otherwise.
    let v = match dim {
        SamDimension::Valence => 2.0 * t - 1.0,
        _ => 0.0,
    };
    let (mw, my, k) = (0.09 * hh, top + 0.28 * hh, 0.07 * hh);
    let mouth: core::Vector<Point> = (0..=10)
        .map(|j| {
            let x = -1.0 + j as f64 / 5.0;
            pt(cx + x * mw, my + v * k * (0.5 - x * x))
        })
        .collect();
    let mut all = core::Vector::<core::Vector<Point>>::new();
    all.push(mouth);
    imgproc::polylines(canvas, &all, false, black, line(0.018), imgproc::LINE_AA, 0)?;
    if dim == SamDimension::Arousal {
        // The burst in the chest: a dot when calm, a large star excited.
        let (bx, by) = (cx, top + 0.6 * hh);
        let outer = (0.03 + 0.2 * t) * hh;
        let inner = (0.02 + 0.07 * t) * hh;
        let spikes = 8;
        let star: core::Vector<Point> = (0..2 * spikes)
            .map(|j| {
                let a = std::f64::consts::PI * j as f64 / spikes as f64;
                let r = if j % 2 == 0 { outer } else { inner };
                pt(bx + r * a.cos(), by + r * a.sin())
            })
            .collect();
        imgproc::fill_poly(
            canvas,
            &star,
            colour(BURST),
            imgproc::LINE_AA,
            0,
            Point::new(0, 0),
        )?;
    }
    Ok(())
}

fn points(canvas: &mut Mat, screen: Screen, item: &SurveyItem) -> opencv::Result<()> {
    let n = (item.max - item.min + 1).max(1) as usize;
    let (h, u) = (screen.height as f64, screen.unit());
    let selected = selected_point(item);
    let per_point = item.anchors.len() == n && n > 2;
    for i in 0..n {
        let (cx, cw) = cell(screen, n, i);
        let value = item.min + i as i64;
        let on = selected == Some(value);
        let side = (0.7 * cw).min(0.16 * h);
        let r = Rect::new(
            (cx - side / 2.0).round() as i32,
            (0.5 * h - side / 2.0).round() as i32,
            side.round() as i32,
            side.round() as i32,
        );
        if on {
            highlight(canvas, screen, cx, cw)?;
            imgproc::rectangle(
                canvas,
                r,
                colour(SELECTED),
                imgproc::FILLED,
                imgproc::LINE_8,
                0,
            )?;
        } else {
            let t = (0.004 * u).max(2.0).round() as i32;
            imgproc::rectangle(canvas, r, colour(DIM), t, imgproc::LINE_8, 0)?;
        }
        text_in_cell(
            canvas,
            &value.to_string(),
            cx,
            0.5 * h,
            0.5 * side,
            0.8 * side,
            if on { layout::BACKGROUND } else { layout::TEXT },
        )?;
        if per_point {
            text_in_cell(
                canvas,
                &item.anchors[i],
                cx,
                0.5 * h + 0.5 * side + 0.06 * h,
                0.03 * u,
                0.9 * cw,
                if on { SELECTED } else { layout::TEXT },
            )?;
        }
    }
    if !per_point {
        end_anchors(canvas, screen, item)?;
    }
    Ok(())
}

fn choice(canvas: &mut Mat, screen: Screen, item: &SurveyItem) -> opencv::Result<()> {
    let (w, h, u) = (screen.width as f64, screen.height as f64, screen.unit());
    let n = item.anchors.len().max(1);
    let step = (0.09 * h).min(0.6 * h / n as f64);
    let selected = selected_point(item);
    for (i, label) in item.anchors.iter().enumerate() {
        let y = 0.34 * h + i as f64 * step;
        let on = selected == Some(i as i64 + 1);
        let c = if on { SELECTED } else { layout::TEXT };
        let text = format!("{}  {label}", i + 1);
        text_at(
            canvas,
            &text,
            0.25 * w,
            y,
            0.55 * step.min(0.06 * u),
            0.65 * w,
            false,
            c,
        )?;
        if on {
            imgproc::rectangle(
                canvas,
                Rect::new(
                    (0.22 * w).round() as i32,
                    (y - 0.45 * step).round() as i32,
                    (0.7 * w).round() as i32,
                    (0.9 * step).round() as i32,
                ),
                colour(SELECTED),
                (0.004 * u).max(2.0).round() as i32,
                imgproc::LINE_8,
                0,
            )?;
        }
    }
    Ok(())
}

fn ranking(
    canvas: &mut Mat,
    screen: Screen,
    items: &[SurveyItem],
    focus: Option<usize>,
    never: Option<&str>,
) -> opencv::Result<()> {
    let (w, h, u) = (screen.width as f64, screen.height as f64, screen.unit());
    let n = items.len().max(1);
    let step = (0.09 * h).min(0.66 * h / n as f64);
    let size = 0.55 * step.min(0.06 * u);
    let hint = match never {
        Some(nv) => format!("1 = most preferred, {n} = least; or never: {nv}"),
        None => format!("1 = most preferred, {n} = least"),
    };
    text_centred(canvas, screen, &hint, 0.2 * h, 0.035 * u, layout::TEXT)?;
    for (i, it) in items.iter().enumerate() {
        let y = 0.3 * h + i as f64 * step;
        let rank = match it.selected.as_deref() {
            Some(s) if s.eq_ignore_ascii_case("never") => "never".to_string(),
            Some(s) => s.to_string(),
            None => "-".to_string(),
        };
        let on = focus == Some(i);
        let c = if it.selected.is_some() { SELECTED } else { DIM };
        text_at(canvas, &rank, 0.3 * w, y, size, 0.12 * w, true, c)?;
        text_at(
            canvas,
            &it.text,
            0.34 * w,
            y,
            size,
            0.6 * w,
            false,
            layout::TEXT,
        )?;
        if on {
            imgproc::rectangle(
                canvas,
                Rect::new(
                    (0.16 * w).round() as i32,
                    (y - 0.45 * step).round() as i32,
                    (0.8 * w).round() as i32,
                    (0.9 * step).round() as i32,
                ),
                colour(layout::TEXT),
                (0.003 * u).max(2.0).round() as i32,
                imgproc::LINE_8,
                0,
            )?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::display::render::{draw as draw_scene, new_canvas, Scene};
    use crate::display::DisplayState;
    use opencv::prelude::*;

    const SCREEN: Screen = Screen {
        width: 1280,
        height: 720,
    };

    fn px(m: &Mat, x: f64, y: f64) -> Bgr {
        let v = m
            .at_2d::<core::Vec3b>(y.round() as i32, x.round() as i32)
            .unwrap();
        [v[0], v[1], v[2]]
    }

    fn sam(dim: SamDimension, selected: Option<&str>) -> Mat {
        let mut m = new_canvas(SCREEN).unwrap();
        let state = DisplayState::Survey {
            title: "SAM".into(),
            prompt: String::new(),
            scale: SurveyScale::Sam,
            items: vec![SurveyItem {
                text: "How do you feel?".into(),
                min: 1,
                max: 9,
                anchors: vec!["low".into(), "high".into()],
                sam: Some(dim),
                selected: selected.map(str::to_string),
            }],
            focus: Some(0),
        };
        draw_scene(&mut m, SCREEN, Scene::State(&state)).unwrap();
        m
    }

    /// Pixels of `c` in the column band of cell `i` of 9.
    fn count_in_cell(m: &Mat, i: usize, c: Bgr) -> usize {
        let (cx, cw) = cell(SCREEN, 9, i);
        let (top, bottom) = highlight_rows(SCREEN);
        let mut n = 0;
        for y in (top as i32 + 6)..(bottom as i32 - 6) {
            for x in (cx - 0.4 * cw) as i32..(cx + 0.4 * cw) as i32 {
                if px(m, x as f64, y as f64) == c {
                    n += 1;
                }
            }
        }
        n
    }

    #[test]
    fn sam_has_nine_positions_and_highlights_the_selection_only() {
        let m = sam(SamDimension::Valence, Some("4"));
        for i in 0..9 {
            let (cx, cw) = cell(SCREEN, 9, i);
            let on = px(&m, cx - 0.46 * cw + 1.0, 0.5 * 720.0) == SELECTED;
            assert_eq!(on, i == 3, "cell {i}");
            assert!(count_in_cell(&m, i, BODY) > 0, "cell {i} is empty");
        }
        // Figures at the odd points, dots between: a figure has far more
        // body than a dot.
        assert!(count_in_cell(&m, 0, BODY) > 20 * count_in_cell(&m, 1, BODY));
        // Nothing selected: no highlight anywhere.
        let m = sam(SamDimension::Valence, None);
        for i in 0..9 {
            let (cx, cw) = cell(SCREEN, 9, i);
            assert_ne!(px(&m, cx - 0.46 * cw + 1.0, 360.0), SELECTED, "cell {i}");
        }
    }

    #[test]
    fn the_manikins_change_along_their_dimension() {
        // Dominance: the figure grows from the first point to the last.
        let m = sam(SamDimension::Dominance, None);
        let small = count_in_cell(&m, 0, BODY);
        let large = count_in_cell(&m, 8, BODY);
        assert!(large > 3 * small, "{small} {large}");
        // Arousal: the burst in the chest grows.
        let m = sam(SamDimension::Arousal, None);
        let calm = count_in_cell(&m, 0, BURST);
        let excited = count_in_cell(&m, 8, BURST);
        assert!(excited > 10 * calm.max(1), "{calm} {excited}");
        // Valence: the mouth curves the other way, so the two ends' faces
        // differ.
        let m = sam(SamDimension::Valence, None);
        let face = |i: usize| {
            let (cx, _) = cell(SCREEN, 9, i);
            let (feet, h) = sam_figure_box(SCREEN, 9);
            let top = feet - 0.85 * h;
            (0..40)
                .flat_map(|dy| (-20..20).map(move |dx| (dx, dy)))
                .map(|(dx, dy)| px(&m, cx + dx as f64, top + 0.22 * 0.85 * h + dy as f64))
                .collect::<Vec<_>>()
        };
        assert_ne!(face(0), face(8));
    }

    #[test]
    fn likert_points_show_their_anchors_and_the_selection() {
        let mut m = new_canvas(SCREEN).unwrap();
        let state = DisplayState::Survey {
            title: "Effort".into(),
            prompt: String::new(),
            scale: SurveyScale::Points,
            items: vec![SurveyItem {
                text: "The task was easy".into(),
                min: 1,
                max: 5,
                anchors: vec!["disagree".into(), "agree".into()],
                sam: None,
                selected: Some("5".into()),
            }],
            focus: Some(0),
        };
        draw_scene(&mut m, SCREEN, Scene::State(&state)).unwrap();
        // The selected box is filled yellow, the others outlined.
        let (c5, _) = cell(SCREEN, 5, 4);
        let (c1, _) = cell(SCREEN, 5, 0);
        let side = (0.7 * cell(SCREEN, 5, 0).1).min(0.16 * 720.0);
        assert_eq!(px(&m, c5 - 0.4 * side, 360.0), SELECTED);
        assert_eq!(px(&m, c1 - 0.4 * side, 360.0), layout::BACKGROUND);
        assert_eq!(px(&m, c1 - 0.5 * side + 1.0, 360.0), DIM);
        // The end anchors under the scale, left and right.
        let row = (0.91 * 720.0) as i32;
        let lit = |x0: i32, x1: i32| {
            (row - 12..row + 12)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .any(|(x, y)| px(&m, x as f64, y as f64) == layout::TEXT)
        };
        assert!(lit(60, 400), "no left anchor");
        assert!(lit(880, 1220), "no right anchor");
    }
}
