"""The paper's tracking loop in Python with OpenCV, for a like-for-like
throughput comparison with smg (benches/throughput.rs writes the frames).

Frames are decoded into memory first; then goodFeaturesToTrack (30 corners)
and calcOpticalFlowPyrLK frame to frame at 512x512 with a 21x21 window,
3 pyramid levels, 30 iterations / 0.01 px. Prints
`python NAME frames=N seconds=S fps=F` (the best of SMG_BENCH_PASSES passes, default 7) per folder.
"""
import glob
import os
import sys
import time

import cv2

PASSES = int(os.environ.get("SMG_BENCH_PASSES", "7"))
LK = dict(
    winSize=(21, 21),
    maxLevel=3,
    criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01),
)


def one_pass(frames):
    t0 = time.perf_counter()
    p0 = cv2.goodFeaturesToTrack(frames[0], maxCorners=30, qualityLevel=0.01, minDistance=7, blockSize=3)
    prev = frames[0]
    for f in frames[1:]:
        p1, st, err = cv2.calcOpticalFlowPyrLK(prev, f, p0, None, **LK)
        p0, prev = p1, f
    return time.perf_counter() - t0


def main():
    for folder in sys.argv[1:]:
        name = os.path.basename(folder.rstrip("/"))
        frames = [cv2.imread(p, cv2.IMREAD_GRAYSCALE) for p in sorted(glob.glob(os.path.join(folder, "*.png")))]
        if not frames:
            print(f"python {name}: no frames in {folder}", file=sys.stderr)
            continue
        one_pass(frames)
        times = sorted(one_pass(frames) for _ in range(max(PASSES, 1)))
        med = times[0]
        print(f"python {name} frames={len(frames)} seconds={med:.4f} fps={len(frames) / med:.1f} (OpenCV {cv2.__version__})")


if __name__ == "__main__":
    main()
