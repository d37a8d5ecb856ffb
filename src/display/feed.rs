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
use super::message::{
    CalibrationPoint, DisplayState, GrayImage, PointRole, SamDimension, SurveyItem, SurveyScale,
};
use crate::protocol::Pose;
use crate::session::engine::{
    Display, HoldCue, PointColour, SessionOutcome, SurveyKind, SurveyView, View,
};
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
        let state = match &view.survey {
            Some(s) => survey_state(s),
            None => state_for_names(&view.display, self.image.as_ref(), &view.pose_names),
        };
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

/// The screen the participant is left with when smg ends: the session is
/// over (`outcome`), or it stopped and will be continued (`None`).
pub fn closing_state(outcome: Option<SessionOutcome>) -> DisplayState {
    match outcome {
        Some(SessionOutcome::Completed) => DisplayState::Closing {
            text: "The session is over. Thank you!".into(),
            detail: Some("You may relax; the investigator will remove the probe.".into()),
        },
        Some(SessionOutcome::Aborted) => DisplayState::Closing {
            text: "The session has ended. Thank you!".into(),
            detail: Some("You may relax; the investigator will remove the probe.".into()),
        },
        None => DisplayState::Closing {
            text: "The session is paused.".into(),
            detail: Some("Please rest; the investigator will continue it.".into()),
        },
    }
}

/// The survey state for the participant's screen.
pub fn survey_state(s: &SurveyView) -> DisplayState {
    let scale = match &s.kind {
        SurveyKind::Sam => SurveyScale::Sam,
        SurveyKind::Scale => SurveyScale::Points,
        SurveyKind::Choice => SurveyScale::Choice,
        SurveyKind::Ranking { never } => SurveyScale::Ranking {
            never: never.clone(),
        },
        SurveyKind::Text => SurveyScale::Text,
    };
    let items = s
        .items
        .iter()
        .map(|it| SurveyItem {
            text: it.text.clone(),
            min: it.min,
            max: it.max,
            anchors: it.anchors.clone(),
            sam: match (&s.kind, it.id.as_str()) {
                (SurveyKind::Sam, "valence") => Some(SamDimension::Valence),
                (SurveyKind::Sam, "arousal") => Some(SamDimension::Arousal),
                (SurveyKind::Sam, _) => Some(SamDimension::Dominance),
                _ => None,
            },
            // A choice by its number on screen (1 = first), not its code.
            selected: match &s.kind {
                SurveyKind::Choice => it.selected.as_ref().and_then(|v| {
                    it.codes
                        .iter()
                        .position(|c| c == v)
                        .map(|i| (i + 1).to_string())
                }),
                _ => it.selected.clone(),
            },
        })
        .collect();
    DisplayState::Survey {
        title: s.title.clone(),
        prompt: s.prompt.clone(),
        scale,
        items,
        focus: s.focus,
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

/// The line above the calibration image: the movement to hold, by its
/// name (`names`, from the protocol's motion; the pose's id without one).
fn calibration_text(
    awaiting: Option<Pose>,
    hold: Option<&HoldCue>,
    names: &[(Pose, String)],
) -> String {
    let name = |p: Pose| {
        names
            .iter()
            .find(|(q, _)| *q == p)
            .map_or_else(|| format!("{} pose", p.id()), |(_, n)| n.clone())
    };
    let ask = match awaiting {
        Some(p) => format!("Hold: {}", name(p)),
        None => "Relax: the calibration is being checked".into(),
    };
    match hold {
        // "hold… 3 2 1 — captured"
        Some(HoldCue::Holding { pose, left }) => {
            format!("Hold: {}. Keep still... {left}", name(*pose))
        }
        Some(HoldCue::Captured(_)) => format!("Captured. {ask}"),
        Some(HoldCue::Moved { pose, .. }) => {
            format!("You moved. Hold: {}, keep still", name(*pose))
        }
        None => ask,
    }
}

/// The wire state for an engine display. The calibration view needs the
/// frame's pixels; without them it is an instruction with its text.
pub fn state_for(display: &Display, image: Option<&GrayImage>) -> DisplayState {
    state_for_names(display, image, &[])
}

/// As [`state_for`], the calibration's poses named as `names` says.
pub fn state_for_names(
    display: &Display,
    image: Option<&GrayImage>,
    names: &[(Pose, String)],
) -> DisplayState {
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
            start,
            countdown,
        } => DisplayState::Task2d {
            target: target.map(|(x, y)| [x, y]),
            cursor: cursor.map(|(x, y)| [x, y]),
            path: path.iter().map(|&(x, y)| [x, y]).collect(),
            start: start.map(|(x, y)| [x, y]),
            countdown_s: countdown.map(f64::from),
        },
        Display::Calibration {
            awaiting,
            points,
            hold,
            ..
        } => {
            let text = calibration_text(*awaiting, hold.as_ref(), names);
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
            calib2d: None,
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
                assert_eq!(text.as_deref(), Some("Hold: up pose. Keep still... 2"));
            }
            s => panic!("{s:?}"),
        }
        assert_eq!(
            state_for(&cal, None),
            DisplayState::Instruction {
                text: "Hold: up pose. Keep still... 2".into(),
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
                start: None,
                countdown: None,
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
                start: None,
                countdown_s: None,
            }
        );
        // Named poses: the movement, not the pose's id.
        let names = vec![(Pose::Up, "elbow flexed".to_string())];
        match state_for_names(&cal, Some(&img), &names) {
            DisplayState::Calibration { text, .. } => {
                assert_eq!(text.as_deref(), Some("Hold: elbow flexed. Keep still... 2"))
            }
            s => panic!("{s:?}"),
        }
        assert!(matches!(
            state_for(&cases[0], None),
            DisplayState::Instruction {
                countdown_s: Some(c),
                ..
            } if c == 3.0
        ));
    }
}
