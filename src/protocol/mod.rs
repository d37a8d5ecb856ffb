//! Protocol scripts: reading a study script (`protocols/*.toml`) into a
//! validated [`Protocol`], checking scripts for `smg protocol check`, and
//! the pure pieces the engine derives from it: target trajectories
//! ([`Trajectory1d`], [`Task2d::target_2d`]) and the flattened step list
//! ([`Protocol::plan`]).
//!
//! Parsing is two-stage (`raw` → `validate`): the raw serde form rejects
//! unknown keys and wrong types, validation rejects inconsistent studies;
//! both report `FILE:LINE:COLUMN: message`. This module does no IO beyond
//! reading the script, and knows nothing of sessions, the tracker or the UI.
//! The format is documented for authors in `docs/protocol.md`.

mod error;
mod model;
pub mod outline;
mod plan;
pub mod poses;
mod raw;
mod trajectory;
mod validate;

use std::io::Write;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

pub use error::{ErrorKind, Position, ProtocolError};
pub use model::*;
pub use plan::{PlanKind, PlanStep, Prompts, StepRole};
pub use trajectory::Trajectory1d;
pub use validate::DEFAULT_FRAME_RATE_HZ;

/// A validated study script. It cannot hold an inconsistent study: the only
/// way to get one is [`Protocol::from_str`] or [`Protocol::from_file`].
#[derive(Debug, Clone, PartialEq)]
pub struct Protocol {
    name: String,
    sha256_hex: String,
    meta: Meta,
    seed: u64,
    frame_rate_hz: f64,
    consent_text: String,
    intake: Vec<IntakeField>,
    instruments: Vec<Instrument>,
    placements: Vec<Placement>,
    one_dof: OneDof,
    two_dof: Option<TwoDof>,
    steps: Vec<Step>,
    prompts: Prompts,
}

/// The largest protocol script read, in bytes (1 MiB; the paper's is a few
/// kilobytes).
pub const MAX_PROTOCOL_BYTES: u64 = 1 << 20;

impl Protocol {
    /// Reads and validates the script at `path`; errors name the path as
    /// given.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Protocol, ProtocolError> {
        use std::io::Read;
        let path = path.as_ref();
        let io = |source| ProtocolError::Io {
            path: path.to_path_buf(),
            source,
        };
        let too_big = || {
            io(std::io::Error::other(format!(
                "larger than {} bytes, the most a protocol script may be",
                MAX_PROTOCOL_BYTES
            )))
        };
        let file = std::fs::File::open(path).map_err(io)?;
        // Refused before it is read: the size where it is known, and
        // never more than the limit read from a device or pipe.
        if file.metadata().map_err(io)?.len() > MAX_PROTOCOL_BYTES {
            return Err(too_big());
        }
        let mut bytes = Vec::new();
        file.take(MAX_PROTOCOL_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        if bytes.len() as u64 > MAX_PROTOCOL_BYTES {
            return Err(too_big());
        }
        let text = String::from_utf8(bytes).map_err(|e| {
            let good = e.utf8_error().valid_up_to();
            let text = std::str::from_utf8(&e.as_bytes()[..good]).unwrap_or_default();
            ProtocolError::Invalid {
                file: path.display().to_string(),
                position: error::Position::of_offset(text, good),
                kind: ErrorKind::Syntax,
                message: format!("not UTF-8 text: byte 0x{:02x} here", e.as_bytes()[good]),
            }
        })?;
        Protocol::from_str(&text, &path.display().to_string())
    }

    /// Validates script `text`; `name` (usually the file path) is used in
    /// error messages and kept as [`Protocol::name`].
    pub fn from_str(text: &str, name: &str) -> Result<Protocol, ProtocolError> {
        let raw: raw::RawProtocol =
            toml::from_str(text).map_err(|e| error::from_toml(&e, name, text))?;
        let v = validate::validate(raw, text).map_err(|e| e.locate(name, text))?;
        Ok(Protocol {
            name: name.to_string(),
            sha256_hex: hex(&Sha256::digest(text.as_bytes())),
            meta: v.meta,
            seed: v.seed,
            frame_rate_hz: v.frame_rate_hz,
            consent_text: v.consent_text,
            intake: v.intake,
            instruments: v.instruments,
            placements: v.placements,
            one_dof: v.one_dof,
            two_dof: v.two_dof,
            steps: v.steps,
            prompts: v.prompts,
        })
    }

