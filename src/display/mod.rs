//! The participant's screen: the `smg display` process (`server`), what it
//! draws (`layout`, `render`), the message format between it and the runner
//! (`message`, documented in docs/display.md), the runner's non-blocking
//! handle on it (`client`) with frame-to-screen latency (`latency`), and
//! the engine views turned into display states (`feed`). The
//! engine decides *what* to show; this module only carries and draws it.

pub mod client;
pub mod feed;
pub mod latency;
pub mod latest;
pub mod layout;
pub mod message;
pub mod render;
pub mod server;
pub mod survey;
pub mod xserver;

pub use client::{ClientCounters, DisplayClient, DisplayStatus, DisplayTarget, SpawnOptions};
pub use feed::DisplayFeed;
pub use latency::LatencyStats;
pub use layout::Screen;
pub use message::{
    CalibrationPoint, DisplayState, GrayImage, PointRole, SamDimension, SurveyItem, SurveyScale,
    DEFAULT_PORT, PROTOCOL_VERSION,
};
