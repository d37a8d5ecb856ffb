//! smg: a session runner for sonomyography (SMG) control studies.
//!
//! The crate is laid out by role, in layers (`docs/architecture.md`, which a
//! test holds: `tests/layering.rs`), bottom up:
//!
//! - [`frames`]: sources of ultrasound images behind one interface, named by
//!   URI (the phantom, video files, frame grabbers, OpenIGTLink), and the
//!   preprocessing they share; [`protocol`]: study scripts, read, validated
//!   and planned; [`rng`]: the one random generator (SplitMix64), under
//!   everything, so a logged seed reproduces the same stream forever.
//! - [`tracking`]: the seed paper's tracking core (point selection,
//!   Lucas–Kanade, the 1- and 2-DOF mappings) in its `paper` and `anchored`
//!   configurations.
//! - [`session`]: the pure engine that walks a protocol, the crash-safe
//!   store, the one reader of session folders, the live tracker, recordings
//!   and replay; and, above those, `session::runner`, the loop that
//!   connects a source, the tracker, the engine and the store.
//! - Beside the runner: [`display`] (the participant's screen) and [`sim`]
//!   (the simulated participant and investigator of `smg demo`).
//! - [`dataset`]: what data managers make from many session folders
//!   (exports).
//! - [`tui`]: the investigator's terminal UI; [`cli`]: the subcommands of
//!   the `smg` binary, a thin command line over the rest.
pub mod cli;
pub mod dataset;
pub mod display;
pub mod figures;
pub mod frames;
pub mod protocol;
pub mod rng;
pub mod session;
pub mod sim;
pub mod streams;
pub mod tracking;
pub mod tui;
