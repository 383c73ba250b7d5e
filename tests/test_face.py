"""Tests for the procedural face surface and its triangulation."""

import numpy as np
import pytest

from facemodes.capture.face import (OUTSIDE, REGIONS, FaceShape, actor_shape, face_mesh, height,
                            inside, landmarks, regions)
from facemodes.io.mesh import min_angles_deg, n_components


def border_loops(faces):
    """Directed border edges and the number of closed loops they form."""
    e = np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return e, cnt, cnt[inv.ravel()] == 1


@pytest.fixture(scope="module")
def mesh3k():
    return face_mesh(3000)


def test_deterministic():
    v1, f1 = face_mesh(2000)
    v2, f2 = face_mesh(2000)
    assert np.array_equal(v1, v2) and np.array_equal(f1, f2)
    assert v1.dtype == np.float64 and f1.dtype == np.int64
    assert v1.shape[1] == 3 and f1.shape[1] == 3


@pytest.mark.parametrize("n", [200, 317, 1000, 4321, 10000, 50000])
def test_node_count(n):
    v, f = face_mesh(n)
    assert abs(len(v) - n) <= 0.03 * n
    assert np.array_equal(np.unique(f), np.arange(len(v)))  # every vertex used


@pytest.mark.parametrize("n", [200, 1000, 10000])
def test_topology(n):
    v, f = face_mesh(n)
    assert len(np.unique(np.sort(f, axis=1), axis=0)) == len(f)
    e, cnt, is_border = border_loops(f)
    assert cnt.max() <= 2  # manifold: no edge shared by more than two triangles
    # Consistent orientation: each interior edge is used once in each direction.
    assert len(np.unique(e, axis=0)) == len(e)
    # Exactly one border loop: every border vertex has one outgoing border edge,
    # and following them from any vertex visits all border vertices.
    b = e[is_border]
    nxt = dict(zip(b[:, 0].tolist(), b[:, 1].tolist()))
    assert len(nxt) == len(b)
    start = b[0, 0]
    i, steps = nxt[start], 1
    while i != start and steps <= len(b):
        i, steps = nxt[i], steps + 1
    assert steps == len(b)
    assert n_components(len(v), f) == 1
    # Vertex-manifold: Euler characteristic of a disc.
    n_edges = len(cnt)
    assert len(v) - n_edges + len(f) == 1


@pytest.mark.parametrize("n", [200, 500, 2000, 10000, 30000])
def test_min_angle(n):
    v, f = face_mesh(n)
    assert min_angles_deg(v, f).min() >= 20.0


def test_actor_min_angle():
    for seed in range(4):
        v, f = face_mesh(1500, actor_shape(seed))
        assert min_angles_deg(v, f).min() >= 20.0


def test_normals_toward_viewer(mesh3k):
    v, f = mesh3k
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert (n[:, 2] > 0).all()


def test_nose_tip_is_highest(mesh3k):
    v, _ = mesh3k
    tip = landmarks()["nose_tip"]
    top = v[np.argmax(v[:, 2])]
    assert abs(top[2] - tip[2]) < 2.0
    assert np.linalg.norm(top[:2] - tip[:2]) < 4.0
    # Also the maximum of the height field itself over a fine grid.
    x, y = np.meshgrid(np.linspace(-75, 75, 601), np.linspace(-100, 100, 801))
    z = np.where(inside(x, y), height(x, y), -np.inf)
    assert z.max() <= tip[2] + 1e-6


def test_landmarks_anatomy():
    L = landmarks()
    for side in ("left", "right"):
        eye = L[f"{side}_eye"]
        assert eye[2] < L[f"{side}_brow"][2] - 2.0
        assert eye[2] < L[f"{side}_cheek"][2] - 2.0
        assert 30.0 < L["nose_tip"][2] - eye[2] < 45.0
    assert L["left_eye"][0] > 0 > L["right_eye"][0]
    assert L["left_mouth_corner"][0] > 0 > L["right_mouth_corner"][0]
    # Vertical order, chin to forehead.
    ys = [L[k][1] for k in ("chin", "lower_lip", "upper_lip", "nose_tip", "left_eye",
                            "left_brow", "forehead")]
    assert np.all(np.diff(ys) > 0)
    for k, p in L.items():
        assert p.shape == (3,) and inside(p[0], p[1]), k
        assert abs(p[2] - height(p[0], p[1])) < 1e-9


