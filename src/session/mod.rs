//! Sessions, layer 2 of `docs/architecture.md` (and the runner above it):
//! everything a study session is made of and writes, without drawing it.
//!
//! - [`engine`]: the pure state machine that walks a protocol's plan
//!   (inputs in, effects out; no IO, no clock).
//! - [`store`]: the crash-safe writer of a session folder, with the row types
//!   in [`records`] and the file mechanics in `csvfile`; [`lock`]: one
//!   process at a time per session; [`label`]: the labels that name
//!   participants, placements and motions in file names.
//! - [`live`]: the live tracker (points, LK, mapping, quality) the runner and
//!   replay share; [`recording`]: lossless trial recordings; [`replay`]:
//!   re-tracking them offline, bit for bit; [`metrics`]: trial errors;
//!   [`storage`]: the disk the recordings need, and a full disk told apart.
//! - [`error_line`]: an error and its causes as one line, each cause once.
//! - [`runner`] (layer 3): the loop that connects a source, the live
//!   tracker, the engine and the store, and hands what happened to its
//!   sinks.
//!
//! Nothing here draws a screen or decides for the investigator; the engine
//! alone decides what step comes next.

pub mod check;
pub mod collect;
mod csvfile;
pub mod engine;
pub mod error_line;
pub mod folder;
pub mod label;
pub mod live;
pub mod lock;
pub mod metrics;
pub mod number;
pub mod recording;
pub mod records;
pub mod replay;
pub mod runner;
pub mod storage;
pub mod store;
pub mod trial_log;

pub use label::{Label, LabelError};
pub use records::{
    CalibrationRow, EventKind, EventRow, FrameRow, Pose, SegmentMetric, Stamp, SurveyRow,
    TrialRecord, TrialStatus,
};
pub use store::{
    DamagedRange, Manifest, NewSession, ProtocolRef, Resumed, Roi, SessionStatus, SourceRef,
    StepRef, Store, StoreError, TrialKey, TrialOutcome, TrialWriter,
};
