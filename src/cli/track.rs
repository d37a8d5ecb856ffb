//! `smg track SOURCE --neutral F --up F (--down F | --right F) [--roi ...]
//! [--out FILE.csv]`: offline tracking as the README specifies. Rows
//! `frame,t_s,cursor_y[,cursor_x],points_ok` go to the file (never an
//! existing one) or to stdout; the last line of stdout is always
//! `frames=N seconds=S fps=F`, tracking time with decoding excluded.
//! An `igtl://` source runs until the sender closes the connection, stalls,
//! or `--frames N` have arrived; stderr says which, with the message counts.

use std::fs::OpenOptions;
use std::io::{self, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;

use crate::frames::igtl::{IgtlConfig, IgtlSource, IgtlStatus};
use crate::frames::{self, parse_size, FrameSource, Preprocess, Roi, SourceUri, WorkingSource};
use crate::session::number;
use crate::tracking::offline::{track_source, CalibrationFrames, Row, SecondPose, TrackOutput};
use crate::tracking::{TrackerConfig, TrackingParams};

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("second").required(true).args(["down", "right"])))]
pub struct TrackArgs {
    /// Source URI: synthetic[:k=v,...], video:PATH, capture:N, igtl://HOST[:PORT].
    #[arg(value_parser = parse_uri)]
    pub source: SourceUri,
    /// Frame index (from 0) of the neutral pose.
    #[arg(long, value_name = "F")]
    pub neutral: u64,
    /// Frame index of the up pose.
    #[arg(long, value_name = "F")]
    pub up: u64,
    /// Frame index of the down pose (1-DOF).
    #[arg(long, value_name = "F")]
    pub down: Option<u64>,
    /// Frame index of the right pose (2-DOF).
    #[arg(long, value_name = "F")]
    pub right: Option<u64>,
    /// Region of interest in source pixels, cropped before resizing.
    #[arg(long, value_name = "X,Y,W,H", value_parser = Roi::parse)]
    pub roi: Option<Roi>,
    /// Working image size.
    #[arg(long, value_name = "WxH", default_value = "512x512", value_parser = parse_size)]
    pub size: (i32, i32),
    /// Write the rows to this CSV file (refused if it exists) instead of stdout.
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
    /// Tracker configuration: `anchored` (default, no drift) or `paper`
    /// (the seed paper's pipeline, unchanged).
    #[arg(long, value_enum, default_value_t = TrackerConfig::default())]
    pub tracker: TrackerConfig,
    /// Stop after this many frames.
    #[arg(long, value_name = "N")]
    pub frames: Option<u64>,
}

fn parse_uri(s: &str) -> Result<SourceUri, String> {
    SourceUri::parse(s).map_err(|e| e.why)
}

