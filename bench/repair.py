"""The FE surface repaired from the measured neutral, and a take transferred onto it, against the phantom's truth.

    python bench/repair.py [--size 1280x1024] [--step 4] [--radius 8] [--nodes 3000 6000 10000]

Reconstructs the neutral with the true rig (so that calibration error stays out), tracks one smile take, then for
each target node count: repair time, node count, minimum angle, the FE surface's distance to the true surface
over measured nodes, on the skin, and inside filled holes (RMS, max), and the transferred displacement's error at
the valid FE nodes (RMS, max).
"""

import argparse
import time

import numpy as np
from _session import one_take

from facemodes.capture import expressions, face
from facemodes.report import accuracy
from facemodes.io import mesh
from facemodes.measure import reconstruct, track
from facemodes.surface import repair
from facemodes.io.neutral import neutral_mesh


def rms(a):
    return float(np.sqrt(np.mean(np.square(a)))) if len(a) else float("nan")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", default="1280x1024")
    p.add_argument("--step", type=int, default=4)
    p.add_argument("--radius", type=int, default=8)
    p.add_argument("--nodes", type=int, nargs="+", default=[3000, 6000, 10000])
    args = p.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    shape = face.actor_shape(1)
    images, rig, R, t = one_take(size)
    started = time.perf_counter()
    rec = reconstruct.reconstruct(rig, images["neutral_left"], images["neutral_right"], step=args.step,
                                  radius=args.radius)
    vertices, faces = neutral_mesh(rec)
    t_rec = time.perf_counter() - started
    started = time.perf_counter()
    take = track.track(rig, rec, images["neutral_left"], images["take_left"], images["take_right"], radius=args.radius)
    t_track = time.perf_counter() - started
    d_neutral, _ = accuracy.distance_to_surface(vertices, R, t, shape)
    print(f"{size[0]}x{size[1]}, step {args.step} px, subsets {2 * args.radius + 1} px: neutral {len(vertices)} "
          f"points in {t_rec:.0f} s, RMS {rms(d_neutral):.4f} mm to the true surface; take tracked in {t_track:.0f} s")
    for n in args.nodes:
        started = time.perf_counter()
        r = repair.repair(vertices, faces, target_nodes=n)
        t_rep = time.perf_counter() - started
        d, pf = accuracy.distance_to_surface(r.vertices, R, t, shape)
        skin = face.regions(pf[:, 0], pf[:, 1], shape) == face.REGIONS["skin"]
        fill = r.in_filled_hole
        disp, ok = repair.transfer(vertices, faces, take.displacement[rec.valid], take.valid[rec.valid], r.vertices,
                                   fill)
        truth = expressions.displacement((r.vertices - t) @ R, "smile", shape, actor_seed=1, take=0) @ R.T
        e = np.linalg.norm(disp[ok] - truth[ok], axis=1)
        print(f"  target {n}: {len(r.vertices)} nodes in {t_rep:.1f} s, min angle {mesh.min_angles_deg(r.vertices, r.faces).min():.1f} deg, "
              f"{len(r.report.holes_filled)} holes filled; distance to the true surface: measured nodes RMS "
              f"{rms(d[~fill]):.4f} mm (skin {rms(d[~fill & skin]):.4f}), max {np.abs(d[~fill]).max():.3f}; "
              f"filled nodes ({fill.sum()}) RMS {rms(d[fill]):.3f} max {np.abs(d[fill]).max():.3f} mm; transfer: "
              f"{100 * ok.mean():.0f} % valid, error RMS {rms(e):.4f} mm, max {e.max():.3f} mm")


if __name__ == "__main__":
    main()
