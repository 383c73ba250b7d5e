"""The measured neutral's files: DIR/neutral.h5 (the measurement grid), DIR/neutral.ply (the mesh) and DIR/left.png,
written as one set; layout in docs/measurement-files.md."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .format import Datasets, Description, Format, hdf5_attributes
from .header import is_format, write_header


@dataclass
class Reconstruction:
    pixels: np.ndarray  # (n, 2) rectified left grid positions
    matched: np.ndarray  # (n, 2) matched positions in the rectified right image
    points: np.ndarray  # (n, 3) mm, left camera frame (NaN where not valid)
    zncc: np.ndarray  # (n,)
    valid: np.ndarray  # (n,) bool
    grid_shape: tuple  # rows, columns of the grid
    pixels_left: np.ndarray  # (n, 2) the grid points in the original (distorted) left image
    status: np.ndarray | None = None  # (n,) why each point is not valid: an index into STATUS (0: valid)
    seed_report: dict | None = None  # the disparity ranges searched (sgbm_seed)
    coverage: dict | None = None  # the face region and how much of it was measured (face_coverage)
    uncertainty: np.ndarray | None = None  # (n,) px: each match's standard uncertainty along the rows (inf: none)
    # (n, 2) rectified left px: the centre of each point's subset where it is not the point itself (a point at the
    # skin's edge is matched with a subset moved onto the skin); None: every subset centred on its point.
    centres: np.ndarray | None = None
    # (n,) bool: the points matched with their subset truncated to the skin (validity.skin_subsets, which
    # tracking computes again from the neutral left image); None: none.
    truncated: np.ndarray | None = None

    def subset_centres(self) -> np.ndarray:
        """Each grid point's subset centre (n, 2), rectified left px: `centres`, or the points themselves."""
        return self.pixels if self.centres is None else self.centres


def grid_mesh(valid: np.ndarray, grid_shape: tuple) -> np.ndarray:
    """Triangles (m, 3) over the grid, indices into the grid's points, using only valid corners; holes stay open."""
    rows, cols = grid_shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    tris = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
    return tris[valid[tris].all(axis=1)]


NEUTRAL_FORMAT = "facemodes-neutral"


NEUTRAL_VERSION = 1


class MeasurementError(ValueError):
    """Measurement input that cannot be used; the message names the file and the problem."""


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


def write_neutral(directory, rec: Reconstruction, left_image: np.ndarray, attrs: dict | None = None,
                  also=None) -> None:
    """DIR/neutral.h5 (the measurement grid, which tracking reads), DIR/neutral.ply (the mesh, mm, left camera
    frame) and DIR/left.png (the neutral left image tracking correlates from), and whatever `also(folder)` writes
    (the COLMAP workspace), as one set: made in a temporary folder beside DIR with a manifest, then renamed into
    place (facemodes.io.atomic.replacing_dir), so DIR never holds files of two runs."""
    import h5py

    from .atomic import replacing_dir
    from .mesh import write_surface

    with replacing_dir(directory) as folder:
        with h5py.File(folder / "neutral.h5", "w") as f:
            write_header(f.attrs, NEUTRAL_FORMAT, NEUTRAL_VERSION,
                         {"units": "mm, left camera frame (x right, y down, z forward); px", **(attrs or {})})
            f.attrs["grid_shape"] = np.array(rec.grid_shape)
            vertices, faces = neutral_mesh(rec)
            for name in ("pixels", "matched", "points", "zncc", "valid", "pixels_left"):
                f.create_dataset(name, data=getattr(rec, name), track_times=False)
            if rec.uncertainty is not None:  # tracking weighs a displacement by both its ends' certainty
                f.create_dataset("uncertainty", data=np.asarray(rec.uncertainty, float), track_times=False)
            if rec.centres is not None:  # tracking matches each point with the subset its neutral was measured with
                f.create_dataset("subset_centres", data=np.asarray(rec.centres, float), track_times=False)
            if rec.truncated is not None:  # likewise, each point's subset truncated to the skin
                f.create_dataset("subset_truncated", data=np.asarray(rec.truncated, bool), track_times=False)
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
            if not is_format(f.attrs, NEUTRAL_FORMAT, NEUTRAL_VERSION):
                raise MeasurementError(f"{path}: not a facemodes neutral file of version {NEUTRAL_VERSION}")
            data, grid_shape = _read_grid(Datasets(f, path, MeasurementError))
    except OSError as exc:
        raise MeasurementError(f"{path}: not a readable neutral file ({exc})") from exc
    left = cv2.imread(str(directory / "left.png"), cv2.IMREAD_GRAYSCALE)
    if left is None:
        raise MeasurementError(f"{directory / 'left.png'}: missing or not a readable image")
    try:
        check_set(directory, ("neutral.h5", "left.png"))
    except SetError as exc:
        raise MeasurementError(str(exc)) from exc
    return Reconstruction(grid_shape=grid_shape, **data), left


