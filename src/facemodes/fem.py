"""The natural modal basis of a face surface: assembly, boundary conditions and the eigen solution.

The model: every triangle a flat shell element (see :mod:`facemodes.shell`), 6 DOF per node, global DOF order
node-major ``ux0 uy0 uz0 rx0 ry0 rz0 ux1 ...``. Units: mm, MPa, t/mm^3, so frequencies come out in Hz.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy
import scipy.sparse as sp

from . import eigen, shell
from .mesh import border_vertices

BOUNDARIES = ("clamped", "pinned", "free")


@dataclass(frozen=True)
class Material:
    """Isotropic elastic material; the default is the steel-like one the method uses."""

    E_mpa: float = 210000.0
    nu: float = 0.3
    rho_t_per_mm3: float = 7.85e-9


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

    @property
    def n_modes(self) -> int:
        return len(self.frequency_hz)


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
             rotary_inertia=False):
    """Global stiffness and mass (6n x 6n CSR)."""
    Ke = shell.element_stiffness(vertices[faces], thickness, material.E_mpa, material.nu, drilling_factor)
    _, rows, cols = _element_dofs(faces)
    n = 6 * len(vertices)
    K = sp.csr_matrix((Ke.ravel(), (rows, cols)), shape=(n, n))
    # Symmetrise away the round-off of the element transformations.
    return (K + K.T) * 0.5, assemble_mass(vertices, faces, thickness, material, mass, rotary_inertia)


def translational_block(M, n_vertices: int) -> sp.csr_matrix:
    """M restricted to the translational DOFs, 3n x 3n in the order x0 y0 z0 x1 ..."""
    translational = (6 * np.arange(n_vertices)[:, None] + np.arange(3)).ravel()
    return M[translational][:, translational].tocsr()


def rotary_energy_share(basis: ModalBasis) -> np.ndarray:
    """Each mode's kinetic energy in rotation over its whole, counted with Mindlin's rotary inertia rho h^3 / 12
    (lumped): near 1 for the spurious rotation modes that inertia brings (shell.element_mass), a few per cent at
    most for plate modes. Needs the rotations (the scipy solver's modes)."""
    inertia = assemble_mass(basis.vertices, basis.faces, basis.thickness, rotary_inertia=True).diagonal()
    x = np.concatenate([basis.shapes, basis.rotations], axis=2)  # (modes, nodes, 6)
    energy = np.einsum("knd,nd->kd", x**2, inertia.reshape(-1, 6))
    return energy[:, 3:].sum(axis=1) / energy.sum(axis=1)


def fixed_dofs(n_vertices: int, border: np.ndarray, boundary: str) -> np.ndarray:
    if boundary not in BOUNDARIES:
        raise ValueError(f"boundary must be one of {BOUNDARIES}, not {boundary!r}")
    per_node = {"clamped": np.arange(6), "pinned": np.arange(3), "free": np.arange(0)}[boundary]
    return (6 * np.asarray(border)[:, None] + per_node).ravel()


def thickness_by_region(vertices, faces, default_mm=1.0, upper_mm=None, above_nose_tip_mm=5.0,
                        up=(0.0, 1.0, 0.0), front=(0.0, 0.0, 1.0), plane=None):
    """Thickness per face: `default_mm`, and `upper_mm` on the upper face.

    The upper face is where the face centroid lies above a plane: either `plane` = (point, normal) given in the
    mesh's frame, or the plane normal to `up` at `above_nose_tip_mm` above the nose tip (the vertex furthest along
    `front`). `upper_mm` None gives a uniform thickness.
    """
    thickness = np.full(len(faces), float(default_mm))
    if upper_mm is None:
        return thickness
    centroids = vertices[faces].mean(axis=1)
    if plane is not None:
        point, normal = (np.asarray(v, float) for v in plane)
    else:
        normal = np.asarray(up, float)
        nose_tip = vertices[np.argmax(vertices @ np.asarray(front, float))]
        point = nose_tip + above_nose_tip_mm * normal / np.linalg.norm(normal)
    thickness[(centroids - point) @ normal > 0] = float(upper_mm)
    return thickness


def solve_eigen(K, M, n_modes, log=None):
    """Lowest `n_modes` eigenpairs of K x = lambda M x, M-orthonormal (see :mod:`facemodes.eigen`)."""
    # Without rotary inertia the rotations carry no mass: the modes are as many as the DOFs that do.
    with_mass = M.diagonal() > 0
    ndof = int(with_mass.sum())
    if n_modes >= ndof - 1:
        raise ValueError(f"{n_modes} modes asked of a model with only {ndof} free degrees of freedom that carry "
                         "mass")
    # A small negative shift keeps K - shift M positive definite when rigid-body modes exist (free boundary).
    shift = -1e-6 * abs(K.diagonal()[with_mass].mean() / M.diagonal()[with_mass].mean())
    return eigen.lowest_modes(K, M, n_modes, shift=shift, log=log)


def modal_basis(vertices, faces, thickness=1.0, n_modes=50, boundary="clamped", material=Material(),
                mass="lumped", border=None, drilling_factor=1e-2, log=None, rotary_inertia=False) -> ModalBasis:
    """The natural vibration modes of the shell: the product's basis (scipy reference solver).

    log: called with progress lines (the eigen solver's shifts)."""
    from . import __version__

    started = time.perf_counter()
    vertices = np.asarray(vertices, float)
    faces = np.asarray(faces, np.int64)
    thickness = np.broadcast_to(np.asarray(thickness, float), (len(faces),)).copy()
    border = border_vertices(faces) if border is None else np.asarray(border, np.int64)
    K, M = assemble(vertices, faces, thickness, material, mass, drilling_factor, rotary_inertia)
    n = len(vertices)
    free = np.setdiff1d(np.arange(6 * n), fixed_dofs(n, border, boundary))
    lam, X, info = solve_eigen(K[free][:, free], M[free][:, free], n_modes, log)
    full = np.zeros((6 * n, len(lam)))
    full[free] = X
    per_node = full.T.reshape(len(lam), n, 6)
    return ModalBasis(
        vertices=vertices,
        faces=faces,
        border=border,
        thickness=thickness,
        frequency_hz=np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi),
        shapes=per_node[:, :, :3].copy(),
        rotations=per_node[:, :, 3:].copy(),
        mass_translational=translational_block(M, n),
        provenance={
            "solver": "scipy",
            "solver_version": f"scipy {scipy.__version__}, numpy {np.__version__}",
            "eigen_method": info["method"],
            "factorization": info["factorization"],
            "element": "CST+DKT flat shell, drilling penalty",
            "mass": mass,
            "rotary_inertia": bool(rotary_inertia),
            "boundary": boundary,
            "drilling_factor": drilling_factor,
            "E_mpa": material.E_mpa,
            "nu": material.nu,
            "rho_t_per_mm3": material.rho_t_per_mm3,
            "package_version": __version__,
            "wall_time_s": time.perf_counter() - started,
        },
    )


