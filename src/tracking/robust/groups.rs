//! The anchored tracker's batch mode with its points in groups, one per
//! core (`AnchoredTracker::track_batch`, what `pipeline::track_frames` runs
//! for `smg track` and replays): the same numbers as tracking frame by
//! frame, bit for bit (`tests/anchored_groups.rs`).
//!
//! Each of a frame's solves (the chained step, the anchored solve from the
//! reference, the backward check, the re-finding) is made point by point:
//! LK's arithmetic for one point does not depend on the others. What
//! couples the points is decided between the solves, on all of them: which
//! points are re-found and from where (their neighbours' motion), whether
//! too few passed (the frame-to-frame fallback), and where a rejected
//! point starts on the next frame. So a frame is worked in phases: every
//! group makes its chained, anchored and backward solves on its own
//! thread (with the fallback probe, `probe`, only the probed points'
//! anchored solves, and the others' once the calling thread has seen that
//! the frame could pass); the calling thread gathers them and decides the
//! re-finding;
//! the groups with points to re-find solve those; the calling thread
//! decides the fallback (asking the groups for their chained solves if
//! the `"predict"` guess skipped them) and the positions. One more thread
//! builds each frame's pyramid for all of them. A group's work that its
//! thread has not taken up by the time the calling thread is done with
//! its own, the calling thread does (`Slot`): on a loaded machine a phase
//! never waits for a thread to be scheduled. Each group keeps its own
//! derivatives of the frames it solves from, around its own points (the
//! same values wherever they are computed); the reference frame's, whole,
//! are shared.
//!
//! Only the single-reference tracker on `lkflow` (the default) has this
//! mode; with further references (`multi_reference`), keyframes
//! (`keyframes`), frame-to-frame only (`anchor` off) or OpenCV's solver,
//! `track_frames` tracks frame by frame on a pyramid thread and a tracking
//! thread, as before.

use std::ops::Range;
use std::sync::mpsc::{channel, sync_channel};
use std::sync::Mutex;

use opencv::core::{Mat, Point2f, Size, TermCriteria, Vector};

use super::super::lk::build_pyramid_for;
use super::super::params::LkParams;
use super::{
    fb_checked, forward_passed, inside_image, lkflow, neighbour_guess, pf, probe, pt,
    solve_derived, solve_levels_of, AnchoredTracker, ChainedGuess, Frame, FrameStats, RobustParams,
    Solver, Work,
};
use crate::tracking::lk::BatchFrame;
use crate::tracking::mapping::Point;

/// One frame of a batch: positions and status, the anchored tracker's
/// figures, and the points re-found since the start.
pub type AnchoredBatchFrame = (BatchFrame, FrameStats, u64);

/// What a group thread is asked to do.
enum Cmd {
    /// A new frame: its pyramid (shared), the group's points' last
    /// positions and, with the `"predict"` guess, their guesses; with the
    /// fallback probe's stride, only the probed points are solved from
    /// the reference (the others are left `None`).
    Step {
        pyr: Vector<Mat>,
        positions: Vec<Point>,
        predicted: Option<Vec<Point2f>>,
        probe: Option<usize>,
    },
    /// Re-find these of the group's points (indices into the group) from
    /// these guesses.
    Refind {
        idx: Vec<usize>,
        guess: Vec<Point2f>,
    },
    /// The chained solves of this frame (a fallback frame under `"predict"`).
    Chained,
}

/// A group's answer: the chained solve's per-point positions where made,
/// and the anchored ones (those passing the check).
type Reply = opencv::Result<Answer>;
type Answer = (Option<Vec<Option<Point>>>, Vec<Option<Point>>);

/// What every group reads and nobody changes during a batch.
struct Shared<'a> {
    lk: &'a LkParams,
    rp: &'a RobustParams,
    criteria: TermCriteria,
    win: Size,
    size: Size,
    reference: &'a Frame,
    ref_pts: &'a [Point2f],
}

impl Shared<'_> {
    fn cfg(&self) -> (&LkParams, TermCriteria, Size) {
        (self.lk, self.criteria, self.win)
    }

    /// As `AnchoredTracker::inside`.
    fn inside(&self, q: Point2f) -> bool {
        inside_image(self.size, q)
    }
}

