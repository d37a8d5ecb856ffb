//! Names in a session folder: which trial a per-frame file belongs to
//! (`sub-<p>_ses-<NN>_place-<x>_motion-<y>[_task-<t>]_run-<NN>_frames.csv`),
//! built and parsed in one place, and the next free number of a
//! numbered entry (`ses-NN`, `run-NN`).

use super::*;

pub(super) const FRAMES_SUFFIX: &str = "_frames.csv";
/// Which trial: placement, motion and, for tasks other than the 1-D
/// trajectory, a task label. Together with the run number it names the
/// per-frame file.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct TrialKey {
    pub placement: Label,
    pub motion: Label,
    pub task: Option<Label>,
}

impl TrialKey {
    pub fn new(placement: &str, motion: &str) -> Result<TrialKey, LabelError> {
        Ok(TrialKey {
            placement: Label::new(placement)?,
            motion: Label::new(motion)?,
            task: None,
        })
    }

    pub fn with_task(self, task: &str) -> Result<TrialKey, LabelError> {
        Ok(TrialKey {
            task: Some(Label::new(task)?),
            ..self
        })
    }
}

/// The name of a trial's per-frame file:
/// `sub-<p>_ses-<NN>_place-<pl>_motion-<m>[_task-<t>]_run-<RR>_frames.csv`.
pub fn frames_file_name(participant: &Label, session: u32, key: &TrialKey, run: u32) -> String {
    let task = key
        .task
        .as_ref()
        .map_or_else(String::new, |t| format!("_task-{t}"));
    format!(
        "sub-{participant}_ses-{session:02}_place-{}_motion-{}{task}_run-{run:02}{FRAMES_SUFFIX}",
        key.placement, key.motion
    )
}

/// A per-frame file name taken apart.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FramesFileName {
    pub participant: Label,
    pub session: u32,
    pub key: TrialKey,
    pub run: u32,
}

/// Parse a name made by [`frames_file_name`]; `None` for any other name.
pub fn parse_frames_file_name(name: &str) -> Option<FramesFileName> {
    let stem = name.strip_suffix(FRAMES_SUFFIX)?;
    let mut parts = stem.split('_').map(|p| p.split_once('-'));
    let mut next = |key: &str| match parts.next() {
        Some(Some((k, v))) if k == key => Some(v),
        _ => None,
    };
    let participant = Label::new(next("sub")?).ok()?;
    let session = number(next("ses")?)?;
    let placement = Label::new(next("place")?).ok()?;
    let motion = Label::new(next("motion")?).ok()?;
    let rest: Vec<_> = parts.collect();
    let (task, run) = match rest.as_slice() {
        [Some(("run", r))] => (None, r),
        [Some(("task", t)), Some(("run", r))] => (Some(Label::new(t).ok()?), r),
        _ => return None,
    };
    Some(FramesFileName {
        participant,
        session,
        key: TrialKey {
            placement,
            motion,
            task,
        },
        run: number(run)?,
    })
}

pub(super) fn number(s: &str) -> Option<u32> {
    (!s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()))
        .then(|| s.parse().ok())
        .flatten()
}

/// Highest `N` among entries `<prefix>N` of `dir` (0 when none).
pub(super) fn highest_numbered(dir: &Path, prefix: &str) -> Result<u32, StoreError> {
    let mut max = 0;
    for entry in fs::read_dir(dir).map_err(io_error("list folder", dir))? {
        let entry = entry.map_err(io_error("list folder", dir))?;
        if let Some(n) = entry
            .file_name()
            .to_str()
            .and_then(|n| n.strip_prefix(prefix))
            .and_then(number)
        {
            max = max.max(n);
        }
    }
    Ok(max)
}
