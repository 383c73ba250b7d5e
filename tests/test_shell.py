"""The shell element and the modal solve against exact results."""

import numpy as np
import pytest
import scipy.linalg

from facemodes.fem import shell
from facemodes.fem.modal_basis import modal_basis
from facemodes.fem.shell_model import Material, assemble
from facemodes.io.mesh import structured_plate

PLATE = Material()  # the default material: every plate check below is dimensionless


def one_element(p):
    return shell.element_stiffness(p[None], 1.0, PLATE.E_mpa, PLATE.nu)[0]


@pytest.mark.parametrize(
    "p",
    [
        np.array([[0.0, 0, 0], [10, 0, 0], [3, 8, 0]]),
        # An arbitrary orientation in space, so the transformation to global axes is exercised too.
        np.array([[1.0, 2, 3], [9, -1, 5], [4, 7, -2]]),
    ],
)
def test_free_element_has_exactly_six_zero_energy_modes(p):
    K = one_element(p)
    assert np.allclose(K, K.T, atol=1e-9 * abs(K).max())
    w = scipy.linalg.eigvalsh(K)
    scale = w.max()
    assert np.sum(np.abs(w) < 1e-9 * scale) == 6
    assert w[6] > 1e-6 * scale  # the seventh is a real deformation mode


def rigid_motion(p, translation, rotation):
    """Nodal DOFs (18) of the rigid motion u = t + r x x."""
    d = np.zeros((3, 6))
    d[:, :3] = translation + np.cross(rotation, p)
    d[:, 3:] = rotation
    return d.ravel()


def test_rigid_motions_carry_no_energy():
    p = np.array([[1.0, 2, 3], [9, -1, 5], [4, 7, -2]])
    K = one_element(p)
    rng = np.random.default_rng(0)
    for _ in range(5):
        d = rigid_motion(p, rng.normal(size=3), rng.normal(size=3))
        assert abs(d @ K @ d) < 1e-9 * np.abs(K).max() * (d @ d)


def patch_mesh():
    # An irregular patch of five triangles around an interior node.
    v = np.array([[0, 0, 0], [10, 0, 0], [10, 8, 0], [0, 10, 0], [4.0, 3.5, 0], [6, 0, 0]], float)
    f = np.array([[0, 5, 4], [5, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    return v, f


def test_membrane_patch_test_constant_strain_is_exact():
    """Border nodes follow a linear in-plane field; the free interior node must follow it too."""
    v, f = patch_mesh()
    K, _ = assemble(v, f, 1.0, PLATE)
    exx, eyy, gxy = 1e-3, -2e-4, 5e-4
    u = np.zeros((len(v), 6))
    u[:, 0] = exx * v[:, 0] + 0.5 * gxy * v[:, 1]
    u[:, 1] = eyy * v[:, 1] + 0.5 * gxy * v[:, 0]
    _check_patch(K, u.ravel(), interior=4)


def test_bending_patch_test_constant_curvature_is_exact():
    """w = (kx x^2 + ky y^2 + kxy x y) / 2 on the border; DKT reproduces it at the interior node."""
    v, f = patch_mesh()
    K, _ = assemble(v, f, 1.0, PLATE)
    kx, ky, kxy = 1e-3, -4e-4, 6e-4
    x, y = v[:, 0], v[:, 1]
    u = np.zeros((len(v), 6))
    u[:, 2] = 0.5 * (kx * x**2 + ky * y**2 + kxy * x * y)
    u[:, 3] = ky * y + 0.5 * kxy * x  # rx = dw/dy
    u[:, 4] = -(kx * x + 0.5 * kxy * y)  # ry = -dw/dx
    _check_patch(K, u.ravel(), interior=4)


def _check_patch(K, exact, interior):
    """Solve for the interior node's six DOFs with every other node held on the exact field."""
    n = K.shape[0]
    free = 6 * interior + np.arange(6)
    fixed = np.setdiff1d(np.arange(n), free)
    Kd = K.toarray()
    solved = np.linalg.solve(Kd[np.ix_(free, free)], -Kd[np.ix_(free, fixed)] @ exact[fixed])
    # Both fields have zero in-plane rotation, so the exact drilling rotation is 0 as well.
    assert np.allclose(solved, exact[free], rtol=1e-8, atol=1e-12 * np.abs(exact).max()), (solved, exact[free])


D_PLATE = PLATE.E_mpa * 1.0**3 / (12 * (1 - PLATE.nu**2))


def leissa_lambda2(frequency_hz, a=100.0, h=1.0):
    return 2 * np.pi * frequency_hz * a**2 * np.sqrt(PLATE.rho_t_per_mm3 * h / D_PLATE)


@pytest.mark.parametrize("mass", ["lumped", "consistent"])
def test_clamped_square_plate_matches_leissa(mass):
    v, f = structured_plate(100.0, 100.0, 40, 40)
    basis = modal_basis(v, f, 1.0, n_modes=6, boundary="clamped", mass=mass)
    leissa = np.array([35.99, 73.41, 73.41, 108.27, 131.64, 132.24])
    error = leissa_lambda2(basis.frequency_hz) / leissa - 1
    assert np.all(np.abs(error) < 0.01), error


def test_simply_supported_square_plate_matches_navier():
    v, f = structured_plate(100.0, 100.0, 40, 40)
    basis = modal_basis(v, f, 1.0, n_modes=4, boundary="pinned")
    exact = np.pi**2 * np.array([2, 5, 5, 8])  # (m^2 + n^2) pi^2
    error = leissa_lambda2(basis.frequency_hz) / exact - 1
    assert np.all(np.abs(error) < 0.01), error


@pytest.mark.parametrize("rotary_inertia", [False, True])
def test_modes_are_mass_orthonormal_over_all_dofs(rotary_inertia):
    # Without rotary inertia (the default) the rotations carry no mass and come from statics; with it they count.
    v, f = structured_plate(100.0, 80.0, 12, 10)
    v[:, 2] = 5e-4 * (v[:, 0] - 50) ** 2  # curved, so membrane and bending couple
    basis = modal_basis(v, f, 1.0, n_modes=20, boundary="clamped", rotary_inertia=rotary_inertia)
    _, M = assemble(v, f, 1.0, PLATE, rotary_inertia=rotary_inertia)
    Q = np.concatenate([basis.shapes, basis.rotations], axis=2).reshape(20, -1)  # node-major: ux uy uz rx ry rz
    assert np.abs(Q @ M @ Q.T - np.eye(20)).max() < 1e-8
    assert np.all(np.diff(basis.frequency_hz) >= 0)


def test_free_plate_has_six_rigid_body_modes():
    v, f = structured_plate(100.0, 60.0, 10, 6)
    basis = modal_basis(v, f, 1.0, n_modes=10, boundary="free")
    f_hz = basis.frequency_hz
    assert np.all(f_hz[:6] < 1e-3 * f_hz[6])
