//! The tracking core of the seed paper (§III): point selection (`select`),
//! frame-to-frame pyramidal Lucas–Kanade (`lk`), the 1- and 2-DOF mappings
//! from point positions to cursor coordinates (`mapping`, pure geometry), the
//! parameters of all three (`params`), and offline tracking of a whole
//! source with calibration frames given by index (`offline`, what
//! `smg track` runs). `robust` is the default `anchored` configuration (no
//! drift: re-tracking from the reference frame, forward–backward checks,
//! robust combination, One Euro filter); `tracker` puts either
//! configuration behind one interface; `quality` is what the investigator
//! is shown about it.
//!
//! Frames come from `crate::frames`; what a session does with the cursor is
//! `crate::session`'s business. `joint` is a second 2-DOF mapping beside
//! the paper's (both axes fitted together, robustly); `calib2d` is what a
//! 2-DOF calibration would give if finished now (the calibration screen's
//! live figures). `pyramid` builds the image pyramids LK
//! tracks on (OpenCV's, bit for bit), and `pipeline` overlaps the work of
//! a batch of frames on the machine's cores.

pub mod accuracy;
pub mod accuracy2d;
pub mod calib2d;
pub mod exact;
pub mod joint;
pub mod lk;
pub mod lkflow;
pub mod mapping;
pub mod offline;
pub mod params;
pub mod pipeline;
pub mod pyramid;
pub mod quality;
pub mod robust;
pub mod select;
pub mod suitability;
pub mod suitability_study;
pub mod tracker;

pub use mapping::{Mapping1, Mapping2, MappingParams, Point};
pub use params::{LkParams, SelectParams, TrackerConfig, TrackingParams};
