"""The take file (HDF5), one row per vertex of the measured neutral (DIR/neutral.ply); docs/measurement-files.md."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .format import Datasets, Description, Format, hdf5_attributes, value_range
from .header import is_format, write_header
from .neutral import MeasurementError, Reconstruction


@dataclass
class Track:
    vertices: np.ndarray  # (n, 3) the neutral's measured points (NaN where the neutral is not valid)
    displacement: np.ndarray  # (n, 3) mm
    quality: np.ndarray  # (n,) the worse ZNCC of the two matches
    valid: np.ndarray  # (n,) bool
    across: np.ndarray | None = None  # (n,) bool: matched, but masked across an opening (validity.across_opening)
    poor: np.ndarray | None = None  # (n,) bool: matched, but masked as far poorer than its neighbours
    inconsistent: np.ndarray | None = None  # (n,) bool: matched, but moving unlike its neighbours (median test)


TAKE_FORMAT = "facemodes-take"


TAKE_VERSION = 1


def write_track(path, result: Track, neutral: Reconstruction, attrs: dict | None = None) -> None:
    """`/vertices` (n, 3) mm, `/displacement` (n, 3) mm, `/quality` (n) ZNCC, `/valid` (n) bool, n the neutral
    mesh's vertex count (its valid grid points, in order). Atomic."""
    import h5py

    from .atomic import replacing

    rows = neutral.valid
    with replacing(path) as tmp, h5py.File(tmp, "w") as f:
        write_header(f.attrs, TAKE_FORMAT, TAKE_VERSION,
                     {"units": "mm, left camera frame (x right, y down, z forward)", **(attrs or {})})
        f.create_dataset("vertices", data=result.vertices[rows], track_times=False).attrs["units"] = "mm"
        f.create_dataset("displacement", data=result.displacement[rows], track_times=False).attrs["units"] = "mm"
        f.create_dataset("quality", data=result.quality[rows], track_times=False)
        f.create_dataset("valid", data=result.valid[rows], track_times=False)


def read_track(path) -> Track:
    """The take file write_track writes, refused (MeasurementError, one line) unless whole: its storage and its
    datasets' shapes checked before they are read, /valid present, and the valid rows finite (the others are not
    measurements: NaN or 0)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            if not is_format(f.attrs, TAKE_FORMAT, TAKE_VERSION):
                raise MeasurementError(f"{path}: not a facemodes take file of version {TAKE_VERSION}")
            d = Datasets(f, path, MeasurementError)
            d.expect("vertices", ("n", 3))
            d.expect("displacement", ("n", 3))
            d.expect("quality", ("n",))
            d.expect("valid", ("n",), "bool")  # without it an untracked row (displacement 0) would read as tracked
            valid = d.read("valid").astype(bool)
            track = Track(d.read("vertices"), d.read("displacement"), d.read("quality"), valid)
            for name in ("vertices", "displacement", "quality"):
                d.finite(name, getattr(track, name), where=valid)
            return track
    except OSError as exc:
        raise MeasurementError(f"{path}: not a readable take file ({exc})") from exc


# ---------------------------------------------------------------- what `facemodes info` says of them


def _describe_take(path) -> Description:
    t = read_track(path)
    measured = np.isfinite(t.vertices[:, 0])
    return [f"{int(t.valid.sum())} of {int(measured.sum())} measured neutral points tracked",
            f"displacement {value_range(np.linalg.norm(t.displacement[t.valid], axis=1), 'mm')}"
            ], hdf5_attributes(path)


FORMATS = (Format(TAKE_FORMAT, "take (tracked)", _describe_take, recorded="hdf5"),)
