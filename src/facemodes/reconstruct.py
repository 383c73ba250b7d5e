"""The measured neutral face: rectify, a dense SGBM seed, IC-GN subset refinement, triangulation, a grid mesh.

Measured on the phantom at 1280 x 1024 (step 8 px, 21 px subsets): every valid point within 0.019 mm RMS of the
true surface, the inner skin (within 90 % of the outline) within 0.014 mm, once the quadratic shape function
removes the curvature bias (affine only: 0.058 mm, biased); 96 % of the skin both cameras see is valid
(`python bench/reconstruct.py`). The files (neutral.h5, neutral.ply, left.png) and the
COLMAP workspace: docs/measurement-files.md, docs/colmap-workspace.md.

Points are measured on a regular grid of the rectified left image (every `step` px); each is a subset matched in
the rectified right image, seeded by OpenCV's semi-global block matching and refined by IC-GN (affine, then
quadratic; ZNSSD; bicubic B-spline: facemodes.correlation). A point whose subset has an untextured quarter, whose
correlation is poor (ZNCC below `zncc_min`), whose refinement did not converge or that moved far from its seed is
masked, not invented. Output in the left camera's
frame, mm.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import scipy.ndimage as ndi

from . import correlation


@dataclass
class Rectification:
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    maps_left: tuple
    maps_right: tuple
    size: tuple


def rectification(rig: dict) -> Rectification:
    size = tuple(rig["image_size"])
    K1, d1 = np.array(rig["left"]["K"]), np.array(rig["left"]["dist"])
    K2, d2 = np.array(rig["right"]["K"]), np.array(rig["right"]["dist"])
    R, T = np.array(rig["R"]), np.array(rig["T"]).reshape(3, 1)
    # No zero-disparity constraint: a converging rig keeps the face in view of both rectified images, with
    # different principal points (the disparity then carries their offset, which P2 accounts for).
    R1, R2, P1, P2, *_ = cv2.stereoRectify(K1, d1, K2, d2, size, R, T, flags=0, alpha=0)
    maps_left = cv2.initUndistortRectifyMap(K1, d1, R1, P1, size, cv2.CV_32FC1)
    maps_right = cv2.initUndistortRectifyMap(K2, d2, R2, P2, size, cv2.CV_32FC1)
    return Rectification(R1, R2, P1, P2, maps_left, maps_right, size)


def rectify(rect: Rectification, image: np.ndarray, side: str) -> np.ndarray:
    """The image resampled on the rectified grid by cubic B-spline interpolation (0 outside). Not cv2.remap: its
    cubic kernel and its subpixel positions quantised to 1/32 px bias every match by up to a few hundredths of a
    pixel, which at 1280 x 1024 doubled the neutral's error (0.030 against 0.014 mm RMS on the inner skin,
    bench/reconstruct.py)."""
    maps = rect.maps_left if side == "left" else rect.maps_right
    coefficients = ndi.spline_filter(np.asarray(image, np.float64), order=3, mode="mirror")
    return ndi.map_coordinates(coefficients, [maps[1], maps[0]], order=3, mode="constant", cval=0.0,
                               prefilter=False).astype(np.float32)


def disparity_range(rect: Rectification, near_mm: float, far_mm: float) -> tuple[int, int]:
    """(minDisparity, numDisparities) covering depths near..far, as SGBM wants them (a multiple of 16)."""
    fb = -rect.P2[0, 3]  # f * baseline, px mm
    offset = rect.P1[0, 2] - rect.P2[0, 2]  # the principal points' offset: disparity = fb / Z + offset
    lo, hi = fb / far_mm + offset, fb / near_mm + offset
    start = int(np.floor(lo / 16) * 16)
    return start, int(np.ceil((hi - start) / 16) * 16)


@dataclass
class Reconstruction:
    pixels: np.ndarray  # (n, 2) rectified left grid positions
    matched: np.ndarray  # (n, 2) matched positions in the rectified right image
    points: np.ndarray  # (n, 3) mm, left camera frame (NaN where not valid)
    zncc: np.ndarray  # (n,)
    valid: np.ndarray  # (n,) bool
    grid_shape: tuple  # rows, columns of the grid
    pixels_left: np.ndarray  # (n, 2) the grid points in the original (distorted) left image


def sgbm_seed(left_r: np.ndarray, right_r: np.ndarray, rect: Rectification, near_mm=450.0, far_mm=900.0):
    start, count = disparity_range(rect, near_mm, far_mm)
    block = 7
    sgbm = cv2.StereoSGBM_create(minDisparity=start, numDisparities=count, blockSize=block, P1=8 * block**2,
                                 P2=32 * block**2, uniquenessRatio=5, speckleWindowSize=100, speckleRange=2,
                                 mode=cv2.STEREO_SGBM_MODE_SGBM)
    d = sgbm.compute(np.clip(left_r, 0, 255).astype(np.uint8), np.clip(right_r, 0, 255).astype(np.uint8))
    d = d.astype(np.float32) / 16.0
    d[d < start] = np.nan
    return d


def triangulate(rect: Rectification, left_px: np.ndarray, right_px: np.ndarray) -> np.ndarray:
    """Points (n, 3) in the left camera's frame from rectified correspondences."""
    X = cv2.triangulatePoints(rect.P1, rect.P2, left_px.T.astype(np.float64), right_px.T.astype(np.float64))
    X = (X[:3] / X[3]).T  # rectified left frame
    return X @ rect.R1  # R1^T X: back to the left camera's frame