def test_symmetric():
    x, y = np.meshgrid(np.linspace(-70, 70, 71), np.linspace(-95, 95, 96))
    assert np.allclose(height(x, y), height(-x, y))


def test_c1_no_kinks():
    """One-sided slopes agree (C1), also on the mirror line and the piecewise seams."""
    rng = np.random.default_rng(0)
    tip_y = landmarks()["nose_tip"][1]
    y = np.r_[np.linspace(-95, 95, 191), tip_y, -23.0]
    x = rng.uniform(-70, 70, 400)
    e = 1e-5
    for px, py in [(np.zeros_like(y), y), (x, np.zeros_like(x)), (x, np.full_like(x, tip_y)),
                   (x, rng.uniform(-95, 95, x.size))]:
        for dx, dy in [(e, 0.0), (0.0, e)]:
            fwd = (height(px + dx, py + dy) - height(px, py)) / e
            bwd = (height(px, py) - height(px - dx, py - dy)) / e
            assert np.abs(fwd - bwd).max() < 1e-3


def test_height_finite_and_moderate_slopes():
    for shape in [FaceShape()] + [actor_shape(s) for s in range(3)]:
        x, y = np.meshgrid(np.linspace(-90, 90, 721), np.linspace(-120, 120, 961))
        z = height(x, y, shape)
        m = inside(x, y, shape)
        assert np.isfinite(z).all()
        gy, gx = np.gradient(z, y[:, 0], x[0])
        slope = np.degrees(np.arctan(np.hypot(gx, gy)))
        assert slope[m].max() < 70.0
        # Curves back toward the outline by a few tens of mm.
        assert 15.0 < z[m].max() - z[m].min() < 90.0


def test_actor_shapes():
    shapes = [actor_shape(s) for s in range(8)]
    assert actor_shape(3) == actor_shape(3)
    assert len(set(shapes)) == len(shapes)
    x, y = np.meshgrid(np.linspace(-60, 60, 25), np.linspace(-80, 80, 33))
    zs = [height(x, y, s) for s in shapes]
    assert all(np.abs(zs[0] - z).max() > 1.0 for z in zs[1:])
    for s in shapes:
        v, _ = face_mesh(800, s)
        w = v[:, 0].max() - v[:, 0].min()
        h = v[:, 1].max() - v[:, 1].min()
        assert 0.85 * 150 <= w <= 1.15 * 150 and 0.85 * 200 <= h <= 1.15 * 200


def test_outline_size_default():
    v, _ = face_mesh(2000)
    assert abs(v[:, 0].max() - v[:, 0].min() - 150.0) < 1.0
    assert abs(v[:, 1].max() - v[:, 1].min() - 200.0) < 1.0
    assert inside(0.0, 0.0) and not inside(76.0, 0.0) and not inside(0.0, -101.0)


def test_regions():
    L = landmarks()
    pts = {"left_eye": "eye", "right_eye": "eye", "nose_tip": "skin", "forehead": "skin",
           "left_brow": "brow", "right_brow": "brow",
           "left_cheek": "skin", "chin": "skin", "upper_lip": "lips", "lower_lip": "lips"}
    for k, name in pts.items():
        assert regions(L[k][0], L[k][1]) == REGIONS[name], k
    x, y = np.meshgrid(np.linspace(-80, 80, 321), np.linspace(-105, 105, 421))
    lab = regions(x, y)
    assert lab.shape == x.shape
    assert set(np.unique(lab)) == set(REGIONS.values()) | {OUTSIDE}
    assert (lab[~inside(x, y)] == OUTSIDE).all()
    # The brow band lies just above each eye; the nostrils just below the nose tip.
    for sx in (1, -1):
        assert regions(sx * 28.0, L["left_brow"][1] + 2.0) == REGIONS["brow"]
    cols = np.unique(x[lab == REGIONS["nostril"]])
    assert (np.abs(cols) < 12).all()
    assert (y[lab == REGIONS["nostril"]] < L["nose_tip"][1]).all()
