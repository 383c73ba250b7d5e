"""Rendering speed of the phantom: one 1280x1024 image of a face, neutral and expression.

    python bench/phantom.py [--size 1280x1024] [--repeat 3] [--face ict] [--pixel-samples 2]
    python bench/phantom.py --corners [--boards 18]    # ChArUco corners found against their true projections

Prints the per-camera set-up (ray directions through the lens, once per camera and dataset), the per-actor set-up
(real face: the actor's neutral from the kit and its solid speckle; procedural: the neutral surface grid and speckle
texture), the per-take set-up (real face: the expression's vertices; procedural: the expression surface grid,
shared by the take's two images) and the time of one image, each the best of --repeat runs.
"""

import argparse
import time

import numpy as np

from facemodes.capture import expressions, face, ict_face, phantom


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - started)
    return min(times), result


def corners(size, boards):
    """Write a calibration set, detect the ChArUco corners as the calibration stage will (OpenCV's detector, then
    cornerSubPix 5 x 5) and print how many are found and how far they are from the truth."""
    import tempfile
    from pathlib import Path

    import cv2
    import h5py

    board = phantom.Board()
    detector = cv2.aruco.CharucoDetector(board.opencv())
    with tempfile.TemporaryDirectory() as tmp:
        phantom.write_dataset(tmp, seed=0, actors=0, image_size=size, n_boards=boards, chessboard=False)
        errors, found = [], []
        with h5py.File(Path(tmp) / "truth.h5") as f:
            for side in ("left", "right"):
                for i in range(1, boards + 1):
                    image = cv2.imread(str(Path(tmp) / "calibration" / side / f"{i:02d}.png"), cv2.IMREAD_GRAYSCALE)
                    c, ids, _, _ = detector.detectBoard(image)
                    c = cv2.cornerSubPix(image, c.astype(np.float32), (5, 5), (-1, -1),
                                         (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4))
                    truth = f[f"board/calibration/corners_px/{side}/{i:02d}"][()]
                    errors.append(np.linalg.norm(c.reshape(-1, 2) - truth[ids.ravel()], axis=1))
                    found.append(len(ids) / len(truth))
    e = np.concatenate(errors)
    print(f"{2 * boards} views at {size[0]}x{size[1]}: {100 * np.mean(found):.1f} % of corners found "
          f"(fewest in a view {100 * np.min(found):.0f} %); error against truth RMS {np.sqrt(np.mean(e**2)):.3f} px, "
          f"max {e.max():.3f} px")


def real_face(rig, rays, size, t_rays, repeat):
    k = ict_face.kit()
    speckle_mm = 4.5 * rig.face_t[2] / rig.left.K[0, 0]

    def actor():
        v = ict_face.neutral(ict_face.identity_weights(0, 1))
        return v, phantom.MeshSurface.of(v, k.faces), phantom.SolidSpeckle.of(v, 1, speckle_mm)

    t_actor, (v, neutral, speckle) = best(actor, repeat)

    def take():
        d = ict_face.displacement(ict_face.expression_weights("smile", 0, 1, 0))
        return phantom.MeshSurface(v + d, k.faces, neutral.material, neutral.material_normals)

    t_take, surface = best(take, repeat)
    rng = np.random.default_rng(0)
    t_image, _ = best(lambda: phantom.render_mesh(rig, rig.left, surface, speckle, rays, rng), repeat)
    print(f"real face (ICT-FaceKit, {len(v)} vertices, {len(k.faces)} triangles), image size {size[0]}x{size[1]}")
    print(f"per camera (rays):                       {t_rays:6.2f} s")
    print(f"per actor (neutral, solid speckle):      {t_actor:6.2f} s")
    print(f"per take (expression vertices):          {t_take:6.2f} s")
    samples = len(rays.parts) ** 0.5 if isinstance(rays, phantom.PixelRays) else 1
    print(f"per image (ray-triangle casting, shading, {samples:.0f}x{samples:.0f} speckle samples per pixel): "
          f"{t_image:6.2f} s")
    print(f"one image of a take, its share of the take included: {t_image + t_take / 2:6.2f} s")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", default="1280x1024")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--corners", action="store_true")
    p.add_argument("--boards", type=int, default=18)
    p.add_argument("--face", choices=["ict", "procedural"], default="ict")
    p.add_argument("--pixel-samples", type=int, default=phantom.PIXEL_SAMPLES,
                   help="real face: texture samples per pixel and axis (1: at the pixel's centre)")
    args = p.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    if args.corners:
        corners(size, args.boards)
        return
    rig = phantom.make_rig(0, size)
    if args.face == "ict":  # its texture averaged over every pixel's area, as the phantom renders it
        rays_of = (lambda: rig.left.pixel_rays(size, args.pixel_samples)) if args.pixel_samples > 1 else (
            lambda: rig.left.rays(size))
        t_rays, rays = best(rays_of, args.repeat)
        real_face(rig, rays, size, t_rays, args.repeat)
        return
    t_rays, rays = best(lambda: rig.left.rays(size), args.repeat)
    shape = face.actor_shape(1)
    t_neutral, neutral = best(lambda: phantom.face_grids(shape), args.repeat)
    t_texture, albedo = best(lambda: phantom.speckle_texture(shape, 1), args.repeat)
    field = lambda pts: expressions.displacement(pts, "smile", shape, actor_seed=1, take=0)
    t_take, grid = best(lambda: phantom.face_grids(shape, field, neutral=neutral), args.repeat)
    rng = np.random.default_rng(0)
    t_image, _ = best(lambda: phantom.render_face(rig, rig.left, grid, albedo, rays, rng), args.repeat)
    print(f"image size {size[0]}x{size[1]}")
    print(f"per camera (rays):                {t_rays:6.2f} s")
    print(f"per actor (neutral grid, texture): {t_neutral + t_texture:6.2f} s")
    print(f"per take (expression grid):       {t_take:6.2f} s")
    print(f"per image (ray casting, shading): {t_image:6.2f} s")
    print(f"one image of a take, its share of the take's grid included: {t_image + t_take / 2:6.2f} s")


if __name__ == "__main__":
    main()
