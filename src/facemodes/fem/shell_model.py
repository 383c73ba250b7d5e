"""The shell a face is modelled as: its material, its thickness and stiffness fields (regions placed in the face's
frame), its border conditions, its global stiffness and mass, and ShellModel, all of it built once from the
configuration (the sections thickness, material and modes). Units: mm, MPa, t/mm^3, s.

Every triangle is a flat shell element (facemodes.fem.shell), 6 DOF per node, global DOF order node-major
``ux0 uy0 uz0 rx0 ry0 rz0 ux1 ...``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import shell, symmetry
from ..surface.face_frame import configured_frame
from ..config import default
from ..io.mesh import border_vertices

BOUNDARIES = ("clamped", "pinned", "free")
# The DOFs a border node's condition fixes (translations 0-2, rotations 3-5).
_FIXED_PER_NODE = {"clamped": np.arange(6), "pinned": np.arange(3), "free": np.arange(0)}


@dataclass(frozen=True)
class Material:
    """Isotropic elastic material; the default is the steel-like one the method uses."""

    E_mpa: float = default("material.E_mpa")
    nu: float = default("material.nu")
    rho_t_per_mm3: float = default("material.rho_t_per_mm3")


def _element_dofs(faces):
    # int32, as scipy's sparse matrices index them: int64 triplets would be copied down first, into memory of their
    # size touched for the first time.
    dofs = (6 * faces[:, :, None] + np.arange(6)).reshape(len(faces), 18).astype(np.int32)
    rows = np.broadcast_to(dofs[:, :, None], (len(faces), 18, 18)).ravel()
    cols = np.broadcast_to(dofs[:, None, :], (len(faces), 18, 18)).ravel()
    return dofs, rows, cols


def assemble_mass(vertices, faces, thickness, material=Material(), mass="lumped", rotary_inertia=False):
    """Global mass (6n x 6n CSR): diagonal when lumped; zero on the rotations without rotary inertia."""
    Me = shell.element_mass(vertices[faces], thickness, material.rho_t_per_mm3, mass, rotary_inertia)
    dofs, rows, cols = _element_dofs(faces)
    n = 6 * len(vertices)
    if mass == "lumped":
        diag = np.zeros(n)
        np.add.at(diag, dofs.ravel(), np.einsum("mii->mi", Me).ravel())
        return sp.diags(diag, format="csr")
    M = sp.csr_matrix((Me.ravel(), (rows, cols)), shape=(n, n))
    return (M + M.T) * 0.5


def assemble(vertices, faces, thickness, material=Material(), mass="lumped", drilling_factor=1e-2,
             rotary_inertia=False, bending_factor=1.0, stiffness_factor=1.0):
    """Global stiffness and mass (6n x 6n CSR). stiffness_factor (scalar or per face) scales E alone."""
    Ke = shell.element_stiffness(vertices[faces], thickness, material.E_mpa, material.nu, drilling_factor,
                                 bending_factor)
    if np.ndim(stiffness_factor) or stiffness_factor != 1.0:
        # A softer (or stiffer) material per face, the same mass: E times the factor there.
        Ke = Ke * np.broadcast_to(np.asarray(stiffness_factor, float), (len(faces),))[:, None, None]
    _, rows, cols = _element_dofs(faces)
    n = 6 * len(vertices)
    K = sp.csr_matrix((Ke.ravel(), (rows, cols)), shape=(n, n))
    # Symmetrise away the round-off of the element transformations.
    return (K + K.T) * 0.5, assemble_mass(vertices, faces, thickness, material, mass, rotary_inertia)


def translational_block(M, n_vertices: int) -> sp.csr_matrix:
    """M restricted to the translational DOFs, 3n x 3n in the order x0 y0 z0 x1 ..."""
    translational = (6 * np.arange(n_vertices)[:, None] + np.arange(3)).ravel()
    return M[translational][:, translational].tocsr()



def fixed_dofs(n_vertices: int, border: np.ndarray, boundary) -> np.ndarray:
    """The fixed DOFs: `boundary` one of BOUNDARIES for the whole border, or one per border node (mixed)."""
    border = np.asarray(border, np.int64)
    kinds = np.broadcast_to(np.asarray(boundary, dtype=object), border.shape)
    unknown = set(kinds.tolist()) - set(BOUNDARIES)
    if unknown:
        raise ValueError(f"boundary must be one of {BOUNDARIES}, not {sorted(unknown)[0]!r}")
    return np.sort(np.concatenate([(6 * border[kinds == kind][:, None] + dofs).ravel()
                                   for kind, dofs in _FIXED_PER_NODE.items()]).astype(np.int64))


def nose_tip(vertices, front=(0.0, 0.0, 1.0)) -> np.ndarray:
    """The vertex furthest along `front`."""
    return vertices[np.argmax(vertices @ np.asarray(front, float))]


def border_conditions(vertices, border, boundary: str, mixed: dict | None = None, up=(0.0, 1.0, 0.0),
                      front=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Each border node's condition (array of BOUNDARIES names, one per node of `border`).

    boundary "mixed": the border nodes more than `mixed["below_nose_tip_mm"]` below the nose tip (along `up`)
    get `mixed["lower"]` (e.g. free: the chin and jaw, whose edge moves), the others `mixed["upper"]` (e.g. clamped:
    forehead and temples, which stay still). Any other `boundary` applies to every border node."""
    border = np.asarray(border, np.int64)
    if boundary != "mixed":
        if boundary not in BOUNDARIES:
            raise ValueError(f"boundary must be one of {BOUNDARIES + ('mixed',)}, not {boundary!r}")
        return np.full(len(border), boundary, dtype=object)
    mixed = {"upper": "clamped", "lower": "free", "below_nose_tip_mm": 20.0, **(mixed or {})}
    up = np.asarray(up, float) / np.linalg.norm(up)
    height = (vertices[border] - nose_tip(vertices, front)) @ up
    return np.where(height < -float(mixed["below_nose_tip_mm"]), mixed["lower"], mixed["upper"]).astype(object)



