"""The mrcal path of the rig calibration: Debian's mrcal, driven through its command-line tool and /usr/bin/python3.

Debian's mrcal Python module is built for Debian's numpy 1.x, so it is never imported in the project's venv (numpy
2). Instead:

1. the corners OpenCV found (facemodes.measure.calibrate.detect_views: ChArUco or chessboard; mrgingham, mrcal's own
   finder, only reads square N x N chessboards) are written as mrcal's corners cache, a vnlog of `filename x y
   level` rows, one per board corner in mrcal's order (x fastest), `- - -` where a corner was not seen;
2. `mrcal-calibrate-cameras` solves both cameras and their relative pose with LENSMODEL_OPENCV8, its outlier
   rejection and its board-warp estimate, and writes a .cameramodel per camera (with its optimization inputs);
3. this same file, run as a script by /usr/bin/python3, reads the two .cameramodel files and prints as JSON what
   the rig file needs: the intrinsics, the left-to-right transform, every corner's residual and inlier flag, and
   mrcal's projection uncertainty at the image centre.

Run in the venv, this module uses only the standard library and numpy; the mrcal side is `_report` below.
"""

from __future__ import annotations

import functools
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

SYSTEM_PYTHON = "/usr/bin/python3"
TOOL = "mrcal-calibrate-cameras"
LENSMODEL = "LENSMODEL_OPENCV8"  # intrinsics fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6: OpenCV's 8-coefficient model
SIDES = ("left", "right")
INSTALL = "apt-get install mrcal python3-mrcal mrgingham"


class MrcalError(RuntimeError):
    """mrcal is missing or its solve failed; the message says which and how."""


def _env() -> dict:
    """The environment for Debian's Python: nothing of the venv's (PYTHONPATH, VIRTUAL_ENV, user site packages)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "VIRTUAL_ENV"}
    env["PYTHONNOUSERSITE"] = "1"
    return env


def _tool() -> str | None:
    return shutil.which(TOOL) or shutil.which(TOOL, path="/usr/bin")


@functools.cache
def unavailable() -> str | None:
    """Why mrcal cannot be used here (None when it can): its tool and Debian's Python with its module."""
    if _tool() is None:
        return f"{TOOL} not found (Debian: {INSTALL})"
    if not os.access(SYSTEM_PYTHON, os.X_OK):
        return f"{SYSTEM_PYTHON} not found (mrcal's Python module is Debian's: {INSTALL})"
    run = subprocess.run([SYSTEM_PYTHON, "-I", "-c", "import mrcal"], check=False, capture_output=True, text=True,
                         env=_env())
    if run.returncode:
        last = (run.stderr.strip().splitlines() or ["no message"])[-1]
        return f"{SYSTEM_PYTHON} cannot import mrcal ({last}; Debian: {INSTALL})"
    return None


@functools.cache
def version() -> str:
    """The Debian package's version, e.g. 2.2-4+b1."""
    try:
        run = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "mrcal"], check=False, capture_output=True,
                             text=True)
    except OSError:
        return "(version unknown)"
    return run.stdout.strip() if run.returncode == 0 and run.stdout.strip() else "(version unknown)"


def _tail(text: str, n: int = 12) -> str:
    lines = [line for line in text.strip().splitlines() if line.strip()]
    return "\n  ".join(lines[-n:]) or "no message"


