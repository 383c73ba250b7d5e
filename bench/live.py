"""The live reader (`facemodes live`) on two video files played at their rate: frames per second sustained, latency
from a frame's read to its publication, frames dropped, points per frame; and the expression it reads against the
phantom's truth.

    python bench/live.py [--size 640x512] [--frames-per-expression 60] [--fps 25] [--points 1200]
                         [--expressions smile sad surprise jaw_drop pucker] [--still-takes 3] [--keep DIR]

One real-face actor measured as a user measures one, with the package's commands: a still session (the neutral
and --still-takes takes of each expression; the rig calibrated from its ChArUco views, OpenCV) gives the rig, the
neutral (the default grid), the FE surface (repair), its default shell's modes and the expressions' statistics
(track, transfer, statistics); a sequence session of the same seed (the same rig and face) gives each expression
as --frames-per-expression frames (onset, apex, release), written one after the other as one lossless stereo video
(FFV1): 5 x 60 = 300 frames at 25 frames/s by default. `facemodes live` then reads the video at its rate, with the
LSL outlet on and the JSON lines kept, and again with --as-fast (every frame, each read when the one before is
published: the cost of a frame that follows its predecessor closely); the bench prints each run's summary and,
for the frames it published, the share of apex frames (90 % or more of their take's expression) read as their expression and of the first and last
frame of each expression read as neutral. The set-up's times are printed but are not the figure: the live run's
are. Nothing else should run on the machine meanwhile. With --keep DIR, a set-up already in DIR is reused.
"""

import argparse
import io
import json
import tempfile
import time
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np

from facemodes.cli import main as facemodes
from facemodes.io.video import StereoVideo, write_video

APEX_SHARE = 0.9


def run(*argv):
    code = facemodes([str(a) for a in argv])
    if code:
        raise SystemExit(f"facemodes {argv[0]} failed ({code})")


def measured_actor(args, root, size):
    """The still session measured: rig, neutral, FE surface, modes, statistics."""
    t0 = time.perf_counter()
    common = ["--seed", "0", "--actors", "1", "--size", f"{size[0]}x{size[1]}", "--face", "ict"]
    expressions = ",".join(args.expressions)
    config = root / "phantom.yaml"
    config.write_text(f"phantom: {{expressions: [{expressions}], boards: {args.boards}}}\n")
    run("phantom", *common, "--takes", args.still_takes, "--config", config, "--out", root / "still")
    run("phantom", *common, "--takes", 1, "--frames-per-take", args.frames_per_expression, "--fps", args.fps,
        "--video", "lossless", "--config", config, "--out", root / "sequence")
    actor = root / "still" / "actors" / "actor1"
    run("calibrate", root / "still" / "calibration", "--out", root / "rig.json")
    run("reconstruct", root / "rig.json", actor / "neutral" / "left.png", actor / "neutral" / "right.png",
        "--no-colmap", "--out", root / "neutral")
    run("repair", root / "neutral" / "neutral.ply", "--out", root / "face.ply")
    run("modes", root / "face.ply", "--out", root / "modes.h5")
    displacements = []
    for e in args.expressions:
        for t in range(1, args.still_takes + 1):
            take = root / "takes" / f"{e}_{t}.h5"
            take.parent.mkdir(exist_ok=True)
            run("track", root / "rig.json", root / "neutral", actor / e / f"take{t}", "--out", take)
            run("transfer", root / "face.ply", root / "neutral" / "neutral.ply", take, "--name", f"{e}/take{t}",
                "--out", take.with_suffix(".d.h5"))
            displacements.append(take.with_suffix(".d.h5"))
    run("statistics", root / "modes.h5", *displacements, "--out", root / "statistics")
    print(f"set-up (phantom sessions, calibration, neutral, FE surface, modes, {len(displacements)} still takes, "
          f"statistics): {time.perf_counter() - t0:.0f} s")


def one_video(args, root):
    """The expressions' sequences one after the other as one stereo video; the true expression of each frame and
    its share of the take's expression."""
    labels, shares = [], []
    share = np.sin(np.pi * np.arange(args.frames_per_expression) / (args.frames_per_expression - 1)) ** 2
    frames = {"left": [], "right": []}
    for e in args.expressions:
        take = root / "sequence" / "actors" / "actor1" / e / "take1"
        with StereoVideo(take / "left.mkv", take / "right.mkv") as video:
            for left, right in video:
                frames["left"].append(left)
                frames["right"].append(right)
        labels += [e] * args.frames_per_expression
        shares += list(share)
    if not (root / "right.mkv").is_file():
        for side in ("left", "right"):
            write_video(root / f"{side}.mkv", frames[side], args.fps)
    return np.array(labels), np.array(shares)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", default="640x512")
    p.add_argument("--frames-per-expression", type=int, default=60)
    p.add_argument("--fps", type=float, default=25.0)
    p.add_argument("--points", type=int, default=None, help="live.points (default: the configuration's)")
    p.add_argument("--expressions", nargs="+", default=["smile", "sad", "surprise", "jaw_drop", "pucker"])
    p.add_argument("--still-takes", type=int, default=3)
    p.add_argument("--boards", type=int, default=15)
    p.add_argument("--keep", type=Path, default=None)
    args = p.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        if args.keep and (root / "statistics" / "statistics.h5").is_file() and (root / "right.mkv").is_file():
            print(f"set-up: reused from {root} (delete it for a new one)")
        else:
            measured_actor(args, root, size)
        labels, shares = one_video(args, root)
        extra = ["--points", args.points] if args.points else []
        for paced in (True, False):
            print(f"live: {len(labels)} frames at {args.fps:g} frames/s, {size[0]} x {size[1]}, "
                  + ("played at their rate" if paced else "every frame, as fast as it reads them (--as-fast)"))
            rows = live_run(root, extra + ([] if paced else ["--as-fast"]))
            said(rows, labels, shares, args.frames_per_expression)


def live_run(root, extra):
    """`facemodes live` on the bench's video (the LSL outlet on): its JSON lines."""
    out = io.StringIO()
    with redirect_stdout(out):
        run("live", root / "rig.json", root / "neutral", root / "modes.h5", "--left-video", root / "left.mkv",
            "--right-video", root / "right.mkv", "--statistics", root / "statistics" / "statistics.h5",
            "--lsl", "facemodes-bench", *extra)
    return [json.loads(line) for line in out.getvalue().splitlines()]


def said(rows, labels, shares, frames_per_expression):
    frame = np.array([r["frame"] for r in rows]) - 1
    read = np.array([r["expression"] for r in rows])
    points = np.array([r["tracked_points"] for r in rows])
    apex = shares[frame] >= APEX_SHARE
    ends = np.isin(frame % frames_per_expression, [0, frames_per_expression - 1])
    share = lambda hits, n: f"{100 * hits / n:.1f} % of {n}" if n else "none published"
    print(f"published {len(rows)} of {len(labels)} frames; tracked points per frame: median {np.median(points):.0f}, "
          f"min {points.min()}")
    print(f"apex frames read as their expression: {share(int(np.sum(read[apex] == labels[frame][apex])), int(apex.sum()))}"
          f"; first and last frames read as neutral: {share(int(np.sum(read[ends] == 'neutral')), int(ends.sum()))}")


if __name__ == "__main__":
    main()
