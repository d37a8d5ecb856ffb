//! From the engine's views to the participant's screen: [`state_for`] turns
//! an engine [`Display`] into a wire [`DisplayState`] (with the ultrasound
//! image for the calibration view), and [`DisplayFeed`] is one of a session
//! runner's sinks ([`RunnerSink`]): after every input the runner hands it
//! the newest view, and the source frame behind it when there is one (its
//! arrival time, for the frame-to-screen latency, and its pixels during a
//! calibration). States driven by a frame are timed
//! ([`DisplayClient::send`]); others go untimed and only when they change
//! ([`DisplayClient::show`]). Trials bracket the latency tally: a trial's
//! beginning discards what came before, its end returns the trial's
//! figures (for its `trials.csv` row).
//!
//! Nothing here blocks: the client's mailbox takes the state and its worker
//! thread does the writing.

use std::sync::Arc;
use std::time::Instant;

use super::client::DisplayClient;
use super::latency::LatencyStats;
use super::message::{CalibrationPoint, DisplayState, GrayImage, PointRole};
use crate::protocol::Pose;
use crate::session::engine::{Display, HoldCue, PointColour, View};
use crate::session::runner::{LatencyFigures, RunnerSink, SinkFrame};

/// A runner's link to the participant's display. See the module docs.
pub struct DisplayFeed {
    client: Arc<DisplayClient>,
    /// The newest state handed to the client.
    last: Option<DisplayState>,
    /// The newest calibration frame, for views that come without one.
    image: Option<GrayImage>,
}

impl DisplayFeed {
    /// A feed into `client` (shared with the UI, which reads its status and
    /// can restart it).
    pub fn new(client: Arc<DisplayClient>) -> Self {
        DisplayFeed {
            client,
            last: None,
            image: None,
        }
    }

    pub fn client(&self) -> &Arc<DisplayClient> {
        &self.client
    }

    /// Shows `view`; `frame` is the source frame it was computed from, if
    /// it was computed from one.
    pub fn update(&mut self, view: &View, frame: Option<&SinkFrame>) {
        let captured: Option<Instant> = frame.map(|f| f.arrived);
        let image = frame
            .and_then(|f| f.image.as_ref())
            .and_then(|i| GrayImage::new(i.width, i.height, i.pixels.clone()).ok());
        if let Some(img) = image {
            self.image = Some(img);
        }
        if !matches!(view.display, Display::Calibration { .. }) {
            self.image = None;
        }
        let state = state_for(&view.display, self.image.as_ref());
        let moving = matches!(
            state,
            DisplayState::Task1d { .. }
                | DisplayState::Task2d { .. }
                | DisplayState::Calibration { .. }
        );
        match captured {
            Some(t) if moving => {
                self.client.send(state.clone(), t);
                self.last = Some(state);
            }
            _ if self.last.as_ref() != Some(&state) => {
                self.client.show(state.clone());
                self.last = Some(state);
            }
            _ => {}
        }
    }

    /// A trial starts: the latency tally so far is dropped.
    pub fn trial_begins(&mut self) {
        let _ = self.client.take_latency();
    }

    /// A trial ends: the latency of the states drawn since it began.
    pub fn trial_ends(&mut self) -> LatencyStats {
        self.client.take_latency()
    }
}

impl RunnerSink for DisplayFeed {
    fn view(&mut self, view: &View, frame: Option<&SinkFrame>) {
        self.update(view, frame);
    }

    fn trial_began(&mut self) {
        self.trial_begins();
    }

    fn trial_ended(&mut self) -> Option<LatencyFigures> {
        let l = self.trial_ends();
        Some(LatencyFigures {
            median_ms: l.median_ms,
            p99_ms: l.p99_ms,
        })
    }
}

/// The line above the calibration image.
fn calibration_text(awaiting: Option<Pose>, hold: Option<&HoldCue>) -> String {
    let ask = match awaiting {
        Some(p) => format!("Hold your {} pose", p.id()),
        None => "Relax: the calibration is being checked".into(),
    };
    match hold {
        // "hold… 3 2 1 — captured"
        Some(HoldCue::Holding { pose, left }) => {
            format!("Hold your {} pose still… {left}", pose.id())
        }
        Some(HoldCue::Captured(pose)) => format!("{} pose captured. {ask}", capital(pose.id())),
        Some(HoldCue::Moved { pose, .. }) => {
            format!(
                "You moved: hold your {} pose still and try again",
                pose.id()
            )
        }
        None => ask,
    }
}

fn capital(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map_or_else(String::new, |f| f.to_uppercase().chain(c).collect())
}

