//! The wire format between the runner and `smg display` (docs/display.md is
//! the reference for authors of other clients). Runner → display: one line of
//! compact JSON per display state, optionally followed by a binary payload
//! (the calibration view's 8-bit grayscale image, `payload_bytes` long).
//! Display → runner: one line of JSON per reply (hello, ack, error). This
//! file owns the types, the encoder and a decoder that names what was wrong;
//! it does no socket handling and no drawing.

use std::io::{self, BufRead, Read};

use serde::{Deserialize, Serialize};

/// Version of the message format, sent in every header and in the hello.
pub const PROTOCOL_VERSION: u32 = 1;
/// Default TCP port of `smg display` (next to OpenIGTLink's 18944).
pub const DEFAULT_PORT: u16 = 18950;
/// Longest JSON header line accepted, in bytes.
pub const MAX_HEADER_BYTES: usize = 1 << 20;
/// Largest binary payload accepted, in bytes (a 4096 x 4096 gray image).
pub const MAX_PAYLOAD_BYTES: usize = 4096 * 4096;

/// One complete picture for the participant's screen. The display draws the
/// newest state it has received and nothing else: every state stands alone.
/// Screen coordinates are fractions, 0 at the top / left edge (docs/architecture.md, Conventions);
/// docs/display.md says how each view maps them to pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DisplayState {
    /// A plain screen between steps: "Rest", "Hold your neutral pose".
    Instruction {
        text: String,
        /// A smaller second line.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        detail: Option<String>,
        /// Seconds left, drawn large under the text (rounded up).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        countdown_s: Option<f64>,
    },
    /// The 1-D task of the paper's figure 1: a vertical track, the target
    /// circle and the cursor. `cursor_y` is absent while tracking is lost,
    /// `target_y` in practice (the cursor moves freely).
    #[serde(rename = "task_1d")]
    Task1d {
        #[serde(default, skip_serializing_if = "Option::is_none")]
        target_y: Option<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cursor_y: Option<f64>,
    },
    /// The 2-D task: the square workspace, target, cursor and the path drawn
    /// so far (the letter U), as `[x, y]` fractions of the workspace. No
    /// `target` in practice.
    #[serde(rename = "task_2d")]
    Task2d {
        #[serde(default, skip_serializing_if = "Option::is_none")]
        target: Option<[f64; 2]>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        cursor: Option<[f64; 2]>,
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        path: Vec<[f64; 2]>,
        /// Where the target starts, marked while the trial counts down.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        start: Option<[f64; 2]>,
        /// Seconds before the trial starts, drawn large (rounded up).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        countdown_s: Option<f64>,
    },
    /// The calibration view: the ultrasound image with coloured points.
    Calibration {
        image: GrayImage,
        #[serde(default)]
        points: Vec<CalibrationPoint>,
        /// A line above the image ("Hold your up pose").
        #[serde(default, skip_serializing_if = "Option::is_none")]
        text: Option<String>,
    },
    /// A black screen.
    Blank,
    /// A survey: the item being answered with its scale (SAM as manikins,
    /// a Likert or rating scale with its anchors, choices, a ranking, free
    /// text) and the investigator's selection highlighted.
    Survey {
        title: String,
        #[serde(default, skip_serializing_if = "String::is_empty")]
        prompt: String,
        scale: SurveyScale,
        items: Vec<SurveyItem>,
        /// Index of the item being answered.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        focus: Option<usize>,
    },
    /// The screen left when the session ends: a thank-you that stays up
    /// after the runner is gone (docs/display.md, Closing).
    Closing {
        text: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        detail: Option<String>,
    },
}

/// How a survey's items are answered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SurveyScale {
    /// Self-Assessment Manikin: `min..=max` (9 points) drawn as five
    /// figures with points between them, per item's `sam` dimension.
    Sam,
    /// Numbered points `min..=max` with the item's anchors.
    Points,
    /// The item's `anchors` are the choices, numbered from 1.
    Choice,
    /// Every item is an option ranked `1..=items`; `never`, if allowed.
    Ranking {
        #[serde(default, skip_serializing_if = "Option::is_none")]
        never: Option<String>,
    },
    /// Free text.
    Text,
}

