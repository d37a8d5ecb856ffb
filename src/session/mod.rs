//! Sessions: the data store that keeps every row of a study session on disk
//! as it happens ([`store`], with the row types in [`records`] and the file
//! mechanics in `csvfile`), the labels that name participants, placements
//! and motions in file names ([`label`]), and the trial metrics ([`metrics`]).
//!
//! The session engine (the protocol state machine) lives beside these and
//! drives the store through its effects; nothing here decides what step
//! comes next.

mod csvfile;
pub mod engine;
pub mod label;
pub mod lock;
pub mod metrics;
pub mod number;
pub mod recording;
pub mod records;
pub mod replay;
pub mod runner;
pub mod store;

pub use label::{Label, LabelError};
pub use records::{
    CalibrationRow, EventKind, EventRow, FrameRow, Pose, SegmentMetric, Stamp, SurveyRow,
    TrialRecord, TrialStatus,
};
pub use store::{
    DamagedRange, Manifest, NewSession, ProtocolRef, Resumed, Roi, SessionStatus, SourceRef,
    StepRef, Store, StoreError, TrialKey, TrialOutcome, TrialWriter,
};
