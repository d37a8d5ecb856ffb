//! The file mechanics under the store: append-only CSV files whose every row
//! reaches the OS as it is written, reading such files back when the last
//! record may have been cut by a crash, and atomic whole-file replacement.
//!
//! Responsible for bytes, fsync and positions in files (line numbers for
//! error messages). Not responsible for which files a session has or what
//! their rows mean ([`super::store`], [`super::records`]). Unix semantics
//! are assumed: rename over an existing file is atomic, and fsync on a
//! directory makes its entries durable.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::store::StoreError;

pub(crate) fn io_error(op: &'static str, path: &Path) -> impl FnOnce(io::Error) -> StoreError {
    let path = path.to_path_buf();
    move |source| StoreError::Io { op, path, source }
}

/// Make a directory's entries (new files, renames) durable.
pub(crate) fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io_error("fsync directory", dir))
}

/// Replace `path` with `bytes` so that a reader, or the file after a crash,
/// holds either the old content or the new, never a mix: write a temporary
/// file beside it, fsync it, rename it over `path`, fsync the directory.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
    // A scratch file, never data: a leftover from a crash is simply reused.
    let tmp = dir.join(format!(".{name}.tmp"));
    let mut f = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(&tmp)
        .map_err(io_error("create temporary file", &tmp))?;
    f.write_all(bytes).map_err(io_error("write", &tmp))?;
    f.sync_all().map_err(io_error("fsync", &tmp))?;
    drop(f);
    fs::rename(&tmp, path).map_err(io_error("rename temporary file over", path))?;
    sync_dir(dir)
}

/// An append-only CSV file. Each row is encoded in memory and handed to the
/// OS with one `write` call, so a crash of this process loses at most the
/// row being written; [`Appender::sync`] makes the rows durable against
/// power loss too.
pub(crate) struct Appender {
    path: PathBuf,
    file: File,
    /// Set when a write failed part way and the partial row could not be
    /// cut off again: the file may end in a partial row, and appending more
    /// would glue rows together. Reopening the session (which handles a cut
    /// last row) is the way on.
    broken: bool,
    /// The file's length after the last whole row: a failed write (a full
    /// disk) is cut back to it, so the file stays whole rows.
    len: u64,
}

/// A CSV encoder for one row.
fn encoder() -> csv::Writer<Vec<u8>> {
    csv::WriterBuilder::new()
        .has_headers(false)
        .buffer_capacity(1024)
        .from_writer(Vec::new())
}

impl Appender {
    /// Create `path`, which must not exist, and write its header durably.
    pub(crate) fn create(path: &Path, header: &[impl AsRef<str>]) -> Result<Appender, StoreError> {
        let file = OpenOptions::new()
            .append(true)
            .create_new(true)
            .open(path)
            .map_err(io_error("create", path))?;
        let mut a = Appender {
            path: path.to_path_buf(),
            file,
            broken: false,
            len: 0,
        };
        a.record(header.iter().map(|h| h.as_ref()))?;
        a.sync()?;
        Ok(a)
    }

