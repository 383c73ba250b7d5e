"""The modes file (HDF5): the one place that writes and reads it. Layout: docs/modes-file.md."""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import scipy.sparse as sp

from .atomic import replacing
from .format import Description, Format, hdf5_attributes, value_range
from .header import write_header

@dataclass
class ModalBasis:
    """Mass-orthonormal mode shapes of a shell surface, in the input's vertex order."""

    vertices: np.ndarray  # (n, 3) mm
    faces: np.ndarray  # (m, 3)
    border: np.ndarray  # vertex indices
    thickness: np.ndarray  # (m,) mm
    frequency_hz: np.ndarray  # (k,) ascending
    shapes: np.ndarray  # (k, n, 3) translations, mass-normalised over all DOFs
    rotations: np.ndarray | None  # (k, n, 3) rad, or None when the solver has none
    mass_translational: sp.csr_matrix  # (3n, 3n), DOF order x0 y0 z0 x1 ...
    provenance: dict = field(default_factory=dict)
    stiffness_factor: np.ndarray | None = None  # (m,) the factor on E per face; None = 1 everywhere

    @property
    def n_modes(self) -> int:
        return len(self.frequency_hz)


FORMAT = "facemodes-modes"
FORMAT_VERSION = 1


class ModesFileError(ValueError):
    """A modes file that is missing, of another format or version, or lacks a dataset."""


def mesh_sha256(vertices: np.ndarray, faces: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, "<f8").tobytes())
    h.update(np.ascontiguousarray(faces, "<i8").tobytes())
    return h.hexdigest()


def write_modes(path: str | os.PathLike, basis: ModalBasis, extra_provenance: dict | None = None) -> None:
    """Write `basis` to `path` atomically (a temporary name, then rename), with provenance attributes."""
    opts = dict(track_times=False)
    with replacing(path) as tmp, h5py.File(tmp, "w", track_order=True) as f:
        write_header(f.attrs, FORMAT, FORMAT_VERSION)
        prov = dict(basis.provenance)
        prov.update(extra_provenance or {})
        prov["mesh_sha256"] = mesh_sha256(basis.vertices, basis.faces)
        generic = basis.provenance.get("basis") == "laplace-beltrami"  # no shell: no material, no thickness
        if not generic:
            values = sorted(set(np.round(basis.thickness, 9).tolist()))
            # A smooth thickness field has a value per triangle: its range then, the field itself is
            # mesh/thickness.
            prov["thickness_mm_values"] = json.dumps(values if len(values) <= 16 else [values[0], values[-1]])
            prov["thickness_min_mm"], prov["thickness_max_mm"] = float(values[0]), float(values[-1])
        for key, value in prov.items():
            f.attrs[key] = value if not isinstance(value, (dict, list)) else json.dumps(value, sort_keys=True)
        mesh = f.create_group("mesh")
        mesh.create_dataset("vertices", data=np.asarray(basis.vertices, "<f8"), **opts).attrs["units"] = "mm"
        mesh.create_dataset("faces", data=np.asarray(basis.faces, "<i8"), **opts)
        mesh.create_dataset("border", data=np.asarray(basis.border, "<i8"), **opts)
        mesh.create_dataset("thickness", data=np.asarray(basis.thickness, "<f8"), **opts).attrs["units"] = "mm"
        if basis.stiffness_factor is not None:
            # The factor on Young's modulus per face (material.regions); absent = 1 everywhere.
            mesh.create_dataset("stiffness_factor", data=np.asarray(basis.stiffness_factor, "<f8"),
                                **opts).attrs["units"] = "1"
        modes = f.create_group("modes")
        modes.create_dataset("frequency_hz", data=np.asarray(basis.frequency_hz, "<f8"), **opts).attrs["units"] = "Hz"
        modes.create_dataset("shapes", data=np.asarray(basis.shapes, "<f8"), **opts).attrs["units"] = (
            "1/mm (area-orthonormal)" if generic else "mm per sqrt(t mm^2)")
        if basis.rotations is not None:
            modes.create_dataset("rotations", data=np.asarray(basis.rotations, "<f8"), **opts).attrs["units"] = "rad"
        mass = f.create_group("mass/translational")
        M = sp.csr_matrix(basis.mass_translational)
        M.sort_indices()
        mass.attrs["units"] = "mm^2" if generic else "t"
        mass.attrs["dof_order"] = "x0 y0 z0 x1 y1 z1 ..."
        mass.create_dataset("data", data=M.data.astype("<f8"), **opts)
        mass.create_dataset("indices", data=M.indices.astype("<i8"), **opts)
        mass.create_dataset("indptr", data=M.indptr.astype("<i8"), **opts)
        mass.create_dataset("shape", data=np.asarray(M.shape, "<i8"), **opts)


