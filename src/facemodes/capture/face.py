"""Procedural human face: a smooth height field z(x, y) over an egg-shaped outline.

Frame (the face's own frame), millimetres, right-handed:
  x across the face, +x = the actor's LEFT (the viewer's right),
  y up (chin at negative y, hairline at positive y),
  z toward the viewer (the nose tip has the largest z).
The origin is the centre of the outline (between the eyes and the mouth, at
the nose).  The surface is a single-valued height field seen from +z, so a
camera pair in front of the face sees all of it (no overhangs).

Built from smooth analytic pieces (Gaussian bumps and grooves on a curved-back
shell): C1 everywhere (smooth except for curvature jumps on a few seams, e.g.
the nose's asymmetric profile at the tip row), with slopes kept moderate
(< ~65 deg) so lifted triangles stay well shaped.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.spatial import Delaunay, cKDTree

# Integer labels returned by regions(); -1 means outside the outline.
REGIONS = {"skin": 0, "eye": 1, "brow": 2, "lips": 3, "nostril": 4}
OUTSIDE = -1


@dataclass(frozen=True)
class FaceShape:
    """Shape parameters; the defaults are an average adult face (mm)."""
    width_mm: float = 150.0           # outline width (x)
    height_mm: float = 200.0          # outline height (y), chin to hairline
    depth_mm: float = 32.0            # how far the outline rim curves back (z)
    jaw_taper: float = 0.14           # outline narrowing toward the chin (0 = ellipse)
    eye_spacing_mm: float = 64.0      # interpupillary distance
    eye_socket_depth_mm: float = 11.0
    brow_ridge_mm: float = 5.0        # brow ridge height above the shell
    nose_length_mm: float = 46.0      # nasion to tip, vertical
    nose_projection_mm: float = 22.0  # tip height above the shell
    nose_width_mm: float = 34.0       # alar width
    lip_fullness_mm: float = 6.0
    mouth_width_mm: float = 50.0
    chin_projection_mm: float = 10.0
    cheek_fullness_mm: float = 9.0


def actor_shape(seed: int) -> FaceShape:
    """Deterministic plausible variation (each parameter +-10 %) around the defaults."""
    rng = np.random.default_rng(seed)
    base = FaceShape()
    # Uniform in +-10 % keeps every actor well inside +-15 % of the default outline.
    return replace(base, **{f.name: float(getattr(base, f.name) * rng.uniform(0.9, 1.1))
                            for f in fields(base)})


def _g(x, y, x0, y0, sx, sy):
    return np.exp(-0.5 * (((x - x0) / sx) ** 2 + ((y - y0) / sy) ** 2))


def _pair(x, y, x0, y0, sx, sy):
    """Mirror pair of bumps at +-x0 (a bump in |x| would have a kink at x = 0)."""
    return _g(x, y, x0, y0, sx, sy) + _g(x, y, -x0, y0, sx, sy)


def feature_layout(s: FaceShape) -> dict:
    """Feature positions; vertical ones scale with the face height."""
    b = s.height_mm / 2
    eye_y = 0.19 * b
    nasion = eye_y + 4.0
    tip = nasion - s.nose_length_mm
    mouth = -0.56 * b           # stomion: a third of the way from nose base to chin
    return dict(a=s.width_mm / 2, b=b, eye_x=s.eye_spacing_mm / 2, eye_y=eye_y,
                brow_y=eye_y + 13.0, nasion=nasion, tip=tip, mouth=mouth,
                chin=-0.86 * b, cheek_y=eye_y - 30.0, mouth_hw=s.mouth_width_mm / 2)


def outline_scale(y, s: FaceShape):
    """Normalised coordinates: (x/ax(y))**2 + v**2 = 1 on the egg-shaped outline."""
    e = s.jaw_taper
    v_max = (np.sqrt(1 + 4 * e * e) - 1) / (2 * e) if e > 0 else 0.0
    u_max = np.exp(e * v_max) * np.sqrt(1 - v_max ** 2)  # so the full width is width_mm
    v = y / (s.height_mm / 2)
    return v, s.width_mm / 2 * np.exp(e * v) / u_max


def inside(x, y, shape: FaceShape = FaceShape()):
    """Boolean array: strictly inside the face outline (width_mm x height_mm egg)."""
    v, ax = outline_scale(np.asarray(y, float), shape)
    return (np.asarray(x, float) / ax) ** 2 + v ** 2 < 1.0


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def height(x, y, shape: FaceShape = FaceShape()):
    """z(x, y) in mm, vectorised; finite everywhere (defined beyond the outline too)."""
    s, L = shape, feature_layout(shape)
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    v, ax = outline_scale(y, s)
    u = x / ax
    # Shell: curves back toward the rim, more sideways (toward the ears) than up/down.
    cv = np.where(v > 0, 0.45, 0.35)   # C1 at v = 0; the forehead recedes a bit more
    z = -s.depth_mm * (u * u + cv * v * v)
    # Forehead/brow ridges with a glabella between them.
    z += s.brow_ridge_mm * np.exp(-0.5 * ((y - L["brow_y"]) / 6.5) ** 2) * (
        np.exp(-0.5 * ((x - 28.0) / 17.0) ** 2) + np.exp(-0.5 * ((x + 28.0) / 17.0) ** 2)
        + 0.6 * np.exp(-0.5 * (x / 10.0) ** 2))
    # Eye sockets (concave), with the eyeball/lids bulging inside them.
    ex, ey = L["eye_x"], L["eye_y"]
    z -= s.eye_socket_depth_mm * _pair(x, y, ex - 2.0, ey + 2.0, 14.0, 10.0)
    z += 0.5 * s.eye_socket_depth_mm * _pair(x, y, ex, ey, 10.0, 6.0)
    # Cheeks and cheekbones.
    z += s.cheek_fullness_mm * _pair(x, y, 44.0, L["cheek_y"], 17.0, 15.0)
    z += 0.6 * s.cheek_fullness_mm * _pair(x, y, 50.0, ey - 14.0, 14.0, 8.0)
    # Nose: a ridge rising from the nasion to the tip, widening toward the tip;
    # asymmetric in y (long dorsum above the tip, short underside below it).
    tip, P = L["tip"], s.nose_projection_mm
    t = (y - tip) / (L["nasion"] - tip)
    sy = np.where(y > tip, 0.5 * s.nose_length_mm, 8.5)
    wx = 10.0 - 5.0 * _smoothstep(t)
    z += P * np.exp(-0.5 * ((y - tip) / sy) ** 2) * np.exp(-0.5 * (x / wx) ** 2)
    z += 0.12 * P * _g(x, y, 0.0, tip, 6.0, 5.0)                # rounded tip lobule
    alx = s.nose_width_mm / 2 - 5.5
    z += 0.3 * P * _pair(x, y, alx, tip - 7.0, 5.0, 5.0)         # alae
    z -= 2.5 * _pair(x, y, 6.0, tip - 9.5, 2.8, 2.8)              # nostrils
    # Mouth: the dental arch pushes the lips forward; upper and lower lip with a
    # mouth line between them that fades out at the corners.
    m, hw, lf = L["mouth"], L["mouth_hw"], s.lip_fullness_mm
    line = m + 0.0015 * x * x
    z += 9.0 * _g(x, y, 0.0, m + 3.0, 26.0, 20.0)
    z += 1.2 * lf * _g(x, y, 0.0, m + 3.5, 0.7 * hw, 3.2)
    z += 1.3 * lf * _g(x, y, 0.0, m - 4.5, 0.6 * hw, 4.0)
    z -= 2.5 * np.exp(-0.5 * ((y - line) / 1.5) ** 2 - (x / (0.85 * hw)) ** 4)
    # Chin.
    z += s.chin_projection_mm * _g(x, y, 0.0, L["chin"], 16.0, 10.0)
    return z


def landmarks(shape: FaceShape = FaceShape()) -> dict[str, np.ndarray]:
    """Named 3D points on the surface; left_* are at +x (the actor's left)."""
    L = feature_layout(shape)
    # The nose tip is the true maximum of z (the shell shifts it a little from L["tip"]).
    r = minimize_scalar(lambda y: -height(0.0, y, shape), method="bounded",
                        bounds=(L["tip"] - 10, L["tip"] + 10), options={"xatol": 1e-4})
    ex, ey, hw = L["eye_x"], L["eye_y"], L["mouth_hw"]
    xy = {"nose_tip": (0.0, r.x),
          "left_mouth_corner": (hw, L["mouth"] + 0.0015 * hw * hw),
          "right_mouth_corner": (-hw, L["mouth"] + 0.0015 * hw * hw),
          "upper_lip": (0.0, L["mouth"] + 4.0), "lower_lip": (0.0, L["mouth"] - 5.0),
          "chin": (0.0, L["chin"]),
          "left_eye": (ex, ey), "right_eye": (-ex, ey),
          "left_brow": (28.0, L["brow_y"]), "right_brow": (-28.0, L["brow_y"]),
          "left_cheek": (44.0, L["cheek_y"]), "right_cheek": (-44.0, L["cheek_y"]),
          "forehead": (0.0, 0.7 * L["b"])}
    return {k: np.array([px, py, float(height(px, py, shape))]) for k, (px, py) in xy.items()}


def regions(x, y, shape: FaceShape = FaceShape()):
    """Integer labels per point, see REGIONS; OUTSIDE (-1) beyond the outline."""
    L = feature_layout(shape)
    x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
    ax_ = abs(x)
    lab = np.full(x.shape, REGIONS["skin"], dtype=np.int64)
    ex, ey = L["eye_x"], L["eye_y"]
    brow_c = L["brow_y"] + 3.0 - 0.006 * (ax_ - 26.0) ** 2     # gently arched
    lab[((ax_ - 28.0) / 21.0) ** 2 + ((y - brow_c) / 3.5) ** 2 < 1] = REGIONS["brow"]
    lab[((ax_ - ex) / 14.0) ** 2 + ((y - ey) / 5.5) ** 2 < 1] = REGIONS["eye"]
    hw, lf = L["mouth_hw"], shape.lip_fullness_mm
    line = L["mouth"] + 0.0015 * x * x
    taper = np.sqrt(np.clip(1 - (x / hw) ** 2, 0, 1))
    lab[(y < line + 1.4 * lf * taper) & (y > line - 1.7 * lf * taper)] = REGIONS["lips"]
    lab[((ax_ - 6.0) / 4.0) ** 2 + ((y - (L["tip"] - 9.5)) / 2.5) ** 2 < 1] = REGIONS["nostril"]
    lab[~inside(x, y, shape)] = OUTSIDE
    return lab


def _outline(shape: FaceShape, n: int) -> tuple[np.ndarray, float]:
    """n points evenly spaced by arc length, counter-clockwise from the chin; perimeter."""
    phi = np.linspace(-np.pi / 2, 1.5 * np.pi, 20 * n + 2001)
    v = np.sin(phi)
    _, ax = outline_scale(v * shape.height_mm / 2, shape)
    p = np.column_stack([ax * np.cos(phi), v * shape.height_mm / 2])
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    t = np.arange(n) * s[-1] / n
    return np.column_stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])]), s[-1]