    /// Open an existing file for appending. The caller has checked its
    /// header and that it ends at a row boundary.
    pub(crate) fn open(path: &Path) -> Result<Appender, StoreError> {
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io_error("open for appending", path))?;
        let len = file.metadata().map_err(io_error("stat", path))?.len();
        Ok(Appender {
            path: path.to_path_buf(),
            file,
            broken: false,
            len,
        })
    }

    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// Append one serde row.
    pub(crate) fn serialize<T: Serialize>(&mut self, row: &T) -> Result<(), StoreError> {
        let mut w = encoder();
        let r = w.serialize(row);
        self.commit(w, r)
    }

    /// Append one row of cells.
    pub(crate) fn record<I, C>(&mut self, cells: I) -> Result<(), StoreError>
    where
        I: IntoIterator<Item = C>,
        C: AsRef<[u8]>,
    {
        let mut w = encoder();
        let r = w.write_record(cells);
        self.commit(w, r)
    }

    fn commit(
        &mut self,
        w: csv::Writer<Vec<u8>>,
        encoded: csv::Result<()>,
    ) -> Result<(), StoreError> {
        let encode_error = |source| StoreError::Encode {
            path: self.path.clone(),
            source,
        };
        encoded.map_err(encode_error)?;
        let bytes = w
            .into_inner()
            .map_err(|e| encode_error(csv::Error::from(e.into_error())))?;
        if self.broken {
            return Err(StoreError::Broken {
                path: self.path.clone(),
            });
        }
        if let Err(e) = self.file.write_all(&bytes) {
            // A part of the row may be on disk (a disk that filled mid
            // row): cut it off, which needs no space, so the file stays
            // whole rows and later rows may follow once there is room.
            self.broken = self.file.set_len(self.len).is_err();
            return Err(io_error("append a row to", &self.path)(e));
        }
        self.len += bytes.len() as u64;
        Ok(())
    }

    /// Terminate a cut last row found on reopening, so that what is appended
    /// next starts on a line of its own. The cut row itself is kept.
    pub(crate) fn terminate_fragment(&mut self) -> Result<(), StoreError> {
        self.file
            .write_all(b"\n")
            .map_err(io_error("terminate a cut last row of", &self.path))?;
        self.len += 1;
        Ok(())
    }

    /// fsync the file.
    pub(crate) fn sync(&self) -> Result<(), StoreError> {
        self.file.sync_all().map_err(io_error("fsync", &self.path))
    }
}

/// A part of a file that is not a complete record: the cut last row a crash
/// left behind.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Fragment {
    pub offset: u64,
    pub len: u64,
    /// 1-based line the fragment starts on.
    pub line: u64,
}

/// A CSV file read back.
#[derive(Debug)]
pub(crate) struct ReadBack {
    /// Complete records after the header, with the 1-based line each starts
    /// on; each has as many cells as the header.
    pub records: Vec<(u64, csv::StringRecord)>,
    /// A cut last record, reported and left out of `records`.
    pub fragment: Option<Fragment>,
    /// False when the file holds no complete header line (it was cut while
    /// the header was written); `records` is then empty.
    pub header_present: bool,
    pub len: u64,
}

/// Split CSV bytes (as written by the csv crate: `"` quotes, `""` escapes,
/// `\n` terminators) into complete records, each with its terminator, plus
/// what follows the last terminator. Quote-aware, so a newline inside a
/// quoted note does not end a record.
fn split_records(bytes: &[u8], base: usize) -> (Vec<Range<usize>>, Option<Range<usize>>) {
    let mut out = Vec::new();
    let (mut start, mut quoted) = (0, false);
    for (i, &b) in bytes.iter().enumerate() {
        match b {
            b'"' => quoted = !quoted,
            b'\n' if !quoted => {
                out.push(base + start..base + i + 1);
                start = i + 1;
            }
            _ => {}
        }
    }
    let rest = (start < bytes.len()).then(|| base + start..base + bytes.len());
    (out, rest)
}

/// 1-based line of each byte offset.
struct Lines(Vec<usize>);

impl Lines {
    fn new(bytes: &[u8]) -> Lines {
        Lines(
            bytes
                .iter()
                .enumerate()
                .filter_map(|(i, &b)| (b == b'\n').then_some(i))
                .collect(),
        )
    }

    fn of(&self, offset: usize) -> u64 {
        self.0.partition_point(|&nl| nl < offset) as u64 + 1
    }
}

fn parse_record(path: &Path, line: u64, bytes: &[u8]) -> Result<csv::StringRecord, StoreError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(bytes);
    let mut rec = csv::StringRecord::new();
    match rdr.read_record(&mut rec) {
        Ok(true) => Ok(rec),
        Ok(false) => Err(StoreError::BadRow {
            path: path.to_path_buf(),
            line,
            message: "empty line".into(),
        }),
        Err(e) => Err(StoreError::BadRow {
            path: path.to_path_buf(),
            line,
            message: e.to_string(),
        }),
    }
}

