"""The modal basis of a face surface: the eigen solution of its shell model (facemodes.fem.shell_model; the scipy
solver or CalculiX), the model softened along the actor's takes, the generic basis, and the modes and deck files.
Units: mm, MPa, t/mm^3, so frequencies come out in Hz.
"""

from __future__ import annotations

import json
import time

import numpy as np
import scipy
import scipy.sparse as sp

from . import calculix, eigen, laplace_beltrami, symmetry
from .shell_model import (BOUNDARIES, Material, ShellModel, per_face_factor, assemble, assemble_mass,
                          fixed_dofs, translational_block)
from ..io.mesh import border_vertices
from ..io.modes import ModalBasis

def rotary_energy_share(basis: ModalBasis) -> np.ndarray:
    """Each mode's kinetic energy in rotation over its whole, counted with Mindlin's rotary inertia rho h^3 / 12
    (lumped): near 1 for the spurious rotation modes that inertia brings (shell.element_mass), a few per cent at
    most for plate modes. Needs the rotations (the scipy solver's modes)."""
    inertia = assemble_mass(basis.vertices, basis.faces, basis.thickness, rotary_inertia=True).diagonal()
    x = np.concatenate([basis.shapes, basis.rotations], axis=2)  # (modes, nodes, 6)
    energy = np.einsum("knd,nd->kd", x**2, inertia.reshape(-1, 6))
    return energy[:, 3:].sum(axis=1) / energy.sum(axis=1)


def rigid_body_modes(vertices, mass_translational) -> np.ndarray:
    """The six rigid-body motions (three translations, three rotations about the centroid), mass-orthonormal over
    the translational DOFs: (6, n, 6) per node ux uy uz rx ry rz."""
    v = np.asarray(vertices, float)
    x = v - v.mean(axis=0)
    n = len(v)
    R = np.zeros((6, n, 6))
    for a in range(3):
        R[a, :, a] = 1.0
        axis = np.eye(3)[a]
        R[3 + a, :, :3] = np.cross(axis, x)
        R[3 + a, :, 3 + a] = 1.0
    T = R[:, :, :3].reshape(6, -1)
    G = T @ (mass_translational @ T.T)
    # Whiten with the Cholesky factor of the Gram matrix: R^T M R = I afterwards.
    L = np.linalg.cholesky((G + G.T) / 2)
    return np.linalg.solve(L, R.reshape(6, -1)).reshape(6, n, 6)


def solve_eigen(K, M, n_modes, log=None):
    """Lowest `n_modes` eigenpairs of K x = lambda M x, M-orthonormal (see :mod:`facemodes.fem.eigen`)."""
    # Without rotary inertia the rotations carry no mass: the modes are as many as the DOFs that do.
    with_mass = M.diagonal() > 0
    ndof = int(with_mass.sum())
    if n_modes >= ndof - 1:
        raise ValueError(f"{n_modes} modes asked of a model with only {ndof} free degrees of freedom that carry "
                         "mass")
    # A small negative shift keeps K - shift M positive definite when rigid-body modes exist (free boundary).
    shift = -1e-6 * abs(K.diagonal()[with_mass].mean() / M.diagonal()[with_mass].mean())
    return eigen.lowest_modes(K, M, n_modes, shift=shift, log=log)


def _boundary_attrs(boundary) -> dict:
    """The border conditions as modes-file attributes: the kind (or "mixed") and the node count of each kind."""
    kinds = np.atleast_1d(np.asarray(boundary, dtype=object))
    names = sorted(set(kinds.tolist()))
    attrs = {"boundary": names[0] if len(names) == 1 else "mixed"}
    if kinds.size > 1:
        attrs.update({f"border_{kind}_nodes": int((kinds == kind).sum()) for kind in BOUNDARIES})
    return attrs


def _explicit_rigid_body_modes(vertices, M, lam, per_node):
    """A model free everywhere: its six lowest modes replaced by the exact rigid-body motions at 0 Hz, and the
    elastic modes made exactly mass-orthogonal to them (the solver gives their span only to its tolerance)."""
    n = len(vertices)
    Mt = translational_block(M, n)
    R = rigid_body_modes(vertices, Mt)
    elastic = per_node[6:].reshape(len(per_node) - 6, -1)
    Rf = R.reshape(6, -1)
    Mfull_R = (M @ Rf.T).T  # (6, 6n): mass over all DOFs (zero on rotations without rotary inertia)
    elastic = elastic - (elastic @ Mfull_R.T) @ Rf
    out = np.concatenate([Rf, elastic]).reshape(len(per_node), n, 6)
    lam = np.concatenate([np.zeros(6), lam[6:]])
    return lam, out


