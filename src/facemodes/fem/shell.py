"""The flat triangular shell element, vectorised over all elements at once.

Each triangle is a flat facet with 6 degrees of freedom per node (ux uy uz rx ry rz, global axes):

- membrane: the constant-strain triangle (CST);
- bending: the discrete Kirchhoff triangle (DKT, Batoz, Bathe & Ho 1980), built from its quadratic rotation
  field with the Kirchhoff constraints at corners and mid-sides, integrated exactly by the three mid-side points;
- drilling: a penalty gamma * integral (rz - omega)^2 dA tying the drilling rotation to the membrane's in-plane
  rotation omega = (dv/dx - du/dy) / 2 (Hughes & Brezzi), which removes the singularity of coplanar nodes without
  adding zero-energy modes; gamma = drilling_factor * G * h.

Units: mm, MPa (N/mm^2), t/mm^3, so that K/M is in (rad/s)^2.
Element arrays have shape (m, 18, 18), DOF order per element: node 1 ux uy uz rx ry rz, node 2 ..., node 3 ...
"""

from __future__ import annotations

import numpy as np


def local_frames(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per element: rotation R (m, 3, 3) whose rows are the local axes, local 2D node coordinates (m, 3, 2), area (m)."""
    e1 = p[:, 1] - p[:, 0]
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    twice_area = np.linalg.norm(n, axis=1)
    e3 = n / twice_area[:, None]
    e2 = np.cross(e3, e1)
    R = np.stack([e1, e2, e3], axis=1)
    local = np.einsum("mij,mkj->mki", R[:, :2], p - p[:, :1])
    return R, local, 0.5 * twice_area


def _bc(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dL_i/dx = b_i / 2A and dL_i/dy = c_i / 2A for the area coordinates, b_i = y_j - y_k, c_i = x_k - x_j."""
    x, y = xy[..., 0], xy[..., 1]
    b = np.stack([y[:, 1] - y[:, 2], y[:, 2] - y[:, 0], y[:, 0] - y[:, 1]], axis=1)
    c = np.stack([x[:, 2] - x[:, 1], x[:, 0] - x[:, 2], x[:, 1] - x[:, 0]], axis=1)
    return b, c


def plane_stress(E: float, nu: float) -> np.ndarray:
    return E / (1 - nu**2) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])


def membrane_drilling_stiffness(xy, area, h, E, nu, drilling_factor):
    """CST membrane + drilling penalty, (m, 9, 9) over (ux uy rz) per node in the local frame."""
    b, c = _bc(xy)
    m = len(area)
    B = np.zeros((m, 3, 9))
    B[:, 0, 0::3] = b
    B[:, 1, 1::3] = c
    B[:, 2, 0::3] = c
    B[:, 2, 1::3] = b
    B /= (2 * area)[:, None, None]
    K = np.swapaxes(B, 1, 2) @ plane_stress(E, nu) @ B * (h * area)[:, None, None]
    # omega = (dv/dx - du/dy) / 2 is constant on a CST; g maps the 9 DOFs to (rz at node i) - omega.
    omega = np.zeros((m, 9))
    omega[:, 1::3] = 0.5 * b / (2 * area)[:, None]
    omega[:, 0::3] = -0.5 * c / (2 * area)[:, None]
    gamma = drilling_factor * E / (2 * (1 + nu)) * h
    # integral over the triangle of (sum N_i rz_i - omega)^2 with linear N_i: exact with the three mid-side points.
    for Lq in ((0.5, 0.5, 0.0), (0.0, 0.5, 0.5), (0.5, 0.0, 0.5)):
        g = -omega.copy()
        g[:, 2::3] += np.array(Lq)
        K += np.einsum("mi,mj->mij", g, g) * (gamma * area / 3)[:, None, None]
    return K


