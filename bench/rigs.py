"""Reconstruction and tracking on phantom rigs drawn across what a lab would build (vergence 0-25 degrees,
baseline 60-300 mm, the face 400-1,000 mm away: phantom.make_rig), against the phantom's truth.

    python bench/rigs.py [--seeds 1-20] [--size 640x512] [--step 4] [--radius 8] [--face ict|procedural]
                         [--calibrated BOARDS] [--camera-effects [--frames N]]

Per seed: the rig (vergence, baseline, the face's distance), the coverage (the share of grid points on skin that
both cameras see, accuracy.visible_skin, that came out valid; and the package's own face-region figure), the
neutral's distance to the true surface (RMS over every valid point), and one take's (smile) displacement error
(RMS and max over the tracked points, and the tracked share of the neutral's points), and the median of the
neutral's matches' own standard uncertainty (px along the rows: correlation.Match.uncertainty, which noise and low
contrast raise; the floor on what any validity test can reach), and the surface and displacement RMS over the
valid points matched with a subset moved onto the skin (reconstruct.edge_centres) or truncated to it
(validity.skin_subsets, the default; --whole-subsets: not) at its edge and over the rest, and why the visible
skin's lost points were lost (the first check each failed, validity.STATUS), and the coverage and errors over
the skin both cameras see within 60 degrees of its normal (accuracy.view_angles; real face), with the share of the
lost visible skin seen beyond that, and the rig's depth resolution at the face (Z^2 / (f B), mm per px of
disparity) with the surface error after the rigid fit in px of disparity. At the end, over all seeds: the
surface RMS of the points matched with such a subset and of the rest, by their distance to the nearest wide
untextured region in the rectified left image (validity.wide_untextured: the outline, eyes, brows), so that the
two are compared where they lie.
By default the face is the real one (ICT-FaceKit) and the rig is calibrated from the session's 15 ChArUco views,
as a user's run calibrates it: the surface error is given in the calibrated frame and after the rigid motion that
best fits the measured points to the true mesh, with that motion (the frame's own error, degrees and mm) beside.
--face procedural and --calibrated 0 give the analytic face and the true rig (exact-surface checks).
--camera-effects measures every seed twice, with clean images and with the
realistic camera options (camera_effects.REALISTIC: vignetting, gamma, contrast 0.7, lens blur 0.7 px, 3 more
grey levels of noise, JPEG 85), and prints the ratios; with --frames N the realistic camera's images are bursts of
N frames (a held pose, each frame with its own noise; phantom frames), averaged when read, while the clean images
stay single frames.
"""

import argparse
import collections
import time

import numpy as np
import scipy.ndimage as ndi

from _session import session
from facemodes.report import accuracy
from facemodes.measure import reconstruct, stereo, track
from facemodes.io.neutral import neutral_mesh
from facemodes.measure import validity