/// A SAM dimension (the figure drawn for it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamDimension {
    Valence,
    Arousal,
    Dominance,
}

/// One survey item on screen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurveyItem {
    pub text: String,
    #[serde(default)]
    pub min: i64,
    #[serde(default)]
    pub max: i64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub anchors: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sam: Option<SamDimension>,
    /// The selection: a scale point, a choice's number (1 = first anchor),
    /// a rank or `never`, or the text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selected: Option<String>,
}

impl DisplayState {
    /// Short name of the view, as in the `kind` field.
    pub fn kind(&self) -> &'static str {
        match self {
            DisplayState::Instruction { .. } => "instruction",
            DisplayState::Task1d { .. } => "task_1d",
            DisplayState::Task2d { .. } => "task_2d",
            DisplayState::Calibration { .. } => "calibration",
            DisplayState::Blank => "blank",
            DisplayState::Survey { .. } => "survey",
            DisplayState::Closing { .. } => "closing",
        }
    }
}

/// An 8-bit grayscale image, row-major, `width * height` bytes. On the wire
/// only the size is in the JSON; the pixels follow it as the payload.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrayImage {
    pub width: u32,
    pub height: u32,
    #[serde(skip)]
    pub pixels: Vec<u8>,
}

impl GrayImage {
    /// Fails when `pixels` does not hold exactly `width * height` bytes.
    pub fn new(width: u32, height: u32, pixels: Vec<u8>) -> Result<Self, MessageError> {
        let img = GrayImage {
            width,
            height,
            pixels,
        };
        img.check()?;
        Ok(img)
    }

    fn expected_len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    fn check(&self) -> Result<(), MessageError> {
        if self.width == 0 || self.height == 0 {
            return Err(MessageError::Invalid(format!(
                "calibration image is {}x{}: both sides must be at least 1",
                self.width, self.height
            )));
        }
        if self.pixels.len() != self.expected_len() {
            return Err(MessageError::Invalid(format!(
                "calibration image is {}x{} = {} bytes but {} pixel bytes were given",
                self.width,
                self.height,
                self.expected_len(),
                self.pixels.len()
            )));
        }
        Ok(())
    }
}

/// A tracked point on the calibration image, in image pixels (x right,
/// y down, pixel centres at whole numbers, as OpenCV's feature points).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationPoint {
    pub x: f64,
    pub y: f64,
    pub role: PointRole,
}

/// What a point stands for, which sets its colour (the paper's figure 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointRole {
    /// Position at the neutral pose: blue.
    Neutral,
    /// Position at the up pose: green.
    Up,
    /// Position at the down pose: purple.
    Down,
    /// Position at the accepted right pose: orange.
    Right,
    /// Current position: red.
    Current,
    /// 2-DOF guidance, current position whose neutral→current vector is
    /// orthogonal enough to its neutral→up vector: magenta.
    Orthogonal,
    /// 2-DOF guidance, current position not (yet) orthogonal enough: green.
    NotOrthogonal,
}

/// Header of one runner → display message. `t_frame` is the source frame's
/// capture time in seconds on the runner's own monotonic clock; the display
/// only echoes it back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateMessage {
    pub v: u32,
    pub seq: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_frame: Option<f64>,
    #[serde(default)]
    pub payload_bytes: usize,
    pub state: DisplayState,
}

/// Display → runner messages, one JSON line each.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Reply {
    /// Sent once when a connection is accepted.
    Hello {
        v: u32,
        /// Screen size in pixels the display draws at.
        screen: [u32; 2],
    },
    /// Sent after the state `seq` is on screen (after `imshow` and the
    /// event pump). `superseded` counts states that arrived since the last
    /// drawn one and were never drawn because a newer one came.
    Ack {
        seq: u64,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        t_frame: Option<f64>,
        superseded: u64,
        /// Milliseconds from receiving the message to the ack.
        draw_ms: f64,
    },
    /// A message was rejected; `message` says why. After a framing error
    /// the display closes the connection.
    Error { message: String },
}

