//! The plain phantom renders bit for bit as before the scanner-like
//! conditions existed: a checksum of frames taken before they were added.

use smg::frames::phantom::{Phantom, Pose};
use smg::frames::synthetic::SyntheticParams;

fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ *b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

#[test]
fn default_phantom_frames_are_unchanged() {
    let p = SyntheticParams::default();
    let ph = Phantom::new(p.phantom_params());
    let mut buf = vec![];
    let mut sums = vec![];
    for (i, pose) in [
        (0u64, Pose::default()),
        (77, Pose { p: -0.7, q: 0.3 }),
        (1234, Pose { p: 1.0, q: 0.0 }),
    ] {
        ph.render(pose, i, &mut buf);
        sums.push(fnv(&buf));
    }
    assert_eq!(
        sums,
        [0x74f73f12616986eb, 0x77bcd30310c63d7c, 0xf63419ce1a908883],
        "the plain phantom's rendering changed"
    );
    // The source renders with the time-varying path: still the same frames.
    let mut src = smg::frames::synthetic::SyntheticSource::new(SyntheticParams {
        frames: 2,
        ..p.clone()
    });
    let (_, _, px) = src.next_pixels().unwrap();
    ph.render(Pose::default(), 0, &mut buf);
    assert_eq!(px, &buf[..]);
    // And a condition switched on does change them.
    let mut q = p.clone();
    q.conditions.clutter = 5.0;
    let mut other = vec![];
    Phantom::new(q.phantom_params()).render(Pose::default(), 0, &mut other);
    assert_ne!(other, buf);
}