def thickness_from_config(vertices, faces, thickness_cfg: dict) -> np.ndarray:
    plane = thickness_cfg.get("plane")
    return thickness_by_region(
        vertices,
        faces,
        default_mm=thickness_cfg["default_mm"],
        upper_mm=thickness_cfg["upper_mm"],
        above_nose_tip_mm=thickness_cfg["above_nose_tip_mm"],
        up=thickness_cfg["up"],
        front=thickness_cfg["front"],
        plane=(plane["point"], plane["normal"]) if plane else None,
    )


def choose_solver(solver: str) -> tuple[str, str]:
    """The solver that runs for a configured `solver`, and why."""
    import shutil

    if solver == "auto":
        if shutil.which("ccx"):
            return "calculix", "auto: ccx found on PATH"
        return "scipy", "auto: ccx not on PATH"
    return solver, "configured"


def build_modal_basis(vertices, faces, config: dict, n_modes: int | None = None, solver: str | None = None,
                      log=None) -> ModalBasis:
    """The modal basis of a checked surface with a validated configuration (see facemodes.config)."""
    mcfg, tcfg = config["modes"], config["thickness"]
    material = Material(**config["material"])
    n_modes = n_modes or mcfg["n_modes"]
    thickness = thickness_from_config(vertices, faces, tcfg)
    border = border_vertices(faces)
    which, why = choose_solver(solver or mcfg["solver"])
    if log:
        log(f"solver: {which} ({why})")
    if which == "scipy":
        basis = modal_basis(vertices, faces, thickness, n_modes, mcfg["boundary"], material, mcfg["mass"], border,
                            mcfg["drilling_factor"], log, mcfg["rotary_inertia"])
    else:
        basis = calculix_modal_basis(vertices, faces, thickness, n_modes, mcfg["boundary"], material, mcfg["mass"],
                                     border, mcfg["calculix_element"])
    basis.provenance["solver_choice"] = why
    return basis


def calculix_modal_basis(vertices, faces, thickness, n_modes, boundary, material, mass, border, element="S6",
                         workdir=None, threads=None) -> ModalBasis:
    """The same model solved by CalculiX ccx. Shapes are ccx's (translations only, mass-normalised over ccx's
    expanded solid); the stored translational mass is this package's, so projections use one mass everywhere."""
    from . import __version__, calculix

    started = time.perf_counter()
    result = calculix.solve(vertices, faces, thickness, border if boundary != "free" else [], boundary=boundary,
                            material={"E": material.E_mpa, "nu": material.nu, "rho": material.rho_t_per_mm3},
                            n_modes=n_modes, element=element, workdir=workdir, threads=threads)
    M = assemble_mass(vertices, faces, thickness, material, mass)
    return ModalBasis(
        vertices=np.asarray(vertices, float),
        faces=np.asarray(faces, np.int64),
        border=np.asarray(border, np.int64),
        thickness=np.asarray(thickness, float),
        frequency_hz=result["frequency_hz"],
        shapes=result["shapes"],
        rotations=None,
        mass_translational=translational_block(M, len(vertices)),
        provenance={
            "solver": "calculix",
            "solver_version": result["solver_version"],
            "element": f"CalculiX {element} (expanded to solids by ccx)",
            "mass": f"ccx consistent (stored translational mass: {mass})",
            "boundary": boundary,
            "E_mpa": material.E_mpa,
            "nu": material.nu,
            "rho_t_per_mm3": material.rho_t_per_mm3,
            "package_version": __version__,
            "wall_time_s": time.perf_counter() - started,
        },
    )


def write_calculix_deck(path, vertices, faces, config: dict, n_modes: int | None = None) -> dict:
    """The configured shell model as a CalculiX deck, so a user can rerun it in ccx or CGX."""
    from . import calculix

    m = config["material"]
    return calculix.write_deck(path, vertices, faces, thickness_from_config(vertices, faces, config["thickness"]),
                               border_vertices(faces), boundary=config["modes"]["boundary"],
                               material={"E": m["E_mpa"], "nu": m["nu"], "rho": m["rho_t_per_mm3"]},
                               n_modes=n_modes or config["modes"]["n_modes"],
                               element=config["modes"]["calculix_element"])