def _lattice(h: float, shape: FaceShape, tree: cKDTree) -> np.ndarray:
    """Equilateral lattice points inside the outline, at least 0.65 h from the border."""
    dy = h * np.sqrt(3) / 2
    rows = np.arange(-int(shape.height_mm / 2 / dy) - 1, int(shape.height_mm / 2 / dy) + 2)
    nx = int(0.6 * shape.width_mm / h) + 2
    i = np.arange(-nx, nx + 1)
    X = (i[None, :] + 0.5 * (rows[:, None] % 2)).ravel() * h   # symmetric about x = 0
    Y = np.repeat(rows * dy, i.size)
    keep = inside(X, Y, shape)
    P = np.column_stack([X[keep], Y[keep]])
    # Only nearness matters: the bounded query is fast and returns inf for far points.
    return P[np.isinf(tree.query(P, distance_upper_bound=0.65 * h)[0])]


def face_mesh(n_nodes: int, shape: FaceShape = FaceShape()) -> tuple[np.ndarray, np.ndarray]:
    """Triangulated face: vertices (n, 3) mm, faces (m, 3) int64, normals toward +z.

    Vertex order: border nodes first (counter-clockwise from the chin), then
    interior lattice nodes row by row.  Deterministic.
    """
    dense, per = _outline(shape, 4000)
    tree = cKDTree(dense)
    area = np.pi * shape.width_mm * shape.height_mm / 4          # ~, refined below
    h = np.sqrt(area / (n_nodes * np.sqrt(3) / 2))
    for _ in range(8):                                           # fit the node count
        n_in = len(_lattice(h, shape, tree))
        h *= np.sqrt((n_in + 1.1 * per / h) / n_nodes)   # border ~10 % denser: better band
    interior = _lattice(h, shape, tree)
    # The border takes up the remainder so the total is exact (spacing within limits).
    n_b = int(np.clip(n_nodes - len(interior), 0.9 * per / h, 1.35 * per / h))
    border, _ = _outline(shape, max(n_b, 12))
    pts = np.vstack([border, interior])
    nb = len(border)
    # A few optimal-Delaunay (ODT) passes even out the band next to the border;
    # the equilateral interior is a fixed point, so only the band is triangulated
    # (the hole it leaves only touches nodes that do not move).  Topology rarely
    # changes, so it is kept fixed until the final triangulation.
    depth = tree.query(pts, distance_upper_bound=3.5 * h)[0]
    band = np.flatnonzero(depth < 3.5 * h)
    tri = band[_triangulate(pts[band], shape)]
    move = np.flatnonzero(depth[nb:] < 2.0 * h) + nb
    for _ in range(3):
        pts[move] = _odt_targets(pts, tri)[move]
    tri = _triangulate(pts, shape)
    verts = np.column_stack([pts, height(pts[:, 0], pts[:, 1], shape)])
    return verts, tri