/// The records of `rows` (one record each, as [`split_records`] found
/// them) parsed by one CSV reader, when the rows are contiguous (no damaged
/// range between them) and the reader finds exactly those records; `None`
/// otherwise, and the caller parses row by row with [`parse_record`], whose
/// errors name the row. The same records as [`parse_record`] row by row,
/// without building a reader (its parser tables) per row, which was most
/// of `smg check`'s time on a paper-protocol dataset (profiled with perf).
fn parse_contiguous(bytes: &[u8], rows: &[Range<usize>]) -> Option<Vec<csv::StringRecord>> {
    let (first, last) = (rows.first()?, rows.last()?);
    if rows.windows(2).any(|w| w[0].end != w[1].start) {
        return None;
    }
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(&bytes[first.start..last.end]);
    let mut out = Vec::with_capacity(rows.len());
    for r in rows {
        let mut rec = csv::StringRecord::new();
        match rdr.read_record(&mut rec) {
            Ok(true) if rec.position()?.byte() as usize + first.start == r.start => out.push(rec),
            _ => return None,
        }
    }
    // Nothing left over: each row held exactly one record.
    let mut rest = csv::StringRecord::new();
    matches!(rdr.read_record(&mut rest), Ok(false)).then_some(out)
}

/// Read the CSV file at `path`, whose header must be `header`. `skip` are
/// byte ranges known to be damaged (cut rows from earlier crashes, each with
/// the newline added after it): they are left out before parsing, so an
/// unclosed quote in one cannot swallow the rows after it. A cut last record
/// is reported in [`ReadBack::fragment`], never an error.
pub(crate) fn read_csv(
    path: &Path,
    header: &[impl AsRef<str>],
    skip: &[Range<u64>],
) -> Result<ReadBack, StoreError> {
    read_csv_collecting(path, header, skip, None)
}

/// [`read_csv`] for a reader that must not stop at a bad row: a row that
/// does not parse or has the wrong number of cells goes into `bad` as
/// (1-based line, what is wrong) and is left out; reading goes on. The file
/// as a whole (missing, header wrong, damaged ranges that do not fit) is
/// still an error.
pub(crate) fn read_csv_lenient(
    path: &Path,
    header: &[impl AsRef<str>],
    skip: &[Range<u64>],
    bad: &mut Vec<(u64, String)>,
) -> Result<ReadBack, StoreError> {
    read_csv_collecting(path, header, skip, Some(bad))
}

