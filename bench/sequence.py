"""Sequence takes tracked frame by frame against the phantom's truth: accuracy per frame, drift, coverage, time;
and the expression read from each frame.

    python bench/sequence.py [--size 1280x1024] [--frames 60] [--fps 25] [--expressions smile ...] [--boards 15]
                             [--step 8] [--radius 8] [--sparse] [--still-takes 3] [--n-modes 50] [--keep DIR]

One real-face actor, one take of each of --expressions as a sequence of --frames frames (phantom frames_per_take:
neutral, onset, apex at the middle frame, release), the rig calibrated from --boards ChArUco views of the session
as a user calibrates it (OpenCV), the neutral reconstructed on the --step grid with --radius subsets, then each
sequence tracked as `facemodes track-sequence` tracks it (measure.track.Tracker, each frame started from the one
before). Printed for the first expression: per frame, the displacement error at the validly tracked points (RMS,
mm), the share of the neutral's measured points tracked, the largest true displacement and the frame's seconds;
then per expression the median and largest RMS, the last frame's RMS against the first's (drift), the smallest
tracked share, the first frame's and later frames' median time, and the apex frame tracked alone as a still take
(track.track, as `facemodes track` tracks one; and, for the first expression, the `facemodes track` command itself
on it, three times, each a process of its own as a workflow job is).

With two expressions or more, the expressions are also read from every frame as the workflow's plot_series reads
them: a session of still takes of the same actor (the same seed: the same rig, face and neutral images;
--still-takes takes of each expression) is measured, carried onto the FE surface (the package's default
repair) and coded in its default shell's --n-modes natural modes; their statistics read each frame
(coding.projection.recognize_frames: the expressions and the neutral). Printed: the share of apex frames (those
showing 90 % or more of the take's expression) read as their expression, and of the first and last frames read as
neutral. --sparse: the sequences tracked with the live reader's subsets (their checkerboard pixels,
live.sparse_subsets), to measure what they cost in accuracy. --keep DIR keeps the sessions and the files.
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from facemodes import config as cfg
from facemodes.capture import phantom
from facemodes.capture.phantom import closest_points
from facemodes.coding import projection
from facemodes.fem import modal_basis as fem
from facemodes.fem.shell_model import ShellModel
from facemodes.io import mesh as meshlib
from facemodes.io.images import read_image_pair, sequence_frames, view_images
from facemodes.io.neutral import read_neutral
from facemodes.io.rig import read_rig
from facemodes.io.truth import read_actor, read_take
from facemodes.measure import calibrate, reconstruct, track
from facemodes.surface import repair

APEX_SHARE = 0.9  # an apex frame shows at least this share of its take's expression


def sessions(args, root, size):
    """The sequence session (and, with two expressions or more, the still session of the same seed)."""
    common = dict(seed=0, actors=1, image_size=size, n_boards=args.boards, chessboard=False,
                  expression_names=tuple(args.expressions), face_model="ict")
    t0 = time.perf_counter()
    phantom.write_dataset(root / "session", takes=1, frames_per_take=args.frames, fps=args.fps, **common)
    if len(args.expressions) > 1:
        phantom.write_dataset(root / "still", takes=args.still_takes, **common)
    print(f"sessions: {args.frames} frames of each of {', '.join(args.expressions)} at {size[0]} x {size[1]}"
          + (f", and {args.still_takes} still takes of each" if len(args.expressions) > 1 else "")
          + f"; {time.perf_counter() - t0:.0f} s to render")


def tracked_sequence(args, tracker, rig, neutral, neutral_left, truth_path, expression, take_dir, verbose):
    """Every frame of a sequence take tracked (by `tracker`, as track-sequence tracks them): (the frames' Tracks,
    RMS errors, tracked shares, seconds, the apex frame's seconds alone, by track.track as `facemodes track`
    tracks a still take: the neutral prepared, then the pair tracked)."""
    frames = sequence_frames(take_dir)
    true_mesh = read_actor(truth_path, "actor1")
    rows = np.flatnonzero(neutral.valid)
    _, tri, bary = closest_points(neutral.points[rows], true_mesh["vertices"], true_mesh["faces"])
    corners = true_mesh["faces"][tri]
    previous, results, seconds, rms, shares = None, [], [], [], []
    if verbose:
        print(f"{expression}:\n{'frame':>5s} {'RMS mm':>8s} {'tracked':>8s} {'true max mm':>11s} {'s':>6s}")
    for i, (lp, rp) in enumerate(frames):
        pair = read_image_pair(lp, rp, rig)
        t0 = time.perf_counter()
        result, previous = tracker.frame(*pair, previous)
        seconds.append(time.perf_counter() - t0)
        results.append(result)
        d = read_take(truth_path, "actor1", expression, f"take1/frame{i + 1:06d}")["displacement"]
        true = (bary[:, :, None] * d[corners]).sum(1)
        ok = result.valid[rows]
        rms.append(float(np.sqrt(np.mean(np.sum((result.displacement[rows][ok] - true[ok]) ** 2, axis=1)))))
        shares.append(float(ok.mean()))
        if verbose:
            print(f"{i + 1:5d} {rms[-1]:8.4f} {100 * shares[-1]:7.1f}% {np.linalg.norm(true, axis=1).max():11.2f} "
                  f"{seconds[-1]:6.2f}")
    apex = read_image_pair(*frames[len(frames) // 2], rig)
    t0 = time.perf_counter()
    track.track(rig, neutral, neutral_left, *apex, radius=args.radius)
    return results, rms, shares, seconds, time.perf_counter() - t0


def still_take_command(root, take_dir):
    """`facemodes track` of the sequence's apex frame as a still take (the schema's subsets), in a process of its
    own as the workflow runs it (imports, numba's cached kernels, the files read and written): its wall time, s."""
    import subprocess
    import sys

    import shutil

    frames = sequence_frames(take_dir)
    take = root / "still_take"
    take.mkdir(exist_ok=True)
    for side, frame in zip(("left", "right"), frames[len(frames) // 2]):
        shutil.copyfile(frame, take / f"{side}{Path(frame).suffix}")
    command = [str(Path(sys.executable).with_name("facemodes")), "track", str(root / "rig.json"),
               str(root / "neutral"), str(take), "--out", str(root / "still_take.h5")]
    t0 = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    return time.perf_counter() - t0


def read_frames(args, root, rig, neutral, neutral_left, sequences):
    """The still session's statistics, and each sequence's frames read with them: (apex frames read right, apex
    frames, end frames read as neutral, end frames)."""
    base = cfg.validate({})
    face = repair.repair_file(root / "neutral" / "neutral.ply", root / "face.ply")
    measured_vertices, measured_faces = meshlib.read_triangles(root / "neutral" / "neutral.ply")
    model = ShellModel.from_config(face.vertices, face.faces, base)
    basis = fem.natural_modal_basis(model, args.n_modes, "scipy", why="the bench's reference solver")

    rows = neutral.valid  # a track's rows are the grid's; the measured mesh's vertices are its valid points

    def coded(tracks):
        d, ok = repair.transfer(measured_vertices, measured_faces, np.stack([t.displacement[rows] for t in tracks]),
                                np.stack([t.valid[rows] for t in tracks]), face.vertices, face.in_filled_hole)
        return projection.project(basis.shapes, basis.mass_translational, d, ok, energy=args.energy,
                                  frequency_hz=basis.frequency_hz).coordinates

    tracker = track.Tracker(rig, neutral, neutral_left, args.radius)
    still, names = [], []
    for e in args.expressions:
        for t in range(1, args.still_takes + 1):
            left, right = view_images(root / "still" / "actors" / "actor1" / e / f"take{t}")
            still.append(tracker.frame(*read_image_pair(left, right, rig))[0])
            names.append(e)
    stats = projection.expression_statistics(coded(still), names)
    right = apex = ends_right = ends = 0
    shares = np.sin(np.pi * np.arange(args.frames) / (args.frames - 1)) ** 2
    for e, tracks in sequences.items():
        labels, _ = projection.recognize_frames(coded(tracks), stats)
        at_apex = shares >= APEX_SHARE
        right += int((labels[at_apex] == e).sum())
        apex += int(at_apex.sum())
        ends_right += int((labels[[0, -1]] == projection.NEUTRAL).sum())
        ends += 2
        print(f"{e}: read as " + " ".join(str(x) for x in labels))
    return right, apex, ends_right, ends


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", default="1280x1024")
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--fps", type=float, default=25.0)
    p.add_argument("--expressions", nargs="+", default=["smile"])
    p.add_argument("--boards", type=int, default=15)
    p.add_argument("--step", type=int, default=8)
    p.add_argument("--radius", type=int, default=8)
    p.add_argument("--still-takes", type=int, default=3)
    p.add_argument("--n-modes", type=int, default=50)
    p.add_argument("--energy", type=float, default=projection.PRIOR_ENERGY,
                   help="the strain-energy weight that fills a frame's gaps when it is coded (coding.energy; 0: "
                        "plain least squares)")
    p.add_argument("--sparse", action="store_true", help="subsets on their checkerboard pixels (the live reader's)")
    p.add_argument("--keep", type=Path, default=None)
    args = p.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        sessions(args, root, size)
        calibrate.calibrate_folder(root / "session" / "calibration", root / "rig.json")
        actor = root / "session" / "actors" / "actor1"
        left, right = view_images(actor / "neutral")
        reconstruct.measure_neutral(root / "rig.json", left, right, root / "neutral", step=args.step,
                                    radius=args.radius, colmap=False)
        rig = read_rig(root / "rig.json")
        neutral, neutral_left = read_neutral(root / "neutral")
        tracker = track.Tracker(rig, neutral, neutral_left, args.radius, sparse=args.sparse)
        tracker.compiled()  # as track_sequence
        print(f"{len(neutral.valid)} grid points, {int(neutral.valid.sum())} measured")
        sequences = {}
        for i, e in enumerate(args.expressions):
            tracks, rms, shares, seconds, still_s = tracked_sequence(
                args, tracker, rig, neutral, neutral_left, root / "session" / "truth.h5", e, actor / e / "take1",
                i == 0)
            sequences[e] = tracks
            print(f"{e}: RMS median {np.median(rms):.4f} mm, max {np.max(rms):.4f} mm; last frame against the "
                  f"first {rms[-1] / rms[0]:.2f}x; tracked share min {100 * np.min(shares):.1f} %; time first "
                  f"{seconds[0]:.2f} s, later median {np.median(seconds[1:]):.2f} s, max {np.max(seconds[1:]):.2f} "
                  f"s; the apex frame alone (a still take, track.track) {still_s:.2f} s")
            if i == 0:
                runs = [still_take_command(root, actor / e / "take1") for _ in range(3)]
                print(f"{e}: `facemodes track` of the apex frame, a process of its own: {np.median(runs):.2f} s "
                      f"median of 3 ({min(runs):.2f}-{max(runs):.2f} s)")
        if len(args.expressions) > 1:
            right, apex, ends_right, ends = read_frames(args, root, rig, neutral, neutral_left, sequences)
            print(f"apex frames read as their expression: {100 * right / apex:.1f} % of {apex}; first and last "
                  f"frames read as neutral: {100 * ends_right / ends:.1f} % of {ends}")


if __name__ == "__main__":
    main()
