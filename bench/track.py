"""Accuracy and time of tracking one take against the phantom's true displacement.

    python bench/track.py [--size 1280x1024] [--step 8] [--radius 10]
"""

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import h5py
import numpy as np

from facemodes import expressions, face, phantom, reconstruct, track


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", default="1280x1024")
    p.add_argument("--step", type=int, default=8)
    p.add_argument("--radius", type=int, default=10)
    args = p.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    shape = face.actor_shape(1)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        phantom.write_dataset(tmp, seed=0, actors=1, takes=1, image_size=size, n_boards=3, chessboard=False,
                              expression_names=("smile",))
        read = lambda q: cv2.imread(str(tmp / q), cv2.IMREAD_GRAYSCALE)
        images = [read(f"actors/actor1/{q}") for q in ("neutral/left.png", "neutral/right.png",
                                                       "smile/take1/left.png", "smile/take1/right.png")]
        rig = phantom.truth_rig(tmp / "truth.h5")
        with h5py.File(tmp / "truth.h5") as f:
            face_R, face_t = f["rig/face_R"][()], f["rig/face_t"][()]
    rec = reconstruct.reconstruct(rig, images[0], images[1], step=args.step, radius=args.radius)
    started = time.perf_counter()
    result = track.track(rig, rec, images[0], images[2], images[3], radius=args.radius)
    elapsed = time.perf_counter() - started
    pf = (result.vertices[result.valid] - face_t) @ face_R
    truth = expressions.displacement(pf, "smile", shape, actor_seed=1, take=0) @ face_R.T
    error = np.linalg.norm(result.displacement[result.valid] - truth, axis=1)
    print(f"{size[0]}x{size[1]}, step {args.step}, radius {args.radius}: tracking {elapsed:.1f} s; "
          f"{result.valid.sum()} of {rec.valid.sum()} neutral points tracked; displacement error RMS "
          f"{np.sqrt(np.mean(error**2)):.4f} mm, median {np.median(error):.4f} mm, max {error.max():.3f} mm, "
          f"{(error > 0.2).sum()} points over 0.2 mm (true displacement up to {np.linalg.norm(truth, axis=1).max():.1f} mm)")


if __name__ == "__main__":
    main()
