//! Where things go on the participant's screen, and in which colour: pure
//! geometry from screen fractions (0 at the top / left edge) and image
//! pixels to screen pixels, shared by the renderer and documented in
//! docs/display.md so a screenshot test can compute positions by hand. No
//! drawing and no OpenCV here.

/// Colours as (blue, green, red), OpenCV's channel order. High contrast on
/// black, readable from across a room.
pub type Bgr = [u8; 3];

pub const BACKGROUND: Bgr = [0, 0, 0];
/// The 1-D track and the 2-D workspace outline.
pub const TRACK: Bgr = [70, 70, 70];
/// The target circle: a thick white ring.
pub const TARGET: Bgr = [255, 255, 255];
/// The cursor: a filled yellow disc.
pub const CURSOR: Bgr = [0, 230, 255];
/// The 2-D path drawn so far.
pub const PATH: Bgr = [255, 170, 60];
pub const TEXT: Bgr = [255, 255, 255];
/// The "waiting for the session" text, dimmer: it is not an instruction.
pub const WAITING_TEXT: Bgr = [150, 150, 150];

/// Calibration point colours, as the paper's figure 2.
pub const NEUTRAL_BLUE: Bgr = [255, 80, 0];
pub const UP_GREEN: Bgr = [0, 220, 0];
pub const DOWN_PURPLE: Bgr = [200, 40, 140];
pub const RIGHT_ORANGE: Bgr = [0, 140, 255];
pub const CURRENT_RED: Bgr = [0, 0, 255];
pub const ORTHOGONAL_MAGENTA: Bgr = [255, 0, 255];

use super::message::PointRole;

/// The colour of a calibration point of this role.
pub fn point_colour(role: PointRole) -> Bgr {
    match role {
        PointRole::Neutral => NEUTRAL_BLUE,
        PointRole::Up | PointRole::NotOrthogonal => UP_GREEN,
        PointRole::Down => DOWN_PURPLE,
        PointRole::Right => RIGHT_ORANGE,
        PointRole::Current => CURRENT_RED,
        PointRole::Orthogonal => ORTHOGONAL_MAGENTA,
    }
}

/// Screen size in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Screen {
    pub width: u32,
    pub height: u32,
}

impl Screen {
    /// The smaller side: every size below scales with it.
    pub fn unit(&self) -> f64 {
        self.width.min(self.height) as f64
    }

    /// Radius of the target ring (outer edge), px.
    pub fn target_radius(&self) -> f64 {
        0.06 * self.unit()
    }

    /// Thickness of the target ring, px.
    pub fn target_thickness(&self) -> f64 {
        (0.015 * self.unit()).max(3.0)
    }

    /// Radius of the cursor disc, px.
    pub fn cursor_radius(&self) -> f64 {
        0.03 * self.unit()
    }

    /// Margin kept on every side of the 1-D track and the 2-D workspace so
    /// that a target at 0 or 1 is still whole on screen: the target radius.
    pub fn margin(&self) -> f64 {
        self.target_radius()
    }

    /// 1-D task: screen pixel of a point at height fraction `y` on the track.
    /// The track is centred horizontally and runs from `margin` to
    /// `height - margin`; fractions outside [0, 1] are clamped.
    pub fn task1d_point(&self, y: f64) -> (f64, f64) {
        let m = self.margin();
        let y = y.clamp(0.0, 1.0);
        (
            self.width as f64 / 2.0,
            m + y * (self.height as f64 - 2.0 * m),
        )
    }

    /// Width of the 1-D track bar, px.
    pub fn track_width(&self) -> f64 {
        0.03 * self.unit()
    }

    /// Inset of the 2-D workspace from the screen's edges: the target
    /// radius and a gap of `0.04 u`, so that a target or cursor at a corner
    /// is wholly on screen with black around it, also on a screen whose
    /// edges the monitor's bezel or a window manager's border hides.
    pub fn workspace_margin(&self) -> f64 {
        self.target_radius() + 0.04 * self.unit()
    }

    /// 2-D task: the square workspace as (left, top, side) in px: the
    /// largest centred square inside the workspace margin.
    pub fn workspace(&self) -> (f64, f64, f64) {
        let side = self.unit() - 2.0 * self.workspace_margin();
        (
            (self.width as f64 - side) / 2.0,
            (self.height as f64 - side) / 2.0,
            side,
        )
    }

    /// 2-D task: screen pixel of workspace fractions `[x, y]` (clamped).
    pub fn task2d_point(&self, p: [f64; 2]) -> (f64, f64) {
        let (left, top, side) = self.workspace();
        (
            left + p[0].clamp(0.0, 1.0) * side,
            top + p[1].clamp(0.0, 1.0) * side,
        )
    }

    /// Height of the text band above the calibration image, px.
    pub fn calibration_band(&self) -> f64 {
        (0.12 * self.height as f64).round()
    }

