//! What data managers make from many session folders at once, layer 3 of
//! `docs/architecture.md`: standard exports of a dataset ([`bids`]: a BIDS dataset; [`redcap`]: the
//! REDCap data dictionary checked against REDCap's rules and the import
//! file for it). Everything here reads session folders through
//! `session::folder` only, and never writes into them; the files it makes
//! are the caller's to place (never over an existing one).

pub mod bids;
pub mod redcap;
pub mod report;