/// What was wrong with a message.
#[derive(Debug, thiserror::Error)]
pub enum MessageError {
    #[error("reading the display socket: {0}")]
    Io(#[from] io::Error),
    #[error(
        "header line is longer than {MAX_HEADER_BYTES} bytes (is the peer speaking this format?)"
    )]
    HeaderTooLong,
    #[error("header is not JSON: {0}")]
    NotJson(String),
    #[error("payload_bytes {0} is over the limit of {MAX_PAYLOAD_BYTES}")]
    PayloadTooLarge(usize),
    #[error("connection closed inside a message: {got} of {want} payload bytes arrived")]
    TruncatedPayload { got: usize, want: usize },
    #[error(
        "message version {0} is not supported (this display speaks version {PROTOCOL_VERSION})"
    )]
    Version(u32),
    /// A well-framed message with an invalid state: the stream can go on.
    #[error("{0}")]
    Invalid(String),
}

impl MessageError {
    /// Whether the stream is still in step after this error (the bad
    /// message was skipped whole), so reading can go on.
    pub fn is_recoverable(&self) -> bool {
        matches!(self, MessageError::Invalid(_) | MessageError::Version(_))
    }
}

/// Encodes one state as header line + payload, ready to write.
pub fn encode_state(seq: u64, t_frame: Option<f64>, state: &DisplayState) -> Vec<u8> {
    let payload: &[u8] = match state {
        DisplayState::Calibration { image, .. } => &image.pixels,
        _ => &[],
    };
    let msg = StateMessage {
        v: PROTOCOL_VERSION,
        seq,
        t_frame,
        payload_bytes: payload.len(),
        state: state.clone_without_pixels(),
    };
    let mut out = serde_json::to_vec(&msg).expect("display states always serialize");
    out.push(b'\n');
    out.extend_from_slice(payload);
    out
}

impl DisplayState {
    fn clone_without_pixels(&self) -> DisplayState {
        match self {
            DisplayState::Calibration {
                image,
                points,
                text,
            } => DisplayState::Calibration {
                image: GrayImage {
                    width: image.width,
                    height: image.height,
                    pixels: Vec::new(),
                },
                points: points.clone(),
                text: text.clone(),
            },
            other => other.clone(),
        }
    }
}

/// Encodes one reply as a JSON line.
pub fn encode_reply(reply: &Reply) -> Vec<u8> {
    let mut out = serde_json::to_vec(reply).expect("replies always serialize");
    out.push(b'\n');
    out
}

/// Reads one line (without its newline) of at most `MAX_HEADER_BYTES`.
/// `Ok(None)` at a clean end of stream.
fn read_line_bounded<R: BufRead>(r: &mut R) -> Result<Option<Vec<u8>>, MessageError> {
    let mut line = Vec::new();
    let n = r
        .by_ref()
        .take(MAX_HEADER_BYTES as u64 + 1)
        .read_until(b'\n', &mut line)?;
    if n == 0 {
        return Ok(None);
    }
    if line.last() == Some(&b'\n') {
        line.pop();
    } else if line.len() > MAX_HEADER_BYTES {
        return Err(MessageError::HeaderTooLong);
    }
    if line.last() == Some(&b'\r') {
        line.pop();
    }
    Ok(Some(line))
}

/// Reads the next state message. `Ok(None)` at a clean end of stream
/// between messages. Blank lines are skipped (handy with `nc`). An error
/// with `is_recoverable()` has consumed the bad message whole.
pub fn read_state<R: BufRead>(r: &mut R) -> Result<Option<StateMessage>, MessageError> {
    let line = loop {
        match read_line_bounded(r)? {
            None => return Ok(None),
            Some(l) if l.iter().all(u8::is_ascii_whitespace) => continue,
            Some(l) => break l,
        }
    };
    // Two stages: the framing (payload length) first, so a message with a
    // bad state can be skipped whole and the stream stays in step.
    let value: serde_json::Value =
        serde_json::from_slice(&line).map_err(|e| MessageError::NotJson(e.to_string()))?;
    let payload_bytes = match value.get("payload_bytes") {
        None => 0,
        Some(v) => v.as_u64().ok_or_else(|| {
            MessageError::NotJson(format!(
                "payload_bytes must be a whole number of bytes, got {v}"
            ))
        })? as usize,
    };
    if payload_bytes > MAX_PAYLOAD_BYTES {
        return Err(MessageError::PayloadTooLarge(payload_bytes));
    }
    let mut payload = vec![0u8; payload_bytes];
    let mut got = 0;
    while got < payload_bytes {
        match r.read(&mut payload[got..]) {
            Ok(0) => {
                return Err(MessageError::TruncatedPayload {
                    got,
                    want: payload_bytes,
                })
            }
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e.into()),
        }
    }
    let mut msg: StateMessage = serde_json::from_value(value)
        .map_err(|e| MessageError::Invalid(format!("bad display state: {e}")))?;
    if msg.v != PROTOCOL_VERSION {
        return Err(MessageError::Version(msg.v));
    }
    match &mut msg.state {
        DisplayState::Calibration { image, .. } => {
            image.pixels = payload;
            image.check()?;
        }
        other if payload_bytes > 0 => {
            return Err(MessageError::Invalid(format!(
                "a {} state carries no payload, but payload_bytes is {payload_bytes}",
                other.kind()
            )))
        }
        _ => {}
    }
    validate(&msg.state)?;
    Ok(Some(msg))
}

