"""The modes file (HDF5): the one place that writes and reads it. Layout: docs/modes-file.md."""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import h5py
import numpy as np
import scipy.sparse as sp

from .atomic import replacing
from .format import Datasets, Description, Format, hdf5_attributes, value_range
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
# 2: the basis_sha256 attribute. Version 1 files (without it) are still read, with the checks that need no checksum.
FORMAT_VERSION = 2
READ_VERSIONS = (1, 2)


class ModesFileError(ValueError):
    """A modes file that is missing, of another format or version, lacks a dataset, or was changed after it was
    written."""


def mesh_sha256(vertices: np.ndarray, faces: np.ndarray) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, "<f8").tobytes())
    h.update(np.ascontiguousarray(faces, "<i8").tobytes())
    return h.hexdigest()


def basis_sha256(basis: ModalBasis) -> str:
    """Checksum of what the basis means on its mesh (mesh_sha256 covers the mesh): its kind (the `basis`
    attribute), frequencies, shapes, rotations, border, thickness, stiffness factor and mass matrix, each with its
    name and shape, as written (float64, int64; the mass in sorted CSR)."""
    M = sp.csr_matrix(basis.mass_translational)
    M = M if M.has_sorted_indices else M.sorted_indices()
    h = hashlib.sha256(f"basis {basis.provenance.get('basis', '')}\0".encode())
    for name, values, dtype in (
            ("frequency_hz", basis.frequency_hz, "<f8"), ("shapes", basis.shapes, "<f8"),
            ("rotations", basis.rotations, "<f8"), ("border", basis.border, "<i8"),
            ("thickness", basis.thickness, "<f8"), ("stiffness_factor", basis.stiffness_factor, "<f8"),
            ("mass/data", M.data, "<f8"), ("mass/indices", M.indices, "<i8"), ("mass/indptr", M.indptr, "<i8"),
            ("mass/shape", M.shape, "<i8")):
        h.update(f"{name}\0".encode())
        if values is None:  # absent, not empty: a file without rotations is not one with none
            h.update(b"absent\0")
            continue
        values = np.ascontiguousarray(values, dtype)
        h.update(np.asarray(values.shape, "<i8").tobytes())
        h.update(values)  # its bytes, without a copy
    return h.hexdigest()


def write_modes(path: str | os.PathLike, basis: ModalBasis, extra_provenance: dict | None = None) -> None:
    """Write `basis` to `path` atomically (a temporary name, then rename), with provenance attributes."""
    opts = dict(track_times=False)
    with replacing(path) as tmp, h5py.File(tmp, "w", track_order=True) as f:
        write_header(f.attrs, FORMAT, FORMAT_VERSION)
        prov = dict(basis.provenance)
        prov.update(extra_provenance or {})
        prov["mesh_sha256"] = mesh_sha256(basis.vertices, basis.faces)
        prov["basis_sha256"] = basis_sha256(replace(basis, provenance=prov))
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
    """The modes file at `path`, refused (ModesFileError, one line) unless whole: its storage and every dataset's
    shape checked before it is read, its numbers finite, its indices in range, and its checksums those of its
    mesh (mesh_sha256) and of its modes (basis_sha256; a version 1 file has none: its shapes' mass norms
    instead)."""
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
        if version not in READ_VERSIONS:
            raise ModesFileError(f"{path}: modes file version {version}, this facemodes reads versions "
                                 f"{', '.join(map(str, READ_VERSIONS))}")
        basis = _read_basis(Datasets(f, path, ModesFileError))
    # The checksum ties coordinates to the mesh they were projected on: it must be there, and be this mesh's.
    recorded = basis.provenance.get("mesh_sha256")
    if recorded is None:
        raise ModesFileError(f"{path}: no mesh_sha256 attribute (written by another program? facemodes modes writes "
                             f"it)")
    if recorded != mesh_sha256(basis.vertices, basis.faces):
        raise ModesFileError(f"{path}: its mesh_sha256 attribute is not the checksum of its /mesh (the mesh was "
                             f"changed after the modes were computed)")
    if version == 1:
        _check_mass_norms(path, basis)
        return basis
    recorded = basis.provenance.get("basis_sha256")
    if recorded is None:
        raise ModesFileError(f"{path}: no basis_sha256 attribute (written by another program? facemodes modes "
                             f"writes it)")
    if recorded != basis_sha256(basis):
        raise ModesFileError(f"{path}: its basis_sha256 attribute is not the checksum of its modes, thickness and "
                             f"mass (/modes, /mesh/border, /mesh/thickness, /mesh/stiffness_factor, /mass or the basis "
                             f"attribute were changed after the modes were computed); run facemodes modes again")
    return basis


