//! Shared driver for the engine tests: a simulated clock, synthetic tracker
//! samples (point positions for the calibration poses, cursor values given
//! directly), scripted investigator actions, and every effect kept in order
//! so that tests can check the whole walk afterwards.
#![allow(dead_code)]

use smg::protocol::{InstrumentKind, IntakeKind, PlanKind, PlanStep, Pose, Protocol};
use smg::session::engine::{
    Action, Display, Effect, Engine, EngineOptions, HoldCue, Input, Refused, Sample, TrackedPoint,
    TrialSummary,
};

/// 32 Hz: a power of two, so simulated times add up exactly.
pub const DT: f64 = 1.0 / 32.0;
pub const COUNTDOWN_S: f64 = 3.0;

pub fn protocol(name: &str) -> Protocol {
    Protocol::from_file(format!("{}/protocols/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// Twelve points on a grid, all shifted by `(dx, dy)` px.
pub fn points(dx: f64, dy: f64) -> Vec<TrackedPoint> {
    (0..12)
        .map(|i| TrackedPoint {
            x: 100.0 + 15.0 * (i % 4) as f64 + dx,
            y: 150.0 + 20.0 * (i / 4) as f64 + dy,
            tracked: true,
        })
        .collect()
}

/// The 1-DOF poses: up 10 px above neutral, down 10 px below (so the up–down
/// distance of every point is 20 px).
pub fn pose_points(pose: Pose) -> Vec<TrackedPoint> {
    match pose {
        Pose::Neutral => points(0.0, 0.0),
        Pose::Up => points(0.0, -10.0),
        Pose::Down => points(0.0, 10.0),
        Pose::Right => points(10.0, 0.0),
    }
}

pub struct Driver {
    pub engine: Engine,
    pub effects: Vec<Effect>,
    pub t: f64,
}

impl Driver {
    pub fn new(p: &Protocol) -> Driver {
        Driver::with_engine(Engine::new(p, 7, options()))
    }

    pub fn with_engine(mut engine: Engine) -> Driver {
        let effects = engine.take_effects();
        let t = engine.view().t_s;
        Driver { engine, effects, t }
    }

    pub fn input(&mut self, input: Input) -> Vec<Effect> {
        let out = self
            .engine
            .handle(input.clone())
            .unwrap_or_else(|e| panic!("{input:?} at {}: {e}", self.step_id()));
        self.effects.extend(out.iter().cloned());
        out
    }

    pub fn act(&mut self, a: Action) -> Vec<Effect> {
        self.input(Input::Action(a))
    }

    /// The action must be refused and leave the engine exactly as it was.
    pub fn refused(&mut self, a: Action) -> Refused {
        let before = format!("{:?}", self.engine);
        let err = self
            .engine
            .handle(Input::Action(a.clone()))
            .expect_err(&format!("{a:?} should be refused at {}", self.step_id()));
        assert_eq!(
            before,
            format!("{:?}", self.engine),
            "{a:?} changed the engine"
        );
        err
    }

    pub fn tick(&mut self, dt: f64) -> Vec<Effect> {
        self.t += dt;
        self.input(Input::Tick { t_s: self.t })
    }

    pub fn sample(
        &mut self,
        cursor_y: Option<f64>,
        cursor_x: Option<f64>,
        pts: Option<Vec<TrackedPoint>>,
    ) -> Vec<Effect> {
        self.t += DT;
        self.input(Input::Sample(Sample {
            t_s: self.t,
            cursor_y,
            cursor_x,
            points_ok: pts.as_ref().map_or(12, |p| p.len() as u32),
            points: pts,
        }))
    }

    pub fn step(&self) -> PlanStep {
        self.engine.view().step.expect("session not over")
    }

    pub fn step_id(&self) -> String {
        self.engine
            .view()
            .step
            .map_or_else(|| "(over)".into(), |s| s.id)
    }

    /// Shows the tracker at `pts`, then captures `pose`: the participant
    /// holds still at `pts` until the hold is over.
    pub fn capture(&mut self, pose: Pose, pts: Vec<TrackedPoint>) -> Vec<Effect> {
        self.hold(pose, |_| pts.clone())
    }

    /// Captures `pose` with the tracker at `at(seconds into the hold)` on
    /// every sample until the hold is over.
    pub fn hold(&mut self, pose: Pose, at: impl Fn(f64) -> Vec<TrackedPoint>) -> Vec<Effect> {
        self.sample(None, None, Some(at(0.0)));
        let t0 = self.t;
        let mut out = self.act(Action::CapturePose(pose));
        while self.holding() {
            let pts = at(self.t + DT - t0);
            out.extend(self.sample(None, None, Some(pts)));
            assert!(self.t < t0 + 60.0, "the hold never ended");
        }
        out
    }

    /// A calibration pose is being held.
    pub fn holding(&self) -> bool {
        matches!(
            self.engine.view().display,
            Display::Calibration {
                hold: Some(HoldCue::Holding { .. }),
                ..
            }
        )
    }

    pub fn calibrate_1d(&mut self) {
        for pose in [Pose::Neutral, Pose::Up, Pose::Down] {
            self.capture(pose, pose_points(pose));
        }
    }

    /// Starts the trial and feeds samples until it ends by itself.
    pub fn run_trial(
        &mut self,
        cursor: impl Fn(f64) -> (Option<f64>, Option<f64>),
    ) -> TrialSummary {
        self.act(Action::StartTrial);
        loop {
            let (y, x) = cursor(self.t + DT);
            for e in self.sample(y, x, None) {
                if let Effect::FinishTrial(s) = e {
                    return s;
                }
            }
            assert!(self.t < 1e5, "trial never ended");
        }
    }

    /// Starts the trial, feeds `seconds` of samples, then gives `input` (an
    /// abort or a lost source).
    pub fn interrupt_trial(&mut self, seconds: f64, input: Input) -> TrialSummary {
        self.act(Action::StartTrial);
        let stop = self.t + COUNTDOWN_S + seconds;
        while self.t < stop {
            self.sample(Some(0.5), None, None);
        }
        self.input(input)
            .into_iter()
            .find_map(|e| match e {
                Effect::FinishTrial(s) => Some(s),
                _ => None,
            })
            .expect("the interruption ends the trial")
    }

    /// Answers every item of the current survey or intake step validly, then
    /// confirms.
    pub fn answer_all(&mut self, p: &Protocol) {
        let step = self.step();
        let answers: Vec<(String, String)> = match &step.kind {
            PlanKind::Intake => p
                .intake()
                .iter()
                .map(|f| {
                    let v = match &f.kind {
                        IntakeKind::Choice { choices } => choices[0].id.clone(),
                        IntakeKind::Integer { min, .. } => min.unwrap_or(1).to_string(),
                        IntakeKind::Number { min, .. } => min.unwrap_or(1.0).to_string(),
                        IntakeKind::Text => "C5 complete".into(),
                    };
                    (f.id.clone(), v)
                })
                .collect(),
            PlanKind::Survey { instrument } => {
                let ins = p.instrument(instrument).unwrap();
                match &ins.kind {
                    InstrumentKind::Ranking { options, .. } => options
                        .iter()
                        .enumerate()
                        .map(|(i, o)| {
                            let v = if i + 1 == options.len() {
                                "never".to_string()
                            } else {
                                (i + 1).to_string()
                            };
                            (o.id.clone(), v)
                        })
                        .collect(),
                    kind => ins
                        .items
                        .iter()
                        .map(|it| {
                            let v = match kind {
                                InstrumentKind::Choice { choices, .. } => choices[0].id.clone(),
                                InstrumentKind::FreeText => "fine".to_string(),
                                k => k.scale().unwrap().max.to_string(),
                            };
                            (it.id.clone(), v)
                        })
                        .collect(),
                }
            }
            k => panic!("not a survey step: {k:?}"),
        };
        for (item, value) in answers {
            self.act(Action::SurveyAnswer { item, value });
        }
        self.act(Action::Confirm);
    }

    /// Does the current step the plain way: confirm, answer everything,
    /// choose the first option, calibrate well and accept, run the trial.
    pub fn default_step(&mut self, p: &Protocol) {
        let step = self.step();
        match &step.kind {
            PlanKind::Consent | PlanKind::Attach | PlanKind::Practice { .. } => {
                self.act(Action::Confirm);
            }
            PlanKind::Practice2d { .. } => {
                self.act(Action::Confirm);
            }
            PlanKind::Intake | PlanKind::Survey { .. } => self.answer_all(p),
            PlanKind::ChooseMotion { choices, .. } | PlanKind::ChoosePlacement2d { choices } => {
                self.act(Action::Choose {
                    value: choices[0].clone(),
                });
            }
            PlanKind::Calibrate { .. } => {
                self.calibrate_1d();
                self.act(Action::AcceptCalibration);
            }
            PlanKind::Calibrate2d { .. } => {
                self.capture(Pose::Neutral, points(0.0, 0.0));
                self.capture(Pose::Up, points(0.0, -10.0));
                self.capture(Pose::Right, points(10.0, 0.0));
                self.act(Action::AcceptCalibration);
            }
            PlanKind::Trial { .. } => {
                self.run_trial(|_| (Some(0.5), None));
            }
            PlanKind::Task2d { .. } => {
                self.run_trial(|_| (Some(0.5), Some(0.5)));
                if self.step_id() == step.id {
                    self.act(Action::Confirm);
                }
            }
        }
    }

    /// Walks the plain way until the current step is `id`.
    pub fn advance_to(&mut self, p: &Protocol, id: &str) {
        assert!(p.plan().iter().any(|s| s.id == id), "no step {id}");
        while self.step_id() != id {
            assert!(!self.engine.is_over(), "passed the end looking for {id}");
            self.default_step(p);
        }
    }

    pub fn finished_trials(&self) -> Vec<TrialSummary> {
        self.effects
            .iter()
            .filter_map(|e| match e {
                Effect::FinishTrial(s) => Some(s.clone()),
                _ => None,
            })
            .collect()
    }
}

pub fn options() -> EngineOptions {
    EngineOptions {
        countdown_s: COUNTDOWN_S,
        ..EngineOptions::default()
    }
}