def measure(seed, size, step, radius, camera, shift=False, truncate=True, frames=1, face_model="ict", boards=15):
    images, rig, R, t, truth = session(size, ("smile",), face_model=face_model, seed=seed, boards=boards,
                                       camera=camera, frames=frames)
    nl, nr, tl, tr = (images[k] for k in ("neutral_left", "neutral_right", "smile_left", "smile_right"))
    shape = truth["shape"]  # FaceShape (procedural) or TrueMesh (real face), in the face's frame
    started = time.perf_counter()
    rec = reconstruct.reconstruct(rig, nl, nr, step=step, radius=radius, shift=shift, truncate=truncate)
    measured = rec.valid.copy()
    neutral_mesh(rec)
    seconds = time.perf_counter() - started
    visible = accuracy.visible_skin(rig, R, t, shape, rec.pixels_left)
    # Why the visible skin's lost points were lost: the first check each failed (validity.STATUS), or isolated
    # from the neutral's mesh.
    lost = collections.Counter("isolated from the mesh" if measured[i] else validity.STATUS[rec.status[i]]
                               for i in np.flatnonzero(visible & ~rec.valid))
    dist, _ = accuracy.distance_to_surface(rec.points[rec.valid], R, t, shape)
    # A calibrated rig's frame is off the true one by the calibration's error: the shape's own error is measured
    # after the rigid motion that best fits it to the truth (the real face's mesh), the frame's beside it.
    fitted = (accuracy.aligned_distance(rec.points[rec.valid], R, t, shape)
              if isinstance(shape, accuracy.TrueMesh) else (dist, 0.0, 0.0))
    # Matched with a subset moved onto the skin, or truncated to it, at its edge.
    moved = np.any(rec.subset_centres() != rec.pixels, axis=1)
    if rec.truncated is not None:
        moved |= rec.truncated
    edge = moved[rec.valid]
    # Each valid point's distance (px) to the nearest wide untextured region, where its subset would be truncated.
    left_r = stereo.rectify(stereo.rectification(rig), nl, "left")
    to_edge = ndi.distance_transform_edt(~validity.wide_untextured(validity.untextured_lines(left_r)))
    px = np.rint(rec.pixels[rec.valid]).astype(int)
    edge_distance = to_edge[px[:, 1], px[:, 0]]
    result = track.track(rig, rec, nl, tl, tr, radius=radius)
    error = np.linalg.norm(result.displacement[result.valid]
                           - truth["fields"]["smile"](result.vertices[result.valid]), axis=1)
    edge_tracked = moved[result.valid]
    rms = lambda e: float(np.sqrt(np.mean(e**2))) if len(e) else float("nan")
    # How obliquely the rig sees each point (the larger of the two cameras' angles to the true normal; real face):
    # the skin a pair sees beyond OBLIQUE_DEG (the cheeks' sides) is what it loses most.
    angle = (accuracy.view_angles(rig, R, t, shape, rec.pixels_left) if isinstance(shape, accuracy.TrueMesh)
             else np.zeros(len(rec.valid)))
    square = angle <= OBLIQUE_DEG
    vergence = np.degrees(np.arccos(np.clip(np.asarray(rig.R)[0, 0], -1, 1)))
    baseline = np.linalg.norm(np.asarray(rig.R).T @ np.asarray(rig.T))
    # The rig's depth resolution at the face: how far one pixel of disparity moves a point there, Z^2 / (f B), mm.
    depth_per_px = t[2] ** 2 / (np.asarray(rig.left.K)[0, 0] * baseline)
    return {"vergence": vergence, "baseline": baseline, "distance": t[2],
            "coverage": 100 * rec.valid[visible].mean(), "visible": int(visible.sum()),
            "face_region": 100 * rec.coverage["coverage"], "valid": int(rec.valid.sum()),
            "surface_rms": float(np.sqrt(np.mean(dist**2))), "fitted_rms": rms(fitted[0]),
            "frame_deg": fitted[1], "frame_mm": fitted[2], "tracked": 100 * result.valid.sum() / rec.valid.sum(),
            "disp_rms": float(np.sqrt(np.mean(error**2))), "disp_max": float(error.max()),
            "scale": rec.seed_report.get("face_scale", rec.seed_report["working_scale"]), "seconds": seconds,
            "uncertainty": float(np.median(rec.uncertainty[rec.valid])), "n_edge": int(edge.sum()),
            "edge_surface_rms": rms(dist[edge]), "rest_surface_rms": rms(dist[~edge]),
            "edge_disp_rms": rms(error[edge_tracked]), "rest_disp_rms": rms(error[~edge_tracked]),
            "edge_distance": edge_distance, "edge": edge, "dist": dist,
            "lost": ", ".join(f"{why} {n}" for why, n in lost.most_common()),
            "square_coverage": 100 * rec.valid[visible & square].mean(), "square_visible": int((visible & square).sum()),
            "lost_oblique": 100 * float(np.mean(~square[visible & ~rec.valid])) if (visible & ~rec.valid).any() else 0.0,
            "square_fitted_rms": rms(fitted[0][square[rec.valid]]),
            "square_disp_rms": rms(error[square[result.valid]]),
            "depth_per_px": depth_per_px, "disparity_error": rms(fitted[0]) / depth_per_px}


OBLIQUE_DEG = 60.0  # beyond it a pair sees the skin too obliquely for its subsets (the lost points' median: ~70 deg)


