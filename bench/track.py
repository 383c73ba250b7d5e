"""Accuracy and time of tracking takes against the phantom's true displacement, per expression.

    python bench/track.py [--size 1280x1024] [--step 8] [--radius 8] [--face ict] [--pixel-samples 2] [--calibrated 15]
                          [--camera realistic] [--frames N] [--expressions smile ...]

Per expression (one take of actor 1; the rig calibrated from the session's boards, --calibrated 0: the true one):
tracking time; the displacement error at the tracked points (RMS, median, max, how many above 0.3 mm); and the coverage: of the neutral's grid points on skin that both cameras
see, the share tracked validly in the take, and (real face) the share of those whose skin both cameras still see in
the take (a blink covers the eye, a jaw drop hides and stretches the lips: what the take itself lets one measure);
the shares the opening test (validity.across_opening) and the median test (validity.displacement_outliers) masked; then where the errors are (by view angle, accuracy.view_angles; away from the borders).
--face procedural: the analytic face and its smooth fields (smile only by default). --calibrated, --camera and --frames as in
bench/reconstruct.py.
"""

import argparse
import time

import numpy as np
from _session import add_session_options, session

from facemodes.capture import ict_face, phantom
from facemodes.report import accuracy
from facemodes.measure import reconstruct, track


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", default="1280x1024")
    p.add_argument("--step", type=int, default=8)
    p.add_argument("--radius", type=int, default=8, help="subset radius, px (default: the schema's)")
    p.add_argument("--face", choices=["ict", "procedural"], default="ict")
    add_session_options(p)
    p.add_argument("--expressions", nargs="+", default=None)
    args = p.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    names = args.expressions or (list(ict_face.EXPRESSIONS) if args.face == "ict" else ["smile"])
    images, rig, face_R, face_t, truth = session(size, names, face_model=args.face, pixel_samples=args.pixel_samples,
                                                 boards=args.calibrated, camera=args.camera, frames=args.frames)
    rec = reconstruct.reconstruct(rig, images["neutral_left"], images["neutral_right"], step=args.step,
                                  radius=args.radius, shift=args.moved_subsets, truncate=not args.whole_subsets)
    visible = accuracy.visible_skin(rig, face_R, face_t, truth["shape"], rec.pixels_left)
    if args.face == "ict":
        angle = accuracy.view_angles(rig, face_R, face_t, truth["shape"], rec.pixels_left)
    print(f"{args.face} face, {size[0]}x{size[1]}, step {args.step}, radius {args.radius}: neutral {rec.valid.sum()} "
          f"valid points, {100 * rec.valid[visible].mean():.1f} % of the {visible.sum()} on skin both cameras see")
    for name in names:
        started = time.perf_counter()
        result = track.track(rig, rec, images["neutral_left"], images[f"{name}_left"], images[f"{name}_right"],
                             radius=args.radius)
        elapsed = time.perf_counter() - started
        ok = result.valid  # per grid point, as the neutral's
        true = truth["fields"][name](result.vertices[ok])
        error = np.linalg.norm(result.displacement[ok] - true, axis=1)
        tracked = ok
        line = (f"{name:9s}: tracking {elapsed:5.1f} s; {ok.sum()} of {rec.valid.sum()} tracked; error RMS "
                f"{np.sqrt(np.mean(error**2)):.4f} mm, median {np.median(error):.4f} mm, max {error.max():.3f} mm, "
                f"{(error > 0.3).sum()} over 0.3 mm (true up to {np.linalg.norm(true, axis=1).max():.1f} mm); "
                f"{100 * tracked[visible].mean():.1f} % of the neutral's skin both cameras see tracked")
        if "mesh" in truth:
            V, F = truth["mesh"]
            moved = V + truth["displacement"][name]
            # Where the neutral's visible skin is in the take: its material point on the true neutral, moved.
            pts = rec.points[visible & rec.valid]
            _, tri, bary = phantom.closest_points(pts, V, F)
            still = accuracy.seen_by_both(rig, moved, F, (bary[:, :, None] * moved[F[tri]]).sum(1))
            in_take = np.zeros(len(rec.valid), bool)
            in_take[np.flatnonzero(visible & rec.valid)[still]] = True
            line += (f"; {100 * still.mean():.1f} % of it still seen by both in the take, "
                     f"{100 * tracked[in_take].mean():.1f} % of that tracked")
        line += (f"; masked across an opening: {result.across[visible].sum()} ({100 * result.across[visible].mean():.1f} %"
                 f" of the neutral's skin both cameras see), far poorer than their neighbours: {result.poor[visible].sum()} "
                 f"({100 * result.poor[visible].mean():.1f} %), moving unlike their neighbours (the median test): "
                 f"{result.inconsistent[visible].sum()} ({100 * result.inconsistent[visible].mean():.1f} %)")
        print(line, flush=True)
        if args.face == "ict":
            # Where the errors are: by how obliquely the rig sees the point, and away from the borders. A NaN angle:
            # the grid point's left ray meets no true surface (it looks through the lips' slit, which its subset
            # bridged in the neutral).
            a = angle[ok]
            inner = truth["shape"].border_distance((result.vertices[ok] - face_t) @ face_R) > 5.0
            big = error > 0.3
            good = (a < 70) & inner
            print(f"    over 0.3 mm: {(big & np.isnan(a)).sum()} seeing no true surface, {(big & (a >= 70)).sum()} "
                  f"at 70-90 deg, {(big & (a < 70)).sum()} within 70 deg; RMS 0-60 deg "
                  f"{np.sqrt(np.mean(error[a < 60] ** 2)):.4f}, 60-70 deg "
                  f"{np.sqrt(np.mean(error[(a >= 60) & (a < 70)] ** 2)):.4f}, 70-90 deg "
                  f"{np.sqrt(np.mean(error[a >= 70] ** 2)):.4f} mm; within 70 deg and 5 mm from the borders "
                  f"{good.sum()} points, RMS {np.sqrt(np.mean(error[good] ** 2)):.4f} mm, max {error[good].max():.3f} mm",
                  flush=True)


if __name__ == "__main__":
    main()