def _blend(signed_distance, transition_mm):
    """0 -> 1 across a boundary: a step, or a smooth (cosine) ramp `transition_mm` wide centred on it."""
    if not transition_mm:
        return (signed_distance > 0).astype(float)
    s = np.clip(signed_distance / float(transition_mm) + 0.5, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * s)


def _region_weight(centroids, region, tip, up_unit, front_unit):
    """0..1 per face: 1 within a region's sphere, 0 outside, blended over its transition_mm."""
    if region.get("center") is not None:
        centre = np.asarray(region["center"], float)
    else:
        centre = (tip - float(region.get("below_nose_tip_mm", 0.0)) * up_unit
                  - float(region.get("behind_nose_tip_mm", 0.0)) * front_unit)
    inside = float(region["radius_mm"]) - np.linalg.norm(centroids - centre, axis=1)
    return _blend(inside, region.get("transition_mm", 0.0))


def _over_regions(vertices, faces, values, regions, key, up, front):
    """`values` per face with each of `regions` laid over it in order: the region's `key` within its sphere,
    blended smoothly into what is outside."""
    centroids = vertices[faces].mean(axis=1)
    up_unit = np.asarray(up, float) / np.linalg.norm(up)
    front_unit = np.asarray(front, float) / np.linalg.norm(front)
    tip = nose_tip(vertices, front)
    for region in regions or ():
        w = _region_weight(centroids, region, tip, up_unit, front_unit)
        values = (1 - w) * values + w * float(region[key])
    return values


def thickness_by_region(vertices, faces, default_mm=1.0, upper_mm=None, above_nose_tip_mm=5.0,
                        up=(0.0, 1.0, 0.0), front=(0.0, 0.0, 1.0), plane=None, transition_mm=0.0, regions=()):
    """Thickness per face: `default_mm`, `upper_mm` on the upper face, then each of `regions` over it.

    The upper face is where the face centroid lies above a plane: either `plane` = (point, normal) given in the
    mesh's frame, or the plane normal to `up` at `above_nose_tip_mm` above the nose tip (the vertex furthest along
    `front`). `upper_mm` None gives no upper face. `transition_mm` > 0 makes the change a smooth ramp that wide.

    regions: dicts with `thickness_mm`, `radius_mm`, `transition_mm` and the centre, either `center` (mesh frame)
    or `below_nose_tip_mm` (along `up`, e.g. 35 for the mouth) and `behind_nose_tip_mm` (along `front`): within
    the sphere the thickness is the region's, blended smoothly into what is outside.
    """
    thickness = np.full(len(faces), float(default_mm))
    centroids = vertices[faces].mean(axis=1)
    up_unit = np.asarray(up, float) / np.linalg.norm(up)
    if upper_mm is not None:
        if plane is not None:
            point, normal = (np.asarray(v, float) for v in plane)
            normal = normal / np.linalg.norm(normal)
        else:
            normal = up_unit
            point = nose_tip(vertices, front) + above_nose_tip_mm * normal
        w = _blend((centroids - point) @ normal, transition_mm)
        thickness = (1 - w) * thickness + w * float(upper_mm)
    return _over_regions(vertices, faces, thickness, regions, "thickness_mm", up, front)