def modal_basis(vertices, faces, thickness=1.0, n_modes=50, boundary="clamped", material=Material(),
                mass="lumped", border=None, drilling_factor=1e-2, log=None, rotary_inertia=False,
                bending_factor=1.0, stiffness_factor=1.0) -> ModalBasis:
    """The natural vibration modes of the shell: the product's basis (scipy reference solver).

    boundary: one of BOUNDARIES for the whole border, or an array of them, one per node of `border` (a mixed
    border: :func:`border_conditions`). A model free everywhere has six rigid-body modes; they are the basis' first
    six, exact and at 0 Hz (mass-orthonormal translations and rotations about the centroid).
    bending_factor: multiplies the bending stiffness (scalar or per face; see shell.element_stiffness).
    stiffness_factor: multiplies Young's modulus alone (scalar or per face: stiffness_by_region), the mass stays.
    log: called with progress lines (the eigen solver's shifts)."""

    started = time.perf_counter()
    vertices = np.asarray(vertices, float)
    faces = np.asarray(faces, np.int64)
    thickness = np.broadcast_to(np.asarray(thickness, float), (len(faces),)).copy()
    stiffness = per_face_factor(stiffness_factor, len(faces), "stiffness_factor")
    border = border_vertices(faces) if border is None else np.asarray(border, np.int64)
    K, M = assemble(vertices, faces, thickness, material, mass, drilling_factor, rotary_inertia, bending_factor,
                    stiffness)
    n = len(vertices)
    fixed = fixed_dofs(n, border, boundary)
    free = np.setdiff1d(np.arange(6 * n), fixed)
    lam, X, info = solve_eigen(K[free][:, free], M[free][:, free], n_modes, log)
    full = np.zeros((6 * n, len(lam)))
    full[free] = X
    per_node = full.T.reshape(len(lam), n, 6)
    rigid = len(fixed) == 0 and len(lam) > 6
    if rigid:
        lam, per_node = _explicit_rigid_body_modes(vertices, M, lam, per_node)
    return _basis(vertices, faces, border, thickness, stiffness, M, np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi),
                  per_node[:, :, :3].copy(), per_node[:, :, 3:].copy(), boundary, bending_factor, material, started, {
                      "solver": "scipy",
                      "solver_version": f"scipy {scipy.__version__}, numpy {np.__version__}",
                      "eigen_method": info["method"],
                      "factorization": info["factorization"],
                      "element": "CST+DKT flat shell, drilling penalty",
                      "mass": mass,
                      "rotary_inertia": bool(rotary_inertia),
                      "rigid_body_modes": 6 if rigid else 0,
                      "drilling_factor": drilling_factor,
                  })


def _basis(vertices, faces, border, thickness, stiffness, M, frequency_hz, shapes, rotations, boundary,
           bending_factor, material, started, solver: dict) -> ModalBasis:
    """A ModalBasis with the provenance every solver records (boundary, bending, stiffness, material, versions),
    beside the solver's own (`solver`); M: the package's mass matrix, whose translational block is stored."""
    from .. import __version__

    return ModalBasis(
        vertices=np.asarray(vertices, float),
        faces=np.asarray(faces, np.int64),
        border=np.asarray(border, np.int64),
        thickness=np.asarray(thickness, float),
        frequency_hz=frequency_hz,
        shapes=shapes,
        rotations=rotations,
        mass_translational=translational_block(M, len(vertices)),
        provenance={
            **solver,
            **_boundary_attrs(boundary),
            "bending_factor": float(np.mean(bending_factor)),
            **_stiffness_attrs(stiffness),
            "E_mpa": material.E_mpa,
            "nu": material.nu,
            "rho_t_per_mm3": material.rho_t_per_mm3,
            "package_version": __version__,
            "wall_time_s": time.perf_counter() - started,
        },
        stiffness_factor=stiffness,
    )


