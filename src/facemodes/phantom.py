"""Phantom actors: what a real capture session writes (calibration boards, neutral and expression image pairs of a
speckled face), plus the ground truth, from the procedural face and its expression fields.

Geometry is in the left camera's frame (OpenCV: x right, y down, z forward), mm. A point X of the left frame is
R X + T in the right camera's frame. Images are rendered by ray casting: every pixel's ray (through the lens
distortion, inverted once per camera) is marched to the first intersection with the surface, which is held as a
height field over a fine grid in the face's own frame, with the material coordinates (u, v) of every point so
that the speckle texture moves with the skin.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from . import expressions, face

GRID_MM = 0.15  # spacing of the face-frame grids that hold the surface, its material coordinates and texture
# Face frame (x actor's left, y up, z toward the viewer) -> left camera (x right, y down, z forward): the actor
# faces the rig, so its left is the image's right.
FACE_TO_CAMERA = np.diag([1.0, -1.0, -1.0])


@dataclass
class Camera:
    K: np.ndarray  # 3 x 3, px
    dist: np.ndarray  # k1 k2 p1 p2 k3
    R: np.ndarray  # left frame -> this camera
    T: np.ndarray  # mm

    @property
    def centre(self) -> np.ndarray:
        return -self.R.T @ self.T

    def project(self, X: np.ndarray) -> np.ndarray:
        """Pixel coordinates (n, 2) of points X (n, 3) in the left frame."""
        rvec = cv2.Rodrigues(self.R)[0]
        return cv2.projectPoints(np.asarray(X, float).reshape(-1, 1, 3), rvec, self.T.astype(float), self.K,
                                 self.dist)[0].reshape(-1, 2)

    def rays(self, size, offsets=(0.0,)) -> np.ndarray:
        """Unit ray directions (h, w, 3) in the left frame through every pixel centre (+ offset, px)."""
        w, h = size
        xs, ys = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        pts = np.stack([xs.ravel(), ys.ravel()], axis=1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-10)
        norm = cv2.undistortPoints(pts, self.K, self.dist, None, np.eye(3), np.eye(3), crit).reshape(-1, 2)
        # Polish with the forward model itself, so that project(ray) lands on the pixel to round-off.
        target = (pts.reshape(-1, 2) - self.K[:2, 2]) / np.diag(self.K)[:2]
        for _ in range(5):
            norm += target - distort(norm, self.dist)
        d = np.column_stack([norm, np.ones(len(norm))]) @ self.R  # camera -> left frame: R^T d
        d /= np.linalg.norm(d, axis=1)[:, None]
        return d.reshape(h, w, 3)


def distort(xy: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Brown-Conrady (OpenCV's k1 k2 p1 p2 k3) on normalised coordinates (n, 2)."""
    k1, k2, p1, p2, k3 = dist
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return np.column_stack([x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y])


@dataclass
class Rig:
    left: Camera
    right: Camera
    image_size: tuple[int, int]  # width, height
    face_R: np.ndarray  # face frame -> left frame
    face_t: np.ndarray  # mm


def make_rig(seed: int = 0, image_size=(1280, 1024), baseline_mm=None, vergence_deg=None,
             distance_mm=600.0) -> Rig:
    """A face-capture stereo rig: two converging cameras with Brown-Conrady distortion (k1 k2 p1 p2 k3)."""
    rng = np.random.default_rng([seed, 7])
    w, h = image_size
    vergence = np.radians(vergence_deg or rng.uniform(12, 18))
    # The axes cross at the working distance: baseline = distance * tan(vergence) (150-220 mm here).
    baseline = baseline_mm or distance_mm * np.tan(vergence)
    cams = []
    for side in (0, 1):
        f = 0.9 * h * distance_mm / 200.0 * rng.uniform(0.98, 1.02)  # a 200 mm face fills ~90 % of the height
        K = np.array([[f, 0, w / 2 + rng.uniform(-8, 8)], [0, f * rng.uniform(0.999, 1.001), h / 2 + rng.uniform(-8, 8)],
                      [0, 0, 1]])
        dist = np.array([rng.uniform(-0.12, -0.05), rng.uniform(0.05, 0.15), rng.uniform(-5e-4, 5e-4),
                         rng.uniform(-5e-4, 5e-4), 0.0])
        cams.append((K, dist))
    # The right camera sits at +baseline along x and turns toward the left camera's axis by the vergence.
    c, s = np.cos(vergence), np.sin(vergence)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    centre = np.array([baseline, 0.0, 0.0])
    left = Camera(cams[0][0], cams[0][1], np.eye(3), np.zeros(3))
    right = Camera(cams[1][0], cams[1][1], R, -R @ centre)
    # The face looks at the rig from where the optical axes cross (on the left camera's axis).
    return Rig(left, right, (w, h), FACE_TO_CAMERA, np.array([0.0, 0.0, baseline / np.tan(vergence)]))


# ---------------------------------------------------------------- the surface as grids in the face frame


