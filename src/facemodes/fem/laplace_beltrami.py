"""The generic smooth basis of a face surface: Laplace-Beltrami eigenfunctions, alone or after the actor's own
directions (the takes' principal components), as a ModalBasis that every later stage reads like the shell's.

A shell's natural modes code an actor's expressions well when the model behaves like the face; with few captured
expressions no fitted shell may beat the smoothest generic basis, and then this is the basis to use
(modes.basis: laplace-beltrami; fit-model chooses it when its held-out trial says so, docs/modal-basis.md).
The eigenfunctions are those of a membrane: the cotangent Laplacian L (P1 stiffness) against the lumped vertex
areas, each used for the three components, in order of eigenvalue. A membrane under tension T with areal density
rho has omega^2 = (T / rho) lambda; the basis' frequencies are those of T / rho = 1 mm^2/s^2, so
frequency_hz = sqrt(lambda) / (2 pi), a wavelength scale (no material), ascending. Shapes are orthonormal in the
area mass (diagonal, mm^2): the projection l = V^T M Q works as with the shell's mass.

Units: mm, mm^2; frequencies as said above.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..io.mesh import border_vertices, face_areas
from ..io.modes import ModalBasis

BORDERS = ("dirichlet", "neumann")


def vertex_areas(vertices, faces) -> np.ndarray:
    """A third of the area of every triangle at each vertex, mm^2 (the lumped area a unit-density membrane has)."""
    a = np.zeros(len(vertices))
    np.add.at(a, np.asarray(faces), np.repeat(face_areas(vertices, faces)[:, None] / 3, 3, axis=1))
    return a


def cotangent_laplacian(vertices, faces) -> sp.csr_matrix:
    """The surface Laplacian's P1 stiffness (n x n): cotangent weights, positive semi-definite."""
    v, f = np.asarray(vertices, float), np.asarray(faces)
    rows, cols, vals = [], [], []
    for k in range(3):
        i, j, o = f[:, k], f[:, (k + 1) % 3], f[:, (k + 2) % 3]
        a, b = v[i] - v[o], v[j] - v[o]
        w = 0.5 * np.einsum("ij,ij->i", a, b) / np.linalg.norm(np.cross(a, b), axis=1)
        rows += [i, j, i, j]
        cols += [j, i, i, j]
        vals += [-w, -w, w, w]
    n = len(v)
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def eigenfunctions(vertices, faces, n_vectors: int, border: str = "dirichlet"):
    """`n_vectors` shapes (k, n, 3), area-orthonormal, each eigenfunction used for the three components in order
    of eigenvalue (zero on the border: dirichlet, or free there: neumann), their eigenvalues (k,) 1/mm^2, and the
    area mass (3n x 3n, diagonal)."""
    import scipy.sparse.linalg as spla

    if border not in BORDERS:
        raise ValueError(f"Laplace-Beltrami border must be one of {', '.join(BORDERS)}, not {border!r}")
    v, f = np.asarray(vertices, float), np.asarray(faces)
    n = len(v)
    L = cotangent_laplacian(v, f)
    m = vertex_areas(v, f)
    keep = np.setdiff1d(np.arange(n), border_vertices(f)) if border == "dirichlet" else np.arange(n)
    per_component = -(-n_vectors // 3)
    if per_component >= len(keep):
        raise ValueError(f"{n_vectors} Laplace-Beltrami shapes asked of a surface with {len(keep)} free nodes")
    # A small negative shift: the Neumann problem's constant has eigenvalue 0.
    # A fixed start vector: the same surface gives the same basis, to the bit (ARPACK's own start is random).
    lam, Q = spla.eigsh(L[keep][:, keep], k=per_component, M=sp.diags(m[keep]), sigma=-1e-6 * m.mean() ** -1,
                        v0=np.ones(len(keep)))
    order = np.argsort(lam)
    lam, Q = np.clip(lam[order], 0.0, None), Q[:, order]
    phi = np.zeros((n, per_component))
    phi[keep] = Q
    shapes = np.zeros((3 * per_component, n, 3))
    for c in range(3):
        shapes[c::3, :, c] = phi.T
    return shapes[:n_vectors], np.repeat(lam, 3)[:n_vectors], sp.diags(np.repeat(m, 3), format="csr")


def principal_directions(deformations, mass, n_directions: int) -> np.ndarray:
    """The deformations' (takes, n, 3) first `n_directions` principal directions in the norm of `mass` (3n x 3n,
    diagonal), mass-orthonormal (fewer when they span fewer), (p, n, 3): what the actor's takes move along most."""
    D = np.asarray(deformations, float)
    if not len(D):
        return np.zeros((0, *D.shape[1:]))
    root = np.sqrt(mass.diagonal())
    X = D.reshape(len(D), -1) * root
    _, s, Vt = np.linalg.svd(X, full_matrices=False)
    rank = int(np.sum(s > 1e-9 * s.max())) if s.size and s.max() > 0 else 0
    return (Vt[: min(int(n_directions), rank)] / root).reshape(-1, *D.shape[1:])


def learned_then_generic(generic, mass, learned) -> np.ndarray:
    """`learned` directions (p, n, 3) first, unchanged in span, then the `generic` shapes (k, n, 3) with those
    taken out, in their order: k shapes, mass-orthonormal (Gram-Schmidt in the norm of `mass`, diagonal)."""
    root = np.sqrt(mass.diagonal())
    P = np.asarray(learned, float).reshape(len(learned), root.size) * root
    R = np.asarray(generic, float).reshape(len(generic), -1)[: len(generic) - len(P)] * root
    R = R - (R @ P.T) @ P
    Q, _ = np.linalg.qr(np.vstack([P, R]).T)
    return (Q.T / root).reshape(-1, *np.shape(generic)[1:])


def modal_basis(vertices, faces, n_modes: int, border: str = "dirichlet", deformations=None,
                learned_directions: int = 0) -> ModalBasis:
    """The Laplace-Beltrami basis of a surface as a ModalBasis (see the module's docstring); with
    `learned_directions` > 0 its first modes are the `deformations`' (the actor's takes, (takes, n, 3) mm, zero
    where invalid) principal directions in the area norm, the eigenfunctions with those taken out after them.
    A learned direction's frequency is its Rayleigh quotient in the same membrane (so not in ascending order)."""
    from .. import __version__

    started = time.perf_counter()
    v, f = np.asarray(vertices, float), np.asarray(faces, np.int64)
    shapes, lam, M = eigenfunctions(v, f, n_modes, border)
    learned = 0
    if learned_directions:
        if deformations is None or not len(deformations):
            raise ValueError(f"modes.learned_directions is {learned_directions}: the basis starts with the actor's "
                             "takes' principal directions, and no takes were given (their displacements file)")
        P = principal_directions(deformations, M, min(learned_directions, n_modes))
        learned = len(P)
        shapes = learned_then_generic(shapes, M, P)
        L = cotangent_laplacian(v, f)
        phi = shapes.transpose(0, 2, 1).reshape(-1, len(v))  # (k * 3, n): each component a scalar field
        energy = np.einsum("in,in->i", phi, (L @ phi.T).T).reshape(len(shapes), 3).sum(axis=1)
        lam = np.clip(energy, 0.0, None)  # the shapes are area-orthonormal: the quotient is the energy
    border_nodes = border_vertices(f)
    return ModalBasis(
        vertices=v, faces=f, border=border_nodes, thickness=np.zeros(len(f)),
        frequency_hz=np.sqrt(lam) / (2 * np.pi), shapes=shapes, rotations=None, mass_translational=M,
        provenance={"basis": "laplace-beltrami", "solver": "scipy-eigsh (cotangent Laplacian, lumped areas)",
                    "laplace_beltrami_border": border, "learned_directions": learned,
                    "frequency_meaning": "membrane of tension over areal density 1 mm^2/s^2: sqrt(eigenvalue)/2pi",
                    "mass_meaning": "vertex areas, mm^2", "package_version": __version__,
                    "wall_time_s": time.perf_counter() - started})