/// One group of points and its own copies of the frames it solves from.
struct Group {
    range: Range<usize>,
    /// The previous frame (`None`: the reference is the previous).
    prev: Option<Frame>,
    cur: Option<Frame>,
    /// The positions the current frame started from.
    positions: Vec<Point>,
    work: Work,
    /// A retired frame's derivative buffers.
    spare: Option<Vec<Mat>>,
}

impl Group {
    fn run(&mut self, sh: &Shared, cmd: Cmd) -> Reply {
        match cmd {
            Cmd::Step {
                pyr,
                positions,
                predicted,
                probe,
            } => {
                if let Some(done) = self.cur.take() {
                    if let Some(old) = self.prev.replace(done) {
                        self.spare = Some(old.into_buffers().1);
                    }
                }
                self.cur = Some(Frame::new(
                    pyr,
                    self.spare.take(),
                    sh.win,
                    Solver::Own,
                    sh.lk,
                )?);
                self.positions = positions;
                let f2f = match predicted {
                    Some(_) => None,
                    None => Some(self.chained(sh)?),
                };
                let guess: Vec<Point2f> = match (&f2f, predicted) {
                    (Some(f2f), _) => f2f
                        .iter()
                        .zip(&self.positions)
                        .map(|(f, p)| pf(f.unwrap_or(*p)))
                        .collect(),
                    (None, Some(g)) => g,
                    (None, None) => unreachable!("one of the two is made above"),
                };
                let start = self.range.start;
                let idx: Vec<usize> = (0..self.range.len())
                    .filter(|&i| probe.is_none_or(|k| probe::probed(start + i, k)))
                    .collect();
                let guess: Vec<Point2f> = idx.iter().map(|&i| guess[i]).collect();
                let mut acc = vec![None; self.range.len()];
                for (&i, a) in idx.iter().zip(self.anchored(sh, &idx, &guess)?) {
                    acc[i] = a;
                }
                Ok((f2f, acc))
            }
            Cmd::Refind { idx, guess } => Ok((None, self.anchored(sh, &idx, &guess)?)),
            Cmd::Chained => Ok((Some(self.chained(sh)?), Vec::new())),
        }
    }

    /// As `AnchoredTracker::chained`, for this group's points.
    fn chained(&mut self, sh: &Shared) -> opencv::Result<Vec<Option<Point>>> {
        let prev: Vec<Point2f> = self.positions.iter().map(|p| pf(*p)).collect();
        let levels = match sh.rp.chained {
            ChainedGuess::Levels(n) if sh.rp.anchor => n as usize,
            _ => usize::MAX,
        };
        let cur = self.cur.as_ref().expect("a frame is being tracked");
        let from: &Frame = match &mut self.prev {
            Some(p) => {
                let l = solve_levels_of(p, cur, sh.lk, levels);
                let w = &mut self.work;
                p.derive_around(&prev, sh.win, l, &mut w.regions, &mut w.scharr)?;
                p
            }
            None => sh.reference,
        };
        let l = solve_levels_of(from, cur, sh.lk, levels);
        let (f, st) = solve_derived(&mut self.work.solver, sh.cfg(), from, cur, &prev, None, l)?;
        Ok((0..prev.len())
            .map(|i| (st[i] && sh.inside(f[i])).then(|| pt(f[i])))
            .collect())
    }

    /// As `AnchoredTracker::anchored_from` from the primary reference, for
    /// the group's points `idx` (indices into the group), starting at
    /// `guess[k]` for `idx[k]`.
    fn anchored(
        &mut self,
        sh: &Shared,
        idx: &[usize],
        guess: &[Point2f],
    ) -> opencv::Result<Vec<Option<Point>>> {
        if idx.is_empty() {
            return Ok(Vec::new());
        }
        let pts: Vec<Point2f> = idx
            .iter()
            .map(|&i| sh.ref_pts[self.range.start + i])
            .collect();
        let cur = self.cur.as_mut().expect("a frame is being tracked");
        let levels = solve_levels_of(sh.reference, cur, sh.lk, usize::MAX);
        let (a, st_a) = solve_derived(
            &mut self.work.solver,
            sh.cfg(),
            sh.reference,
            cur,
            &pts,
            Some(guess),
            levels,
        )?;
        // The backward check only for the points that can pass it (as
        // `AnchoredTracker::backward`).
        let fwd = forward_passed(&a, &st_a, |q| sh.inside(q));
        let mut b: Vec<Option<Point2f>> = vec![None; a.len()];
        if !fwd.is_empty() {
            let from: Vec<Point2f> = fwd.iter().map(|&k| a[k]).collect();
            let levels = solve_levels_of(cur, sh.reference, sh.lk, usize::MAX);
            let w = &mut self.work;
            cur.derive_around(&from, sh.win, levels, &mut w.regions, &mut w.scharr)?;
            let (bb, st_b) = solve_derived(
                &mut w.solver,
                sh.cfg(),
                cur,
                sh.reference,
                &from,
                None,
                levels,
            )?;
            for (j, &k) in fwd.iter().enumerate() {
                b[k] = st_b[j].then_some(bb[j]);
            }
        }
        Ok(fb_checked(sh.rp, &pts, &a, &b))
    }
}