def solve(grids: np.ndarray, grid_shape: tuple[int, int], spacing: float, image_size: tuple[int, int],
          focal: tuple[float, float], log=None) -> dict:
    """Calibrate the pair with mrcal-calibrate-cameras from `grids` (n_views, 2 cameras, H * W, 2): the image
    position of every board corner in mrcal's order (index iy * W + ix), NaN where not seen. `spacing`: the
    board's square in the rig's length unit; `focal`: a first guess per camera, px.

    Returns a dict: `version`, `lensmodel`, `intrinsics` (2 x 12), `R`, `T` (left to right), `calobject_warp`,
    `inlier` (n_views, 2, H * W) bool, `error` (n_views, 2, H * W, 2) px (projection - observation; NaN where
    not seen), `uncertainty` (per camera: `distance`, `at_distance_px`, `at_infinity_px`), `cameramodels` (the
    two .cameramodel files' text) and `output` (what the tool printed)."""
    reason = unavailable()
    if reason:
        raise MrcalError(reason)
    say = log or (lambda message: None)
    grids = np.asarray(grids, float)
    n = len(grids)
    W, H = grid_shape
    if grids.shape != (n, 2, W * H, 2):
        raise ValueError(f"corner grids of shape {grids.shape}; expected ({n}, 2, {W * H}, 2)")
    digits = max(3, len(str(n - 1)))
    with tempfile.TemporaryDirectory(prefix="facemodes-mrcal-") as tmp:
        tmp = Path(tmp)
        rows = ["# filename x y level"]
        for k, views in enumerate(grids):
            for side, points in zip(SIDES, views):
                name = f"{side}/frame{k:0{digits}d}.png"  # never read: the cache holds the corners
                rows += [f"{name} - - -" if not np.isfinite(p).all() else f"{name} {p[0]:.6f} {p[1]:.6f} 0"
                         for p in points]
        (tmp / "corners.vnl").write_text("\n".join(rows) + "\n")
        # Paths relative to the temporary folder, the tool's working directory (mrcal's vnlog takes no spaces).
        command = [_tool(), "--corners-cache", "corners.vnl", "--lensmodel", LENSMODEL,
                   "--focal", ",".join(f"{f:.3f}" for f in focal), "--object-spacing", repr(float(spacing)),
                   "--object-width-n", str(W), "--object-height-n", str(H),
                   "--imagersize", str(int(image_size[0])), str(int(image_size[1])), "--outdir", ".",
                   *(f"{side}/frame*.png" for side in SIDES)]
        say(f"mrcal: {TOOL} on {n} views ({LENSMODEL})")
        run = subprocess.run(command, check=False, capture_output=True, text=True, env=_env(), cwd=tmp)
        if run.returncode:
            raise MrcalError(f"{TOOL} failed (exit {run.returncode}):\n  {_tail(run.stderr or run.stdout)}")
        models = [tmp / "camera-0.cameramodel", tmp / "camera-1.cameramodel"]
        if not all(m.is_file() for m in models):
            raise MrcalError(f"{TOOL} wrote no camera models:\n  {_tail(run.stdout + run.stderr)}")
        report = subprocess.run([SYSTEM_PYTHON, "-I", str(Path(__file__).resolve()), *map(str, models)],
                                check=False, capture_output=True, text=True, env=_env(), cwd=tmp)
        if report.returncode:
            raise MrcalError(f"reading mrcal's camera models failed:\n  {_tail(report.stderr)}")
        try:
            out = json.loads(report.stdout)
        except ValueError as exc:
            raise MrcalError(f"reading mrcal's camera models gave no report ({exc}):\n  {_tail(report.stderr)}")
        out["cameramodels"] = [m.read_text() for m in models]
    # mrcal lists the observations by frame and camera; map them back by their (made-up) image names.
    inlier = np.zeros((n, 2, W * H), bool)
    error = np.full((n, 2, W * H, 2), np.nan)
    for obs in out.pop("observations"):
        path = Path(obs["path"])
        k, c = int(re.fullmatch(r"frame(\d+)\.png", path.name).group(1)), SIDES.index(path.parent.name)
        if c != obs["camera"]:
            raise MrcalError(f"mrcal put {path} in camera {obs['camera']}")
        inlier[k, c] = obs["inlier"]
        error[k, c] = obs["error"]
    seen = np.isfinite(grids).all(axis=-1)
    inlier &= seen
    error[~seen] = np.nan
    out.update(inlier=inlier, error=error, version=version(), output=run.stdout)
    return out


# ---------------------------------------------------------------- the mrcal side, run by /usr/bin/python3


def _report(model_paths) -> dict:
    import mrcal

    models = [mrcal.cameramodel(str(p)) for p in model_paths]
    oi = models[0].optimization_inputs()
    observations = oi["observations_board"]  # (n, H, W, 3): x, y, weight (< 0: not seen, or an outlier)
    index = oi["indices_frame_camintrinsics_camextrinsics"]
    cams = index[:, 1]
    p_cam = mrcal.hypothesis_board_corner_positions(**oi)[0]  # every corner in its observing camera's frame
    q = mrcal.project(p_cam, oi["lensmodel"], oi["intrinsics"][cams][:, None, None, :])
    error = q - observations[..., :2]
    inlier = observations[..., 2] > 0
    Rt = [m.extrinsics_Rt_fromref() for m in models]
    Rt_right_left = mrcal.compose_Rt(Rt[1], mrcal.invert_Rt(Rt[0]))  # X_right = R X_left + T
    uncertainty = []
    for c, model in enumerate(models):
        w, h = model.imagersize()
        ray = mrcal.unproject(np.array([(w - 1) / 2, (h - 1) / 2]), *model.intrinsics(), normalize=True)
        distance = float(np.mean(np.linalg.norm(p_cam[cams == c][inlier[cams == c]], axis=-1)))
        uncertainty.append({
            "distance": distance,
            "at_distance_px": float(mrcal.projection_uncertainty(ray * distance, model,
                                                                 what="worstdirection-stdev")),
            "at_infinity_px": float(mrcal.projection_uncertainty(ray, model, atinfinity=True,
                                                                 what="worstdirection-stdev")),
        })
    return {
        "lensmodel": models[0].intrinsics()[0],
        "intrinsics": [m.intrinsics()[1].tolist() for m in models],
        "image_size": [int(v) for v in models[0].imagersize()],
        "R": Rt_right_left[:3].tolist(),
        "T": Rt_right_left[3].tolist(),
        "calobject_warp": None if oi.get("calobject_warp") is None else np.asarray(oi["calobject_warp"]).tolist(),
        "uncertainty": uncertainty,
        "observations": [{"path": str(path), "camera": int(cams[i]), "inlier": inlier[i].ravel().tolist(),
                          "error": error[i].reshape(-1, 2).tolist()} for i, path in enumerate(oi["imagepaths"])],
    }


if __name__ == "__main__":
    json.dump(_report(sys.argv[1:]), sys.stdout)