    /// Calibration view: where an image of `w x h` px is drawn, as
    /// (left, top, scale): as large as fits below the text band, centred.
    pub fn calibration_placement(&self, w: u32, h: u32) -> (f64, f64, f64) {
        let band = self.calibration_band();
        let area_h = self.height as f64 - band;
        let scale = (self.width as f64 / w as f64).min(area_h / h as f64);
        let (dw, dh) = ((w as f64 * scale).round(), (h as f64 * scale).round());
        (
            ((self.width as f64 - dw) / 2.0).floor(),
            (band + (area_h - dh) / 2.0).floor(),
            scale,
        )
    }

    /// Calibration view: screen pixel of image pixel (x, y), with pixel
    /// centres at whole numbers on both sides (OpenCV's resize convention).
    pub fn calibration_point(&self, w: u32, h: u32, x: f64, y: f64) -> (f64, f64) {
        let (left, top, s) = self.calibration_placement(w, h);
        (left + (x + 0.5) * s - 0.5, top + (y + 0.5) * s - 0.5)
    }

    /// Radius of a calibration point disc, px.
    pub fn point_radius(&self) -> f64 {
        (0.014 * self.unit()).max(5.0)
    }
}

/// Parses `WxH`, e.g. `1920x1080`.
pub fn parse_screen(s: &str) -> Result<Screen, String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("screen size {s:?} is not WxH, e.g. 1920x1080"))?;
    let parse = |v: &str, what: &str| -> Result<u32, String> {
        match v.trim().parse::<u32>() {
            Ok(n) if (64..=16384).contains(&n) => Ok(n),
            _ => Err(format!(
                "screen {what} {v:?} in {s:?} is not a number of pixels from 64 to 16384"
            )),
        }
    };
    Ok(Screen {
        width: parse(w, "width")?,
        height: parse(h, "height")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const HD: Screen = Screen {
        width: 1280,
        height: 720,
    };

    #[test]
    fn task1d_spans_the_track_top_to_bottom() {
        // unit 720, margin 43.2
        let (x, top) = HD.task1d_point(0.0);
        let (_, bottom) = HD.task1d_point(1.0);
        let (_, mid) = HD.task1d_point(0.5);
        assert_eq!(x, 640.0);
        assert!((top - 43.2).abs() < 1e-9);
        assert!((bottom - (720.0 - 43.2)).abs() < 1e-9);
        assert!((mid - 360.0).abs() < 1e-9);
        assert_eq!(HD.task1d_point(-0.3), HD.task1d_point(0.0));
    }

    #[test]
    fn task2d_workspace_is_a_centred_square_with_0_at_top_left() {
        // margin 43.2 + 28.8 = 72
        let (l, t, s) = HD.workspace();
        assert!((s - (720.0 - 144.0)).abs() < 1e-9);
        assert!((l - (1280.0 - s) / 2.0).abs() < 1e-9);
        assert!((t - 72.0).abs() < 1e-9);
        // A target at the bottom-right corner ends 28.8 px from both edges.
        let (x, y) = HD.task2d_point([1.0, 1.0]);
        assert!(720.0 - (y + HD.target_radius()) > 28.0);
        assert!(1280.0 - (x + HD.target_radius()) > 28.0);
        assert_eq!(HD.task2d_point([0.0, 0.0]), (l, t));
        assert_eq!(HD.task2d_point([1.0, 1.0]), (l + s, t + s));
    }

    #[test]
    fn calibration_image_fits_below_the_band() {
        let (l, t, s) = HD.calibration_placement(512, 512);
        let band = HD.calibration_band();
        assert_eq!(band, 86.0);
        assert!((s - (720.0 - 86.0) / 512.0).abs() < 1e-9);
        assert!(t >= band);
        assert!(l + 512.0 * s <= 1280.0);
        // The image centre maps to the centre of the drawn rectangle, in
        // the same pixel-centre convention on screen.
        let (cx, cy) = HD.calibration_point(512, 512, 255.5, 255.5);
        assert!((cx - (l + 256.0 * s - 0.5)).abs() < 1e-6);
        assert!((cy - (t + 256.0 * s - 0.5)).abs() < 1e-6);
        // A wide image is limited by the width.
        let (_, _, s) = HD.calibration_placement(2560, 100);
        assert!((s - 0.5).abs() < 1e-9);
    }

    #[test]
    fn screen_sizes_parse_and_bad_ones_are_named() {
        assert_eq!(parse_screen("1920x1080").unwrap().height, 1080);
        assert!(parse_screen("1920").unwrap_err().contains("not WxH"));
        assert!(parse_screen("0x100").unwrap_err().contains("width \"0\""));
    }

    #[test]
    fn each_role_has_the_papers_colour() {
        assert_eq!(point_colour(PointRole::Neutral), NEUTRAL_BLUE);
        assert_eq!(point_colour(PointRole::NotOrthogonal), UP_GREEN);
        assert_eq!(point_colour(PointRole::Orthogonal), ORTHOGONAL_MAGENTA);
        assert_eq!(point_colour(PointRole::Current), CURRENT_RED);
    }
}