def _read_basis(d: Datasets) -> ModalBasis:
    """The datasets' shapes checked against each other before any is read (n nodes, m triangles, k modes), then
    read: the numbers finite, the indices in range, the mass matrix a 3n x 3n CSR."""
    d.expect("mesh/vertices", ("n", 3))
    d.expect("mesh/faces", ("m", 3), "integer")
    d.expect("mesh/border", ("b",), "integer")
    d.expect("mesh/thickness", ("m",))
    stiffness = d.expect("mesh/stiffness_factor", ("m",), optional=True)
    d.expect("modes/frequency_hz", ("k",))
    d.expect("modes/shapes", ("k", "n", 3))
    rotations = d.expect("modes/rotations", ("k", "n", 3), optional=True)
    dofs = 3 * d.size("n")
    d.known("3n", dofs, "3 x the rows of /mesh/vertices")
    d.expect("mass/translational/shape", (2,), "integer")
    d.expect("mass/translational/indptr", (dofs + 1,), "integer")
    d.expect("mass/translational/data", ("nnz",))
    d.expect("mass/translational/indices", ("nnz",), "integer")
    faces, border = d.read("mesh/faces"), d.read("mesh/border")
    d.indices("mesh/faces", faces, "n")
    d.indices("mesh/border", border, "n")
    shape = tuple(int(x) for x in d.read("mass/translational/shape"))
    if shape != (dofs, dofs):
        raise ModesFileError(f"{d.path}: dataset /mass/translational/shape is {shape}, expected ({dofs}, {dofs}) "
                             f"(3 x the rows of /mesh/vertices)")
    indptr, indices = d.read("mass/translational/indptr"), d.read("mass/translational/indices")
    if indptr[0] != 0 or indptr[-1] != len(indices) or (np.diff(indptr) < 0).any():
        raise ModesFileError(f"{d.path}: dataset /mass/translational/indptr is not a CSR row pointer over its "
                             f"{len(indices)} entries")
    d.indices("mass/translational/indices", indices, "3n")
    return ModalBasis(
        vertices=d.read("mesh/vertices", finite=True),
        faces=faces,
        border=border,
        thickness=d.read("mesh/thickness", finite=True),
        frequency_hz=d.read("modes/frequency_hz", finite=True),
        shapes=d.read("modes/shapes", finite=True),
        rotations=d.read("modes/rotations", finite=True) if rotations else None,
        mass_translational=sp.csr_matrix((d.read("mass/translational/data", finite=True), indices, indptr),
                                         shape=shape),
        provenance={k: (v.item() if hasattr(v, "item") else v) for k, v in d.f.attrs.items()},
        stiffness_factor=d.read("mesh/stiffness_factor", finite=True) if stiffness else None,
    )


# A version 1 file has no checksum of its modes; their mass norms in /mass/translational are what can be checked:
# 1 to round-off with the default model, within a few per cent with ccx's own mass, below 1 when the rotations carry
# mass too (rotary inertia; files without the attribute had it); shapes scaled by hand are far off.
_MASS_NORM_RANGE = (0.5, 2.0)


def _check_mass_norms(path, basis: ModalBasis) -> None:
    Q = basis.shapes.reshape(basis.n_modes, -1)
    norms = np.einsum("ij,ij->i", Q, (basis.mass_translational @ Q.T).T)
    low, high = _MASS_NORM_RANGE
    if basis.provenance.get("basis") != "laplace-beltrami" and bool(basis.provenance.get("rotary_inertia", True)):
        low = 0.0
    off = np.flatnonzero((norms < low) | (norms > high))
    if len(off):
        i = off[0]
        raise ModesFileError(f"{path}: mode {i + 1}'s mass norm is {norms[i]:.3g}, a mass-normalised mode's is 1 "
                             f"(its /modes/shapes were changed after they were computed?); this version 1 file has "
                             f"no checksum of its modes: run facemodes modes again")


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
        # meshio's VTU writer (to 5.3.5 at least) writes no FieldData element, whatever Mesh.field_data holds, and
        # VTK's reader then finds none: add the element where VTK reads it, one tuple per mode.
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
