"""The COLMAP workspace's files (layout and use: docs/colmap-workspace.md): its marker, facemodes-workspace.json
(JSON, format facemodes-colmap-workspace), and the readers and writer of COLMAP's own files that the workspace holds:
dense arrays (depth and normal maps) and binary PLY point clouds (fused.ply). The workspace itself (pycolmap's
models, the rendered maps, the fusion) is made by facemodes.measure.colmap_workspace.write_workspace."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .format import Description, Format
from .header import write_header

WORKSPACE_FORMAT = "facemodes-colmap-workspace"
WORKSPACE_VERSION = 1
MARKER = "facemodes-workspace.json"  # written last; a directory holding it may be replaced by a new workspace


def write_marker(directory, facts: dict) -> None:
    """The marker of the workspace being written in `directory` (a temporary folder: the workspace appears whole,
    io.atomic.replacing_dir): its format and version, then `facts` (units, images, rig, counts, conventions)."""
    meta = {}
    write_header(meta, WORKSPACE_FORMAT, WORKSPACE_VERSION, facts)
    (Path(directory) / MARKER).write_text(json.dumps(meta, indent=2) + "\n")


def read_marker(path) -> dict:
    """A workspace's marker (the file, or the workspace folder holding it)."""
    path = Path(path)
    path = path / MARKER if path.is_dir() else path
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable workspace marker ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != WORKSPACE_FORMAT:
        raise ValueError(f"{path}: not a facemodes COLMAP workspace marker")
    return meta


# ---------------------------------------------------------------- COLMAP's own files


def write_colmap_array(path, array: np.ndarray) -> None:
    """COLMAP's dense array file (depth and normal maps): ASCII `width&height&channels&`, then float32
    little-endian in planar order (channel by channel, each row by row)."""
    a = np.asarray(array, np.float32)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3 or 0 in a.shape:
        raise ValueError(f"array of shape {np.shape(array)}: expected (H, W) or (H, W, C)")
    h, w, c = a.shape
    with open(path, "wb") as f:
        f.write(f"{w}&{h}&{c}&".encode("ascii"))
        f.write(np.ascontiguousarray(a.transpose(2, 0, 1)).astype("<f4").tobytes())


def read_colmap_array(path) -> np.ndarray:
    """A COLMAP dense array file as (H, W) for one channel, (H, W, C) otherwise."""
    data = Path(path).read_bytes()
    header, end = [], 0
    for _ in range(3):
        stop = data.index(b"&", end)
        header.append(int(data[end:stop]))
        end = stop + 1
    w, h, c = header
    a = np.frombuffer(data, "<f4", count=w * h * c, offset=end).reshape(c, h, w).transpose(1, 2, 0)
    return np.array(a[..., 0] if c == 1 else a, np.float32)


def read_ply(path) -> dict[str, np.ndarray]:
    """The vertices of a binary little-endian PLY (as COLMAP's fused.ply): {property name: array}."""
    types = {"char": "i1", "uchar": "u1", "int8": "i1", "uint8": "u1", "short": "<i2", "ushort": "<u2",
             "int16": "<i2", "uint16": "<u2", "int": "<i4", "uint": "<u4", "int32": "<i4", "uint32": "<u4",
             "float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8"}
    data = Path(path).read_bytes()
    end = data.index(b"end_header") + len(b"end_header")
    end = data.index(b"\n", end) + 1
    lines = data[:end].decode("ascii").splitlines()
    if lines[0] != "ply" or "format binary_little_endian 1.0" not in lines:
        raise ValueError(f"{path}: not a binary little-endian PLY")
    count, fields, current = 0, [], None
    for line in lines:
        words = line.split()
        if words[:1] == ["element"]:
            current = words[1]
            if current == "vertex":
                count = int(words[2])
            elif not fields:
                raise ValueError(f"{path}: element {current} before the vertices")
        elif words[:1] == ["property"] and current == "vertex":
            if words[1] == "list":
                raise ValueError(f"{path}: list properties in the vertices")
            fields.append((words[2], types[words[1]]))
    vertices = np.frombuffer(data, np.dtype(fields), count=count, offset=end)
    return {name: np.array(vertices[name]) for name, _ in fields}


# ---------------------------------------------------------------- what `facemodes info` says of them


def _describe_marker(path) -> Description:
    meta = read_marker(path)
    return [f"{meta.get('valid_points')} valid points, {meta.get('triangles')} triangles, images "
            f"{meta.get('images')}"], {"rig_backend": meta.get("rig", {}).get("backend")}


def _describe_workspace(folder) -> Description:
    lines, provenance = _describe_marker(Path(folder) / MARKER)
    present = [p for p in ("images", "sparse", "stereo/depth_maps", "stereo/normal_maps", "fused.ply")
               if (Path(folder) / p).exists()]
    held = f"holds {', '.join(present)}" if present else "holds none of COLMAP's folders (images, sparse, stereo)"
    return lines + [held], provenance


FORMATS = (Format(WORKSPACE_FORMAT, "COLMAP workspace marker", _describe_marker, recorded="json"),
           Format("colmap-workspace", "COLMAP workspace", _describe_workspace, marker=MARKER))