def line(r):
    return (f"vergence {r['vergence']:4.1f} deg, baseline {r['baseline']:5.1f} mm, face at {r['distance']:5.0f} mm | "
            f"coverage {r['coverage']:5.1f} % of {r['visible']} visible skin points (face region {r['face_region']:5.1f} %) | "
            f"surface {r['surface_rms']:.4f} mm RMS over {r['valid']}, {r['fitted_rms']:.4f} mm after the rigid fit (frame off by "
            f"{r['frame_deg']:.4f} deg, {r['frame_mm']:.4f} mm; matches' median uncertainty {r['uncertainty']:.4f} px) | displacement {r['disp_rms']:.4f} mm RMS, "
            f"max {r['disp_max']:.3f} mm, {r['tracked']:5.1f} % tracked | reconstruct {r['seconds']:4.1f} s | "
            f"{r['n_edge']} valid with a subset moved onto the skin or truncated to it at its edge: surface {r['edge_surface_rms']:.4f} "
            f"(rest {r['rest_surface_rms']:.4f}), displacement {r['edge_disp_rms']:.4f} (rest {r['rest_disp_rms']:.4f}) mm RMS | "
            f"visible skin lost: {r['lost']} | seen within {OBLIQUE_DEG:g} deg of the normal by both cameras: "
            f"coverage {r['square_coverage']:5.1f} % of {r['square_visible']}, surface {r['square_fitted_rms']:.4f} mm "
            f"after the rigid fit, displacement {r['square_disp_rms']:.4f} mm RMS; {r['lost_oblique']:.0f} % of the "
            f"lost visible skin is seen beyond it | depth resolution {r['depth_per_px']:.2f} mm per px of disparity: "
            f"the surface error after the rigid fit is {r['disparity_error']:.3f} px of it")


