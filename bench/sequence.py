"""A sequence take tracked frame by frame against the phantom's truth: accuracy per frame, drift, coverage, time.

    python bench/sequence.py [--size 1280x1024] [--frames 60] [--fps 25] [--expression smile] [--boards 15]
                             [--step 8] [--radius 8] [--keep DIR]

One real-face actor, one take of --expression as a sequence of --frames frames (phantom frames_per_take: neutral,
onset, apex at the middle frame, release), the rig calibrated from --boards ChArUco views of the session as a user
calibrates it (OpenCV), the neutral reconstructed on the --step grid with --radius subsets, then the sequence
tracked as `facemodes track-sequence` tracks it (measure.track.Tracker, each frame started from the one before).
Printed: per frame, the displacement error at the validly tracked points (RMS, mm), the share of the neutral's
measured points tracked, the largest true displacement and the frame's seconds; then the first frame's and later
frames' median time, the last frame's RMS against the first's (drift), and the still take's time (the same tracker
on the apex frame alone, as `facemodes track` tracks a take). --keep DIR keeps the session and the files.
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from facemodes.capture import phantom
from facemodes.capture.phantom import closest_points
from facemodes.io.images import read_image_pair, sequence_frames, view_images
from facemodes.io.neutral import read_neutral
from facemodes.io.rig import read_rig
from facemodes.io.truth import read_actor, read_take
from facemodes.measure import calibrate, reconstruct, track


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", default="1280x1024")
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--fps", type=float, default=25.0)
    p.add_argument("--expression", default="smile")
    p.add_argument("--boards", type=int, default=15)
    p.add_argument("--step", type=int, default=8)
    p.add_argument("--radius", type=int, default=8)
    p.add_argument("--keep", type=Path, default=None)
    args = p.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        session = root / "session"
        t0 = time.perf_counter()
        phantom.write_dataset(session, seed=0, actors=1, takes=1, image_size=size, n_boards=args.boards,
                              chessboard=False, expression_names=(args.expression,), face_model="ict",
                              frames_per_take=args.frames, fps=args.fps)
        print(f"session: {args.frames} frames of {args.expression} at {size[0]} x {size[1]}, "
              f"{time.perf_counter() - t0:.0f} s to render")
        calibrate.calibrate_folder(session / "calibration", root / "rig.json")
        actor = session / "actors" / "actor1"
        left, right = view_images(actor / "neutral")
        reconstruct.measure_neutral(root / "rig.json", left, right, root / "neutral", step=args.step,
                                    radius=args.radius, colmap=False)
        rig = read_rig(root / "rig.json")
        neutral, neutral_left = read_neutral(root / "neutral")
        frames = sequence_frames(actor / args.expression / "take1")
        truth_path = session / "truth.h5"
        true_mesh = read_actor(truth_path, "actor1")
        rows = np.flatnonzero(neutral.valid)
        _, tri, bary = closest_points(neutral.points[rows], true_mesh["vertices"], true_mesh["faces"])
        corners = true_mesh["faces"][tri]

        tracker = track.Tracker(rig, neutral, neutral_left, args.radius)
        previous, seconds, rms, shares = None, [], [], []
        print(f"{'frame':>5s} {'RMS mm':>8s} {'tracked':>8s} {'true max mm':>11s} {'s':>6s}")
        for i, (lp, rp) in enumerate(frames):
            pair = read_image_pair(lp, rp, rig)
            t0 = time.perf_counter()
            result, previous = tracker.frame(*pair, previous)
            seconds.append(time.perf_counter() - t0)
            d = read_take(truth_path, "actor1", args.expression, f"take1/frame{i + 1:06d}")["displacement"]
            true = (bary[:, :, None] * d[corners]).sum(1)
            ok = result.valid[rows]
            error = result.displacement[rows][ok] - true[ok]
            rms.append(float(np.sqrt(np.mean(np.sum(error**2, axis=1)))))
            shares.append(float(ok.mean()))
            print(f"{i + 1:5d} {rms[-1]:8.4f} {100 * shares[-1]:7.1f}% {np.linalg.norm(true, axis=1).max():11.2f} "
                  f"{seconds[-1]:6.2f}")
        apex = len(frames) // 2
        t0 = time.perf_counter()
        tracker.frame(*read_image_pair(*frames[apex], rig))
        still = time.perf_counter() - t0
        print(f"{len(neutral.valid)} grid points, {len(rows)} measured; time per frame: first {seconds[0]:.2f} s, "
              f"later frames median {np.median(seconds[1:]):.2f} s, max {np.max(seconds[1:]):.2f} s; the apex frame "
              f"alone (a still take, no earlier frame) {still:.2f} s")
        print(f"RMS error: median over frames {np.median(rms):.4f} mm, max {np.max(rms):.4f} mm; last frame against "
              f"the first: {rms[-1] / rms[0]:.2f}x; tracked share: min {100 * np.min(shares):.1f} %")


if __name__ == "__main__":
    main()