/// Reads the next reply line. `Ok(None)` at end of stream.
pub fn read_reply<R: BufRead>(r: &mut R) -> Result<Option<Reply>, MessageError> {
    loop {
        match read_line_bounded(r)? {
            None => return Ok(None),
            Some(l) if l.iter().all(u8::is_ascii_whitespace) => continue,
            Some(l) => {
                return serde_json::from_slice(&l)
                    .map(Some)
                    .map_err(|e| MessageError::NotJson(e.to_string()))
            }
        }
    }
}

fn check_fraction(what: &str, v: f64) -> Result<(), MessageError> {
    // Slightly outside [0, 1] is allowed (and clamped when drawn): a raw
    // tracker output may overshoot; NaN or infinity is a bug upstream.
    if !v.is_finite() || !(-1.0..=2.0).contains(&v) {
        return Err(MessageError::Invalid(format!(
            "{what} is {v}: expected a screen fraction, 0 at the top/left edge, 1 at the bottom/right"
        )));
    }
    Ok(())
}

/// Checks the numbers of a state: fractions finite and near [0, 1],
/// countdown finite and not negative, points finite.
pub fn validate(state: &DisplayState) -> Result<(), MessageError> {
    match state {
        DisplayState::Instruction { countdown_s, .. } => {
            if let Some(c) = countdown_s {
                if !c.is_finite() || *c < 0.0 {
                    return Err(MessageError::Invalid(format!(
                        "countdown_s is {c}: expected seconds left, 0 or more"
                    )));
                }
            }
        }
        DisplayState::Task1d { target_y, cursor_y } => {
            if let Some(t) = target_y {
                check_fraction("target_y", *t)?;
            }
            if let Some(c) = cursor_y {
                check_fraction("cursor_y", *c)?;
            }
        }
        DisplayState::Task2d {
            target,
            cursor,
            path,
            start,
            countdown_s,
        } => {
            if let Some(c) = countdown_s {
                if !c.is_finite() || *c < 0.0 {
                    return Err(MessageError::Invalid(format!(
                        "countdown_s is {c}: expected seconds left, 0 or more"
                    )));
                }
            }
            if let Some(t) = start {
                check_fraction("start[0] (x)", t[0])?;
                check_fraction("start[1] (y)", t[1])?;
            }
            if let Some(t) = target {
                check_fraction("target[0] (x)", t[0])?;
                check_fraction("target[1] (y)", t[1])?;
            }
            if let Some(c) = cursor {
                check_fraction("cursor[0] (x)", c[0])?;
                check_fraction("cursor[1] (y)", c[1])?;
            }
            for (i, p) in path.iter().enumerate() {
                check_fraction(&format!("path[{i}][0] (x)"), p[0])?;
                check_fraction(&format!("path[{i}][1] (y)"), p[1])?;
            }
        }
        DisplayState::Calibration { points, .. } => {
            for (i, p) in points.iter().enumerate() {
                if !p.x.is_finite() || !p.y.is_finite() {
                    return Err(MessageError::Invalid(format!(
                        "points[{i}] is ({}, {}): expected finite image pixel coordinates",
                        p.x, p.y
                    )));
                }
            }
        }
        DisplayState::Survey {
            scale,
            items,
            focus,
            ..
        } => {
            if let Some(f) = focus {
                if *f >= items.len() {
                    return Err(MessageError::Invalid(format!(
                        "focus is {f} but the survey has {} items",
                        items.len()
                    )));
                }
            }
            for (i, it) in items.iter().enumerate() {
                let scaled = matches!(scale, SurveyScale::Sam | SurveyScale::Points);
                if scaled && (it.max < it.min || it.max - it.min > 20) {
                    return Err(MessageError::Invalid(format!(
                        "items[{i}] scale is {}..={}: expected at most 21 points, min <= max",
                        it.min, it.max
                    )));
                }
                if matches!(scale, SurveyScale::Sam) && it.sam.is_none() {
                    return Err(MessageError::Invalid(format!(
                        "items[{i}] of a SAM survey has no `sam` dimension"
                    )));
                }
            }
        }
        DisplayState::Blank | DisplayState::Closing { .. } => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    fn calibration() -> DisplayState {
        DisplayState::Calibration {
            image: GrayImage::new(3, 2, vec![0, 1, 2, 3, 4, 255]).unwrap(),
            points: vec![CalibrationPoint {
                x: 1.0,
                y: 0.5,
                role: PointRole::Orthogonal,
            }],
            text: Some("Hold your right pose".into()),
        }
    }

    #[test]
    fn every_state_round_trips_and_the_stream_stays_in_step() {
        let states = [
            DisplayState::Instruction {
                text: "Rest".into(),
                detail: None,
                countdown_s: Some(3.5),
            },
            DisplayState::Task1d {
                target_y: Some(0.25),
                cursor_y: Some(0.75),
            },
            calibration(),
            DisplayState::Task2d {
                target: Some([0.1, 0.9]),
                cursor: None,
                path: vec![[0.0, 0.0], [0.1, 0.9]],
                start: None,
                countdown_s: None,
            },
            DisplayState::Task2d {
                target: None,
                cursor: Some([0.0, 1.0]),
                path: vec![[0.0, 0.0], [0.1, 0.9]],
                start: Some([0.0, 0.0]),
                countdown_s: Some(2.0),
            },
            DisplayState::Survey {
                title: "Self-Assessment Manikin".into(),
                prompt: String::new(),
                scale: SurveyScale::Sam,
                items: vec![SurveyItem {
                    text: "How unhappy or happy do you feel?".into(),
                    min: 1,
                    max: 9,
                    anchors: vec!["unhappy".into(), "happy".into()],
                    sam: Some(SamDimension::Valence),
                    selected: Some("3".into()),
                }],
                focus: Some(0),
            },
            DisplayState::Closing {
                text: "The session is over. Thank you!".into(),
                detail: None,
            },
            DisplayState::Blank,
        ];
        let mut wire = Vec::new();
        for (i, s) in states.iter().enumerate() {
            wire.extend(encode_state(i as u64, Some(i as f64 * 0.5), s));
        }
        let mut r = Cursor::new(wire);
        for (i, s) in states.iter().enumerate() {
            let m = read_state(&mut r).unwrap().unwrap();
            assert_eq!(m.seq, i as u64);
            assert_eq!(m.t_frame, Some(i as f64 * 0.5));
            assert_eq!(&m.state, s);
        }
        assert!(read_state(&mut r).unwrap().is_none());
    }

    #[test]
    fn the_payload_is_raw_bytes_after_the_header_line() {
        let wire = encode_state(7, None, &calibration());
        let nl = wire.iter().position(|&b| b == b'\n').unwrap();
        let header: serde_json::Value = serde_json::from_slice(&wire[..nl]).unwrap();
        assert_eq!(header["payload_bytes"], 6);
        assert_eq!(header["state"]["kind"], "calibration");
        assert_eq!(header["state"]["image"]["width"], 3);
        assert_eq!(header["state"]["points"][0]["role"], "orthogonal");
        assert_eq!(&wire[nl + 1..], &[0, 1, 2, 3, 4, 255]);
    }

    #[test]
    fn a_hand_written_line_is_accepted() {
        let text = "\n{\"v\":1,\"seq\":3,\"state\":{\"kind\":\"task_1d\",\"target_y\":0.5}}\r\n";
        let m = read_state(&mut Cursor::new(text)).unwrap().unwrap();
        assert_eq!(
            m.state,
            DisplayState::Task1d {
                target_y: Some(0.5),
                cursor_y: None
            }
        );
    }

    #[test]
    fn a_bad_state_is_skipped_whole_and_named() {
        let mut wire = Vec::new();
        wire.extend_from_slice(
            b"{\"v\":1,\"seq\":1,\"payload_bytes\":2,\"state\":{\"kind\":\"task_3d\"}}\nab",
        );
        wire.extend(encode_state(2, None, &DisplayState::Blank));
        let mut r = Cursor::new(wire);
        let e = read_state(&mut r).unwrap_err();
        assert!(e.is_recoverable());
        assert!(e.to_string().contains("task_3d"), "{e}");
        assert_eq!(read_state(&mut r).unwrap().unwrap().seq, 2);
    }

    #[test]
    fn errors_say_what_was_wrong() {
        let cases: &[(&[u8], &str)] = &[
            (b"not json\n", "header is not JSON"),
            (
                b"{\"v\":1,\"seq\":1,\"payload_bytes\":10,\"state\":{\"kind\":\"blank\"}}\nabc",
                "3 of 10 payload bytes",
            ),
            (
                b"{\"v\":1,\"seq\":1,\"payload_bytes\":3,\"state\":{\"kind\":\"blank\"}}\nabc",
                "a blank state carries no payload",
            ),
            (
                b"{\"v\":1,\"seq\":1,\"payload_bytes\":5,\"state\":{\"kind\":\"calibration\",\"image\":{\"width\":3,\"height\":2}}}\nabcde",
                "3x2 = 6 bytes but 5",
            ),
            (
                b"{\"v\":2,\"seq\":1,\"state\":{\"kind\":\"blank\"}}\n",
                "version 2 is not supported",
            ),
            (
                b"{\"v\":1,\"seq\":1,\"state\":{\"kind\":\"task_1d\",\"target_y\":7.0}}\n",
                "target_y is 7",
            ),
            (
                b"{\"v\":1,\"seq\":1,\"state\":{\"kind\":\"task_1d\",\"target_y\":0.1,\"cursor\":0.2}}\n",
                "unknown field `cursor`",
            ),
            (
                b"{\"v\":1,\"seq\":1,\"state\":{\"kind\":\"instruction\",\"text\":\"Rest\",\"countdown_s\":-1}}\n",
                "countdown_s is -1",
            ),
        ];
        for (wire, want) in cases {
            let e = read_state(&mut Cursor::new(*wire)).unwrap_err();
            assert!(
                e.to_string().contains(want),
                "for {:?}: got {e}, want {want}",
                String::from_utf8_lossy(wire)
            );
        }
    }

    #[test]
    fn an_endless_line_is_refused_without_reading_it_all() {
        let wire = vec![b'x'; MAX_HEADER_BYTES + 10];
        let e = read_state(&mut Cursor::new(wire)).unwrap_err();
        assert!(matches!(e, MessageError::HeaderTooLong), "{e}");
    }

    #[test]
    fn replies_round_trip() {
        let replies = [
            Reply::Hello {
                v: 1,
                screen: [1280, 720],
            },
            Reply::Ack {
                seq: 9,
                t_frame: Some(1.25),
                superseded: 2,
                draw_ms: 3.5,
            },
            Reply::Error {
                message: "bad".into(),
            },
        ];
        let mut wire = Vec::new();
        for r in &replies {
            wire.extend(encode_reply(r));
        }
        let mut c = Cursor::new(wire);
        for r in &replies {
            assert_eq!(&read_reply(&mut c).unwrap().unwrap(), r);
        }
        assert!(read_reply(&mut c).unwrap().is_none());
    }

    #[test]
    fn gray_image_size_must_match() {
        assert!(GrayImage::new(2, 2, vec![0; 3]).is_err());
        assert!(GrayImage::new(0, 2, vec![]).is_err());
        assert!(GrayImage::new(2, 2, vec![0; 4]).is_ok());
    }
}