def _stiffness_attrs(stiffness) -> dict:
    """The factor on E as modes-file attributes (its range; the field itself is mesh/stiffness_factor)."""
    return {"stiffness_factor_min": float(np.min(stiffness)), "stiffness_factor_max": float(np.max(stiffness))}


def choose_solver(solver: str, vertices, faces, thickness, element: str = "auto",
                  bending_factor: float = 1.0) -> tuple[str, str, str]:
    """The solver that runs for a configured `solver`, the ccx element it would use, and why.

    calculix solves this package's Kirchhoff shell only through an expanded element (S6, S3) whose expansion into
    a solid holds: where it would fold (a thick shell on a curved face), `calculix` is refused with one line and
    `auto` takes scipy.  US3 (ccx's unexpanded Mindlin shell) is solved only when configured by name."""
    import shutil

    if solver == "scipy":
        return "scipy", "", "configured"
    if solver == "auto" and not shutil.which("ccx"):
        return "scipy", "", "auto: ccx not on PATH"
    try:
        chosen, why = calculix.deck_element(vertices, faces, thickness, element, bending_factor)
    except calculix.CalculixError as exc:
        if solver == "auto":
            return "scipy", "", f"auto: {exc}"
        raise
    if chosen == "US3" and str(element).upper() != "US3":
        if solver == "auto":
            return "scipy", "", f"auto: {why}"
        raise calculix.CalculixError(
            f"modes.solver calculix: {why}, and ccx's unexpanded US3 is another model (transverse shear, which "
            "this package's Kirchhoff shell has not); use modes.solver scipy or auto, or modes.calculix_element US3 "
            "to solve ccx's Mindlin shell knowingly")
    return "calculix", chosen, ("auto: ccx found on PATH, " if solver == "auto" else "configured, ") + why


def build_modal_basis(vertices, faces, config: dict, n_modes: int | None = None, solver: str | None = None,
                      log=None, deformations=None) -> ModalBasis:
    """The modal basis of a checked surface with a validated configuration (see facemodes.config): the generic
    basis (modes.basis laplace-beltrami), or the natural modes of its ShellModel.

    deformations: the actor's takes' displacements (takes, n, 3) mm, zero where invalid; the model is softened
    along them (:func:`soften`) when modes.softening is above 0, and then they are required."""
    mcfg = config["modes"]
    n_modes = n_modes or mcfg["n_modes"]
    solver = solver or mcfg["solver"]
    if mcfg["basis"] == "laplace-beltrami":
        return _generic_basis(vertices, faces, config, n_modes, solver, log, deformations)
    if mcfg["learned_directions"]:
        raise ValueError(f"modes.learned_directions is {mcfg['learned_directions']}: learned directions go before "
                         "the generic basis (modes.basis: laplace-beltrami), not the shell's modes (soften it: "
                         "modes.softening)")
    model = ShellModel.from_config(vertices, faces, config)
    if model.softening > 0:
        return softened_modal_basis(model, n_modes, deformations, solver, log)
    return natural_modal_basis(model, n_modes, solver, mcfg["calculix_element"], log)


def softened_modal_basis(model: ShellModel, n_modes: int, deformations, solver: str = "scipy",
                         log=None) -> ModalBasis:
    """The model's natural modes softened along `deformations` (takes, n, 3) mm (and their mirror images with
    model.softening_mirrored) by model.softening (:func:`soften`)."""
    if deformations is None or not len(deformations):
        raise ValueError(f"modes.softening is {model.softening:g}: the model is softened along the actor's "
                         "takes, and none were given (their displacements file)")
    if solver == "calculix":
        raise ValueError(f"modes.softening is {model.softening:g}: it needs the scipy solver's rotations, "
                         "not calculix")
    started = time.perf_counter()
    natural = natural_modal_basis(model, model.softening_subspace_modes or 3 * n_modes, "scipy", log=log,
                                  why="modes.softening needs the modes' rotations")
    K, M = model.assemble()
    mirrored = {}
    if model.softening_mirrored:
        plane = model.mirror_plane()
        deformations = np.concatenate([deformations, symmetry.mirrored(model.vertices, model.faces, deformations,
                                                                       plane)[0]])
        mirrored = {"softening_mirror_normal": json.dumps(plane.normal.round(6).tolist()),
                    "softening_mirror_point_mm": json.dumps(plane.point.round(4).tolist()),
                    "softening_mirror_residual_mm": plane.residual_mm}
    basis = soften(natural, K, M, deformations, [model.softening], n_modes, model.held_dofs(),
                   model.softening_weighting, model.softening_directions or None)[0]
    basis.provenance.update(softening_mirrored=model.softening_mirrored, **mirrored)
    basis.provenance["wall_time_s"] = time.perf_counter() - started
    return basis


