"""Each camera option alone and all together, on one seed's neutral: coverage of the skin both cameras see, the
surface's RMS distance to the truth, and why the lost points were lost (validity.STATUS).

    python bench/camera_effects.py [--seed 1] [--size 640x512] [--effects clean,vignetting,...,all]
                                   [--radius 8] [--refine-iterations 8] [--tol 0.001]

--refine-iterations, --tol and --uncertainty-factor change the quadratic stage's iteration cap, both stages'
convergence tolerance (px) and the uncertainty test's factor (validity.UNCERTAINTY_FACTOR), to measure what they
trade.
"""

import argparse

import numpy as np
from _session import session

from facemodes.capture import camera_effects as ce
from facemodes.report import accuracy
from facemodes.measure import correlation, reconstruct
from facemodes.measure import validity

CASES = {"clean": ce.CameraEffects(), "vignetting": ce.CameraEffects(vignetting=0.3),
         "gamma": ce.CameraEffects(gamma=2.2), "contrast": ce.CameraEffects(contrast=0.7),
         "blur": ce.CameraEffects(lens_blur_px=0.7), "noise": ce.CameraEffects(noise=3.0),
         "jpeg": ce.CameraEffects(jpeg_quality=85), "all": ce.REALISTIC}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--size", default="640x512")
    p.add_argument("--effects", default=",".join(CASES))
    p.add_argument("--radius", type=int, default=8)
    p.add_argument("--refine-iterations", type=int, default=validity.REFINE_ITERATIONS)
    p.add_argument("--tol", type=float, default=1e-3)
    p.add_argument("--uncertainty-factor", type=float, default=validity.UNCERTAINTY_FACTOR)
    args = p.parse_args()
    validity.REFINE_ITERATIONS = args.refine_iterations
    validity.UNCERTAINTY_FACTOR = args.uncertainty_factor
    icgn = correlation.icgn
    correlation.icgn = lambda *a, **k: icgn(*a, **{"tol": args.tol, **k})
    size = tuple(int(v) for v in args.size.split("x"))
    for name in args.effects.split(","):
        images, rig, R, t, truth = session(size, (), seed=args.seed, camera=CASES[name])
        shape = truth["shape"]  # the real face's true neutral (TrueMesh), in the face's frame
        rec = reconstruct.reconstruct(rig, images["neutral_left"], images["neutral_right"], step=4, radius=args.radius)
        visible = accuracy.visible_skin(rig, R, t, shape, rec.pixels_left)
        dist, _ = accuracy.distance_to_surface(rec.points[rec.valid], R, t, shape)
        lost = rec.status[visible]
        print(f"{name:10s} coverage {100 * rec.valid[visible].mean():5.1f} %, surface {np.sqrt(np.mean(dist**2)):.4f} mm "
              f"RMS, matches' median uncertainty {np.median(rec.uncertainty[rec.valid]):.4f} px; lost: " + ", ".join(f"{validity.STATUS[c]} {(lost == c).sum()}"
                                         for c in range(1, len(validity.STATUS)) if (lost == c).any()), flush=True)


if __name__ == "__main__":
    main()