def read_modes(path: str | os.PathLike) -> ModalBasis:
    path = Path(path)
    if not path.is_file():
        raise ModesFileError(f"{path}: no such modes file")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ModesFileError(f"{path}: not an HDF5 file ({exc})") from exc
    with f:
        if f.attrs.get("format") != FORMAT:
            raise ModesFileError(f"{path}: not a facemodes modes file (format attribute {f.attrs.get('format')!r})")
        version = int(f.attrs.get("format_version", -1))
        if version != FORMAT_VERSION:
            raise ModesFileError(f"{path}: modes file version {version}, this facemodes reads version {FORMAT_VERSION}")
        try:
            g = f["mass/translational"]
            M = sp.csr_matrix((g["data"][()], g["indices"][()], g["indptr"][()]), shape=tuple(g["shape"][()]))
            basis = ModalBasis(
                vertices=f["mesh/vertices"][()],
                faces=f["mesh/faces"][()],
                border=f["mesh/border"][()],
                thickness=f["mesh/thickness"][()],
                frequency_hz=f["modes/frequency_hz"][()],
                shapes=f["modes/shapes"][()],
                rotations=f["modes/rotations"][()] if "modes/rotations" in f else None,
                mass_translational=M,
                provenance={k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()},
                stiffness_factor=f["mesh/stiffness_factor"][()] if "mesh/stiffness_factor" in f else None,
            )
        except KeyError as exc:
            raise ModesFileError(f"{path}: missing dataset ({exc})") from exc
    # The checksum ties coordinates to the mesh they were projected on: it must be there, and be this mesh's.
    recorded = basis.provenance.get("mesh_sha256")
    if recorded is None:
        raise ModesFileError(f"{path}: no mesh_sha256 attribute (written by another program? facemodes modes writes "
                             f"it)")
    if recorded != mesh_sha256(basis.vertices, basis.faces):
        raise ModesFileError(f"{path}: its mesh_sha256 attribute is not the checksum of its /mesh (the mesh was "
                             f"changed after the modes were computed)")
    return basis


def write_vtu(path: str | os.PathLike, basis: ModalBasis) -> None:
    """Mode shapes as VTU point data (mode_001, ...), thickness as cell data and the frequencies as field data
    (`frequency_hz`, one value per mode, in mode order), so ParaView shows them (Information panel, Data Arrays)."""
    import meshio

    width = max(3, len(str(basis.n_modes)))
    point_data = {f"mode_{i + 1:0{width}d}": basis.shapes[i] for i in range(basis.n_modes)}
    mesh = meshio.Mesh(basis.vertices, [("triangle", basis.faces)], point_data=point_data,
                       cell_data={"thickness_mm": [basis.thickness]})
    with replacing(path) as tmp:
        meshio.write(tmp, mesh)
        # meshio's VTU writer drops field data: add the VTK XML FieldData element it leaves out.
        text = tmp.read_text()
        values = " ".join(f"{f:.17g}" for f in np.asarray(basis.frequency_hz, float))
        field = (f'<FieldData>\n<DataArray type="Float64" Name="frequency_hz" NumberOfTuples="{basis.n_modes}" '
                 f'format="ascii">\n{values}\n</DataArray>\n</FieldData>\n')
        if text.count("<UnstructuredGrid>") != 1:
            raise RuntimeError(f"{path}: meshio wrote an unexpected VTU layout; cannot add the frequencies")
        tmp.write_text(text.replace("<UnstructuredGrid>", "<UnstructuredGrid>\n" + field, 1))


# ---------------------------------------------------------------- what `facemodes info` says of them


def _describe_modes(path) -> Description:
    b = read_modes(path)
    f = b.frequency_hz
    first = " ".join(f"{v:.3g}" for v in f[:10]) + (" ..." if len(f) > 10 else "")
    head = f"{len(b.vertices)} nodes, {len(b.faces)} triangles, {b.n_modes} modes"
    if b.provenance.get("basis") == "laplace-beltrami":
        learned = int(b.provenance.get("learned_directions", 0))
        summary = [head + ": Laplace-Beltrami eigenfunctions (the generic basis, no shell)"
                   + (f" after {learned} directions learned from the takes" if learned else ""),
                   f"membrane frequencies (tension over areal density 1 mm^2/s^2, Hz): {first}",
                   f"{len(b.border)} border nodes (held at zero)"]
    else:
        summary = [head, "frequencies (Hz): " + " ".join(f"{v:.1f}" for v in f[:10]) + (" ..." if len(f) > 10 else ""),
                   f"thickness {value_range(b.thickness, 'mm')}, {len(b.border)} border nodes"]
    return summary, hdf5_attributes(path)


def _is_modes_vtu(path) -> bool:
    from .mesh import point_data_names

    return any(name.startswith("mode_") for name in point_data_names(path))


def _describe_vtu(path) -> Description:
    from .mesh import read_mesh

    mesh = read_mesh(path)
    modes = sorted(k for k in mesh.point_data if k.startswith("mode_"))
    triangles = sum(len(c.data) for c in mesh.cells if c.type == "triangle")
    return [f"{len(mesh.points)} nodes, {triangles} triangles (mm)",
            f"{len(modes)} mode shapes as point data; frequencies "
            + ("in its field data" if "frequency_hz" in mesh.field_data else "not in the file")], {}


FORMATS = (Format(FORMAT, "modal basis", _describe_modes, recorded="hdf5"),
           Format("modes-vtu", "modal basis for ParaView", _describe_vtu, suffixes=(".vtu",), test=_is_modes_vtu))