def needs_takes(config: dict) -> bool:
    """Whether the configured basis is made from the actor's takes too (a softening, or learned directions)."""
    mcfg = config["modes"]
    return mcfg["softening"] > 0 or mcfg["learned_directions"] > 0  # build_modal_basis refuses what cannot be


def modes_file(mesh_path, out, config: dict, displacements_paths=None, vtu=None, log=None) -> ModalBasis:
    """`facemodes modes` and the workflow's modes rule: the configured basis of the FE surface at `mesh_path`
    (build_modal_basis), made from the actor's takes too (displacements files of that surface, invalid nodes
    still) where the configuration learns from takes (needs_takes), written as a modes file at `out` with the
    run's provenance, and with `vtu` its VTU beside it: the two appear together or not at all."""
    from ..io.atomic import replacing_all
    from ..io.displacements import read_displacements_files
    from ..io.mesh import read_face_surface
    from ..io.modes import mesh_sha256, write_modes, write_vtu
    from ..io.provenance import provenance

    vertices, faces = read_face_surface(mesh_path, need_border=config["modes"]["boundary"] != "free")
    takes = None
    if displacements_paths:
        if not needs_takes(config):
            raise ValueError(f"{displacements_paths[0]}: takes given, but the configured basis learns nothing from "
                             "them (a shell is softened along takes only with --softening or modes.softening above "
                             "0; the generic basis learns from them with modes.learned_directions above 0)")
        d = read_displacements_files(displacements_paths, len(vertices), mesh_sha256(vertices, faces),
                                     str(mesh_path))
        takes = d.displacement * d.valid[..., None]
    basis = build_modal_basis(vertices, faces, config, log=log, deformations=takes)
    with replacing_all(*[p for p in (out, vtu) if p]) as paths:
        write_modes(paths[0], basis, provenance(config, mesh_file=str(mesh_path)))
        if vtu:
            write_vtu(paths[1], basis)
    return basis


def _generic_basis(vertices, faces, config, n_modes, solver, log, deformations) -> ModalBasis:
    """modes.basis laplace-beltrami: the generic basis, no shell (so no material, thickness, softening or ccx)."""
    mcfg = config["modes"]
    if mcfg["softening"] > 0:
        raise ValueError(f"modes.softening is {mcfg['softening']:g}: a softening is the shell's (modes.basis: "
                         "shell); the generic basis learns from the takes through modes.learned_directions")
    if (solver or mcfg["solver"]) == "calculix":
        raise ValueError("modes.basis laplace-beltrami: no shell for calculix to solve (solver scipy or auto)")
    basis = laplace_beltrami.modal_basis(vertices, faces, n_modes, "dirichlet", deformations,
                                         mcfg["learned_directions"])
    if log:
        log(f"basis: Laplace-Beltrami eigenfunctions"
            + (f" after {basis.provenance['learned_directions']} learned directions" if mcfg["learned_directions"]
               else "") + " (modes.basis)")
    basis.provenance["softening"] = 0.0
    return basis


def natural_modal_basis(model: ShellModel, n_modes: int, solver: str = "auto", calculix_element: str = "auto",
                        log=None, why=None) -> ModalBasis:
    """The model's natural modes by the solver `solver` chooses (choose_solver; `why` given: scipy, for that
    reason)."""
    which, element, why = ("scipy", "", why) if why else choose_solver(
        solver, model.vertices, model.faces, model.thickness, calculix_element, model.bending_factor)
    if log:
        log(f"solver: {which}{' ' + element if element else ''} ({why})")
    basis = None
    if which == "calculix":
        try:
            basis = calculix_modal_basis(model.vertices, model.faces, model.thickness, n_modes, model.boundary,
                                         model.material, model.mass, model.border, element,
                                         bending_factor=model.bending_factor, stiffness_factor=model.stiffness)
        except calculix.CalculixError as exc:  # auto never ends on a route that failed: scipy is always there
            if solver != "auto":
                raise
            why = f"auto: ccx failed ({' '.join(str(exc).split())[:200]}), so scipy"
            if log:
                log(f"solver: scipy ({why})")
    if basis is None:
        basis = modal_basis(model.vertices, model.faces, model.thickness, n_modes, model.boundary, model.material,
                            model.mass, model.border, model.drilling_factor, log, model.rotary_inertia,
                            model.bending_factor, model.stiffness)
    basis.provenance.update(model.provenance(), solver_choice=why, softening=0.0, basis="shell")
    return basis


