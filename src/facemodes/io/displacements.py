"""The displacements file (HDF5): every take of one actor on the modes file's mesh. Layout: docs/coding-files.md.

The same file the repair stage writes and one that users of other 3D-DIC systems can write themselves; a single
take may also come as VTU point data (`displacement`, optionally `valid`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .atomic import replacing
from .format import Datasets, Description, Format, hdf5_attributes, value_range
from .header import write_header

FORMAT = "facemodes-displacements"
FORMAT_VERSION = 1


class DisplacementsFileError(ValueError):
    """A displacements file that is missing, malformed or does not fit the mesh it is used with."""


@dataclass
class Displacements:
    displacement: np.ndarray  # (takes, n, 3) mm, on the modes file's mesh and vertex order
    valid: np.ndarray  # (takes, n) bool: measured there
    takes: list[str]  # "smile/take1", ...
    attrs: dict = field(default_factory=dict)

    def __post_init__(self):
        self.displacement = np.asarray(self.displacement, float)
        if self.displacement.ndim == 2:
            self.displacement = self.displacement[None]
        self.valid = np.broadcast_to(np.asarray(self.valid, bool), self.displacement.shape[:2]).copy()
        self.takes = [str(t) for t in self.takes]
        if len(self.takes) != len(self.displacement):
            raise DisplacementsFileError(f"{len(self.takes)} take names for {len(self.displacement)} takes")

    @property
    def expressions(self) -> list[str]:
        """Per take, the expression part of its name ("smile/take1" -> "smile"; a population's
        "actor2/smile/take1" -> "smile")."""
        return [take_expression(t) for t in self.takes]


# A sequence take's frame as a take of its own: smile/take1#000001 (its expression and actor parse as its take's).
FRAME_MARK = "#"


def take_frame(take: str) -> tuple[str, int | None]:
    """A take name's take and frame number: smile/take1#000002 -> (smile/take1, 2); smile/take1 -> (smile/take1,
    None)."""
    name, mark, frame = take.rpartition(FRAME_MARK)
    return (name, int(frame)) if mark and frame.isdigit() else (take, None)


def take_expression(take: str) -> str:
    """The expression of a take's name: smile/take1 and actor2/smile/take1 (a population's take) -> smile."""
    parts = take.split("/")
    return parts[-2] if len(parts) >= 2 else parts[0]


def take_actor(take: str) -> str | None:
    """The actor of a population's take name (actor2/smile/take1 -> actor2), None for an actor's own take."""
    parts = take.split("/")
    return parts[0] if len(parts) >= 3 else None


def write_displacements(path, d: Displacements) -> None:
    """Atomic write: a temporary name in the same folder, then rename."""
    with replacing(path) as tmp, h5py.File(tmp, "w") as f:
        write_header(f.attrs, FORMAT, FORMAT_VERSION, d.attrs)
        f.create_dataset("displacement", data=d.displacement.astype("<f8"), track_times=False).attrs["units"] = "mm"
        f.create_dataset("valid", data=d.valid, track_times=False)
        f.create_dataset("takes", data=np.array(d.takes, dtype=h5py.string_dtype()), track_times=False)


# The FE surface a displacements file is on (io.modes.mesh_sha256 of its vertices and triangles, as the modes file
# records for its mesh): written by the transfer stage, compared by the readers that are given the modes' one.
MESH_KEY = "fe_mesh_sha256"


def gather_displacements(parts: list[Displacements], attrs: dict | None = None, names=None) -> Displacements:
    """Several displacements files of one mesh (e.g. one per take) as one, takes in the given order; the surface's
    checksum (MESH_KEY) kept when they record one. `names`: the parts' file names, for the errors."""
    names = list(names) if names is not None else [f"part {i + 1}" for i in range(len(parts))]
    if not parts:
        raise DisplacementsFileError("no takes to gather")
    sizes = {p.displacement.shape[1] for p in parts}
    if len(sizes) > 1:
        raise DisplacementsFileError(f"the takes are on meshes of different sizes: {sorted(sizes)} nodes")
    meshes = {p.attrs[MESH_KEY]: n for p, n in zip(parts, names) if MESH_KEY in p.attrs}
    if len(meshes) > 1:
        (a, first), (b, other) = list(meshes.items())[:2]
        raise DisplacementsFileError(f"{other}: on another FE surface than {first} ({MESH_KEY} {str(b)[:12]}... "
                                     f"against {str(a)[:12]}...)")
    seen = {}
    for p, n in zip(parts, names):
        for t in p.takes:
            if t in seen:
                raise DisplacementsFileError(f"{n}: take {t!r} is in {seen[t]} too")
            seen[t] = n
    attrs = dict(attrs or {})
    if meshes:
        attrs[MESH_KEY] = next(iter(meshes))
    return Displacements(np.concatenate([p.displacement for p in parts]), np.concatenate([p.valid for p in parts]),
                         [t for p in parts for t in p.takes], attrs)


