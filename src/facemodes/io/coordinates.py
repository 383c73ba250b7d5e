"""The coordinates file (HDF5) and its per-take table (CSV): an expression's coordinates in a modal basis;
layout in docs/coding-files.md."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .atomic import replacing
from .displacements import take_expression
from .csv import read_table, write_table
from .format import Datasets, Description, Format, hdf5_attributes, open_hdf5, value_range
from .header import is_format, write_header


@dataclass
class Projection:
    coordinates: np.ndarray  # (takes, k)
    residual: np.ndarray  # (takes,) |V - Q c|_M / |V|_M over the valid nodes
    valid_fraction: np.ndarray  # (takes,)
    condition: np.ndarray  # (takes,) condition number of the fit's normal matrix
    method: str


COORDINATES_FORMAT = "facemodes-coordinates"


COORDINATES_VERSION = 1



def write_coordinates(path, projection: Projection, takes: list[str], frequency_hz=None, attrs=None) -> None:
    """Atomic write of the coordinates file; layout in docs/coding-files.md."""
    with replacing(path) as tmp, h5py.File(tmp, "w") as f:
        write_header(f.attrs, COORDINATES_FORMAT, COORDINATES_VERSION, {"method": projection.method, **(attrs or {})})
        opts = dict(track_times=False)
        f.create_dataset("coordinates", data=projection.coordinates, **opts)
        f.create_dataset("residual", data=projection.residual, **opts)
        f.create_dataset("valid_fraction", data=projection.valid_fraction, **opts)
        f.create_dataset("condition", data=projection.condition, **opts)
        f.create_dataset("takes", data=np.array(takes, dtype=h5py.string_dtype()), **opts)
        if frequency_hz is not None:
            f.create_dataset("frequency_hz", data=np.asarray(frequency_hz), **opts)



def read_coordinates(path) -> tuple[Projection, list[str]]:
    """The coordinates file write_coordinates writes, refused (one line) unless whole: its storage and its
    datasets' shapes checked before they are read, its numbers finite (a condition may be infinite: modes the
    valid nodes do not see)."""
    path = Path(path)
    with open_hdf5(path) as f:
        if not is_format(f.attrs, COORDINATES_FORMAT):
            raise ValueError(f"{path}: not a facemodes coordinates file")
        if "method" not in f.attrs:
            raise ValueError(f"{path}: no method attribute (the projection that made the coordinates)")
        d = Datasets(f, path)
        d.expect("coordinates", ("takes", "k"))
        for name in ("residual", "valid_fraction", "condition"):
            d.expect(name, ("takes",))
        d.expect("takes", ("takes",), "text")
        d.expect("frequency_hz", ("k",), optional=True)
        p = Projection(d.read("coordinates", finite=True), d.read("residual", finite=True),
                       d.read("valid_fraction", finite=True), d.read("condition"), str(f.attrs["method"]))
        d.finite("condition", p.condition, allow_inf=True)
        if "frequency_hz" in f:
            d.read("frequency_hz", finite=True)
        takes = d.text("takes")
    return p, takes


TAKES_CSV_COLUMNS = ("take", "expression", "residual", "valid_fraction", "condition")



def write_coordinates_csv(path, projection: Projection, takes: list[str]) -> None:
    """The coordinates file as a table a spreadsheet, R or pandas opens: one row per take, columns take,
    expression, residual, valid_fraction, condition, then c001 ... (the coordinates, mm sqrt(t)). Numbers are
    written in their shortest exact form, so reading the table back gives the HDF5 file's values bit for bit.
    Atomic; layout in docs/coding-files.md."""
    k = projection.coordinates.shape[1]
    width = max(3, len(str(k)))
    rows = []
    for t, take in enumerate(takes):
        numbers = (projection.residual[t], projection.valid_fraction[t], projection.condition[t],
                   *projection.coordinates[t])
        rows.append([take, take_expression(take), *(repr(float(x)) for x in numbers)])
    write_table(path, [*TAKES_CSV_COLUMNS, *(f"c{i + 1:0{width}d}" for i in range(k))], rows)



SERIES_CSV_COLUMNS = ("take", "frame", "time_s", "mode", "coordinate")


def write_coordinate_series_csv(path, projection: Projection, takes: list[str], time_s) -> None:
    """A sequence's coordinates as a time series in long form (one row per frame and mode: take, frame, time_s,
    mode, coordinate), which R, pandas and plotting tools read as it is; takes are frames (TAKE#000001, ...) and
    time_s their times, s. Atomic; layout in docs/coding-files.md."""
    from .displacements import take_frame

    time_s = np.asarray(time_s, float)
    if len(time_s) != len(takes):
        raise ValueError(f"{path}: {len(time_s)} frame times for {len(takes)} frames")
    rows = []
    for t, name in enumerate(takes):
        take, frame = take_frame(name)
        if frame is None:
            raise ValueError(f"{path}: {name!r} is a take, not a sequence's frame (TAKE#000001)")
        rows += [[take, frame, repr(float(time_s[t])), m + 1, repr(float(c))]
                 for m, c in enumerate(projection.coordinates[t])]
    write_table(path, list(SERIES_CSV_COLUMNS), rows)


def read_coordinate_series_csv(path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The table write_coordinate_series_csv writes: (per frame its take, its time (frames,) s, its coordinates
    (frames, k)), frames in the table's order; refused in one line unless every frame has every mode."""
    rows = read_table(path)
    if not rows or tuple(rows[0]) != SERIES_CSV_COLUMNS:
        raise ValueError(f"{path}: not a facemodes coordinate series table (expected the header "
                         f"{','.join(SERIES_CSV_COLUMNS)})")
    frames: dict = {}
    try:
        for row in rows[1:]:
            frames.setdefault((row[0], int(row[1])), {"time": float(row[2]), "modes": {}})["modes"][int(row[3])] = (
                float(row[4]))
    except (ValueError, IndexError) as exc:
        raise ValueError(f"{path}: a row that is not take, frame, time_s, mode, coordinate ({exc})") from exc
    k = max((max(f["modes"]) for f in frames.values()), default=0)
    if not frames or any(sorted(f["modes"]) != list(range(1, k + 1)) for f in frames.values()):
        raise ValueError(f"{path}: not every frame has the coordinates of modes 1 to {k}")
    keys = list(frames)
    return ([t for t, _ in keys], np.array([frames[key]["time"] for key in keys]),
            np.array([[frames[key]["modes"][m] for m in range(1, k + 1)] for key in keys]))


def read_coordinates_csv(path, method: str = "unknown") -> tuple[Projection, list[str]]:
    """The table write_coordinates_csv writes (the projection's method is not in it: `method`)."""
    path = Path(path)
    rows = read_table(path)
    if not rows or tuple(rows[0][: len(TAKES_CSV_COLUMNS)]) != TAKES_CSV_COLUMNS:
        raise ValueError(f"{path}: not a facemodes per-take coordinates table (expected the header "
                         f"{','.join(TAKES_CSV_COLUMNS)},c001,...)")
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(rows[0]):
            raise ValueError(f"{path}, line {line}: {len(row)} values, the header has {len(rows[0])}")
    try:
        values = np.array([[float(x) for x in row[2:]] for row in rows[1:]]).reshape(len(rows) - 1, -1)
    except ValueError as exc:
        raise ValueError(f"{path}: a value that is not a number ({exc})") from None
    p = Projection(values[:, 3:], values[:, 0], values[:, 1], values[:, 2], method)
    return p, [row[0] for row in rows[1:]]



def gather_coordinates(paths) -> tuple[Projection, list[str], np.ndarray | None]:
    """Per-take coordinates files stacked into one, in the given order (the actor's file); they must come from the
    same basis: the same number of coordinates, method and frequencies."""
    parts, names, frequency = [], [], None
    for path in paths:
        p, takes = read_coordinates(path)
        with h5py.File(path, "r") as f:
            hz = f["frequency_hz"][()] if "frequency_hz" in f else None
        if parts:
            first = parts[0]
            same_basis = p.coordinates.shape[1] == first.coordinates.shape[1] and p.method == first.method and (
                (hz is None) == (frequency is None) and (hz is None or np.array_equal(hz, frequency)))
            if not same_basis:
                raise ValueError(f"{path}: coordinates in another basis than {paths[0]} "
                                 f"({p.coordinates.shape[1]} {p.method} coordinates against "
                                 f"{first.coordinates.shape[1]} {first.method})")
        else:
            frequency = hz
        parts.append(p)
        names += takes
    if not parts:
        raise ValueError("no coordinates files to gather")
    joined = Projection(*(np.concatenate([getattr(p, k) for p in parts]) for k in
                          ("coordinates", "residual", "valid_fraction", "condition")), parts[0].method)
    return joined, names, frequency


# ---------------------------------------------------------------- what `facemodes info` says of them


def _describe_coordinates(path) -> Description:
    p, takes = read_coordinates(path)
    expressions = list(dict.fromkeys(take_expression(t) for t in takes))
    return [f"{len(takes)} takes ({', '.join(expressions)}), {p.coordinates.shape[1]} coordinates each "
            f"(mm sqrt(t)), method {p.method}",
            f"residual {value_range(100 * p.residual, '%')}, valid {value_range(100 * p.valid_fraction, '%')}"
            ], hdf5_attributes(path)


def _describe_table(path) -> Description:
    p, takes = read_coordinates_csv(path)
    beside = Path(path).with_suffix(".h5")
    return [f"{len(takes)} takes, {p.coordinates.shape[1]} coordinates each (mm sqrt(t))"] + (
        [f"provenance: in {beside.name} beside it"] if beside.exists() else []), {}


def _describe_series(path) -> Description:
    rows = read_table(path)[1:]
    takes = list(dict.fromkeys(r[0] for r in rows))
    frames = {(r[0], r[1]) for r in rows}
    times = [float(r[2]) for r in rows]
    return [f"{len(takes)} sequence take{'s' if len(takes) != 1 else ''} ({', '.join(takes)}), {len(frames)} frames "
            f"over {max(times) - min(times):.2f} s, {max(int(r[3]) for r in rows)} coordinates per frame "
            f"(mm sqrt(t))"], {}


FORMATS = (Format(COORDINATES_FORMAT, "coordinates", _describe_coordinates, recorded="hdf5"),
           Format("coordinates-table", "coordinates table (one row per take)", _describe_table,
                  first_line=",".join(TAKES_CSV_COLUMNS[:2]) + ","),
           Format("coordinate-series-table", "coordinates as a time series (one row per frame and mode)",
                  _describe_series, first_line=",".join(SERIES_CSV_COLUMNS)))