def calculix_modal_basis(vertices, faces, thickness, n_modes, boundary, material, mass, border, element="S6",
                         workdir=None, threads=None, bending_factor=1.0, stiffness_factor=1.0) -> ModalBasis:
    """The same model solved by CalculiX ccx. Shapes are ccx's (translations only, mass-normalised over ccx's
    expanded solid); the stored translational mass is this package's, so projections use one mass everywhere."""
    started = time.perf_counter()
    stiffness = per_face_factor(stiffness_factor, len(faces), "stiffness_factor")
    result = calculix.solve(vertices, faces, thickness, border, boundary=boundary,
                            material={"E": material.E_mpa, "nu": material.nu, "rho": material.rho_t_per_mm3},
                            n_modes=n_modes, element=element, workdir=workdir, threads=threads,
                            bending_factor=bending_factor, stiffness_factor=stiffness)
    M = assemble_mass(vertices, faces, thickness, material, mass)
    return _basis(vertices, faces, border, thickness, stiffness, M, result["frequency_hz"], result["shapes"], None,
                  boundary, bending_factor, material, started, {
                      "solver": "calculix",
                      "solver_version": result["solver_version"],
                      "element": f"CalculiX {element} " + ("(unexpanded Mindlin shell)" if element == "US3"
                                                           else "(expanded to solids by ccx)"),
                      "mass": f"ccx consistent (stored translational mass: {mass})",
                  })


def deck_file(mesh_path, out, config: dict) -> dict:
    """`facemodes deck` and the workflow's calculix_deck rule: the configured shell model of the FE surface at
    `mesh_path` as a CalculiX deck at `out` (write_calculix_deck, modes.n_modes modes asked)."""
    from ..io.mesh import read_face_surface

    vertices, faces = read_face_surface(mesh_path, need_border=config["modes"]["boundary"] != "free")
    return write_calculix_deck(out, vertices, faces, config)


def write_calculix_deck(path, vertices, faces, config: dict, n_modes: int | None = None) -> dict:
    """The configured shell model as a CalculiX deck, so a user can rerun it in ccx or CGX: with S6 where ccx
    expands it without folding, else (modes.calculix_element auto) ccx's unexpanded US3, the deck's header saying
    why. Returns calculix.write_deck's dict with `element_reason`."""
    mcfg = config["modes"]
    model = ShellModel.from_config(vertices, faces, config)
    element, why = calculix.deck_element(model.vertices, model.faces, model.thickness, mcfg["calculix_element"],
                                         model.bending_factor)
    m = model.material
    info = calculix.write_deck(path, model.vertices, model.faces, model.thickness, model.border,
                               boundary=model.boundary, material={"E": m.E_mpa, "nu": m.nu, "rho": m.rho_t_per_mm3},
                               n_modes=n_modes or mcfg["n_modes"], element=element,
                               bending_factor=model.bending_factor, stiffness_factor=model.stiffness,
                               note=why if mcfg["basis"] == "shell" else
                               f"{why}; the configured basis is the generic one (modes.basis "
                               f"{mcfg['basis']}), not this shell's modes")
    return {**info, "element_reason": why}


# ---------------------------------------------------------------- a model softened along the actor's own motions


def energy_minimising_rotations(K, translations, held=None) -> np.ndarray:
    """Rotations (r, n, 3) rad that make each translation field (r, n, 3) mm cheapest in the shell's energy:
    K_rr rot = -K_rt u, the rotations a measured field (translations only) leaves to the model; the rotation DOFs
    in `held` (global DOF indices, e.g. a clamped border's) stay 0."""
    import scipy.sparse.linalg as spla

    t = np.asarray(translations, float)
    n = t.shape[1]
    tr = (6 * np.arange(n)[:, None] + np.arange(3)).ravel()
    ro = np.setdiff1d(tr + 3, [] if held is None else held)
    K = sp.csr_matrix(K)
    rhs = -(K[ro][:, tr] @ t.reshape(len(t), -1).T)
    out = np.zeros((len(t), 6 * n))
    out[:, ro] = spla.splu(sp.csc_matrix(K[ro][:, ro])).solve(np.asarray(rhs)).T
    return out.reshape(len(t), n, 6)[:, :, 3:]


