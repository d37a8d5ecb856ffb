//! `smg suitability SOURCE [--roi x,y,w,h] [--frames N]`: the placement
//! suitability readout (`tracking::suitability`) of a recording, the whole
//! clip's motion taken as the participant's trial movements. Prints the
//! figures, the readout's cost per frame, and last one line
//! `verdict=good|marginal|poor reason="..."`. Exit 0 whatever the verdict;
//! a source that cannot be read is an error.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Args;

use crate::frames::{self, parse_size, FaultKind, FrameSource, Roi, SourceEvent, SourceUri};
use crate::tracking::suitability::{no_features, Probe, SuitabilityParams};
use crate::tracking::TrackingParams;

#[derive(Debug, Args)]
pub struct SuitabilityArgs {
    /// Source URI: synthetic[:k=v,...], video:PATH, capture:N, igtl://HOST[:PORT].
    #[arg(value_parser = parse_uri)]
    pub source: SourceUri,
    /// Region of interest in source pixels, cropped before resizing.
    #[arg(long, value_name = "X,Y,W,H", value_parser = Roi::parse)]
    pub roi: Option<Roi>,
    /// Read at most this many frames (the first is the reference).
    #[arg(long, value_name = "N")]
    pub frames: Option<u64>,
    /// Working image size.
    #[arg(long, value_name = "WxH", default_value = "512x512", value_parser = parse_size)]
    pub size: (i32, i32),
    /// Motions the participant makes: 1, or 2 (the readout then says how
    /// well they are told apart). Default: the phantom's own, else 1.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub dof: Option<u8>,
}

fn parse_uri(s: &str) -> Result<SourceUri, String> {
    SourceUri::parse(s).map_err(|e| e.why)
}

pub fn run(a: SuitabilityArgs) -> anyhow::Result<ExitCode> {
    let dof = a.dof.unwrap_or(match &a.source {
        SourceUri::Synthetic(p) => p.dof,
        _ => 1,
    });
    let params = TrackingParams::default();
    let sp = SuitabilityParams::default();
    let mut source = frames::open_working(&a.source, a.roi, a.size.0, a.size.1)
        .with_context(|| format!("{}: cannot open", a.source))?;
    let limit = a.frames.unwrap_or(u64::MAX);
    let (mut read, mut bad) = (0u64, 0u64);
    let mut probe: Option<Probe> = None;
    let mut no_points: Option<String> = None;
    let mut busy = Duration::ZERO;
    while read < limit {
        let frame = match source.next_event() {
            SourceEvent::Frame(f) => f,
            SourceEvent::End => break,
            SourceEvent::Fault(f) if f.kind == FaultKind::BadFrame => {
                eprintln!("smg: skipped a frame: {}", f.message);
                bad += 1;
                continue;
            }
            SourceEvent::Fault(f) => anyhow::bail!("{}: {}", a.source, f.message),
        };
        read += 1;
        let t0 = Instant::now();
        match &mut probe {
            Some(p) => p
                .frame(&frame.image)
                .with_context(|| format!("tracking frame {}", frame.index))?,
            None if no_points.is_none() => {
                match Probe::start(&frame.image, &params, dof, usize::MAX) {
                    Ok(p) => probe = Some(p),
                    Err(e) => no_points = Some(e.to_string()),
                }
            }
            None => {}
        }
        busy += t0.elapsed();
    }
    if read == 0 {
        anyhow::bail!("{}: no frames", a.source);
    }
    let t0 = Instant::now();
    let readout = match &probe {
        Some(p) => p.readout(&sp),
        None => no_features(read.saturating_sub(1) as usize),
    };
    let assess_ms = t0.elapsed().as_secs_f64() * 1e3;
    if let Some(why) = &no_points {
        eprintln!("smg: no points selected on the first frame: {why}");
    }
    println!("source={} dof={dof} bad_frames={bad}", a.source);
    println!("{}", readout.figures_line());
    println!(
        "cost: track_ms_per_frame={:.3} assess_ms={:.3}",
        busy.as_secs_f64() * 1e3 / read as f64,
        assess_ms
    );
    println!("{}", readout.verdict_line());
    Ok(ExitCode::SUCCESS)
}