def read_displacements_files(paths, n_vertices: int | None = None, mesh_sha256: str | None = None,
                             against: str = "the modes file's mesh") -> Displacements:
    """One or more displacements files (HDF5, or VTU for one take) of one mesh as one (read_displacements'
    checks on each, gather_displacements' across them)."""
    paths = [Path(p) for p in paths]
    parts = [read_displacements(p, n_vertices, mesh_sha256, against) for p in paths]
    if len(parts) == 1:
        return parts[0]
    return gather_displacements(parts, {"displacements_files": json.dumps([str(p) for p in paths])}, names=paths)


def read_displacements(path, n_vertices: int | None = None, mesh_sha256: str | None = None,
                       against: str = "the modes file's mesh") -> Displacements:
    """Read an HDF5 displacements file, or a VTU with point data `displacement` (one take); check it against the
    mesh size when `n_vertices` is given, and against the mesh itself when `mesh_sha256` (io.modes.mesh_sha256 of
    the surface it is used with, named `against` in the error) is given and the file records its own (MESH_KEY)."""
    path = Path(path)
    if not path.is_file():
        raise DisplacementsFileError(f"{path}: no such displacements file")
    if path.suffix.lower() == ".vtu":
        d = _read_vtu(path)
    else:
        try:
            f = h5py.File(path, "r")
        except OSError as exc:
            raise DisplacementsFileError(f"{path}: not an HDF5 file ({exc})") from exc
        with f:
            d = _read_hdf5(Datasets(f, path, DisplacementsFileError))
    if n_vertices is not None and d.displacement.shape[1] != n_vertices:
        raise DisplacementsFileError(
            f"{path}: {d.displacement.shape[1]} vertices per take, the modes file's mesh has {n_vertices}"
        )
    recorded = d.attrs.get(MESH_KEY)
    if mesh_sha256 is not None and recorded is not None and recorded != mesh_sha256:
        raise DisplacementsFileError(f"{path}: carried onto another FE surface than {against} ({MESH_KEY} "
                                     f"{str(recorded)[:12]}... against {mesh_sha256[:12]}...)")
    # A measurement that is not finite is not a measurement.
    d.valid &= np.isfinite(d.displacement).all(axis=-1)
    d.displacement = np.where(d.valid[..., None], d.displacement, 0.0)
    # A take with no measured node has no coordinates (its residual would read 0 %): refused, not coded.
    empty = [t for t, v in zip(d.takes, d.valid) if not v.any()]
    if empty:
        raise DisplacementsFileError(f"{path}: {len(empty)} of {len(d.takes)} takes have no measured node (all "
                                     f"invalid or not finite), first {empty[0]!r}: nothing to code")
    return d


def _read_hdf5(d: Datasets) -> Displacements:
    """The shapes checked against each other before any dataset is read; /valid required: without it a node
    not measured (stored as 0 once read) would count as measured."""
    if "valid" not in d.f:
        raise DisplacementsFileError(f"{d.path}: no dataset /valid (which nodes were measured), which a "
                                     f"displacements file must have")
    d.expect("displacement", ("takes", "n", 3))
    d.expect("valid", ("takes", "n"), "bool")
    d.expect("takes", ("takes",), "text")
    # Not finite where not valid is allowed (not a measurement); where valid it counts as not valid (the
    # format's rule for other systems' files), below.
    return Displacements(d.read("displacement"), d.read("valid"), d.text("takes"),
                         {k: (v.item() if hasattr(v, "item") else v) for k, v in d.f.attrs.items()})


def _read_vtu(path: Path) -> Displacements:
    import meshio

    try:
        mesh = meshio.read(path)
    except (Exception, SystemExit) as exc:
        raise DisplacementsFileError(f"{path}: cannot be read as VTU ({exc})") from exc
    if "displacement" not in mesh.point_data:
        raise DisplacementsFileError(f"{path}: no point data named 'displacement' (has {sorted(mesh.point_data)})")
    disp = np.asarray(mesh.point_data["displacement"], float)
    valid = np.asarray(mesh.point_data.get("valid", np.ones(len(disp))), bool).reshape(-1)
    return Displacements(disp[None], valid[None], [path.stem])


# ---------------------------------------------------------------- what `facemodes info` says of them


def _describe_displacements(path) -> Description:
    d = read_displacements(path)
    magnitude = np.linalg.norm(d.displacement, axis=2)[d.valid]
    return [f"{len(d.takes)} takes on {d.displacement.shape[1]} nodes; valid "
            f"{value_range(100 * d.valid.mean(axis=1), '%')} of the nodes per take",
            f"largest displacement {magnitude.max() if magnitude.size else 0:.3g} mm"], hdf5_attributes(path)


def _is_vtu_take(path) -> bool:
    from .mesh import point_data_names

    return "displacement" in point_data_names(path)


def _describe_vtu_take(path) -> Description:
    d = _read_vtu(Path(path))
    magnitude = np.linalg.norm(d.displacement[0], axis=1)[d.valid[0]]
    return [f"one take on {d.displacement.shape[1]} nodes, {int(d.valid.sum())} valid; largest displacement "
            f"{magnitude.max() if magnitude.size else 0:.3g} mm"], {}


FORMATS = (Format(FORMAT, "displacements", _describe_displacements, recorded="hdf5"),
           Format("displacements-vtu", "surface with a displacement field", _describe_vtu_take, suffixes=(".vtu",),
                  test=_is_vtu_take))