pub fn run(a: TrackArgs) -> anyhow::Result<ExitCode> {
    // The batch's own threads take the cores (set while this is the only
    // thread).
    crate::tracking::pipeline::batch_owns_the_cores()?;
    let second = match (a.down, a.right) {
        (Some(d), None) => SecondPose::Down(d),
        (None, Some(r)) => SecondPose::Right(r),
        _ => anyhow::bail!("give exactly one of --down (1-DOF) or --right (2-DOF)"),
    };
    let cal = CalibrationFrames {
        neutral: a.neutral,
        up: a.up,
        second,
    };
    // Open the output first: a name that exists is refused before any work.
    let mut out: Box<dyn Write> = match &a.out {
        Some(path) => Box::new(io::BufWriter::new(
            OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(path)
                .with_context(|| {
                    if path.exists() {
                        format!(
                            "{}: exists; smg never overwrites data, choose another name",
                            path.display()
                        )
                    } else {
                        format!("{}: cannot create", path.display())
                    }
                })?,
        )),
        None => Box::new(io::BufWriter::new(io::stdout().lock())),
    };
    let params = TrackingParams::for_config(a.tracker);
    // A live OpenIGTLink stream ends when the sender stops: a lost
    // connection ends the rows (kept) instead of failing the command.
    let (inner, igtl): (Box<dyn FrameSource>, _) = match &a.source {
        SourceUri::Igtl { host, port } => {
            let cfg = IgtlConfig {
                end_on_loss: true,
                ..IgtlConfig::default()
            };
            let s = IgtlSource::connect(host, *port, cfg)?;
            let status = s.status_handle();
            (Box::new(s), Some(status))
        }
        other => (frames::open(other)?, None),
    };
    let mut source = WorkingSource::new(inner, Preprocess::new(a.roi, a.size.0, a.size.1));
    let result = track_source(&mut source, cal, &params, a.frames);
    if let Some(status) = &igtl {
        let frames = result.as_ref().map_or(0, |o| o.frames() as u64);
        report_igtl_end(&a.source, status, a.frames.filter(|n| *n == frames));
    }
    let output = match result {
        Ok(o) => o,
        Err(e) => {
            drop(out);
            if let Some(path) = &a.out {
                // Nothing was written to the file we just created: leave no
                // empty file behind to be mistaken for data.
                let _ = std::fs::remove_file(path);
            }
            // Name the source: "no frames" alone does not say which file.
            if matches!(e, crate::tracking::offline::TrackError::Empty) {
                anyhow::bail!(
                    "{}: the source delivered no frames (a file OpenCV cannot decode, e.g. cut                      short?)",
                    a.source
                );
            }
            return Err(e.into());
        }
    };
    write_rows(&mut out, &output).context("writing rows")?;
    out.flush().context("writing rows")?;
    drop(out);
    for (i, why) in &output.bad_frames {
        eprintln!("smg: skipped frame {i}: {why}");
    }
    eprintln!(
        "smg: {} points selected ({} corners, {} away from the border), {} calibrated, mean up-neutral distance {:.2} px",
        output.selection.points.len(),
        output.selection.corners_found,
        output.selection.corners_inside,
        output.calibrated_points,
        output.mean_span_px
    );
    println!(
        "frames={} seconds={:.4} fps={:.1}",
        output.frames(),
        output.tracking_time.as_secs_f64(),
        output.fps()
    );
    Ok(ExitCode::SUCCESS)
}

/// Says on stderr how an OpenIGTLink stream ended and what it carried.
fn report_igtl_end(
    uri: &SourceUri,
    status: &std::sync::Mutex<IgtlStatus>,
    stopped_at: Option<u64>,
) {
    let s = status.lock().map(|s| s.clone()).unwrap_or_default();
    let how = match (stopped_at, &s.ended) {
        (Some(n), _) => format!("stopped after --frames {n}"),
        (None, Some(why)) => why.clone(),
        (None, None) => "stopped".to_string(),
    };
    eprintln!("smg: {uri}: {how}; {}", s.stats);
}

/// Writes the CSV: header, then one row per frame; empty cursor cells where
/// no point was usable.
pub fn write_rows(out: &mut dyn Write, o: &TrackOutput) -> csv::Result<()> {
    let mut w = csv::Writer::from_writer(out);
    if o.dof == 2 {
        w.write_record(["frame", "t_s", "cursor_y", "cursor_x", "points_ok"])?;
    } else {
        w.write_record(["frame", "t_s", "cursor_y", "points_ok"])?;
    }
    let f = |v: Option<f64>| v.map(number::format).unwrap_or_default();
    for Row {
        frame,
        t_s,
        cursor_y,
        cursor_x,
        points_ok,
    } in &o.rows
    {
        let mut rec = vec![frame.to_string(), number::format(*t_s), f(*cursor_y)];
        if o.dof == 2 {
            rec.push(f(*cursor_x));
        }
        rec.push(points_ok.to_string());
        w.write_record(&rec)?;
    }
    w.flush()?;
    Ok(())
}