def _odt_targets(pts: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Area-weighted mean of the circumcentres of the triangles around each node."""
    P = pts[tri]
    l2 = np.stack([((P[:, (k + 1) % 3] - P[:, (k + 2) % 3]) ** 2).sum(1) for k in range(3)], 1)
    lam = l2 * (l2.sum(1, keepdims=True) - 2 * l2)       # barycentrics of the circumcentre
    cc = (lam[:, :, None] * P).sum(1) / lam.sum(1, keepdims=True)
    d = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
    area = np.repeat(0.5 * np.abs(d[0][:, 0] * d[1][:, 1] - d[0][:, 1] * d[1][:, 0]), 3)
    w = np.bincount(tri.ravel(), area, len(pts))
    out = [np.bincount(tri.ravel(), area * np.repeat(cc[:, k], 3), len(pts)) for k in range(2)]
    return np.column_stack(out) / np.maximum(w, 1e-300)[:, None]


def _triangulate(pts: np.ndarray, shape: FaceShape) -> np.ndarray:
    tri = Delaunay(pts).simplices.astype(np.int64)
    c = pts[tri].mean(axis=1)
    tri = tri[inside(c[:, 0], c[:, 1], shape)]     # guard against any concave border stretch
    a, b, d = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (d[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (d[:, 0] - a[:, 0])
    tri[cross < 0] = tri[cross < 0][:, [0, 2, 1]]   # counter-clockwise in xy => normals +z
    # Stable face order: rotate so the smallest index leads, then sort rows.
    r = np.argmin(tri, axis=1)
    tri = np.take_along_axis(tri, (r[:, None] + np.arange(3)) % 3, axis=1)
    return tri[np.lexsort(tri.T[::-1])]
