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


SEQUENCE_FORMAT = "facemodes-take-sequence"
SEQUENCE_VERSION = 1


@dataclass
class SequenceTrack:
    """A sequence take tracked frame by frame, each frame against the neutral."""

    vertices: np.ndarray  # (n, 3) the neutral's measured points, mm (NaN where the neutral is not valid)
    displacement: np.ndarray  # (frames, n, 3) mm
    quality: np.ndarray  # (frames, n) the worse ZNCC of the two matches
    valid: np.ndarray  # (frames, n) bool
    time_s: np.ndarray  # (frames,) s from the first frame


def write_sequence_track(path, frames: list[Track], time_s, neutral: Reconstruction,
                         attrs: dict | None = None) -> None:
    """`/vertices` (n, 3) mm, `/displacement` (frames, n, 3) mm, `/quality` (frames, n) ZNCC, `/valid` (frames, n)
    bool, `/time_s` (frames,) s; n the neutral mesh's vertex count, as in the take file. Atomic."""
    import h5py

    from .atomic import replacing

    rows = neutral.valid
    stack = lambda name: np.stack([getattr(t, name)[rows] for t in frames])
    with replacing(path) as tmp, h5py.File(tmp, "w") as f:
        write_header(f.attrs, SEQUENCE_FORMAT, SEQUENCE_VERSION,
                     {"units": "mm, left camera frame (x right, y down, z forward); s", **(attrs or {})})
        f.create_dataset("vertices", data=frames[0].vertices[rows], track_times=False).attrs["units"] = "mm"
        f.create_dataset("displacement", data=stack("displacement"), track_times=False).attrs["units"] = "mm"
        f.create_dataset("quality", data=stack("quality"), track_times=False)
        f.create_dataset("valid", data=stack("valid"), track_times=False)
        f.create_dataset("time_s", data=np.asarray(time_s, float), track_times=False).attrs["units"] = "s"


def read_sequence_track(path) -> SequenceTrack:
    """The sequence take file write_sequence_track writes, refused (MeasurementError, one line) unless whole, as
    read_track refuses a take file."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            if not is_format(f.attrs, SEQUENCE_FORMAT, SEQUENCE_VERSION):
                raise MeasurementError(f"{path}: not a facemodes sequence take file of version {SEQUENCE_VERSION}")
            d = Datasets(f, path, MeasurementError)
            d.expect("vertices", ("n", 3))
            d.expect("displacement", ("frames", "n", 3))
            d.expect("quality", ("frames", "n"))
            d.expect("valid", ("frames", "n"), "bool")
            d.expect("time_s", ("frames",))
            valid = d.read("valid").astype(bool)
            track = SequenceTrack(d.read("vertices"), d.read("displacement"), d.read("quality"), valid,
                                  d.read("time_s"))
            d.finite("vertices", track.vertices, where=valid.any(axis=0))
            for name in ("displacement", "quality"):
                d.finite(name, getattr(track, name), where=valid)
            d.finite("time_s", track.time_s)
            return track
    except OSError as exc:
        raise MeasurementError(f"{path}: not a readable sequence take file ({exc})") from exc


# ---------------------------------------------------------------- what `facemodes info` says of them


def _describe_take(path) -> Description:
    t = read_track(path)
    measured = np.isfinite(t.vertices[:, 0])
    return [f"{int(t.valid.sum())} of {int(measured.sum())} measured neutral points tracked",
            f"displacement {value_range(np.linalg.norm(t.displacement[t.valid], axis=1), 'mm')}"
            ], hdf5_attributes(path)


def _describe_sequence(path) -> Description:
    t = read_sequence_track(path)
    measured = int(np.isfinite(t.vertices[:, 0]).sum())
    share = t.valid.sum(axis=1) / max(measured, 1)
    rate = f", {(len(t.time_s) - 1) / t.time_s[-1]:.1f} frames/s" if len(t.time_s) > 1 and t.time_s[-1] > 0 else ""
    return [f"{len(t.time_s)} frames over {t.time_s[-1]:.2f} s{rate}",
            f"{measured} measured neutral points; tracked per frame {value_range(100 * share, '%')}",
            f"displacement {value_range(np.linalg.norm(t.displacement[t.valid], axis=1), 'mm')}"
            ], hdf5_attributes(path)


FORMATS = (Format(TAKE_FORMAT, "take (tracked)", _describe_take, recorded="hdf5"),
           Format(SEQUENCE_FORMAT, "sequence take (tracked frame by frame)", _describe_sequence, recorded="hdf5"))