    /// The file name (or name given to `from_str`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Lower-case hex sha256 of the exact source text, for provenance in
    /// `session.json`.
    pub fn sha256_hex(&self) -> &str {
        &self.sha256_hex
    }

    pub fn meta(&self) -> &Meta {
        &self.meta
    }

    /// The script's default trajectory seed (0 when it gives none); a
    /// session may override it, and logs whichever it used.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Frames per second the source must deliver (`[protocol]
    /// frame_rate_hz`; 30, the paper's rate, when the script names none).
    /// `smg source check` calls a slower source degraded.
    pub fn frame_rate_hz(&self) -> f64 {
        self.frame_rate_hz
    }

    pub fn consent_text(&self) -> &str {
        &self.consent_text
    }

    pub fn intake(&self) -> &[IntakeField] {
        &self.intake
    }

    pub fn instruments(&self) -> &[Instrument] {
        &self.instruments
    }

    pub fn instrument(&self, id: &str) -> Option<&Instrument> {
        self.instruments.iter().find(|i| i.id == id)
    }

    /// Placements in the order they are run.
    pub fn placements(&self) -> &[Placement] {
        &self.placements
    }

    pub fn placement(&self, id: &str) -> Option<&Placement> {
        self.placements.iter().find(|p| p.id == id)
    }

    pub fn one_dof(&self) -> &OneDof {
        &self.one_dof
    }

    pub fn two_dof(&self) -> Option<&TwoDof> {
        self.two_dof.as_ref()
    }

    /// The top-level steps in order; [`Protocol::plan`] unrolls them.
    pub fn steps(&self) -> &[Step] {
        &self.steps
    }

    pub fn prompts(&self) -> &Prompts {
        &self.prompts
    }

    /// The 1-D trial trajectory for `seed` (see [`OneDof::trajectory`]).
    pub fn trajectory_1d(&self, seed: u64) -> Trajectory1d {
        self.one_dof.trajectory(seed)
    }

