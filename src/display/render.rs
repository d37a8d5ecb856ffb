//! Draws one display state (or the "waiting for the session" screen) into a
//! BGR canvas the size of the screen, with the geometry and colours of
//! `layout`. Pure drawing with OpenCV's imgproc: no window, no socket, so it
//! is tested on a plain `Mat`.

use opencv::core::{self, Mat, Point, Rect, Scalar, Size, CV_8UC1, CV_8UC3};
use opencv::imgproc;
use opencv::prelude::*;

use super::layout::{self, Bgr, Screen};
use super::message::{CalibrationPoint, DisplayState, GrayImage};
use super::survey;

/// What to draw: a state from the runner, or the screen shown while no
/// runner is connected.
#[derive(Debug, Clone, Copy)]
pub enum Scene<'a> {
    State(&'a DisplayState),
    Waiting { listen: &'a str },
}

const FONT: i32 = imgproc::FONT_HERSHEY_DUPLEX;

fn colour(c: Bgr) -> Scalar {
    Scalar::new(c[0] as f64, c[1] as f64, c[2] as f64, 0.0)
}

fn pt(p: (f64, f64)) -> Point {
    Point::new(p.0.round() as i32, p.1.round() as i32)
}

/// A canvas of the screen's size, black.
pub fn new_canvas(screen: Screen) -> opencv::Result<Mat> {
    Mat::new_rows_cols_with_default(
        screen.height as i32,
        screen.width as i32,
        CV_8UC3,
        colour(layout::BACKGROUND),
    )
}

/// Draws `scene` over the whole of `canvas` (which must be the screen's
/// size, 8-bit BGR).
pub fn draw(canvas: &mut Mat, screen: Screen, scene: Scene<'_>) -> opencv::Result<()> {
    canvas.set_to_def(&colour(layout::BACKGROUND))?;
    match scene {
        Scene::Waiting { listen } => {
            let u = screen.unit();
            text_centred(
                canvas,
                screen,
                "Waiting for the session",
                0.45 * screen.height as f64,
                0.1 * u,
                layout::WAITING_TEXT,
            )?;
            text_centred(
                canvas,
                screen,
                &format!("smg display on {listen}"),
                0.62 * screen.height as f64,
                0.035 * u,
                layout::TRACK,
            )?;
        }
        Scene::State(DisplayState::Blank) => {}
        Scene::State(DisplayState::Instruction {
            text,
            detail,
            countdown_s,
        }) => instruction(canvas, screen, text, detail.as_deref(), *countdown_s)?,
        Scene::State(DisplayState::Task1d { target_y, cursor_y }) => {
            task1d(canvas, screen, *target_y, *cursor_y)?
        }
        Scene::State(DisplayState::Task2d {
            target,
            cursor,
            path,
            start,
            countdown_s,
        }) => {
            task2d(canvas, screen, *target, *cursor, path)?;
            if let Some(at) = start {
                start_mark(canvas, screen, *at)?;
            }
            if let Some(c) = countdown_s {
                // Large digits in the workspace's middle, over the path.
                let (l, t, side) = screen.workspace();
                let _ = l;
                text_centred(
                    canvas,
                    screen,
                    &(c.ceil() as u64).to_string(),
                    t + side / 2.0,
                    0.22 * screen.unit(),
                    layout::CURSOR,
                )?;
            }
        }
        Scene::State(DisplayState::Survey {
            title,
            prompt,
            scale,
            items,
            focus,
        }) => survey::draw(canvas, screen, title, prompt, scale, items, *focus)?,
        Scene::State(DisplayState::Closing { text, detail }) => {
            instruction(canvas, screen, text, detail.as_deref(), None)?
        }
        Scene::State(DisplayState::Calibration {
            image,
            points,
            text,
        }) => calibration(canvas, screen, image, points, text.as_deref())?,
    }
    Ok(())
}

/// Text centred horizontally on `cy`, with capital height about `height`
/// px, shrunk to fit 90 % of the screen width.
pub(super) fn text_centred(
    canvas: &mut Mat,
    screen: Screen,
    text: &str,
    cy: f64,
    height: f64,
    c: Bgr,
) -> opencv::Result<()> {
    if text.is_empty() {
        return Ok(());
    }
    let fit = Fitted::new(text, height, 0.9 * screen.width as f64)?;
    let org = Point::new(
        ((screen.width as i32 - fit.size.width) / 2).max(0),
        (cy + fit.size.height as f64 / 2.0).round() as i32,
    );
    fit.put(canvas, text, org, c)
}

/// A line of text sized for the display: the Hershey font's scale and
/// stroke for a capital height of about `height` px, shrunk to `max_w` px
/// wide where it is wider; every text on the participant's screen is
/// sized so (here and in `survey`), each placed by its caller.
pub(super) struct Fitted {
    scale: f64,
    thickness: i32,
    /// The text's size at that scale, px.
    pub size: Size,
}

impl Fitted {
    pub fn new(text: &str, height: f64, max_w: f64) -> opencv::Result<Fitted> {
        // Hershey fonts are about 22 px tall at scale 1.
        let mut scale = height / 22.0;
        let mut thickness = ((scale * 2.0).round() as i32).max(1);
        let mut base = 0;
        let mut size = imgproc::get_text_size(text, FONT, scale, thickness, &mut base)?;
        if size.width as f64 > max_w {
            scale *= max_w / size.width as f64;
            thickness = ((scale * 2.0).round() as i32).max(1);
            size = imgproc::get_text_size(text, FONT, scale, thickness, &mut base)?;
        }
        Ok(Fitted {
            scale,
            thickness,
            size,
        })
    }

    /// Draws `text` (the one it was sized for) with its baseline's left end
    /// at `org`, anti-aliased, in `c`.
    pub fn put(&self, canvas: &mut Mat, text: &str, org: Point, c: Bgr) -> opencv::Result<()> {
        imgproc::put_text(
            canvas,
            text,
            org,
            FONT,
            self.scale,
            colour(c),
            self.thickness,
            imgproc::LINE_AA,
            false,
        )
    }
}

fn instruction(
    canvas: &mut Mat,
    screen: Screen,
    text: &str,
    detail: Option<&str>,
    countdown_s: Option<f64>,
) -> opencv::Result<()> {
    let u = screen.unit();
    let h = screen.height as f64;
    let text_y = if countdown_s.is_some() {
        0.3 * h
    } else {
        0.42 * h
    };
    text_centred(canvas, screen, text, text_y, 0.09 * u, layout::TEXT)?;
    if let Some(d) = detail {
        text_centred(
            canvas,
            screen,
            d,
            text_y + 0.14 * h,
            0.045 * u,
            layout::TEXT,
        )?;
    }
    if let Some(c) = countdown_s {
        let n = c.ceil() as u64;
        text_centred(
            canvas,
            screen,
            &n.to_string(),
            0.7 * h,
            0.22 * u,
            layout::CURSOR,
        )?;
    }
    Ok(())
}

/// The target's start before a 2-D trial: the target ring where it will
/// appear, and "Start" beside it, inside the workspace.
fn start_mark(canvas: &mut Mat, screen: Screen, at: [f64; 2]) -> opencv::Result<()> {
    let c = screen.task2d_point(at);
    target(canvas, screen, c)?;
    let r = screen.target_radius();
    let (l, _, side) = screen.workspace();
    let scale = 0.05 * screen.unit() / 22.0;
    let thickness = ((scale * 2.0).round() as i32).max(1);
    let mut base = 0;
    let size = imgproc::get_text_size("Start", FONT, scale, thickness, &mut base)?;
    // Right of the ring unless that leaves the workspace, then left of it.
    let x = if c.0 + 1.5 * r + size.width as f64 <= l + side {
        c.0 + 1.5 * r
    } else {
        c.0 - 1.5 * r - size.width as f64
    };
    let y = (c.1 - r - 0.5 * size.height as f64).max(size.height as f64 + 2.0);
    imgproc::put_text(
        canvas,
        "Start",
        pt((x, y)),
        FONT,
        scale,
        colour(layout::TARGET),
        thickness,
        imgproc::LINE_AA,
        false,
    )
}

fn target(canvas: &mut Mat, screen: Screen, at: (f64, f64)) -> opencv::Result<()> {
    // The ring's outer edge at target_radius: OpenCV draws a thick circle
    // centred on the radius, so pull the radius in by half the thickness.
    let t = screen.target_thickness();
    imgproc::circle(
        canvas,
        pt(at),
        (screen.target_radius() - t / 2.0).round() as i32,
        colour(layout::TARGET),
        t.round() as i32,
        imgproc::LINE_AA,
        0,
    )
}

fn cursor(canvas: &mut Mat, screen: Screen, at: (f64, f64)) -> opencv::Result<()> {
    imgproc::circle(
        canvas,
        pt(at),
        screen.cursor_radius().round() as i32,
        colour(layout::CURSOR),
        imgproc::FILLED,
        imgproc::LINE_AA,
        0,
    )
}

fn task1d(
    canvas: &mut Mat,
    screen: Screen,
    target_y: Option<f64>,
    cursor_y: Option<f64>,
) -> opencv::Result<()> {
    let (x, top) = screen.task1d_point(0.0);
    let (_, bottom) = screen.task1d_point(1.0);
    let half = screen.track_width() / 2.0;
    imgproc::rectangle(
        canvas,
        Rect::new(
            (x - half).round() as i32,
            top.round() as i32,
            (2.0 * half).round() as i32,
            (bottom - top).round() as i32,
        ),
        colour(layout::TRACK),
        imgproc::FILLED,
        imgproc::LINE_8,
        0,
    )?;
    if let Some(t) = target_y {
        target(canvas, screen, screen.task1d_point(t))?;
    }
    if let Some(c) = cursor_y {
        cursor(canvas, screen, screen.task1d_point(c))?;
    }
    Ok(())
}

fn task2d(
    canvas: &mut Mat,
    screen: Screen,
    target_at: Option<[f64; 2]>,
    cursor_at: Option<[f64; 2]>,
    path: &[[f64; 2]],
) -> opencv::Result<()> {
    let (l, t, s) = screen.workspace();
    let line = (0.006 * screen.unit()).max(2.0).round() as i32;
    imgproc::rectangle(
        canvas,
        Rect::new(
            l.round() as i32,
            t.round() as i32,
            s.round() as i32,
            s.round() as i32,
        ),
        colour(layout::TRACK),
        line,
        imgproc::LINE_8,
        0,
    )?;
    if path.len() >= 2 {
        let pts: core::Vector<Point> = path.iter().map(|p| pt(screen.task2d_point(*p))).collect();
        let mut all = core::Vector::<core::Vector<Point>>::new();
        all.push(pts);
        imgproc::polylines(
            canvas,
            &all,
            false,
            colour(layout::PATH),
            (1.5 * line as f64).round() as i32,
            imgproc::LINE_AA,
            0,
        )?;
    }
    if let Some(t) = target_at {
        target(canvas, screen, screen.task2d_point(t))?;
    }
    if let Some(c) = cursor_at {
        cursor(canvas, screen, screen.task2d_point(c))?;
    }
    Ok(())
}

fn calibration(
    canvas: &mut Mat,
    screen: Screen,
    image: &GrayImage,
    points: &[CalibrationPoint],
    text: Option<&str>,
) -> opencv::Result<()> {
    let (w, h) = (image.width, image.height);
    let (left, top, s) = screen.calibration_placement(w, h);
    let (dw, dh) = ((w as f64 * s).round() as i32, (h as f64 * s).round() as i32);
    let mut gray = Mat::new_rows_cols_with_default(h as i32, w as i32, CV_8UC1, 0.into())?;
    gray.data_bytes_mut()?.copy_from_slice(&image.pixels);
    let mut scaled = Mat::default();
    imgproc::resize(
        &gray,
        &mut scaled,
        Size::new(dw, dh),
        0.0,
        0.0,
        imgproc::INTER_LINEAR,
    )?;
    let mut bgr = Mat::default();
    imgproc::cvt_color(&scaled, &mut bgr, imgproc::COLOR_GRAY2BGR, 0)?;
    {
        let mut roi = canvas.roi_mut(Rect::new(left as i32, top as i32, dw, dh))?;
        bgr.copy_to(&mut roi)?;
    }
    if let Some(t) = text {
        text_centred(
            canvas,
            screen,
            t,
            screen.calibration_band() / 2.0,
            0.5 * screen.calibration_band(),
            layout::TEXT,
        )?;
    }
    let r = screen.point_radius();
    for p in points {
        let at = pt(screen.calibration_point(w, h, p.x, p.y));
        // A black rim keeps a point visible on bright tissue.
        imgproc::circle(
            canvas,
            at,
            (r + 2.0).round() as i32,
            colour(layout::BACKGROUND),
            imgproc::FILLED,
            imgproc::LINE_AA,
            0,
        )?;
        imgproc::circle(
            canvas,
            at,
            r.round() as i32,
            colour(layout::point_colour(p.role)),
            imgproc::FILLED,
            imgproc::LINE_AA,
            0,
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::display::message::PointRole;

    const SCREEN: Screen = Screen {
        width: 640,
        height: 360,
    };

    fn px(m: &Mat, p: (f64, f64)) -> Bgr {
        let v = m
            .at_2d::<core::Vec3b>(p.1.round() as i32, p.0.round() as i32)
            .unwrap();
        [v[0], v[1], v[2]]
    }

    fn ring_point(screen: Screen, c: (f64, f64)) -> (f64, f64) {
        (
            c.0 + screen.target_radius() - screen.target_thickness() / 2.0,
            c.1,
        )
    }

    #[test]
    fn task1d_draws_target_ring_cursor_and_track() {
        let mut m = new_canvas(SCREEN).unwrap();
        let state = DisplayState::Task1d {
            target_y: Some(0.2),
            cursor_y: Some(0.8),
        };
        draw(&mut m, SCREEN, Scene::State(&state)).unwrap();
        let t = SCREEN.task1d_point(0.2);
        let c = SCREEN.task1d_point(0.8);
        assert_eq!(px(&m, ring_point(SCREEN, t)), layout::TARGET);
        assert_eq!(px(&m, c), layout::CURSOR);
        // Inside the ring the track shows; far to the side, background.
        assert_eq!(px(&m, t), layout::TRACK);
        assert_eq!(px(&m, (20.0, 180.0)), layout::BACKGROUND);
    }

    #[test]
    fn task2d_draws_target_cursor_and_path() {
        let mut m = new_canvas(SCREEN).unwrap();
        let state = DisplayState::Task2d {
            target: Some([0.9, 0.1]),
            cursor: Some([0.1, 0.9]),
            path: vec![[0.5, 0.2], [0.5, 0.6]],
            start: None,
            countdown_s: None,
        };
        draw(&mut m, SCREEN, Scene::State(&state)).unwrap();
        assert_eq!(
            px(&m, ring_point(SCREEN, SCREEN.task2d_point([0.9, 0.1]))),
            layout::TARGET
        );
        assert_eq!(px(&m, SCREEN.task2d_point([0.1, 0.9])), layout::CURSOR);
        assert_eq!(px(&m, SCREEN.task2d_point([0.5, 0.4])), layout::PATH);
        assert_eq!(px(&m, SCREEN.task2d_point([0.3, 0.3])), layout::BACKGROUND);
    }

    #[test]
    fn calibration_shows_the_image_and_coloured_points() {
        // Left half dark (40), right half bright (200).
        let (w, h) = (64u32, 48u32);
        let pixels = (0..w * h)
            .map(|i| if i % w < w / 2 { 40 } else { 200 })
            .collect();
        let image = GrayImage::new(w, h, pixels).unwrap();
        let points = vec![
            CalibrationPoint {
                x: 10.0,
                y: 10.0,
                role: PointRole::Neutral,
            },
            CalibrationPoint {
                x: 50.0,
                y: 30.0,
                role: PointRole::Orthogonal,
            },
        ];
        let state = DisplayState::Calibration {
            image,
            points,
            text: Some("Hold".into()),
        };
        let mut m = new_canvas(SCREEN).unwrap();
        draw(&mut m, SCREEN, Scene::State(&state)).unwrap();
        assert_eq!(
            px(&m, SCREEN.calibration_point(w, h, 10.0, 10.0)),
            layout::NEUTRAL_BLUE
        );
        assert_eq!(
            px(&m, SCREEN.calibration_point(w, h, 50.0, 30.0)),
            layout::ORTHOGONAL_MAGENTA
        );
        assert_eq!(px(&m, SCREEN.calibration_point(w, h, 20.0, 40.0)), [40; 3]);
        assert_eq!(px(&m, SCREEN.calibration_point(w, h, 40.0, 5.0)), [200; 3]);
    }

    #[test]
    fn a_new_state_replaces_the_old_one_whole() {
        let mut m = new_canvas(SCREEN).unwrap();
        let a = DisplayState::Task1d {
            target_y: Some(0.2),
            cursor_y: Some(0.8),
        };
        draw(&mut m, SCREEN, Scene::State(&a)).unwrap();
        draw(&mut m, SCREEN, Scene::State(&DisplayState::Blank)).unwrap();
        assert_eq!(px(&m, SCREEN.task1d_point(0.8)), layout::BACKGROUND);
        draw(&mut m, SCREEN, Scene::Waiting { listen: "x" }).unwrap();
        assert_eq!(px(&m, SCREEN.task1d_point(0.8)), layout::BACKGROUND);
    }
}
