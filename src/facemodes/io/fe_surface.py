"""The FE surface, FACE.ply (PLY, mm), with its per-node flag `in_filled_hole`, its repair report FACE.repair.json
(JSON) and the same surface and flag as FACE.vtu beside it (ParaView and VTK drop a PLY's custom properties);
layout in docs/measurement-files.md. Made by facemodes.surface.repair.repair_file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .atomic import replacing_all
from .format import Description, Format
from .mesh import MeshError, point_data_names, read_mesh, write_surface

FLAG = "in_filled_hole"  # 1 at the nodes the repair put in a hole of the measurement


def report_path(path) -> Path:
    """The repair report beside an FE surface: FACE.ply -> FACE.repair.json."""
    return Path(str(path).rsplit(".", 1)[0] + ".repair.json")


def view_path(path) -> Path:
    """The VTU copy beside an FE surface: FACE.ply -> FACE.vtu (None when the surface is a VTU already)."""
    path = Path(path)
    return None if path.suffix.lower() == ".vtu" else path.with_suffix(".vtu")


def fe_surface_paths(path) -> list[Path]:
    """The files of an FE surface set: the surface, its report, its VTU copy (not when the surface is a VTU)."""
    return [p for p in (Path(path), report_path(path), view_path(path)) if p is not None]


def write_fe_surface(path, vertices, faces, in_filled_hole, report: dict) -> None:
    """The FE surface with its flag as point data, its report (what the repair did) and its VTU copy beside it,
    as one set."""
    with replacing_all(*fe_surface_paths(path)) as tmps:
        write_fe_surface_files(tmps, vertices, faces, in_filled_hole, report)


def write_fe_surface_files(paths, vertices, faces, in_filled_hole, report: dict) -> None:
    """The files of an FE surface set written to `paths` (fe_surface_paths' order, e.g. the temporary names of a
    larger set), as they are: for a writer that publishes them with other files as one set."""
    flag = {FLAG: np.asarray(in_filled_hole).astype(np.uint8)}
    write_surface(paths[0], vertices, faces, point_data=flag)
    Path(paths[1]).write_text(json.dumps(report, indent=2) + "\n")
    if len(paths) == 3:
        write_surface(paths[2], vertices, faces, point_data=flag)


def read_filled_flags(path) -> np.ndarray:
    """The per-node `in_filled_hole` flag of an FE surface written by :func:`write_fe_surface`."""
    mesh = read_mesh(path)
    if FLAG not in mesh.point_data:
        raise MeshError(f"{path}: no {FLAG} point data (not written by facemodes repair)")
    return np.asarray(mesh.point_data[FLAG]).astype(bool).ravel()


def read_filled_flags_if_any(path):
    """The surface's `in_filled_hole` flags, or None for a mesh that has none (a lab's own template)."""
    try:
        return read_filled_flags(path)
    except (MeshError, ValueError):
        return None


def read_repair_report(path) -> dict:
    """A repair report (FACE.repair.json, or the report beside the FE surface at `path`)."""
    path = Path(path)
    path = path if path.name.endswith(".repair.json") else report_path(path)
    try:
        report = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable repair report ({exc})") from None
    if not isinstance(report, dict):
        raise ValueError(f"{path}: not a repair report (a JSON object of what the repair did)")
    return report


# ---------------------------------------------------------------- what `facemodes info` says of them


def _is_fe_surface(path) -> bool:
    return FLAG in point_data_names(path)


def _describe_fe_surface(path) -> Description:
    mesh = read_mesh(path)
    flags = read_filled_flags(path)
    triangles = sum(len(c.data) for c in mesh.cells if c.type == "triangle")
    report = report_path(path)
    return [f"{len(mesh.points)} nodes, {triangles} triangles (mm)", f"{int(flags.sum())} nodes in filled holes",
            f"point data: {', '.join(sorted(mesh.point_data))}"], \
        {"repair_report": report.name} if report.is_file() else {}


def _describe_report(path) -> Description:
    return [f"{k}: {v}" for k, v in read_repair_report(path).items() if not isinstance(v, (list, dict))], {}


FORMATS = (Format("fe-surface", "FE surface (facemodes repair)", _describe_fe_surface, suffixes=(".ply", ".vtu"),
                  test=_is_fe_surface),
           Format("repair-report", "repair report", _describe_report, suffixes=(".repair.json",)))