SOFTENING_WEIGHTINGS = ("normalized", "variance", "uniform")


def principal_directions(deformations, Mt, normalized: bool = True, limit: int | None = None, seed: int = 0):
    """The deformations' principal directions in the translational mass Mt: (directions (k, 3n), each of unit mass
    norm, and their variances (k,)), independent, none of round-off size; `normalized`: each deformation scaled to
    unit mass norm first (a take that does not move dropped).

    With more deformations than `limit` (a population's many takes) only the `limit` largest are kept, found by a
    randomised range finder with two power iterations (Halko, Martinsson and Tropp 2011) over the rows in chunks, so
    that time and memory grow with the number of takes, not with its square (bench/population.py --scale); a
    lumped (diagonal) mass is needed then, as the package assembles."""
    D = np.asarray(deformations, float).reshape(len(deformations), -1)
    diagonal = Mt.diagonal() if sp.issparse(Mt) and Mt.nnz == Mt.shape[0] else None
    if limit is None or len(D) <= limit or diagonal is None:
        gram = D @ np.asarray(Mt @ D.T)
        if normalized:  # each take scaled to unit mass norm: its Gram matrix scaled the same way
            norms = np.sqrt(np.diag(gram))
            moves = norms > 0  # a take that does not move teaches nothing
            D = D[moves] / norms[moves, None]
            gram = gram[np.ix_(moves, moves)] / np.outer(norms[moves], norms[moves])
        mu, E = np.linalg.eigh(gram)
        keep = mu > 1e-10 * max(mu.max(), 0.0)
        if limit is not None:
            keep &= np.arange(len(mu)) >= len(mu) - limit  # eigh: ascending
        return (E[:, keep] / np.sqrt(mu[keep])).T @ D, mu[keep]
    w = np.sqrt(diagonal)
    X = D * w  # rows in the mass-weighted space, where the mass inner product is the plain one
    if normalized:
        norms = np.linalg.norm(X, axis=1)
        X = X[norms > 0] / norms[norms > 0, None]
    chunk = 2048
    rows = lambda Y: np.concatenate([X[i:i + chunk] @ Y for i in range(0, len(X), chunk)])  # X Y
    cols = lambda Z: sum(X[i:i + chunk].T @ Z[i:i + chunk] for i in range(0, len(X), chunk))  # X^T Z
    Q = np.linalg.qr(cols(np.random.default_rng(seed).standard_normal((len(X), limit + 10))))[0]
    for _ in range(2):
        Q = np.linalg.qr(cols(rows(Q)))[0]
    u, sigma, _ = np.linalg.svd(rows(Q).T, full_matrices=False)  # (X Q)^T = Q^T X^T: its left vectors span
    directions = (Q @ u[:, :limit]).T  # the top of X's row space, unit norm in the weighted space
    keep = sigma[:limit] ** 2 > 1e-10 * sigma[0] ** 2
    return directions[keep] / w, sigma[:limit][keep] ** 2


