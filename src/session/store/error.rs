//! The store's one error type: what went wrong, always with the file it
//! concerns. Its own module so that the CSV layer below the store
//! (`csvfile`) can return it without using the store's writer.

use super::*;

/// What went wrong in the store, always with the file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("cannot {op} {}: {source}", path.display())]
    Io {
        op: &'static str,
        path: PathBuf,
        source: io::Error,
    },
    #[error(
        "{}: the header is `{found}` but this store writes `{expected}`; a file with another layout is never appended to",
        path.display()
    )]
    HeaderMismatch {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("{}, line {line}: {message}", path.display())]
    BadRow {
        path: PathBuf,
        line: u64,
        message: String,
    },
    #[error("{}: {message}", path.display())]
    BadManifest { path: PathBuf, message: String },
    #[error("{}: cannot encode a row as CSV: {source}", path.display())]
    Encode { path: PathBuf, source: csv::Error },
    #[error(
        "{}: an earlier write failed part way, so this process appends no more rows to it; reopen the session to continue",
        path.display()
    )]
    Broken { path: PathBuf },
    #[error(
        "trial metrics name segment {name:?}, which is not a segment of this session ({known}); the trial row was not written to {}",
        path.display()
    )]
    UnknownSegment {
        name: String,
        known: String,
        path: PathBuf,
    },
    #[error(
        "segment id {name:?} cannot name columns of {}: segment ids are 1-32 ASCII letters, digits and '_', each used once",
        path.display()
    )]
    BadSegmentId { name: String, path: PathBuf },
    #[error(transparent)]
    Locked(#[from] LockError),
    #[error(
        "{}: a symlink (to {}); a session is never made through one, so that nothing lands \
         outside the sessions folder {}: remove the link, or give the folder it points into \
         as the sessions folder",
        path.display(),
        target.display(),
        root.display()
    )]
    OutsideRoot {
        path: PathBuf,
        target: PathBuf,
        root: PathBuf,
    },
}