fn read_csv_collecting(
    path: &Path,
    header: &[impl AsRef<str>],
    skip: &[Range<u64>],
    mut bad: Option<&mut Vec<(u64, String)>>,
) -> Result<ReadBack, StoreError> {
    let bytes = fs::read(path).map_err(io_error("read", path))?;
    let lines = Lines::new(&bytes);
    let mut skip: Vec<Range<usize>> = skip
        .iter()
        .map(|r| r.start as usize..(r.end as usize).min(bytes.len()))
        .collect();
    skip.sort_by_key(|r| r.start);

    let mut ranges = Vec::new();
    let mut fragment = None;
    let mut pos = 0;
    let mut pieces: Vec<Range<usize>> = Vec::new();
    for r in &skip {
        if r.start > bytes.len() || r.start < pos {
            return Err(StoreError::BadManifest {
                path: path.to_path_buf(),
                message: format!(
                    "damaged range at byte {} does not fit the file ({} bytes)",
                    r.start,
                    bytes.len()
                ),
            });
        }
        pieces.push(pos..r.start);
        pos = r.end;
    }
    pieces.push(pos..bytes.len());
    let last = pieces.len() - 1;
    for (k, piece) in pieces.into_iter().enumerate() {
        let (recs, rest) = split_records(&bytes[piece.clone()], piece.start);
        ranges.extend(recs);
        if let Some(rest) = rest {
            if k != last {
                return Err(StoreError::BadRow {
                    path: path.to_path_buf(),
                    line: lines.of(rest.start),
                    message: "a partial row before a known damaged range".into(),
                });
            }
            fragment = Some(Fragment {
                offset: rest.start as u64,
                len: rest.len() as u64,
                line: lines.of(rest.start),
            });
        }
    }

    let expected: Vec<&str> = header.iter().map(|h| h.as_ref()).collect();
    let mut it = ranges.into_iter();
    let Some(first) = it.next() else {
        // No complete line: the file was cut while its header was written.
        let cut = fragment.as_ref().map_or(&[][..], |f| {
            &bytes[f.offset as usize..(f.offset + f.len) as usize]
        });
        let full = format!("{}\n", expected.join(","));
        if !full.as_bytes().starts_with(cut) {
            return Err(StoreError::HeaderMismatch {
                path: path.to_path_buf(),
                found: String::from_utf8_lossy(cut).into_owned(),
                expected: expected.join(","),
            });
        }
        return Ok(ReadBack {
            records: Vec::new(),
            fragment,
            header_present: false,
            len: bytes.len() as u64,
        });
    };
    let found = parse_record(path, lines.of(first.start), &bytes[first.clone()])?;
    if found.iter().ne(expected.iter().copied()) {
        return Err(StoreError::HeaderMismatch {
            path: path.to_path_buf(),
            found: found.iter().collect::<Vec<_>>().join(","),
            expected: expected.join(","),
        });
    }
    let rows: Vec<Range<usize>> = it.collect();
    let mut fast = parse_contiguous(&bytes, &rows).map(Vec::into_iter);
    let mut records = Vec::new();
    for r in rows {
        let line = lines.of(r.start);
        let parsed = match fast.as_mut().and_then(Iterator::next) {
            Some(rec) => Ok(rec),
            None => parse_record(path, line, &bytes[r]),
        };
        let rec = parsed.and_then(|rec| {
            if rec.len() == expected.len() {
                Ok(rec)
            } else {
                Err(StoreError::BadRow {
                    path: path.to_path_buf(),
                    line,
                    message: format!(
                        "{} cells, but the header has {} columns",
                        rec.len(),
                        expected.len()
                    ),
                })
            }
        });
        match (rec, bad.as_deref_mut()) {
            (Ok(rec), _) => records.push((line, rec)),
            (Err(StoreError::BadRow { message, .. }), Some(bad)) => bad.push((line, message)),
            (Err(e), _) => return Err(e),
        }
    }
    Ok(ReadBack {
        records,
        fragment,
        header_present: true,
        len: bytes.len() as u64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_respects_quotes_and_reports_the_rest() {
        let b = b"a,b\n1,\"x\ny\"\n2,\"cut\nhere";
        let (recs, rest) = split_records(b, 0);
        assert_eq!(recs, vec![0..4, 4..12]);
        assert_eq!(rest, Some(12..b.len()));
        let (recs, rest) = split_records(b"a\n", 10);
        assert_eq!(recs, vec![10..12]);
        assert_eq!(rest, None);
    }

    #[test]
    fn one_reader_parses_what_a_reader_per_row_parses() {
        let b = b"a,b\n1,\"x\ny\"\n\"q\"\"\",\n2,3,4\n";
        let (recs, _) = split_records(b, 0);
        let fast = parse_contiguous(b, &recs).expect("contiguous rows");
        let slow: Vec<_> = recs
            .iter()
            .map(|r| parse_record(Path::new("t.csv"), 1, &b[r.clone()]).unwrap())
            .collect();
        assert_eq!(fast, slow);
        assert_eq!(fast[1].get(1), Some("x\ny"));
        assert_eq!(fast[2].get(0), Some("q\""));
        // Rows with a gap (a damaged range left out), an empty line (which
        // a reader skips) or bad UTF-8: row by row, for its error.
        assert!(parse_contiguous(b, &[recs[0].clone(), recs[2].clone()]).is_none());
        let e = b"a\n\nb\n";
        let (recs, _) = split_records(e, 0);
        assert!(parse_contiguous(e, &recs).is_none());
        let u = b"a\n\xff\n";
        let (recs, _) = split_records(u, 0);
        assert!(parse_contiguous(u, &recs).is_none());
    }

    #[test]
    fn line_numbers_count_from_one() {
        let l = Lines::new(b"a\nb\nc");
        assert_eq!(l.of(0), 1);
        assert_eq!(l.of(2), 2);
        assert_eq!(l.of(4), 3);
    }
}
