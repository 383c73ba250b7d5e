"""Accuracy and time of the neutral reconstruction against the phantom's true surface.

    python bench/reconstruct.py [--size 1280x1024] [--step 8] [--radius 6 10 15] [--affine] [--face ict] [--pixel-samples 2]
                                [--calibrated 15] [--camera realistic] [--frames N]

Prints, per subset radius: wall time, valid points on the inner skin and their distance to the true surface (RMS,
median, mean: the mean shows a bias), with the second-order shape function unless --affine; and the coverage: the
share of grid points on skin that both cameras see (accuracy.visible_skin) that came out valid, and how much of it the
opening test (validity.across_opening) masked. First, the baseline:
OpenCV's SGBM disparity alone at the same grid points. --face ict (default): the real face (inner skin: more than
--border-mm from its outline and the rims of its eye and mouth openings; the distance is to the true triangle
mesh); procedural: the analytic face (inner skin: within 90 % of
its outline, off eyes, brows, lips and nostrils). The rig calibrated (OpenCV) from --calibrated N (default 15, the
workflow's phantom.boards) ChArUco views of the session, as the workflow's calibrate rule does, or with
--calibrated 0 the true rig; on the real face it also prints the error after the rigid motion that best fits the
points to the true mesh (accuracy.aligned_distance): the shape's error apart from the calibrated frame's pose
error. --camera realistic: every image, the boards' too, as the realistic
camera records it (camera_effects.REALISTIC), so that with --calibrated the calibration carries that camera's error.
--frames N: every image, the boards' too, a burst of N frames, each with its own noise, read as their mean
(phantom frames).
"""

import argparse
import time

import numpy as np
from _session import add_session_options, session

