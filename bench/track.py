"""Accuracy and time of tracking one take against the phantom's true displacement.

    python bench/track.py [--size 1280x1024] [--step 8] [--radius 10]
"""

import argparse
import time

import numpy as np
from _session import one_take

from facemodes import expressions, face, reconstruct, track


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", default="1280x1024")
    p.add_argument("--step", type=int, default=8)
    p.add_argument("--radius", type=int, default=10)
    args = p.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    shape = face.actor_shape(1)
    images, rig, face_R, face_t = one_take(size)
    rec = reconstruct.reconstruct(rig, images["neutral_left"], images["neutral_right"], step=args.step,
                                  radius=args.radius)
    started = time.perf_counter()
    result = track.track(rig, rec, images["neutral_left"], images["take_left"], images["take_right"],
                         radius=args.radius)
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