def soften(natural: ModalBasis, K, M, deformations, softenings, n_modes: int, held=None,
           weighting: str = "normalized", max_directions: int | None = None) -> list[ModalBasis]:
    """The natural modes of the shell whose stiffness is lowered along the actor's own deformations, one basis
    per softening s in [0, 1].

    The face is not a passive shell: its muscles make the actor's expressions cheap. The softened model's stiffness
    is K_s = K - s K P (P^T K P)^-1 P^T K, where P spans the deformations (translations (r, n, 3) mm, e.g. the
    actor's other takes; with energy-minimising rotations): a motion in that span costs (1 - s) of its shell
    energy, one K-orthogonal to it the same. Solved by Rayleigh-Ritz on the span of the natural basis (its
    `n_modes`-or-more modes, with rotations: the scipy solver's) and P: eigenpairs of K_s, M-orthonormal, lowest
    first. `held`: the DOFs the model's border holds (fixed_dofs); P's rotations there stay 0, but its
    translations are the deformations', so a border node the actor moves moves (the actor's own motion is
    admissible). With deformations the border conditions allow, s = 0 gives the natural modes back; s = 1 makes
    the deformations' span r mechanisms at 0 Hz.

    `weighting` "uniform" softens every direction of the span by s, as above. "variance" softens each of the
    deformations' principal directions by how much of their energy it carries: the model's compliance plus the
    deformations' covariance, K_s^-1 = K^-1 + c P V P^T (V: each principal direction's variance), c set so that
    the direction of median energy (variance times its energy per unit of mass norm) is softened by s; a direction
    the actor uses more, or that costs the shell more, is softened more, one barely used barely. So the directions
    an actor's takes share come before those one take alone moved along. "normalized" (the default) is "variance"
    over the deformations each scaled to unit mass norm: every take counts alike however far it moves, so an
    expression of small motion (a gaze, a blink) is learned as much as a jaw drop (docs/modal-basis.md).
    `max_directions`: at most this many of the deformations' principal directions (principal_directions)."""
    softenings = [float(s) for s in np.atleast_1d(softenings)]
    bad = [s for s in softenings if not 0.0 <= s <= 1.0]
    if bad:
        raise ValueError(f"softening must be within [0, 1], not {bad[0]:g}")
    if weighting not in SOFTENING_WEIGHTINGS:
        raise ValueError(f"softening weighting must be one of {', '.join(SOFTENING_WEIGHTINGS)}, not {weighting!r}")
    if natural.rotations is None:
        raise ValueError("soften needs the natural modes' rotations (the scipy solver's modes)")
    n = len(natural.vertices)
    D, variance = principal_directions(deformations, natural.mass_translational, weighting == "normalized",
                                       max_directions)
    t = D.reshape(-1, n, 3)
    P = np.concatenate([t, energy_minimising_rotations(K, t, held)], axis=2).reshape(len(t), -1)
    Z = np.concatenate([np.concatenate([natural.shapes, natural.rotations], axis=2).reshape(natural.n_modes, -1), P])
    KZ = np.asarray((K @ Z.T).T)
    # M-orthonormal coordinates of the subspace (the natural modes and P overlap).
    mu, E = np.linalg.eigh(Z @ np.asarray(M @ Z.T))
    keep = mu > 1e-10 * mu.max()
    if keep.sum() < n_modes:
        raise ValueError(f"{n_modes} softened modes asked of a space of {keep.sum()} ({natural.n_modes} natural "
                         f"modes and {len(P)} independent deformations)")
    T = E[:, keep] / np.sqrt(mu[keep])
    A = T.T @ (Z @ KZ.T) @ T
    KP = T.T @ (Z @ KZ[natural.n_modes:].T)  # K P in the coordinates
    G = P @ KZ[natural.n_modes:].T  # P^T K P
    correction = KP @ np.linalg.solve(G, KP.T)
    energy = variance * np.diag(G)  # each principal direction's share of the deformations' energy
    out = []
    for s in softenings:
        if weighting == "uniform" or s in (0.0, 1.0):
            softened = A - s * correction
        else:  # Woodbury: (K^-1 + c P V P^T)^-1 = K - K P (P^T K P + (c V)^-1)^-1 P^T K, c = s / (1 - s) / median E
            softened = A - KP @ np.linalg.solve(G + np.diag((1 - s) / s * np.median(energy) / variance), KP.T)
        lam, c = np.linalg.eigh(0.5 * (softened + softened.T))
        x = ((T @ c[:, :n_modes]).T @ Z).reshape(n_modes, n, 6)
        basis = ModalBasis(
            vertices=natural.vertices, faces=natural.faces, border=natural.border, thickness=natural.thickness,
            frequency_hz=np.sqrt(np.clip(lam[:n_modes], 0.0, None)) / (2 * np.pi), shapes=x[:, :, :3].copy(),
            rotations=x[:, :, 3:].copy(), mass_translational=natural.mass_translational,
            provenance={**natural.provenance, "softening": s, "softening_weighting": weighting,
                        "softened_deformations": len(P),
                        "softened_subspace_modes": natural.n_modes,
                        "eigen_method": f"Rayleigh-Ritz on {natural.n_modes} natural modes and {len(P)} deformations"},
            stiffness_factor=natural.stiffness_factor)
        out.append(basis)
    return out