# From a converged affine match the quadratic shape function converges in 3 to 6 iterations; a subset that needs
# more than 8 straddles a fold or the face's outline, where no smooth warp fits, and comes out wrong with a high
# ZNCC (0.24 mm RMS at 1280 x 1024 against 0.035 mm for the rest, bench/reconstruct.py): masked as not converged.
REFINE_ITERATIONS = 8
# Grey-level standard deviation below which a subset's quarter counts as untextured (8-bit images).
TEXTURE_MIN = 8.0


def reconstruct(rig: dict, left: np.ndarray, right: np.ndarray, step: int = 4, radius: int = 10,
                zncc_min: float = 0.9, max_seed_change_px: float = 2.0, second_order: bool = True,
                log=None) -> Reconstruction:
    say = log or (lambda message: None)
    rect = rectification(rig)
    left_r, right_r = rectify(rect, left, "left"), rectify(rect, right, "right")
    seed = sgbm_seed(left_r, right_r, rect)
    h, w = left_r.shape
    margin = radius + 2
    ys, xs = np.mgrid[margin : h - margin : step, margin : w - margin : step]
    grid_shape = ys.shape
    pixels = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
    d0 = seed[ys.ravel(), xs.ravel()]
    # Texture: a subset with no contrast cannot be matched (eyes, brows, background), and one whose quarter has
    # none straddles the edge of such a region (the outline, eyes, brows), where its warp does not fit either
    # (0.05 mm RMS there against 0.018 mm on the skin): skip both from the start.
    half = radius // 2 + 1
    quarter_std = np.sqrt(np.maximum(cv2.blur(left_r**2, (radius + 1,) * 2) - cv2.blur(left_r, (radius + 1,) * 2) ** 2, 0))
    textured = np.ones(len(pixels), bool)
    for dy in (-half, half):
        for dx in (-half, half):
            textured &= quarter_std[ys.ravel() + dy, xs.ravel() + dx] > TEXTURE_MIN
    todo = np.flatnonzero(np.isfinite(d0) & textured)
    say(f"{len(todo)} of {len(pixels)} grid points seeded by SGBM")
    matched = np.full_like(pixels, np.nan)
    zncc = np.zeros(len(pixels))
    ok = np.zeros(len(pixels), bool)
    fs, gs = correlation.spline(left_r), correlation.spline(right_r)
    fk = correlation.knots_of(fs)  # shared by every chunk and stage (the grid's centres are whole pixels)
    from .progress import progress

    for chunk in progress(np.array_split(todo, max(1, len(todo) // 4000)), desc="reconstruct", unit="chunk"):
        guess = pixels[chunk] - np.column_stack([d0[chunk], np.zeros(len(chunk))])
        m = correlation.icgn(left_r, right_r, pixels[chunk], guess, radius=radius, reference_spline=fs,
                             deformed_spline=gs, reference_knots=fk)
        if second_order:
            m = correlation.icgn(left_r, right_r, pixels[chunk], m, radius=radius, shape="quadratic",
                                 max_iterations=REFINE_ITERATIONS, reference_spline=fs, deformed_spline=gs,
                                 reference_knots=fk)
        matched[chunk] = m.position
        zncc[chunk] = m.zncc
        moved = np.linalg.norm(m.position - guess, axis=1)
        ok[chunk] = m.converged & (m.zncc >= zncc_min) & (moved <= max_seed_change_px) & (np.abs(m.position[:, 1] - pixels[chunk, 1]) < 1.0)
    points = np.full((len(pixels), 3), np.nan)
    points[ok] = triangulate(rect, pixels[ok], matched[ok])
    # Where each grid point lies in the original left image (the tracking stage works there).
    mapx, mapy = rect.maps_left
    pixels_left = np.column_stack([mapx[ys.ravel(), xs.ravel()], mapy[ys.ravel(), xs.ravel()]]).astype(float)
    say(f"{ok.sum()} points valid (ZNCC >= {zncc_min})")
    return Reconstruction(pixels, matched, points, zncc, ok, grid_shape, pixels_left)


def grid_mesh(valid: np.ndarray, grid_shape: tuple) -> np.ndarray:
    """Triangles (m, 3) over the grid, indices into the grid's points, using only valid corners; holes stay open."""
    rows, cols = grid_shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
    return tris[valid[tris].all(axis=1)]


# --- Files: the measured neutral (DIR/neutral.h5, DIR/neutral.ply, DIR/left.png); layout in docs/measurement-files.md.

NEUTRAL_FORMAT = "facemodes-neutral"
NEUTRAL_VERSION = 1


class MeasurementError(ValueError):
    """Measurement input that cannot be used; the message names the file and the problem."""


def read_image_pair(left_path, right_path, rig: dict | None = None, rig_path="rig") -> tuple[np.ndarray, np.ndarray]:
    """Both images of a view, grey 8 bit; refused when missing, unreadable, of different sizes, or of another
    resolution than the rig's."""
    from .calibrate import CalibrationError, read_grey

    images = []
    for path in (left_path, right_path):
        try:
            images.append(read_grey(path))
        except CalibrationError as exc:
            raise MeasurementError(str(exc)) from exc
    for path, image in zip((left_path, right_path), images):
        # A black or constant image has nothing to correlate: say so, not what the matcher makes of it.
        low, high = np.percentile(image[::4, ::4], [1, 99])
        if high - low < 10:
            raise MeasurementError(f"{path}: almost uniform (grey levels {low:.0f} to {high:.0f} on 98 % of it): a "
                                   f"black or constant image has no texture to match (exposure, lens cap, lights?)")
    (h1, w1), (h2, w2) = images[0].shape, images[1].shape
    if (h1, w1) != (h2, w2):
        raise MeasurementError(f"{left_path} is {w1}x{h1} px but {right_path} is {w2}x{h2} px")
    if rig is not None and tuple(rig["image_size"]) != (w1, h1):
        w, h = rig["image_size"]
        raise MeasurementError(f"{left_path} is {w1}x{h1} px but the rig file {rig_path} was calibrated at {w}x{h} px")
    return images[0], images[1]


def neutral_mesh(rec: Reconstruction) -> tuple[np.ndarray, np.ndarray]:
    """The measured neutral as a triangle mesh: its vertices are the valid grid points (in grid order), holes
    left open. Valid points in no triangle (isolated measurements) are first marked not valid in `rec`."""
    in_mesh = np.zeros(len(rec.valid), bool)
    in_mesh[grid_mesh(rec.valid, rec.grid_shape).ravel()] = True
    rec.valid &= in_mesh
    rec.points[~rec.valid] = np.nan
    index = np.full(len(rec.valid), -1)
    index[rec.valid] = np.arange(rec.valid.sum())
    return rec.points[rec.valid], index[grid_mesh(rec.valid, rec.grid_shape)]


NEUTRAL_SET = ("neutral.h5", "neutral.ply", "left.png", "colmap")


def write_neutral(directory, rec: Reconstruction, left_image: np.ndarray, attrs: dict | None = None,
                  also=None) -> None:
    """DIR/neutral.h5 (the measurement grid, which tracking reads), DIR/neutral.ply (the mesh, mm, left camera
    frame) and DIR/left.png (the neutral left image tracking correlates from), and whatever `also(folder)` writes
    (the COLMAP workspace), as one set: made in a temporary folder beside DIR with a manifest, then renamed into
    place (facemodes.atomic.replacing_dir), so DIR never holds files of two runs."""
    import h5py

    from .atomic import replacing_dir
    from .mesh import write_surface

    with replacing_dir(directory, members=NEUTRAL_SET) as folder:
        with h5py.File(folder / "neutral.h5", "w") as f:
            f.attrs["format"], f.attrs["format_version"] = NEUTRAL_FORMAT, NEUTRAL_VERSION
            f.attrs["units"] = "mm, left camera frame (x right, y down, z forward); px"
            for key, value in (attrs or {}).items():
                f.attrs[key] = value
            f.attrs["grid_shape"] = np.array(rec.grid_shape)
            vertices, faces = neutral_mesh(rec)
            for name in ("pixels", "matched", "points", "zncc", "valid", "pixels_left"):
                f.create_dataset(name, data=getattr(rec, name), track_times=False)
        write_surface(folder / "neutral.ply", vertices, faces)
        if not cv2.imwrite(str(folder / "left.png"), left_image):
            raise OSError(f"{directory / 'left.png'}: could not write the image")
        if also is not None:
            also(folder)


def read_neutral(directory) -> tuple[Reconstruction, np.ndarray]:
    """The measurement grid and the neutral left image of a reconstruct output folder, refused unless both are
    of the set written together (its manifest)."""
    import h5py

    from .atomic import SetError, check_set

    directory = Path(directory)
    path = directory / "neutral.h5"
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != NEUTRAL_FORMAT or f.attrs.get("format_version") != NEUTRAL_VERSION:
                raise MeasurementError(f"{path}: not a facemodes neutral file of version {NEUTRAL_VERSION}")
            data = {name: f[name][()] for name in ("pixels", "matched", "points", "zncc", "valid", "pixels_left")}
            grid_shape = tuple(int(v) for v in f.attrs["grid_shape"])
    except (OSError, KeyError) as exc:
        raise MeasurementError(f"{path}: not a readable neutral file ({exc})") from exc
    left = cv2.imread(str(directory / "left.png"), cv2.IMREAD_GRAYSCALE)
    if left is None:
        raise MeasurementError(f"{directory / 'left.png'}: missing or not a readable image")
    try:
        check_set(directory, ("neutral.h5", "left.png"))
    except SetError as exc:
        raise MeasurementError(str(exc)) from exc
    return Reconstruction(grid_shape=grid_shape, **data), left


def measure_neutral(rig_path, left_path, right_path, out_dir, step: int = 4, radius: int = 8, zncc_min: float = 0.9,
                    colmap: bool = True, attrs: dict | None = None, log=None) -> Reconstruction:
    """`facemodes reconstruct`: the rig file and the neutral's two images to DIR/neutral.{h5,ply}, DIR/left.png
    and, with `colmap`, a COLMAP workspace DIR/colmap (docs/colmap-workspace.md)."""
    from .calibrate import CalibrationError, read_rig

    try:
        rig = read_rig(rig_path)
    except CalibrationError as exc:
        raise MeasurementError(str(exc)) from exc
    left, right = read_image_pair(left_path, right_path, rig, rig_path)
    rec = reconstruct(rig, left, right, step=step, radius=radius, zncc_min=zncc_min, log=log)
    if rec.valid.sum() < 3:
        raise MeasurementError(f"{left_path}, {right_path}: no surface could be matched ({rec.valid.sum()} points)")
    also = None
    if colmap:
        from .colmap_workspace import write_workspace

        def also(folder):
            write_workspace(folder / "colmap", rig, left, right, rec, log=log)
    from .calibrate import rig_sha256

    write_neutral(out_dir, rec, left, {"left_image": str(left_path), "right_image": str(right_path),
                                       "rig_file": str(rig_path), "rig_sha256": rig_sha256(rig), "step_px": step, "subset_radius_px": radius,
                                       "zncc_min": zncc_min, **(attrs or {})}, also=also)
    return rec