# The grid's datasets: their columns and kinds; the optional ones, absent in files written before them (or when
# every subset is centred, none truncated), with the Reconstruction field each fills.
_GRID = {"pixels": (2, "number"), "matched": (2, "number"), "points": (3, "number"), "zncc": (None, "number"),
         "valid": (None, "bool"), "pixels_left": (2, "number")}
_OPTIONAL = {"uncertainty": ("uncertainty", None, "number"), "subset_centres": ("centres", 2, "number"),
             "subset_truncated": ("truncated", None, "bool")}


def _read_grid(d: Datasets) -> tuple[dict, tuple]:
    """The grid's datasets, one row per grid point (the grid_shape attribute's rows x columns), their shapes
    checked before any is read; the grid positions finite everywhere, the measurements where valid (NaN
    elsewhere: not measured)."""
    shape = d.f.attrs.get("grid_shape")
    if shape is None or np.shape(shape) != (2,) or min(int(v) for v in shape) < 1:
        raise MeasurementError(f"{d.path}: no grid_shape attribute of two positive counts (rows, columns)")
    grid_shape = tuple(int(v) for v in shape)
    d.known("g", grid_shape[0] * grid_shape[1], "its grid_shape attribute (rows x columns)")
    present = [name for name in _OPTIONAL if name in d.f]
    for name, (columns, kind) in _GRID.items():
        d.expect(name, ("g",) if columns is None else ("g", columns), kind)
    for name in present:
        _, columns, kind = _OPTIONAL[name]
        d.expect(name, ("g",) if columns is None else ("g", columns), kind)
    data = {name: d.read(name) for name in _GRID}
    data["valid"] = data["valid"].astype(bool)
    d.finite("pixels", data["pixels"])
    for name in ("matched", "points", "zncc", "pixels_left"):
        d.finite(name, data[name], where=data["valid"])
    for name in present:
        data[_OPTIONAL[name][0]] = d.read(name)
    if "uncertainty" in data:  # inf: no match
        d.finite("uncertainty", data["uncertainty"], allow_inf=True)
    if "centres" in data:
        d.finite("subset_centres", data["centres"])
    if "truncated" in data:
        data["truncated"] = data["truncated"].astype(bool)
    return data, grid_shape


# ---------------------------------------------------------------- what `facemodes info` says of them


def _describe_neutral(path) -> Description:
    rec, left = read_neutral(Path(path).parent)
    return [f"{int(rec.valid.sum())} of {len(rec.valid)} grid points measured (grid {rec.grid_shape[1]} x "
            f"{rec.grid_shape[0]}), left image {left.shape[1]} x {left.shape[0]} px"], hdf5_attributes(path)


def _describe_folder(path) -> Description:
    return _describe_neutral(Path(path) / "neutral.h5")


FORMATS = (Format(NEUTRAL_FORMAT, "measured neutral", _describe_neutral, recorded="hdf5"),
           Format("neutral-folder", "measured neutral", _describe_folder, marker="neutral.h5"))