from facemodes.capture import face
from facemodes.report import accuracy
from facemodes.measure import reconstruct
from facemodes.measure import validity


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", default="1280x1024")
    p.add_argument("--step", type=int, default=8)
    p.add_argument("--radius", type=int, nargs="+", default=[6, 10, 15])
    p.add_argument("--affine", action="store_true")
    p.add_argument("--face", choices=["ict", "procedural"], default="ict")
    add_session_options(p)
    p.add_argument("--border-mm", type=float, default=5.0, help="real face: inner skin is this far from any border")
    args = p.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    images, rig, face_R, face_t, truth = session(size, (), face_model=args.face, pixel_samples=args.pixel_samples,
                                                 boards=args.calibrated, camera=args.camera, frames=args.frames)
    shape = truth["shape"]
    left, right = images["neutral_left"], images["neutral_right"]
    # The baseline: OpenCV's SGBM alone (its disparity at the grid points, triangulated), on the same points.
    rec = reconstruct.reconstruct(rig, left, right, step=args.step, radius=10)
    rect = reconstruct.rectification(rig)
    seed = reconstruct.sgbm_seed(reconstruct.rectify(rect, left, "left"), reconstruct.rectify(rect, right, "right"),
                                 rect)
    px = rec.pixels[rec.valid]
    d0 = seed[px[:, 1].astype(int), px[:, 0].astype(int)]
    ok = np.isfinite(d0)
    sgbm = reconstruct.triangulate(rect, px[ok], px[ok] - np.column_stack([d0[ok], np.zeros(ok.sum())]))
    dist, _ = accuracy.distance_to_surface(sgbm, face_R, face_t, shape)
    print(f"SGBM alone at the {ok.sum()} valid points of radius 10: RMS {np.sqrt(np.mean(dist**2)):.4f} mm, "
          f"median |d| {np.median(np.abs(dist)):.4f} mm")
    for radius in args.radius:
        started = time.perf_counter()
        rec = reconstruct.reconstruct(rig, left, right, step=args.step, radius=radius, second_order=not args.affine,
                                      shift=args.moved_subsets, truncate=not args.whole_subsets)
        elapsed = time.perf_counter() - started
        dist, pf = accuracy.distance_to_surface(rec.points[rec.valid], face_R, face_t, shape)
        if args.face == "ict":
            inner = shape.border_distance(pf) > args.border_mm
        else:
            v, ax = face.outline_scale(pf[:, 1], shape)
            inner = (face.regions(pf[:, 0], pf[:, 1], shape) == face.REGIONS["skin"]) & (np.hypot(pf[:, 0] / ax, v) < 0.9)
        d = dist[inner]
        visible = accuracy.visible_skin(rig, face_R, face_t, shape, rec.pixels_left)
        print(f"{args.face} face, {size[0]}x{size[1]}, step {args.step}, radius {radius:2d} ({'affine' if args.affine else 'second order'}): {elapsed:5.1f} s, "
              f"{inner.sum()} inner-skin points, RMS {np.sqrt(np.mean(d**2)):.4f} mm, median |d| "
              f"{np.median(np.abs(d)):.4f} mm, mean {d.mean():+.4f} mm; all {rec.valid.sum()} valid points RMS "
              f"{np.sqrt(np.mean(dist**2)):.4f} mm; {100 * rec.valid[visible].mean():.1f} % of the "
              f"{visible.sum()} grid points on skin both cameras see are valid")
        across = rec.status == validity.STATUS.index("across an opening")  # every other check passed
        print(f"    masked across an opening (a thin untextured band cuts the subset, or untextured regions wider than 5 px cover "
              f"{100 * validity.OPENING_AREA:.0f} % of it): {across[visible].sum()} grid points on skin both cameras see "
              f"({100 * across[visible].mean():.1f} % of it), {across.sum()} in all")
        poor = rec.status == validity.STATUS.index("poor correlation for its neighbours")
        print(f"    masked as far poorer than their neighbours (validity.correlation_outliers): {poor[visible].sum()} "
              f"({100 * poor[visible].mean():.1f} %), {poor.sum()} in all")
        if args.face == "ict":
            angle = accuracy.view_angles(rig, face_R, face_t, shape, rec.pixels_left)
            bins = [(0, 45), (45, 60), (60, 70), (70, 80), (80, 90)]
            print("    coverage by the worse camera's angle to the normal: " + ", ".join(
                f"{lo}-{hi} deg {100 * rec.valid[visible & (angle >= lo) & (angle < hi)].mean():.1f} % of "
                f"{(visible & (angle >= lo) & (angle < hi)).sum()}" for lo, hi in bins)
                + f"; within 70 deg {100 * rec.valid[visible & (angle < 70)].mean():.1f} %")
            a = angle[rec.valid]
            b = shape.border_distance(pf)
            rms = lambda sel: f"{np.sqrt(np.mean(dist[sel] ** 2)):.4f} mm ({sel.sum()})" if sel.any() else "none"
            print("    where the error is, RMS (points) of all valid points: by angle " + ", ".join(
                f"{lo}-{hi} deg {rms((a >= lo) & (a < hi))}" for lo, hi in bins) + f"; seeing no true surface (the "
                f"left ray passes through an opening) {rms(np.isnan(a))}; by distance to the borders " + ", ".join(
                f"{lo}-{hi} mm {rms((b >= lo) & (b < hi))}" for lo, hi in ((0, 2), (2, 5), (5, 8), (8, 12), (12, 999)))
                + f"; the worst 1 % of the inner skin's points hold "
                f"{100 * np.sort(d**2)[::-1][: max(1, len(d) // 100)].sum() / (d**2).sum():.0f} % of its squared error")
            for name, sel in (("valid points within 70 deg", a < 70), ("inner skin within 70 deg", inner & (a < 70))):
                print(f"    {name}: {sel.sum()}, RMS {np.sqrt(np.mean(dist[sel] ** 2)):.4f} mm, max "
                      f"{np.abs(dist[sel]).max():.3f} mm")
            aligned, angle_deg, shift_mm = accuracy.aligned_distance(rec.points[rec.valid], face_R, face_t, shape)
            print(f"    after the rigid motion that best fits them to the true mesh ({angle_deg:.4f} deg, {shift_mm:.4f} mm: "
                  f"the rig frame's pose error, with --calibrated): all valid points RMS "
                  f"{np.sqrt(np.mean(aligned**2)):.4f} mm, inner skin {np.sqrt(np.mean(aligned[inner] ** 2)):.4f} mm")


if __name__ == "__main__":
    main()