def seeds(text):
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=seeds, default=seeds("1-20"), help="e.g. 1-20 or 0,3,11")
    p.add_argument("--size", default="640x512")
    p.add_argument("--step", type=int, default=None, help="grid step, px (default 4 at 640 px wide, else 8)")
    p.add_argument("--radius", type=int, default=None, help="subset radius, px (default 8 at 640 px, else 10)")
    p.add_argument("--camera-effects", action="store_true", help="each seed clean and with realistic camera options")
    p.add_argument("--frames", type=int, default=1,
                   help="with --camera-effects: the realistic camera's images as bursts of this many frames, averaged")
    p.add_argument("--moved-subsets", action="store_true",
                   help="points at the skin's edge matched with subsets moved onto it (reconstruct shift=True)")
    p.add_argument("--whole-subsets", action="store_true",
                   help="points at the skin's edge not matched with subsets truncated to it (reconstruct "
                        "truncate=False)")
    p.add_argument("--face", choices=["ict", "procedural"], default="ict",
                   help="the real face (ICT-FaceKit, the default) or the procedural one (its exact surface)")
    p.add_argument("--calibrated", type=int, default=15, metavar="BOARDS",
                   help="calibrate the rig from this many ChArUco views of the session, as the workflow does (the "
                        "default, 15: the workflow's phantom.boards); 0: the true rig")
    args = p.parse_args()
    if args.frames != 1 and not args.camera_effects:
        p.error("--frames: only with --camera-effects (the realistic camera's bursts)")
    size = tuple(int(v) for v in args.size.split("x"))
    step = args.step or (4 if size[0] <= 640 else 8)
    radius = args.radius or (8 if size[0] <= 640 else 10)
    print(f"{size[0]}x{size[1]}, step {step} px, radius {radius} px, {args.face} face, "
          + (f"rig calibrated from {args.calibrated} boards" if args.calibrated else "true rig"), flush=True)
    rows = []
    for seed in args.seeds:
        clean = measure(seed, size, step, radius, None, args.moved_subsets, not args.whole_subsets, 1, args.face,
                        args.calibrated)
        print(f"seed {seed:4d}: {line(clean)}", flush=True)
        rows.append(clean)
        if args.camera_effects:
            real = measure(seed, size, step, radius, "realistic", args.moved_subsets, not args.whole_subsets,
                           args.frames, args.face, args.calibrated)
            burst = f", {args.frames} frames averaged per image" if args.frames > 1 else ""
            print(f"  realistic camera{burst}: {line(real)}", flush=True)
            print(f"  ratios: surface RMS {real['surface_rms'] / clean['surface_rms']:.2f}x, displacement RMS "
                  f"{real['disp_rms'] / clean['disp_rms']:.2f}x; valid fraction {real['coverage'] - clean['coverage']:+.1f} "
                  f"points (coverage), {real['tracked'] - clean['tracked']:+.1f} points (tracked)", flush=True)
    cov = [r["coverage"] for r in rows]
    print(f"over {len(rows)} seeds: vergence {min(r['vergence'] for r in rows):.1f}-{max(r['vergence'] for r in rows):.1f} deg, "
          f"baseline {min(r['baseline'] for r in rows):.0f}-{max(r['baseline'] for r in rows):.0f} mm, distance "
          f"{min(r['distance'] for r in rows):.0f}-{max(r['distance'] for r in rows):.0f} mm; coverage "
          f"{min(cov):.1f}-{max(cov):.1f} % (median {np.median(cov):.1f} %, {sum(c >= 90 for c in cov)} of {len(cov)} "
          f"at 90 % or more); surface RMS {min(r['surface_rms'] for r in rows):.4f}-{max(r['surface_rms'] for r in rows):.4f} mm, "
          f"after the rigid fit {min(r['fitted_rms'] for r in rows):.4f}-{max(r['fitted_rms'] for r in rows):.4f} mm (frame off by "
          f"up to {max(r['frame_deg'] for r in rows):.4f} deg, {max(r['frame_mm'] for r in rows):.4f} mm); "
          f"displacement RMS {min(r['disp_rms'] for r in rows):.4f}-{max(r['disp_rms'] for r in rows):.4f} mm, worst point "
          f"{max(r['disp_max'] for r in rows):.3f} mm", flush=True)
    span = lambda key, f="{:.4f}": f"{f.format(min(r[key] for r in rows))}-{f.format(max(r[key] for r in rows))}"
    print(f"  the skin both cameras see within {OBLIQUE_DEG:g} deg of its normal: coverage "
          f"{span('square_coverage', '{:.1f}')} % (median {np.median([r['square_coverage'] for r in rows]):.1f} %), "
          f"surface {span('square_fitted_rms')} mm after the rigid fit, displacement {span('square_disp_rms')} mm RMS; "
          f"lost visible skin seen beyond it {span('lost_oblique', '{:.0f}')} %", flush=True)
    px = np.median([r["disparity_error"] for r in rows])
    print(f"  depth resolution {span('depth_per_px', '{:.2f}')} mm per px of disparity; the surface error after the "
          f"rigid fit is {span('disparity_error', '{:.3f}')} px of it (median {px:.3f} px): a rig reaches a surface RMS "
          f"of e mm where Z^2 / (f B) <= e / {px:.3f}", flush=True)
    by_distance(rows)


BINS_PX = (0, 4, 8, 12, 16, np.inf)


def by_distance(rows):
    """Over the seeds: surface RMS of the points matched with a subset moved or truncated at the skin's edge, and of
    the rest, by distance to the nearest wide untextured region (px, rectified left image)."""
    d = np.concatenate([r["edge_distance"] for r in rows])
    edge = np.concatenate([r["edge"] for r in rows])
    err = np.concatenate([r["dist"] for r in rows])
    parts = []
    for lo, hi in zip(BINS_PX[:-1], BINS_PX[1:]):
        inside = (d >= lo) & (d < hi)
        cell = lambda sel: (f"{np.sqrt(np.mean(err[sel] ** 2)):.4f} mm ({sel.sum()})" if sel.any() else "none")
        parts.append(f"{lo:g}-{hi:g} px: at the edge {cell(inside & edge)}, rest {cell(inside & ~edge)}")
    print("surface RMS by distance to a wide untextured region, over the seeds: " + "; ".join(parts), flush=True)


if __name__ == "__main__":
    main()