def stiffness_by_region(vertices, faces, regions=(), up=(0.0, 1.0, 0.0), front=(0.0, 0.0, 1.0)) -> np.ndarray:
    """The factor on Young's modulus per face: 1, then each of `regions` over it (the same spheres as
    thickness_by_region's, with `stiffness_factor` instead of `thickness_mm`): a softer material there, the same
    mass."""
    return _over_regions(np.asarray(vertices, float), faces, np.ones(len(faces)), regions, "stiffness_factor", up,
                         front)



def per_face_factor(factor, n_faces, name):
    out = np.broadcast_to(np.asarray(factor, float), (n_faces,)).copy()
    if not np.all(np.isfinite(out) & (out > 0)):
        raise ValueError(f"{name} must be finite and > 0 on every face")
    return out



MAP_STEPS_PER_DECADE = 16  # a stiffness map's resolution: factors 10^(1/16) = 1.155 apart, few ccx materials


def encode_stiffness_map(factor, vertices, faces, exponent: float | None = None) -> dict:
    """A factor on E per face as the config's material.stiffness_map (log10 steps, one signed byte per face,
    base64), tied to its surface by the mesh checksum. Factors are rounded to the nearest step, within
    10^(+-127/16)."""
    import base64

    from ..io.modes import mesh_sha256

    factor = per_face_factor(factor, len(faces), "stiffness map")
    steps = np.clip(np.rint(MAP_STEPS_PER_DECADE * np.log10(factor)), -127, 127).astype(np.int8)
    entry = {"mesh_sha256": mesh_sha256(np.asarray(vertices, float), np.asarray(faces, np.int64)),
             "steps_per_decade": MAP_STEPS_PER_DECADE, "steps": base64.b64encode(steps.tobytes()).decode("ascii")}
    if exponent is not None:
        entry["exponent"] = float(exponent)
    return entry


def decode_stiffness_map(entry: dict, vertices, faces) -> np.ndarray:
    """The factor per face of a material.stiffness_map entry, checked against the surface it is used on."""
    import base64
    import binascii

    from ..config import ConfigError
    from ..io.modes import mesh_sha256

    if entry["mesh_sha256"] != mesh_sha256(np.asarray(vertices, float), np.asarray(faces, np.int64)):
        raise ConfigError("material.stiffness_map: made for another surface (its mesh_sha256 "
                          f"{entry['mesh_sha256'][:12]}... is not this mesh's): fit the model on this surface")
    try:
        steps = np.frombuffer(base64.b64decode(entry["steps"], validate=True), np.int8)
    except (binascii.Error, ValueError) as exc:
        raise ConfigError(f"material.stiffness_map.steps: not base64 ({exc})") from None
    if len(steps) != len(faces):
        raise ConfigError(f"material.stiffness_map.steps: {len(steps)} factors for {len(faces)} triangles")
    return 10.0 ** (steps / float(entry["steps_per_decade"]))


