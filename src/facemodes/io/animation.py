"""An animation from the neutral to an expression: NAME.xdmf, an XDMF time series ParaView opens, and its heavy
data NAME.h5 (HDF5, format facemodes-animation), written as one set; layout in docs/avatar-files.md. The GIF preview
beside them is drawn by facemodes.report.avatar.write_animation."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .atomic import replacing_all
from .format import Description, Format, check_contained, hdf5_attributes
from .header import write_header

ANIMATION_FORMAT = "facemodes-animation"
ANIMATION_VERSION = 1
LAYOUT = ("data0: points (n x 3), data1: triangles (m x 3), data2...: displacement (n x 3) at each frame's time "
          "(0 to 1)")


@dataclass
class Animation:
    vertices: np.ndarray  # (n, 3) mm, the neutral
    faces: np.ndarray  # (m, 3)
    times: np.ndarray  # (frames,) 0 to 1
    displacement: np.ndarray  # (frames, n, 3) mm


def write_animation_xdmf(xdmf, vertices, faces, displacement, frames: int) -> Path:
    """XDMF (`xdmf`) and heavy data (the same name with .h5) of `frames` steps from the neutral (`vertices`) to
    `displacement` (mm); one set, atomic. Returns the heavy data's path."""
    import meshio

    xdmf = Path(xdmf)
    heavy_path = xdmf.with_suffix(".h5")
    steps = np.linspace(0.0, 1.0, frames)
    # meshio puts the heavy data in the working folder, named after the XDMF file (the set's temporary names agree
    # on that): write from inside the folder, then name the final one in the XDMF.
    with replacing_all(xdmf, heavy_path) as (tmp, heavy):
        with contextlib.chdir(xdmf.parent), meshio.xdmf.TimeSeriesWriter(tmp.name) as writer:
            writer.write_points_cells(vertices, [("triangle", np.asarray(faces))])
            for s in steps:
                writer.write_data(float(s), point_data={"displacement": s * displacement})
        # meshio's heavy data has no attributes: say what it is, so that it is a documented facemodes file too.
        with h5py.File(heavy, "a") as f:
            write_header(f.attrs, ANIMATION_FORMAT, ANIMATION_VERSION,
                         {"xdmf_file": xdmf.name, "units": "mm", "frames": frames, "layout": LAYOUT})
        tmp.write_text(tmp.read_text().replace(heavy.name, heavy_path.name))
    return heavy_path


def read_animation(path) -> Animation:
    """The animation of an XDMF file (or of its heavy data, which names it) that write_animation_xdmf wrote, refused
    (one line) unless its data is in HDF5 files beside it, each whole (check_contained), and of one mesh: every
    step's displacement a row per point, finite."""
    import meshio

    path = Path(path)
    if path.suffix.lower() == ".h5":
        with h5py.File(path, "r") as f:
            name = f.attrs.get("xdmf_file")
        if name is None:
            raise ValueError(f"{path}: no xdmf_file attribute (not an animation's heavy data)")
        path = path.with_name(str(name))
    for heavy in _heavy_data(path):
        if not heavy.is_file():
            raise ValueError(f"{path}: its heavy data {heavy.name} is missing")
        with h5py.File(heavy, "r") as f:
            check_contained(f, heavy)
    try:
        with meshio.xdmf.TimeSeriesReader(str(path)) as reader:
            points, cells = reader.read_points_cells()
            steps = [reader.read_data(k) for k in range(reader.num_steps)]
    except (Exception, SystemExit) as exc:  # meshio raises many kinds
        raise ValueError(f"{path}: not a readable XDMF time series ({' '.join(str(exc).split())})") from None
    faces = np.concatenate([c.data for c in cells if c.type == "triangle"]) if cells else np.zeros((0, 3), int)
    if any("displacement" not in data for _, data, _ in steps):
        raise ValueError(f"{path}: a step without point data 'displacement'")
    points = np.asarray(points, float)
    n = len(points)
    for k, (_, data, _) in enumerate(steps):
        if np.shape(data["displacement"]) != (n, 3):
            raise ValueError(f"{path}: step {k}'s displacement is {np.shape(data['displacement'])}, the mesh has "
                             f"{n} points")
    a = Animation(points, faces, np.array([t for t, _, _ in steps], float),
                  np.array([data["displacement"] for _, data, _ in steps], float).reshape(len(steps), n, 3))
    for what, values in (("points", a.vertices), ("times", a.times), ("displacement", a.displacement)):
        if not np.isfinite(values).all():
            raise ValueError(f"{path}: its {what} hold NaN or infinite values")
    if a.faces.size and (a.faces.min() < 0 or a.faces.max() >= n):
        raise ValueError(f"{path}: a triangle names a point outside its {n} points")
    return a


def _heavy_data(xdmf: Path) -> list[Path]:
    """The HDF5 files an XDMF file's data items name, each in its folder: meshio would read a raw binary data item
    (a path the file gives) or heavy data anywhere, so those are refused."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(xdmf).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ValueError(f"{xdmf}: not a readable XDMF file ({exc})") from None
    names = set()
    for item in root.iter("DataItem"):
        kind = item.get("Format", "XML")
        if kind == "XML":
            continue
        if kind != "HDF":
            raise ValueError(f"{xdmf}: a data item in format {kind!r} (data in a file it names) — refused: "
                             f"facemodes reads XDMF data as XML or in HDF5 files beside it")
        name = (item.text or "").strip().split(":")[0]
        if name in ("", ".", "..") or Path(name).name != name:
            raise ValueError(f"{xdmf}: heavy data {name!r} not in its folder — refused")
        names.add(name)
    return [xdmf.resolve().parent / name for name in sorted(names)]


# ---------------------------------------------------------------- what `facemodes info` says of them


def _summary(a: Animation) -> list[str]:
    largest = np.linalg.norm(a.displacement[-1], axis=1).max() if a.displacement.size else 0.0
    return [f"{len(a.times)} frames from {a.times.min() if len(a.times) else 0:g} to "
            f"{a.times.max() if len(a.times) else 0:g} on {len(a.vertices)} nodes, {len(a.faces)} triangles",
            f"largest displacement in the last frame {largest:.3g} mm"]


def _describe_heavy(path) -> Description:
    return _summary(read_animation(path)) + ["the arrays of the XDMF file it names (open that in ParaView)"], \
        hdf5_attributes(path)


def _describe_xdmf(path) -> Description:
    heavy = Path(path).with_suffix(".h5")
    found = "" if heavy.is_file() else " (missing)"
    return _summary(read_animation(path)) + [f"heavy data: {heavy.name}{found}"], {}


def _is_other_heavy_data(path) -> bool:
    """An HDF5 file without a format attribute that an XDMF file beside it names (another program's heavy data)."""
    with h5py.File(path, "r") as f:
        if "format" in f.attrs:
            return False
    return any(path.name in x.read_text(errors="replace") for x in Path(path).parent.glob("*.xdmf"))


def _describe_other(path) -> Description:
    xdmf = [x for x in Path(path).parent.glob("*.xdmf") if Path(path).name in x.read_text(errors="replace")]
    return [f"the arrays of {xdmf[0].name} (open that)"], {}


FORMATS = (Format(ANIMATION_FORMAT, "animation (XDMF heavy data)", _describe_heavy, recorded="hdf5"),
           Format("animation-xdmf", "animation (XDMF time series, ParaView)", _describe_xdmf, suffixes=(".xdmf",)),
           Format("xdmf-heavy-data", "XDMF heavy data", _describe_other, suffixes=(".h5",), test=_is_other_heavy_data))