@dataclass
class SurfaceGrid:
    x0: float  # face-frame x of column 0, mm
    y0: float  # face-frame y of row 0
    Z: np.ndarray  # height of the (deformed) surface over (x, y)
    U: np.ndarray  # material coordinates of the point seen there
    V: np.ndarray
    Zx: np.ndarray  # slopes dZ/dx, dZ/dy
    Zy: np.ndarray
    inside: np.ndarray  # float 0/1: inside the face outline (material)

    def sample(self, grid, x, y, interpolation=cv2.INTER_LINEAR):
        """grid values at face-frame points (x, y), of any shape."""
        mx = ((x - self.x0) / GRID_MM).astype(np.float32)
        my = ((y - self.y0) / GRID_MM).astype(np.float32)
        if mx.ndim == 2 and max(mx.shape) < 32767:
            return cv2.remap(grid, mx, my, interpolation, borderMode=cv2.BORDER_REPLICATE)
        # remap takes maps of fewer than 32767 rows and columns: fold long point lists into rows of 4096.
        n, cols = mx.size, 4096
        rows = -(-n // cols)
        fold = lambda a: np.pad(a.ravel(), (0, rows * cols - n)).reshape(rows, cols)
        out = cv2.remap(grid, fold(mx), fold(my), interpolation, borderMode=cv2.BORDER_REPLICATE)
        return out.ravel()[:n].reshape(mx.shape)


def _axes(shape: face.FaceShape):
    half_w, half_h = 0.6 * shape.width_mm, 0.6 * shape.height_mm
    return np.arange(-half_w, half_w + GRID_MM / 2, GRID_MM), np.arange(-half_h, half_h + GRID_MM / 2, GRID_MM)


def face_grids(shape: face.FaceShape, displacement=None, neutral: SurfaceGrid | None = None) -> SurfaceGrid:
    """The (deformed) face on a GRID_MM grid: heights, slopes and material coordinates. `displacement` maps
    material points (n, 3) to their displacement (n, 3) in the face frame (None: the neutral); `neutral`, the
    actor's neutral grid, saves evaluating the face again."""
    xs, ys = _axes(shape)
    u, v = np.meshgrid(xs, ys)
    h0 = neutral.Z if neutral is not None else face.height(u, v, shape).astype(np.float32)
    if displacement is None:
        U, V, Z = u.astype(np.float32), v.astype(np.float32), h0
    else:
        d = displacement(np.column_stack([u.ravel(), v.ravel(), h0.ravel()])).reshape(*u.shape, 3).astype(np.float32)
        grid = SurfaceGrid(xs[0], ys[0], None, None, None, None, None, None)
        # Invert x = u + dx(u, v): fixed-point iterations, each a grid lookup of the displacement.
        U, V = u.astype(np.float32), v.astype(np.float32)
        for _ in range(30):
            U_new = u - grid.sample(d[..., 0], U, V)
            V_new = v - grid.sample(d[..., 1], U, V)
            step = max(np.abs(U_new - U).max(), np.abs(V_new - V).max())
            U, V = U_new.astype(np.float32), V_new.astype(np.float32)
            if step < 1e-4:
                break
        Z = grid.sample(h0, U, V, cv2.INTER_CUBIC) + grid.sample(d[..., 2], U, V, cv2.INTER_CUBIC)
    Zy, Zx = np.gradient(Z.astype(np.float64), GRID_MM)
    inside = face.inside(U, V, shape).astype(np.float32)
    return SurfaceGrid(xs[0], ys[0], Z.astype(np.float32), U, V, Zx.astype(np.float32), Zy.astype(np.float32), inside)


def cast(grid: SurfaceGrid, origin: np.ndarray, rays: np.ndarray, max_steps: int = 200):
    """First intersection of rays (h, w, 3; face frame) from `origin` with the surface: t (h, w) and hit mask."""
    shape = rays.shape[:2]
    r = rays.reshape(-1, 3)
    z_front = float(grid.Z.max()) + 1.0
    z_back = float(grid.Z.min()) - 1.0
    t = (z_front - origin[2]) / r[:, 2]
    slope = float(np.hypot(grid.Zx, grid.Zy).max())
    rate = np.abs(r[:, 2]) + slope * np.hypot(r[:, 0], r[:, 1])
    # Sphere tracing: never step past the surface, since its height changes by at most `slope` per mm sideways.
    active = np.arange(len(t))
    for _ in range(max_steps):
        X = origin + t[active, None] * r[active]
        g = X[:, 2] - grid.sample(grid.Z, X[:, 0], X[:, 1])
        t[active] += np.maximum(g, 0.0) / rate[active]
        moving = (g > 1e-3) & (X[:, 2] > z_back)
        active = active[moving]
        if not len(active):
            break
    for _ in range(3):  # Newton to the exact root of z(t) - Z(x(t), y(t)) on the smooth interpolant
        X = origin + t[:, None] * r
        g = X[:, 2] - grid.sample(grid.Z, X[:, 0], X[:, 1], cv2.INTER_CUBIC)
        dg = r[:, 2] - (grid.sample(grid.Zx, X[:, 0], X[:, 1]) * r[:, 0]
                        + grid.sample(grid.Zy, X[:, 0], X[:, 1]) * r[:, 1])
        t -= g / np.where(np.abs(dg) > 1e-6, dg, 1e-6)
    X = origin + t[:, None] * r
    hit = np.abs(X[:, 2] - grid.sample(grid.Z, X[:, 0], X[:, 1], cv2.INTER_CUBIC)) < 1e-3
    hit &= grid.sample(grid.inside, X[:, 0], X[:, 1], cv2.INTER_NEAREST) > 0.5
    return t.reshape(shape), hit.reshape(shape)


# ---------------------------------------------------------------- texture and images


def speckle_texture(shape: face.FaceShape, seed: int, speckle_mm: float = 0.9) -> np.ndarray:
    """Albedo over the material grid: a random speckle (blobs about `speckle_mm` across) on the skin, none on the
    eyes and brows (low texture there leaves realistic holes), softer on the lips."""
    xs, ys = _axes(shape)
    rng = np.random.default_rng([seed, 11])
    noise = rng.standard_normal((len(ys), len(xs))).astype(np.float32)
    sigma = speckle_mm / 2.5 / GRID_MM
    field = cv2.GaussianBlur(noise, (0, 0), sigma)
    field /= field.std()
    albedo = 0.5 + 0.38 * np.tanh(1.5 * field)
    u, v = np.meshgrid(xs, ys)
    labels = face.regions(u, v, shape)
    albedo = np.where(labels == face.REGIONS["eye"], 0.22, albedo)
    albedo = np.where(labels == face.REGIONS["brow"], 0.18, albedo)
    albedo = np.where(labels == face.REGIONS["lips"], 0.45 + 0.5 * (albedo - 0.5), albedo)
    # Soften the region edges so that the texture stays band-limited.
    return cv2.GaussianBlur(albedo.astype(np.float32), (0, 0), 1.0)


def finish(image: np.ndarray, rng, noise: float, blur_px: float = 0.5) -> np.ndarray:
    """Sensor: slight blur, Gaussian noise (grey levels), 8-bit quantisation."""
    image = cv2.GaussianBlur(image.astype(np.float32), (0, 0), blur_px) if blur_px else image
    image = 255.0 * image + noise * rng.standard_normal(image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def render_face(rig: Rig, camera: Camera, grid: SurfaceGrid, albedo: np.ndarray, rays=None, rng=None,
                noise: float = 1.0) -> np.ndarray:
    """One camera's 8-bit image of the face (diffuse shading, speckled skin, dark background)."""
    rays = camera.rays(rig.image_size) if rays is None else rays
    # Into the face frame: X_face = R^T (X_left - t).
    origin = rig.face_R.T @ (camera.centre - rig.face_t)
    rays_f = rays @ rig.face_R  # R^T r for every ray
    t, hit = cast(grid, origin, rays_f)
    x, y = origin[0] + t * rays_f[..., 0], origin[1] + t * rays_f[..., 1]
    u, v = grid.sample(grid.U, x, y, cv2.INTER_CUBIC), grid.sample(grid.V, x, y, cv2.INTER_CUBIC)
    tex = grid.sample(albedo, u, v, cv2.INTER_CUBIC)
    zx, zy = grid.sample(grid.Zx, x, y), grid.sample(grid.Zy, x, y)
    normal = np.stack([-zx, -zy, np.ones_like(zx)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    light = np.array([0.3, 0.5, 1.0]) / np.linalg.norm([0.3, 0.5, 1.0])  # from above, in front: diffuse
    shade = 0.35 + 0.65 * np.clip(normal @ light, 0.0, 1.0)
    background = 0.08 + 0.02 * np.sin(0.05 * np.arange(rig.image_size[0]))[None, :]
    image = np.where(hit, tex * shade, background)
    return finish(image, rng or np.random.default_rng(0), noise)


def render_board(rig: Rig, camera: Camera, board_image: np.ndarray, board_px_per_mm: float, R_b, t_b, rays=None,
                 rng=None, noise: float = 1.0) -> np.ndarray:
    """A calibration board (its image, plane z = 0 in board coordinates) at pose X_left = R_b X_b + t_b."""
    rays = camera.rays(rig.image_size) if rays is None else rays
    n, c = R_b[:, 2], camera.centre
    t = ((t_b - c) @ n) / (rays @ n)
    X = c + t[..., None] * rays
    Xb = (X - t_b) @ R_b  # R_b^T (X - t_b)
    mx = (Xb[..., 0] * board_px_per_mm).astype(np.float32)
    my = (Xb[..., 1] * board_px_per_mm).astype(np.float32)
    white = cv2.remap(board_image.astype(np.float32) / 255.0, mx, my, cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0)
    image = np.where(white >= 0, 0.1 + 0.8 * white, 0.3) * np.where(t > 0, 1.0, 0.0)
    return finish(image, rng or np.random.default_rng(0), noise)