@dataclass(frozen=True)
class ShellModel:
    """The shell model of one surface as the configuration makes it (from_config): what the scipy solver
    assembles, ccx's deck holds and the softening softens. Arrays per face (m,) or per border node."""

    vertices: np.ndarray  # (n, 3) mm
    faces: np.ndarray  # (m, 3)
    border: np.ndarray  # the border's node indices
    thickness: np.ndarray  # (m,) mm
    material: Material
    stiffness: np.ndarray  # (m,) factor on E: material.regions times material.stiffness_map
    boundary: object  # one of BOUNDARIES for the whole border, or one per border node (modes.boundary mixed)
    up: np.ndarray  # the face frame the regions are placed in (thickness.up, thickness.front)
    front: np.ndarray
    frame_configured: bool  # False: found from the face
    mass: str = "lumped"
    drilling_factor: float = 1e-2
    rotary_inertia: bool = False
    bending_factor: float = 1.0
    stiffness_regions: tuple = ()
    stiffness_map: bool = False
    softening: float = 0.0  # modes.softening: how much of the shell energy along the actor's takes is taken off
    softening_weighting: str = "normalized"
    softening_mirrored: bool = False
    softening_subspace_modes: int = 0  # 0: three times the modes asked
    softening_directions: int = 0  # modes.softening_directions: at most this many of the takes' directions (0: all)

    @classmethod
    def from_config(cls, vertices, faces, config: dict) -> "ShellModel":
        """The model a validated configuration (facemodes.config) gives the surface (vertices, faces)."""
        vertices, faces = np.asarray(vertices, float), np.asarray(faces, np.int64)
        tcfg, mat, mcfg = config["thickness"], config["material"], config["modes"]
        up, front = configured_frame(vertices, faces, tcfg)
        plane = tcfg.get("plane")
        thickness = thickness_by_region(vertices, faces, default_mm=tcfg["default_mm"], upper_mm=tcfg["upper_mm"],
                                        above_nose_tip_mm=tcfg["above_nose_tip_mm"], up=up, front=front,
                                        plane=(plane["point"], plane["normal"]) if plane else None,
                                        transition_mm=tcfg.get("transition_mm", 0.0),
                                        regions=tcfg.get("regions", ()))
        regions = tuple(mat.get("regions", ()))
        stiffness = stiffness_by_region(vertices, faces, regions, up, front)
        entry = mat.get("stiffness_map")
        if entry is not None:
            stiffness = stiffness * decode_stiffness_map(entry, vertices, faces)
        border = border_vertices(faces)
        boundary = mcfg["boundary"]
        if boundary == "mixed":
            boundary = border_conditions(vertices, border, "mixed", mcfg.get("mixed"), up, front)
        return cls(vertices, faces, border, thickness,
                   Material(E_mpa=mat["E_mpa"], nu=mat["nu"], rho_t_per_mm3=mat["rho_t_per_mm3"]), stiffness,
                   boundary, up, front, tcfg.get("up") is not None and tcfg.get("front") is not None,
                   mcfg["mass"], mcfg["drilling_factor"], mcfg["rotary_inertia"], mcfg.get("bending_factor", 1.0),
                   regions, entry is not None, mcfg["softening"], mcfg["softening_weighting"],
                   bool(mcfg["softening_mirrored"]), mcfg["softening_subspace_modes"] or 0,
                   mcfg["softening_directions"] or 0)

    def assemble(self):
        """The global stiffness and mass (6n x 6n CSR, no border condition applied)."""
        return assemble(self.vertices, self.faces, self.thickness, self.material, self.mass, self.drilling_factor,
                        self.rotary_inertia, self.bending_factor, self.stiffness)

    def mirror_plane(self) -> symmetry.MirrorPlane:
        """The face's mirror plane in its frame (symmetry.mirror_plane), for a softening along mirrored takes."""
        return symmetry.mirror_plane(self.vertices, self.faces, self.up, self.front)

    def held_dofs(self) -> np.ndarray:
        """The DOFs the border holds (fixed_dofs of its conditions)."""
        return fixed_dofs(len(self.vertices), self.border, self.boundary)

    def provenance(self) -> dict:
        """What a modes file records of the model beside its fields."""
        return {"thickness_min_mm": float(self.thickness.min()), "thickness_max_mm": float(self.thickness.max()),
                # + 0.0: no -0.0 in the file
                "face_up": json.dumps((self.up.round(6) + 0.0).tolist()),
                "face_front": json.dumps((self.front.round(6) + 0.0).tolist()),
                "face_frame": "configured" if self.frame_configured else "found from the face",
                "stiffness_regions": json.dumps(list(self.stiffness_regions), sort_keys=True),
                "stiffness_map": self.stiffness_map}