/// A group on a thread of its own: the calling thread posts a command in
/// the slot and wakes the thread, which runs it with the slot locked and
/// leaves the reply there. A command the thread has not taken up by the
/// time the calling thread is done with its own group, the calling thread
/// runs itself: on a machine whose other core is busy nobody waits for a
/// thread to be scheduled (the work is the same whoever does it).
struct Slot {
    state: Mutex<SlotState>,
}

struct SlotState {
    group: Group,
    cmd: Option<Cmd>,
    reply: Option<Reply>,
}

fn panicked() -> opencv::Error {
    opencv::Error::new(opencv::core::StsError, "a tracking thread panicked")
}

impl AnchoredTracker {
    /// Whether `track_batch` splits the points into groups (see the
    /// module docs); otherwise it tracks frame by frame.
    pub fn has_groups_mode(&self) -> bool {
        self.solver == Solver::Own
            && lkflow::available()
            && self.rp.anchor
            && (!self.rp.multi_reference || self.extra.is_empty())
            && self.rp.keyframes.is_none()
            && self.positions.len() >= 2
    }

    /// Tracks the points through `frames` in order, with them split into
    /// `groups` groups on threads of their own (the module docs), as
    /// `track` on each frame would, bit for bit; per frame, the positions
    /// and status, the figures and the points re-found so far. The tracker
    /// then goes on from the last frame. Without the groups mode
    /// (`has_groups_mode`), or with one group, frame by frame.
    pub fn track_batch(
        &mut self,
        frames: &[&Mat],
        groups: usize,
    ) -> opencv::Result<Vec<AnchoredBatchFrame>> {
        let n = self.positions.len();
        let groups = groups.clamp(1, n.max(1));
        if !self.has_groups_mode() || groups < 2 {
            let mut out = Vec::with_capacity(frames.len());
            for f in frames {
                let p = self.track(f)?.to_vec();
                out.push(((p, self.ok.clone()), self.stats, self.refound_total));
            }
            return Ok(out);
        }
        if frames.is_empty() {
            return Ok(Vec::new());
        }
        let range = |g: usize| (g * n / groups)..((g + 1) * n / groups);
        let new_group = |g: usize| -> opencv::Result<Group> {
            Ok(Group {
                range: range(g),
                // Each group's copy of the previous frame, without
                // derivatives yet: it computes those around its own points.
                prev: match &self.prev {
                    Some(p) => Some(Frame::new(
                        p.pyr.iter().collect(),
                        None,
                        self.win,
                        Solver::Own,
                        &self.lk,
                    )?),
                    None => None,
                },
                cur: None,
                positions: Vec::new(),
                work: Work::default(),
                spare: None,
            })
        };
        let mut local = new_group(0)?;
        let slots = (1..groups)
            .map(|g| {
                Ok(Slot {
                    state: Mutex::new(SlotState {
                        group: new_group(g)?,
                        cmd: None,
                        reply: None,
                    }),
                })
            })
            .collect::<opencv::Result<Vec<Slot>>>()?;
        let sh = Shared {
            lk: &self.lk,
            rp: &self.rp,
            criteria: self.criteria,
            win: self.win,
            size: self.size,
            reference: &self.reference_frame,
            ref_pts: &self.ref_pts,
        };
        let rp = &self.rp;
        let predict = rp.chained == ChainedGuess::Predict;
        let refs: Vec<Point> = self.ref_pts.iter().copied().map(pt).collect();
        let positions = &mut self.positions;
        let ok = &mut self.ok;
        let motion = &mut self.motion;
        let (stats_out, refound_total) = (&mut self.stats, &mut self.refound_total);
        let sent_back_out = &mut self.sent_back;
        let lk = &self.lk;
        let mut out = Vec::with_capacity(frames.len());
        let mut last_pyr: Option<Vector<Mat>> = None;
        std::thread::scope(|s| -> opencv::Result<()> {
            let sh = &sh;
            let (pyr_tx, pyr_rx) = sync_channel(2);
            s.spawn(move || {
                for f in frames {
                    let pyr = build_pyramid_for(f, lk);
                    let failed = pyr.is_err();
                    if pyr_tx.send(pyr).is_err() || failed {
                        break;
                    }
                }
            });
            let mut wakes = Vec::with_capacity(groups - 1);
            for slot in &slots {
                let (wake, woken) = channel::<()>();
                s.spawn(move || {
                    // Each token: look at the slot.
                    for () in woken {
                        let Ok(mut st) = slot.state.lock() else { break };
                        let st = &mut *st;
                        if let Some(c) = st.cmd.take() {
                            st.reply = Some(st.group.run(sh, c));
                        }
                    }
                });
                wakes.push(wake);
            }
            let ranges: Vec<Range<usize>> = (0..groups).map(range).collect();
            // Posts `cmd(g)` to the groups `g` it gives one for (the first
            // is this thread's own), and returns their replies in order.
            let ask = |local: &mut Group,
                       mut cmd: Box<dyn FnMut(usize) -> Option<Cmd> + '_>|
             -> opencv::Result<Vec<Option<Answer>>> {
                let mut posted = vec![false; groups];
                for (g, (slot, wake)) in slots.iter().zip(&wakes).enumerate() {
                    if let Some(c) = cmd(g + 1) {
                        slot.state.lock().map_err(|_| panicked())?.cmd = Some(c);
                        // A thread that is gone leaves its commands to us.
                        let _ = wake.send(());
                        posted[g + 1] = true;
                    }
                }
                let mut replies = Vec::with_capacity(groups);
                replies.push(match cmd(0) {
                    Some(c) => Some(local.run(sh, c)?),
                    None => None,
                });
                for (g, slot) in slots.iter().enumerate() {
                    if !posted[g + 1] {
                        replies.push(None);
                        continue;
                    }
                    let mut st = slot.state.lock().map_err(|_| panicked())?;
                    let st = &mut *st;
                    let r = match st.cmd.take() {
                        Some(c) => st.group.run(sh, c),
                        None => st.reply.take().ok_or_else(panicked)?,
                    };
                    replies.push(Some(r?));
                }
                Ok(replies)
            };
            // The points `pick` takes solved again from the reference, each
            // from `guess`, every group for its own on its thread: per point
            // solved, its index and the position if it passed.
            let refind = |local: &mut Group,
                          pick: &dyn Fn(usize) -> bool,
                          guess: &dyn Fn(usize) -> Point2f|
             -> opencv::Result<Vec<(usize, Option<Point>)>> {
                let mut per: Vec<Option<(Vec<usize>, Vec<Point2f>)>> = ranges
                    .iter()
                    .map(|r| {
                        Some(
                            r.clone()
                                .filter(|&i| pick(i))
                                .map(|i| (i - r.start, guess(i)))
                                .unzip(),
                        )
                    })
                    .collect();
                let replies = ask(
                    local,
                    Box::new(|g| {
                        let (idx, guess) = per[g].take()?;
                        (!idx.is_empty()).then_some(Cmd::Refind { idx, guess })
                    }),
                )?;
                let mut got = Vec::new();
                for (g, reply) in replies.into_iter().enumerate() {
                    let Some((_, again)) = reply else { continue };
                    got.extend(ranges[g].clone().filter(|&i| pick(i)).zip(again));
                }
                Ok(got)
            };
            for _ in frames {
                let pyr = pyr_rx.recv().map_err(|_| {
                    opencv::Error::new(opencv::core::StsError, "pyramid thread ended early")
                })??;
                let before = positions.clone();
                let predicted: Option<Vec<Point2f>> = predict.then(|| {
                    positions
                        .iter()
                        .zip(motion.iter())
                        .map(|(p, m)| pf(Point::new(p.x + m.x, p.y + m.y)))
                        .collect()
                });
                let probe = rp.probe_stride(stats_out.fallback);
                let replies = ask(
                    &mut local,
                    Box::new(|g| {
                        let r = ranges[g].clone();
                        Some(Cmd::Step {
                            pyr: pyr.iter().collect(),
                            positions: before[r.clone()].to_vec(),
                            predicted: predicted.as_ref().map(|p| p[r].to_vec()),
                            probe,
                        })
                    }),
                )?;
                let mut f2f: Option<Vec<Option<Point>>> = (!predict).then(Vec::new);
                let mut acc: Vec<Option<Point>> = Vec::with_capacity(n);
                for (f, a) in replies.into_iter().flatten() {
                    if let (Some(all), Some(f)) = (&mut f2f, f) {
                        all.extend(f);
                    }
                    acc.extend(a);
                }
                // The fallback probe (`anchored_single`): the other points
                // from the same guesses if the probed ones could pass.
                let mut sent_back = false;
                if let Some(k) = probe {
                    let probed = (0..n).filter(|&i| probe::probed(i, k)).count();
                    if rp.probe_could_pass(acc.iter().flatten().count(), probed, n) {
                        let guess_of = |i: usize| match (&f2f, &predicted) {
                            (Some(f), _) => pf(f[i].unwrap_or(before[i])),
                            (None, Some(p)) => p[i],
                            (None, None) => unreachable!("one of the two is made"),
                        };
                        let rest = |i: usize| !probe::probed(i, k);
                        for (i, a) in refind(&mut local, &rest, &guess_of)? {
                            acc[i] = a;
                        }
                    } else {
                        sent_back = true;
                    }
                }
                // Re-finding (`anchored_single`), decided on all points.
                let mut refound = vec![false; n];
                let passed = acc.iter().flatten().count();
                if rp.refind && !sent_back && passed >= rp.min_anchored && passed < n {
                    let sigma = rp.neighbour_sigma_px;
                    let failed = |i: usize| acc[i].is_none();
                    let guess = |i: usize| pf(neighbour_guess(&refs, &acc, i, sigma));
                    for (i, a) in refind(&mut local, &failed, &guess)? {
                        if a.is_some() {
                            acc[i] = a;
                            refound[i] = true;
                        }
                    }
                }
                let passed = acc.iter().flatten().count();
                let enough =
                    passed >= rp.min_anchored && passed as f64 >= rp.min_anchored_frac * n as f64;
                let mut stats = FrameStats {
                    anchored: passed,
                    refound: refound.iter().filter(|r| **r).count(),
                    fallback: false,
                };
                if enough {
                    for i in 0..n {
                        match acc[i] {
                            Some(p) => {
                                positions[i] = p;
                                ok[i] = true;
                            }
                            None => {
                                positions[i] =
                                    neighbour_guess(&refs, &acc, i, rp.neighbour_sigma_px);
                                ok[i] = false;
                            }
                        }
                    }
                } else {
                    stats.fallback = true;
                    let f2f = match f2f {
                        Some(f) => f,
                        None => {
                            let replies = ask(&mut local, Box::new(|_| Some(Cmd::Chained)))?;
                            replies
                                .into_iter()
                                .flatten()
                                .flat_map(|r| r.0.unwrap_or_default())
                                .collect()
                        }
                    };
                    for (i, f) in f2f.iter().enumerate() {
                        if let Some(p) = f {
                            positions[i] = *p;
                        }
                        ok[i] = f.is_some();
                    }
                }
                *refound_total += stats.refound as u64;
                *stats_out = stats;
                *sent_back_out = sent_back;
                if predict {
                    for (m, (p, b)) in motion.iter_mut().zip(positions.iter().zip(&before)) {
                        *m = Point::new(p.x - b.x, p.y - b.y);
                    }
                }
                out.push(((positions.clone(), ok.clone()), stats, *refound_total));
                last_pyr = Some(pyr);
            }
            // Ends the group threads.
            drop(wakes);
            Ok(())
        })?;
        // Nobody else holds the frames' pixels now (the buffers of the
        // previous frame are reused for a later one's).
        drop(local);
        drop(slots);
        // The last frame is the previous one from now on (its derivatives
        // are computed again where the next frames need them).
        if let Some(pyr) = last_pyr {
            let reuse = self.work.spare.take().map(|s| s.1);
            let frame = Frame::new(pyr, reuse, self.win, self.solver, &self.lk)?;
            if let Some(old) = self.prev.replace(frame) {
                self.work.spare = Some(old.into_buffers());
            }
        }
        Ok(out)
    }
}
