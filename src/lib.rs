//! smg: a session runner for sonomyography (SMG) control studies.
//!
//! The crate is laid out by role, as `DESIGN.md` draws it: `frames` (sources of
//! ultrasound images), `tracking` (point selection, optical flow, the 1- and
//! 2-DOF mappings of the seed paper), `protocol` (study scripts), `session`
//! (the engine and the data store). The binary `smg` is a thin command line
//! over these.
pub mod cli;
pub mod display;
pub mod frames;
pub mod protocol;
pub mod session;
pub mod sim;
pub mod streams;
pub mod tracking;
pub mod tui;