def dkt_bending_stiffness(xy, area, h, E, nu):
    """DKT plate bending, (m, 9, 9) over (uz rx ry) per node in the local frame."""
    m = len(area)
    b, c = _bc(xy)
    # The normal's rotation beta = (rx, ry) x ... : u = z * beta_x, v = z * beta_y with beta_x = ry, beta_y = -rx.
    P = np.array([[0.0, 1.0], [-1.0, 0.0]])
    # G maps the 9 DOFs to beta at the 6 nodes of the quadratic field (corners 0-2, mid-sides 3: 1-2, 4: 2-0, 5: 0-1).
    G = np.zeros((m, 6, 2, 9))
    for i in range(3):
        G[:, i, :, 3 * i + 1 : 3 * i + 3] = P
    for k, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
        d = xy[:, j] - xy[:, i]
        length = np.linalg.norm(d, axis=1)
        t = d / length[:, None]
        n = np.stack([t[:, 1], -t[:, 0]], axis=1)
        # Normal rotation linear along the edge; tangential rotation = -dw/ds of the cubic w along the edge.
        A = -0.25 * np.einsum("mi,mj->mij", t, t) + 0.5 * np.einsum("mi,mj->mij", n, n)
        G[:, 3 + k, :, 3 * i] = 1.5 / length[:, None] * t
        G[:, 3 + k, :, 3 * j] = -1.5 / length[:, None] * t
        G[:, 3 + k, :, 3 * i + 1 : 3 * i + 3] += A @ P
        G[:, 3 + k, :, 3 * j + 1 : 3 * j + 3] += A @ P
    G = G.reshape(m, 12, 9)
    D = plane_stress(E, nu) * (h**3 / 12)[:, None, None]
    dL = np.stack([b, c], axis=-1) / (2 * area)[:, None, None]  # (m, 3, 2): dL_i/dx, dL_i/dy
    K = np.zeros((m, 9, 9))
    for Lq in ((0.5, 0.5, 0.0), (0.0, 0.5, 0.5), (0.5, 0.0, 0.5)):
        L = np.array(Lq)
        dN = np.zeros((m, 6, 2))
        for i in range(3):
            dN[:, i] = (4 * L[i] - 1) * dL[:, i]
        for k, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
            dN[:, 3 + k] = 4 * (L[j] * dL[:, i] + L[i] * dL[:, j])
        Bq = np.zeros((m, 3, 12))
        Bq[:, 0, 0::2] = dN[:, :, 0]  # d beta_x / dx
        Bq[:, 1, 1::2] = dN[:, :, 1]  # d beta_y / dy
        Bq[:, 2, 0::2] = dN[:, :, 1]
        Bq[:, 2, 1::2] = dN[:, :, 0]
        B = Bq @ G
        K += np.swapaxes(B, 1, 2) @ D @ B * (area / 3)[:, None, None]
    return K


MEMBRANE_DOFS = np.array([0, 1, 5, 6, 7, 11, 12, 13, 17])  # ux uy rz of each node within the 18
BENDING_DOFS = np.array([2, 3, 4, 8, 9, 10, 14, 15, 16])  # uz rx ry


def _to_global(K_local: np.ndarray, R: np.ndarray) -> np.ndarray:
    """T^T K T with T = diag(R, ..., R), one 3 x 3 block per node and field, as two batched products with R alone
    (a tenth of the time of the 18 x 18 products with T)."""
    m = len(R)
    right = np.matmul(K_local.reshape(m, 108, 3), R)  # rows (node a, k, node b), columns j
    return np.matmul(np.swapaxes(R, 1, 2)[:, None], right.reshape(m, 6, 3, 18)).reshape(m, 18, 18)


def element_stiffness(p, h, E, nu, drilling_factor=1e-2, bending_factor=1.0):
    """Global-frame stiffness (m, 18, 18) of flat shell triangles with corner coordinates p (m, 3, 3) mm.

    bending_factor (scalar or per element) multiplies the bending stiffness E h^3 / 12 (1 - nu^2) alone: the
    membrane/bending balance of the model (1 is a homogeneous shell of thickness h)."""
    R, xy, area = local_frames(p)
    h = np.broadcast_to(np.asarray(h, float), area.shape)
    bending_factor = np.broadcast_to(np.asarray(bending_factor, float), area.shape)
    K = np.zeros((len(area), 18, 18))
    K[:, MEMBRANE_DOFS[:, None], MEMBRANE_DOFS] = membrane_drilling_stiffness(xy, area, h, E, nu, drilling_factor)
    K[:, BENDING_DOFS[:, None], BENDING_DOFS] = (dkt_bending_stiffness(xy, area, h, E, nu)
                                                 * bending_factor[:, None, None])
    return _to_global(K, R)


def element_mass(p, h, rho, kind="lumped", rotary_inertia=False):
    """Global-frame mass (m, 18, 18).

    lumped: a third of rho*h*A on each node's translations. consistent: the same total spread with the
    linear-interpolation matrix A/12 (1 + delta_ij). Both are invariant under rotation, so no transformation to
    global axes is needed.

    rotary_inertia: also rho*h^3/12*A on each rotation, the drilling one included (Mindlin's rotary inertia).
    Kirchhoff's theory, which the DKT element discretises, has none, and with it this model gains spurious modes
    that are almost pure rotation (the drilling penalty and the rotary inertia oscillate against each other): on
    the 10,000-node face with its 3 mm upper part, 75 of modes 120-200, all within 30.6-31.6 kHz, where the model
    without it has plate modes up to 45 kHz (`python bench/modes.py --no-ccx --rotary-inertia` counts them). Off
    by default.
    """
    _, _, area = local_frames(p)
    h = np.broadcast_to(np.asarray(h, float), area.shape)
    per_dof = np.array([1, 1, 1, 0, 0, 0], float)[None, :] * (rho * h * area)[:, None]
    if rotary_inertia:
        per_dof += np.array([0, 0, 0, 1, 1, 1], float)[None, :] * (rho * h**3 / 12 * area)[:, None]
    if kind == "lumped":
        weights = np.eye(3) / 3
    elif kind == "consistent":
        weights = (np.ones((3, 3)) + np.eye(3)) / 12
    else:
        raise ValueError(f"mass must be 'lumped' or 'consistent', not {kind!r}")
    # M[(a, dof), (b, dof)] = weights[a, b] * per_dof[dof]
    M = np.einsum("ab,md,de->madbe", weights, per_dof, np.eye(6))
    return M.reshape(len(area), 18, 18)
