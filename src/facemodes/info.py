"""`facemodes info`: what a facemodes file is (its format and version), what it holds, and what made it.

Every file is read with the reader of its own module, so a file that `info` describes is one the pipeline reads,
and a broken one gets that reader's error. Provenance: the HDF5 files' attributes (the package and library
versions, the configuration's checksum, the inputs they were made from); the rig file's backend, board and views.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class FileInfo:
    path: str
    kind: str  # in the user's words: "rig", "modes", "coordinates", ...
    format: str = ""
    format_version: int | None = None
    summary: list[str] = field(default_factory=list)
    provenance: dict = field(default_factory=dict)

    def text(self) -> str:
        head = f"{self.path}: {self.kind}"
        if self.format:
            head += f" ({self.format}" + (f", version {self.format_version})" if self.format_version is not None
                                          else ")")
        lines = [head] + [f"  {s}" for s in self.summary]
        if self.provenance:
            lines.append("  provenance:")
            lines += [f"    {k}: {v}" for k, v in sorted(self.provenance.items())]
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {"path": self.path, "kind": self.kind, "format": self.format, "format_version": self.format_version,
                "summary": self.summary, "provenance": self.provenance}


def _plain(value):
    if isinstance(value, bytes):
        return value.decode(errors="replace")
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value.item() if hasattr(value, "item") else value


def _attrs(path) -> dict:
    import h5py

    with h5py.File(path, "r") as f:
        return {k: _plain(v) for k, v in f.attrs.items()}


def _provenance(attrs: dict) -> dict:
    return {k: v for k, v in attrs.items() if k not in ("format", "format_version")}


def _range(values, unit: str) -> str:
    values = np.asarray(values, float)
    return f"{values.min():.3g} to {values.max():.3g} {unit}" if values.size else "none"


# ---------------------------------------------------------------- HDF5 kinds, by their format attribute


def _modes(path, attrs):
    from .io.modes import read_modes

    b = read_modes(path)
    f = b.frequency_hz
    head = f"{len(b.vertices)} nodes, {len(b.faces)} triangles, {b.n_modes} modes"
    if b.provenance.get("basis") == "laplace-beltrami":
        learned = int(b.provenance.get("learned_directions", 0))
        return "modal basis", [head + ": Laplace-Beltrami eigenfunctions (the generic basis, no shell)"
                               + (f" after {learned} directions learned from the takes" if learned else ""),
                               "membrane frequencies (tension over areal density 1 mm^2/s^2, Hz): "
                               + " ".join(f"{v:.3g}" for v in f[:10]) + (" ..." if len(f) > 10 else ""),
                               f"{len(b.border)} border nodes (held at zero)"]
    return "modal basis", [head, "frequencies (Hz): " + " ".join(f"{v:.1f}" for v in f[:10])
                           + (" ..." if len(f) > 10 else ""),
                           f"thickness {_range(b.thickness, 'mm')}, {len(b.border)} border nodes"]


def _coordinates(path, attrs):
    from .io.coordinates import read_coordinates

    p, takes = read_coordinates(path)
    expressions = sorted(set(t.split("/")[0] for t in takes), key=[t.split("/")[0] for t in takes].index)
    return "coordinates", [f"{len(takes)} takes ({', '.join(expressions)}), {p.coordinates.shape[1]} coordinates "
                           f"each (mm sqrt(t)), method {p.method}",
                           f"residual {_range(100 * p.residual, '%')}, valid {_range(100 * p.valid_fraction, '%')}"]


def _displacements(path, attrs):
    from .io.displacements import read_displacements

    d = read_displacements(path)
    magnitude = np.linalg.norm(d.displacement, axis=2)[d.valid]
    return "displacements", [f"{len(d.takes)} takes on {d.displacement.shape[1]} nodes; valid "
                             f"{_range(100 * d.valid.mean(axis=1), '%')} of the nodes per take",
                             f"largest displacement {magnitude.max() if magnitude.size else 0:.3g} mm"]


def _take(path, attrs):
    from .io.take import read_track

    t = read_track(path)
    measured = np.isfinite(t.vertices[:, 0])
    return "take (tracked)", [f"{int(t.valid.sum())} of {int(measured.sum())} measured neutral points tracked",
                              f"displacement {_range(np.linalg.norm(t.displacement[t.valid], axis=1), 'mm')}"]


def _neutral(path, attrs):
    from .io.neutral import read_neutral

    rec, left = read_neutral(Path(path).parent)
    return "measured neutral", [f"{int(rec.valid.sum())} of {len(rec.valid)} grid points measured "
                                f"(grid {rec.grid_shape[1]} x {rec.grid_shape[0]}), left image "
                                f"{left.shape[1]} x {left.shape[0]} px"]


def _statistics(path, attrs):
    from .io.statistics import read_statistics

    s = read_statistics(path)
    return "expression statistics", [f"{len(s.expressions)} expressions, {s.mean.shape[1]} coordinates each",
                                     *(f"{e}: {n} takes, reliability {r:.3g}" for e, n, r in
                                       zip(s.expressions, s.n_takes, s.reliability))]


def _semantic(path, attrs):
    from .io.semantic import read_semantic

    names, principal, shapes = read_semantic(path)
    return "semantic basis", [f"{len(shapes)} semantic modes on {shapes.shape[1]} nodes, starting from the "
                              f"{len(names)} principal expressions {', '.join(names)}"]


def _truth(path, attrs):
    import h5py

    from .report.accuracy import truth_rig

    rig = truth_rig(path)
    with h5py.File(path, "r") as f:
        actors = list(f["actors"]) if "actors" in f else []
        takes = sum(1 for a in actors for e in f[f"actors/{a}"] if e != "neutral" for _ in f[f"actors/{a}/{e}"])
    return "phantom ground truth", [f"{len(actors)} actors ({', '.join(actors)}), {takes} takes; rig "
                                    f"{rig['image_size'][0]} x {rig['image_size'][1]} px, baseline "
                                    f"{np.linalg.norm(rig['T']):.1f} mm"]


HDF5_KINDS = {"facemodes-modes": _modes, "facemodes-coordinates": _coordinates,
              "facemodes-displacements": _displacements, "facemodes-take": _take, "facemodes-neutral": _neutral,
              "facemodes-statistics": _statistics, "facemodes-semantic": _semantic,
              "facemodes-phantom-truth": _truth}


def _hdf5(path: Path) -> FileInfo:
    attrs = _attrs(path)
    fmt = attrs.get("format")
    if fmt is None:
        xdmf = [x for x in path.parent.glob("*.xdmf") if path.name in x.read_text(errors="replace")]
        if xdmf:
            return FileInfo(str(path), "XDMF heavy data", summary=[f"the arrays of {xdmf[0].name} (open that)"])
        raise ValueError(f"{path}: an HDF5 file without a format attribute: not a facemodes file")
    if fmt not in HDF5_KINDS:
        raise ValueError(f"{path}: HDF5 format {fmt!r} is not one facemodes knows ({', '.join(sorted(HDF5_KINDS))})")
    kind, summary = HDF5_KINDS[fmt](path, attrs)
    version = attrs.get("format_version")
    return FileInfo(str(path), kind, fmt, None if version is None else int(version), summary, _provenance(attrs))


# ---------------------------------------------------------------- JSON, CSV, meshes, folders


def _json(path: Path) -> FileInfo:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not readable JSON ({exc})") from None
    fmt = data.get("format") if isinstance(data, dict) else None
    if fmt == "facemodes-rig":
        from .io.rig import read_rig

        rig = read_rig(path)
        views = rig.get("views", [])
        used = sum(1 for v in views if v.get("used"))
        summary = [f"{rig['image_size'][0]} x {rig['image_size'][1]} px, baseline {np.linalg.norm(rig['T']):.1f} mm",
                   f"RMS {rig['rms_px']:.3f} px, epipolar RMS {rig['epipolar_rms_px']:.3f} px, {used} of "
                   f"{len(views)} views used"]
        prov = {"backend": rig.get("backend"), "board": json.dumps(rig.get("board"), sort_keys=True)}
        left_out = [f"{v['name']} ({v.get('reason') or 'outlier'})" for v in views if not v.get("used")]
        if left_out:
            prov["views_left_out"] = ", ".join(left_out)
        if "mrcal" in rig:
            prov["mrcal_cameramodels"] = json.dumps(rig["mrcal"].get("cameramodels", {}), sort_keys=True)
        return FileInfo(str(path), "rig", fmt, rig["format_version"], summary, prov)
    if fmt == "facemodes-colmap-workspace":
        return FileInfo(str(path), "COLMAP workspace marker", fmt, data.get("format_version"),
                        [f"{data.get('valid_points')} valid points, {data.get('triangles')} triangles, images "
                         f"{data.get('images')}"], {"rig_backend": data.get("rig", {}).get("backend")})
    if path.name.endswith(".repair.json"):
        return FileInfo(str(path), "repair report", summary=[f"{k}: {v}" for k, v in data.items()
                                                             if not isinstance(v, (list, dict))])
    if isinstance(data, dict) and {"type", "rows", "columns"} <= set(data):
        return FileInfo(str(path), "calibration board", summary=[json.dumps(data, sort_keys=True)])
    raise ValueError(f"{path}: JSON without a facemodes format key: not a facemodes file")


def _csv(path: Path) -> FileInfo:
    with open(path, newline="") as f:
        first = f.readline().strip()
    beside = f"provenance: in {path.with_suffix('.h5').name} beside it" if path.with_suffix(".h5").exists() else ""
    if first.startswith("take,expression,"):
        from .io.coordinates import read_coordinates_csv

        p, takes = read_coordinates_csv(path)
        return FileInfo(str(path), "coordinates table (one row per take)",
                        summary=[f"{len(takes)} takes, {p.coordinates.shape[1]} coordinates each (mm sqrt(t))"]
                        + ([beside] if beside else []))
    if first.split("\t")[:5] == ["actor", "expression", "take", "left", "right"]:
        with open(path, newline="") as f:
            sheet = list(csv.DictReader(f, delimiter="\t"))
        actors = sorted({r["actor"] for r in sheet}, key=[r["actor"] for r in sheet].index)
        takes = [r for r in sheet if r["expression"] != "neutral"]
        return FileInfo(str(path), "sample sheet", summary=[
            f"{len(actors)} actors ({', '.join(actors)}), {len(takes)} takes of "
            f"{len({r['expression'] for r in takes})} expressions; image paths relative to the dataset"])
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#"))]
    if first == "expression,n_takes,reliability,mode,frequency_hz,mean,std":
        names = sorted({r[0] for r in rows[1:]})
        return FileInfo(str(path), "expression statistics table",
                        summary=[f"{len(names)} expressions, {len(rows) - 1} rows (expression x mode)"]
                        + ([beside] if beside else []))
    if first == "quantity,where,n,rms_mm,max_mm":
        return FileInfo(str(path), "accuracy against the phantom's truth",
                        summary=[f"{r[0]}, {r[1]}: RMS {float(r[3]):.4f} mm, max {float(r[4]):.3f} mm"
                                 for r in rows[1:]])
    if first.startswith("# leave-one-take-out accuracy"):
        return FileInfo(str(path), "recognition (confusion matrix)", summary=[first.lstrip("# ")])
    raise ValueError(f"{path}: a CSV file facemodes does not write (header {first[:60]!r})")


def _mesh(path: Path) -> FileInfo:
    import meshio

    try:
        mesh = meshio.read(path)
    except Exception as exc:  # meshio raises many kinds
        raise ValueError(f"{path}: not a mesh meshio reads ({exc})") from None
    triangles = sum(len(c.data) for c in mesh.cells if c.type == "triangle")
    data = sorted(mesh.point_data)
    summary = [f"{len(mesh.points)} nodes, {triangles} triangles (mm)"]
    kind = "surface mesh"
    modes = [k for k in data if k.startswith("mode_")]
    if modes:
        kind = "modal basis for ParaView"
        summary.append(f"{len(modes)} mode shapes as point data; frequencies "
                       + ("in its field data" if "frequency_hz" in mesh.field_data else "not in the file"))
    elif "in_filled_hole" in data:
        kind = "FE surface (facemodes repair)"
        summary.append(f"{int(np.asarray(mesh.point_data['in_filled_hole']).astype(bool).sum())} nodes in filled "
                       "holes")
    elif "displacement" in data:
        kind = "surface with a displacement field"
    other = [k for k in data if not k.startswith("mode_")]
    if other:
        summary.append(f"point data: {', '.join(other)}")
    return FileInfo(str(path), kind, summary=summary)


def _folder(path: Path) -> FileInfo:
    from .measure.colmap_workspace import MARKER

    if (path / "neutral.h5").is_file():
        info = describe(path / "neutral.h5")
        info.path = str(path)
        return info
    if (path / MARKER).is_file():
        info = describe(path / MARKER)
        info.path, info.kind = str(path), "COLMAP workspace"
        return info
    raise ValueError(f"{path}: a folder that is neither a reconstruct output nor a COLMAP workspace")


def describe(path) -> FileInfo:
    """What the facemodes file (or reconstruct / COLMAP folder) at `path` is; ValueError when it is none."""
    try:
        return _describe(Path(path))
    except (KeyError, IndexError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: a facemodes file with a part missing or malformed ({type(exc).__name__}: "
                         f"{exc})") from None


def _describe(path: Path) -> FileInfo:
    import h5py

    if path.is_dir():
        return _folder(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".json":
        return _json(path)
    if suffix in (".csv", ".tsv"):
        return _csv(path)
    if suffix in (".ply", ".vtu", ".vtk", ".obj", ".stl", ".off"):
        return _mesh(path)
    if h5py.is_hdf5(path):
        return _hdf5(path)
    raise ValueError(f"{path}: not a file facemodes writes (HDF5, JSON, CSV or a mesh)")