/// The wire state for an engine display. The calibration view needs the
/// frame's pixels; without them it is an instruction with its text.
pub fn state_for(display: &Display, image: Option<&GrayImage>) -> DisplayState {
    match display {
        Display::Instruction { text, countdown } => DisplayState::Instruction {
            text: text.clone(),
            detail: None,
            countdown_s: countdown.map(f64::from),
        },
        Display::Task1d { target_y, cursor_y } => DisplayState::Task1d {
            target_y: *target_y,
            cursor_y: *cursor_y,
        },
        Display::Task2d {
            target,
            cursor,
            path,
        } => DisplayState::Task2d {
            target: target.map(|(x, y)| [x, y]),
            cursor: cursor.map(|(x, y)| [x, y]),
            path: path.iter().map(|&(x, y)| [x, y]).collect(),
        },
        Display::Calibration {
            awaiting,
            points,
            hold,
            ..
        } => {
            let text = calibration_text(*awaiting, hold.as_ref());
            match image {
                Some(img) => DisplayState::Calibration {
                    image: img.clone(),
                    points: points
                        .iter()
                        .filter_map(|p| {
                            let role = match p.colour {
                                PointColour::Captured(Pose::Neutral) => PointRole::Neutral,
                                PointColour::Captured(Pose::Up) => PointRole::Up,
                                PointColour::Captured(Pose::Down) => PointRole::Down,
                                PointColour::Captured(Pose::Right) => PointRole::Right,
                                PointColour::Live => PointRole::Current,
                                PointColour::Qualifying => PointRole::Orthogonal,
                                PointColour::NotQualifying => PointRole::NotOrthogonal,
                                // A point optical flow lost is not shown.
                                PointColour::Lost => return None,
                            };
                            Some(CalibrationPoint {
                                x: p.x,
                                y: p.y,
                                role,
                            })
                        })
                        .collect(),
                    text: Some(text),
                },
                None => DisplayState::Instruction {
                    text,
                    detail: None,
                    countdown_s: None,
                },
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::display::message;
    use crate::session::engine::DisplayPoint;

    #[test]
    fn every_engine_display_becomes_a_valid_state() {
        let img = GrayImage::new(4, 2, vec![7; 8]).unwrap();
        let cal = Display::Calibration {
            awaiting: Some(Pose::Up),
            points: vec![
                DisplayPoint {
                    x: 1.0,
                    y: 1.0,
                    colour: PointColour::Captured(Pose::Neutral),
                },
                DisplayPoint {
                    x: 2.0,
                    y: 1.0,
                    colour: PointColour::Live,
                },
                DisplayPoint {
                    x: 3.0,
                    y: 0.0,
                    colour: PointColour::Lost,
                },
            ],
            qualifying: None,
            hold: Some(HoldCue::Holding {
                pose: Pose::Up,
                left: 2,
            }),
        };
        match state_for(&cal, Some(&img)) {
            DisplayState::Calibration {
                image,
                points,
                text,
            } => {
                assert_eq!(image, img);
                assert_eq!(
                    points.iter().map(|p| p.role).collect::<Vec<_>>(),
                    vec![PointRole::Neutral, PointRole::Current]
                );
                assert_eq!(text.as_deref(), Some("Hold your up pose still… 2"));
            }
            s => panic!("{s:?}"),
        }
        assert_eq!(
            state_for(&cal, None),
            DisplayState::Instruction {
                text: "Hold your up pose still… 2".into(),
                detail: None,
                countdown_s: None
            }
        );
        let cases = [
            Display::Instruction {
                text: "Get ready".into(),
                countdown: Some(3),
            },
            Display::Task1d {
                target_y: None,
                cursor_y: Some(0.4),
            },
            Display::Task1d {
                target_y: Some(0.2),
                cursor_y: None,
            },
            Display::Task2d {
                target: Some((0.1, 0.2)),
                cursor: Some((0.3, 0.4)),
                path: vec![(0.0, 0.0), (0.0, 1.0)],
            },
        ];
        for d in &cases {
            let s = state_for(d, None);
            message::validate(&s).unwrap_or_else(|e| panic!("{d:?} -> {s:?}: {e}"));
        }
        assert_eq!(
            state_for(&cases[3], None),
            DisplayState::Task2d {
                target: Some([0.1, 0.2]),
                cursor: Some([0.3, 0.4]),
                path: vec![[0.0, 0.0], [0.0, 1.0]],
            }
        );
        assert!(matches!(
            state_for(&cases[0], None),
            DisplayState::Instruction {
                countdown_s: Some(c),
                ..
            } if c == 3.0
        ));
    }
}
