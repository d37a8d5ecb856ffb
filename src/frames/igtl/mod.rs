//! OpenIGTLink input (`igtl://HOST[:PORT]`): IMAGE messages as PlusServer
//! sends them from the scanner PC, turned into frames. `decode` is the pure
//! wire format (header, CRC-64, extended header, IMAGE body, rejects and
//! their counters) with no IO; `client` is the TCP source that feeds it and
//! reports frames, the sender closing, and faults (stalls, lost framing) as
//! `SourceEvent`s. Preprocessing (ROI, resize) is not done here, and neither
//! is reconnecting on its own: the session layer calls
//! `IgtlSource::reconnect` when it decides to. See `docs/igtl.md`.

pub mod client;
pub mod decode;

pub use client::{IgtlConfig, IgtlSource, IgtlStatus, ImageMeta};
pub use decode::{DecodeStats, Reject, RejectReason, StreamDecoder};