    /// The segment ids of the 1-D trajectory built from `seed`, in order:
    /// a session manifest's `trial_segments` (the `mae_<id>` columns).
    pub fn trial_segment_ids(&self, seed: u64) -> Vec<String> {
        self.trajectory_1d(seed)
            .segments()
            .iter()
            .map(|s| s.id.clone())
            .collect()
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Validates each script, printing `PATH: ok` or its one-line error, and
/// returns whether all were valid. Write errors on `out` are ignored: the
/// return value is the verdict, and a closed pipe must not turn an invalid
/// script into a panic.
pub fn check(paths: &[PathBuf], out: &mut impl Write) -> bool {
    let mut all_ok = true;
    for path in paths {
        match Protocol::from_file(path) {
            Ok(_) => {
                let _ = writeln!(out, "{}: ok", path.display());
            }
            Err(e) => {
                all_ok = false;
                let _ = writeln!(out, "{e}");
            }
        }
    }
    all_ok
}

#[cfg(test)]
mod tests {
    use super::*;

    const QUICK: &str = include_str!("../../protocols/quick.toml");

    /// quick.toml with one exact replacement, so each test states only what
    /// it changes.
    fn quick_with(old: &str, new: &str) -> String {
        assert_eq!(QUICK.matches(old).count(), 1, "{old}");
        QUICK.replace(old, new)
    }

    #[test]
    fn one_calibration_per_motion_when_not_per_trial() {
        let text = quick_with(
            "trials_per_motion = 1\n",
            "trials_per_motion = 2\ncalibrate_each_trial = false\n",
        );
        let p = Protocol::from_str(&text, "t").unwrap();
        let bic: Vec<&str> = p
            .plan()
            .iter()
            .filter(|s| s.placement.as_deref() == Some("BIC"))
            .map(|s| s.kind.name())
            .collect();
        assert_eq!(
            bic,
            [
                "attach",
                "calibrate",
                "practice",
                "trial",
                "trial",
                "survey"
            ]
        );
        let ids: Vec<String> = p.plan().into_iter().map(|s| s.id).collect();
        assert!(ids.contains(&"one_dof.BIC.prescribed.calibrate".to_string()));
        assert!(ids.contains(&"one_dof.BIC.prescribed.trial2.trial".to_string()));
    }

    #[test]
    fn prompt_templates_are_filled_in() {
        let text = quick_with(
            "[[step]]\nid = \"consent\"",
            "[prompts]\ntrial = \"Run {trial}/{trials} on the {location} ({placement}), {length_s} s\"\n\n[[step]]\nid = \"consent\"",
        );
        let p = Protocol::from_str(&text, "t").unwrap();
        let trial = p
            .plan()
            .into_iter()
            .find(|s| s.kind.name() == "trial")
            .unwrap();
        assert_eq!(trial.prompt, "Run 1/1 on the biceps (BIC), 10 s");
    }

    #[test]
    fn recalibration_limit_becomes_attempts_including_the_first() {
        let p = Protocol::from_str(QUICK, "t").unwrap();
        let cal = p
            .plan()
            .into_iter()
            .find(|s| s.kind.name() == "calibrate")
            .unwrap();
        assert_eq!(
            cal.kind,
            PlanKind::Calibrate {
                poses: POSES_1D,
                max_attempts: Limit::AtMost(2)
            }
        );
        assert!(Limit::AtMost(3).allows(3) && !Limit::AtMost(3).allows(4));
        assert!(Limit::Unbounded.allows(u32::MAX));
    }

    #[test]
    fn a_survey_step_with_a_custom_prompt_uses_it() {
        let text = quick_with(
            "instruments = [\"sam\"]\n",
            "instruments = [\"sam\"]\nprompt = \"Baseline SAM, please.\"\n",
        );
        let p = Protocol::from_str(&text, "t").unwrap();
        let s = p
            .plan()
            .into_iter()
            .find(|s| s.id == "intake_sam.sam")
            .unwrap();
        assert_eq!(s.prompt, "Baseline SAM, please.");
    }

    #[test]
    fn a_two_dof_table_without_its_step_is_refused() {
        let text = quick_with("[[step]]\nid = \"two_dof\"\nkind = \"two_dof\"\n", "");
        let e = Protocol::from_str(&text, "t.toml").unwrap_err().to_string();
        assert!(e.contains("no step of kind two_dof"), "{e}");
        assert!(e.starts_with("t.toml:"), "{e}");
    }

    #[test]
    fn a_sine_after_a_rapid_segment_is_refused() {
        // Swap the rapid segment ahead of the fast sine.
        let text = quick_with(
            "id = \"fast_sine\"\nkind = \"sine\"",
            "id = \"fast_sine\"\nkind = \"rapid\"\nmin = 0.1\nmax = 0.9\ndwell_min_s = 0.3\ndwell_max_s = 0.6\nmove_s = 0.1",
        );
        let text = text.replace("center = 0.5\namplitude = 0.3\nperiod_s = 0.5\n", "");
        let text = text.replace(
            "id = \"rapid\"\nkind = \"rapid\"\nstart_s = 7\nend_s = 10\nmin = 0.1\nmax = 0.9\ndwell_min_s = 0.3\ndwell_max_s = 0.6\nmove_s = 0.1\nmin_jump = 0.2",
            "id = \"last\"\nkind = \"sine\"\nstart_s = 7\nend_s = 10\ncenter = 0.5\namplitude = 0.3\nperiod_s = 1",
        );
        let e = Protocol::from_str(&text, "t").unwrap_err().to_string();
        assert!(e.contains("cannot follow the rapid segment"), "{e}");
    }
}
