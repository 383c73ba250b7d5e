"""Phantom actors: what a real capture session writes (calibration boards, neutral and expression image pairs of a
speckled face), plus the ground truth: real faces (facemodes.capture.ict_face: ICT-FaceKit's identity modes and expression
shapes, the default) or the procedural face and its expression fields (facemodes.capture.face, facemodes.capture.expressions).

Geometry is in the left camera's frame (OpenCV: x right, y down, z forward), mm. A point X of the left frame is
R X + T in the right camera's frame. Images are rendered by ray casting: every pixel's ray (through the lens
distortion, inverted once per camera) meets the surface first where it is seen. The real face is the deformed
triangle mesh itself (exact ray-triangle intersection, a z-buffer over the triangles a pixel's projection covers),
its speckle a solid texture at each hit's material point; the procedural face is a height field over a fine grid in
the face's own frame, marched to its first intersection, with the material coordinates (u, v) of every point. Either
way the speckle texture moves with the skin.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from . import expressions, face, ict_face
from ..config import default
from ..io.atomic import MANIFEST, replacing, replacing_dir
from ..io.board import Board, write_board_json
from ..io.images import write_image
from ..io import rig as rig_file
from ..io.mesh import vertex_normals
from ..io.truth import is_truth_file, writing_truth

# A sensor integrates the light over each pixel's area. Sampled at the pixel's centre alone, the speckle aliases
# where the skin is foreshortened (the face's sides in the other camera), which biased the matches there and set
# the real face's error floor (docs/benchmarks.md). The real face's texture is averaged over PIXEL_SAMPLES x
# PIXEL_SAMPLES points of every pixel.
PIXEL_SAMPLES = 2
COARSE = 3  # expression fields are evaluated on a grid this many times coarser, then upsampled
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

    def rays(self, size, offset=(0.0, 0.0)) -> np.ndarray:
        """Unit ray directions (h, w, 3) in the left frame through every pixel centre (+ offset (x, y), px)."""
        w, h = size
        xs, ys = np.meshgrid(np.arange(w, dtype=float) + offset[0], np.arange(h, dtype=float) + offset[1])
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

    def pixel_rays(self, size, samples: int, centre: np.ndarray | None = None) -> "PixelRays":
        """The rays through every pixel's centre (`centre`, when the caller has them: rays(size)) and through the
        centres of its samples x samples parts."""
        parts = [((i + 0.5) / samples - 0.5, (j + 0.5) / samples - 0.5) for j in range(samples) for i in range(samples)]
        return PixelRays(self.rays(size) if centre is None else centre, np.stack([self.rays(size, o) for o in parts]))


@dataclass
class PixelRays:
    centre: np.ndarray  # (h, w, 3) unit directions, left frame
    parts: np.ndarray  # (k, h, w, 3): through the centres of k equal parts of every pixel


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

    def true_rig(self) -> rig_file.Rig:
        """The rig as a perfect calibration would give it (what truth.h5 records)."""
        return rig_file.Rig(self.image_size, rig_file.Camera(self.left.K, self.left.dist),
                            rig_file.Camera(self.right.K, self.right.dist), self.right.R, self.right.T, "phantom truth")


# The range of rigs the phantom draws from (seed 0 excepted: the demo's rig): what a lab would build to capture a
# face, with vergence 0-25 degrees, baseline 60-300 mm, the face 400-1,000 mm away.
RIG_RANGE = {"vergence_deg": (0.0, 25.0), "baseline_mm": (60.0, 300.0), "distance_mm": (400.0, 1000.0)}


def _camera(rng, w, h, f):
    K = np.array([[f, 0, w / 2 + rng.uniform(-8, 8)], [0, f * rng.uniform(0.999, 1.001), h / 2 + rng.uniform(-8, 8)],
                  [0, 0, 1]])
    dist = np.array([rng.uniform(-0.12, -0.05), rng.uniform(0.05, 0.15), rng.uniform(-5e-4, 5e-4),
                     rng.uniform(-5e-4, 5e-4), 0.0])
    return K, dist


def _turned(vergence: float) -> np.ndarray:
    c, s = np.cos(vergence), np.sin(vergence)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def make_rig(seed: int = 0, image_size=(1280, 1024), baseline_mm=None, vergence_deg=None,
             distance_mm=None) -> Rig:
    """A face-capture stereo rig: two cameras with Brown-Conrady distortion (k1 k2 p1 p2 k3), the right one at
    +baseline along x and turned toward the left one's axis by the vergence. Seed 0 is the demo's rig (vergence
    12-18 degrees, the axes crossing at 600 mm where the face is); every other seed draws vergence, baseline and
    distance over RIG_RANGE, and a lens for which the face fills 65-85 % of the image height, until the face fits
    in both views (a rig whose cameras miss the face is not one a lab would use). Overrides: baseline_mm,
    vergence_deg, distance_mm."""
    rng = np.random.default_rng([seed, 7])
    w, h = image_size
    if seed == 0 and baseline_mm is None and vergence_deg is None and distance_mm is None:
        vergence = np.radians(rng.uniform(12, 18))
        baseline, distance = 600.0 * np.tan(vergence), 600.0
        cams = [_camera(rng, w, h, 0.8 * h * distance / 200.0 * rng.uniform(0.98, 1.02)) for _ in (0, 1)]
        R = _turned(vergence)
        right_centre = np.array([baseline, 0.0, 0.0])
        # The face looks at the rig from where the optical axes cross (on the left camera's axis).
        return Rig(Camera(*cams[0], np.eye(3), np.zeros(3)), Camera(*cams[1], R, -R @ right_centre), (w, h),
                   FACE_TO_CAMERA, np.array([0.0, 0.0, baseline / np.tan(vergence)]))
    box = np.array([[x, y, z] for x in (-80, 80) for y in (-105, 105) for z in (-35, 25)], float)  # face frame
    for _ in range(10000):
        vergence = np.radians(vergence_deg if vergence_deg is not None else rng.uniform(*RIG_RANGE["vergence_deg"]))
        baseline = baseline_mm if baseline_mm is not None else rng.uniform(*RIG_RANGE["baseline_mm"])
        distance = distance_mm if distance_mm is not None else rng.uniform(*RIG_RANGE["distance_mm"])
        fill = rng.uniform(0.65, 0.85)
        cams = [_camera(rng, w, h, fill * h * distance / 200.0 * rng.uniform(0.98, 1.02)) for _ in (0, 1)]
        R = _turned(vergence)
        right_centre = np.array([baseline, 0.0, 0.0])
        left, right = Camera(*cams[0], np.eye(3), np.zeros(3)), Camera(*cams[1], R, -R @ right_centre)
        # The face midway between the two optical axes at its distance, turned toward the rig's middle.
        x = 0.5 * (baseline - distance * np.tan(vergence))
        face_t = np.array([x, 0.0, distance])
        face_R = _turned(np.arctan2(0.5 * baseline - x, distance)) @ FACE_TO_CAMERA
        corners = box @ face_R.T + face_t
        if all(((px > 0.04 * np.array([w, h])) & (px < 0.96 * np.array([w, h]))).all()
               for px in (left.project(corners), right.project(corners))):
            return Rig(left, right, (w, h), face_R, face_t)
    raise ValueError(f"no rig with the face in both views (baseline {baseline_mm}, vergence {vergence_deg}, "
                     f"distance {distance_mm})")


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
        mx = ((x - np.float32(self.x0)) * np.float32(1 / GRID_MM)).astype(np.float32, copy=False)
        my = ((y - np.float32(self.y0)) * np.float32(1 / GRID_MM)).astype(np.float32, copy=False)
        if mx.ndim == 2 and max(mx.shape) < 32767:
            return cv2.remap(grid, mx, my, interpolation, borderMode=cv2.BORDER_REPLICATE)
        # remap takes maps of fewer than 32767 rows and columns: fold long point lists into rows of 4096.
        n, cols = mx.size, 4096
        rows = -(-n // cols)
        fold = lambda a: np.pad(a.ravel(), (0, rows * cols - n)).reshape(rows, cols)
        out = cv2.remap(grid, fold(mx), fold(my), interpolation, borderMode=cv2.BORDER_REPLICATE)
        return out.ravel()[:n].reshape(mx.shape)


def _upsample(a: np.ndarray, size) -> np.ndarray:
    """Bicubic upsampling of a coarse grid whose samples sit on every COARSE-th fine node (node-aligned)."""
    h, w = a.shape
    W, H = size
    mx, my = np.meshgrid(np.arange(W, dtype=np.float32) / COARSE, np.arange(H, dtype=np.float32) / COARSE)
    return cv2.remap(a.astype(np.float32), mx, my, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)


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
        # Expression fields are smooth (features of 5 mm and more): evaluate them, and invert x = u + d(u), on a
        # grid COARSE times coarser, then upsample bicubically (error below 1 micrometre).
        cu, cv = u[::COARSE, ::COARSE], v[::COARSE, ::COARSE]
        ch = h0[::COARSE, ::COARSE]
        d = displacement(np.column_stack([cu.ravel(), cv.ravel(), ch.ravel()])).reshape(*cu.shape, 3)
        d = d.astype(np.float32)
        step_mm = GRID_MM * COARSE
        U, V = cu.astype(np.float32), cv.astype(np.float32)
        for _ in range(50):  # fixed-point inversion, each step a lookup of the displacement
            mx, my = (U - xs[0]) / step_mm, (V - ys[0]) / step_mm
            U_new = cu - cv2.remap(d[..., 0], mx.astype(np.float32), my.astype(np.float32), cv2.INTER_CUBIC,
                                   borderMode=cv2.BORDER_REPLICATE)
            V_new = cv - cv2.remap(d[..., 1], mx.astype(np.float32), my.astype(np.float32), cv2.INTER_CUBIC,
                                   borderMode=cv2.BORDER_REPLICATE)
            change = max(np.abs(U_new - U).max(), np.abs(V_new - V).max())
            U, V = U_new.astype(np.float32), V_new.astype(np.float32)
            if change < 1e-6:
                break
        size = (u.shape[1], u.shape[0])
        up = lambda a: _upsample(a, size)
        U = (u + up(U - cu)).astype(np.float32)
        V = (v + up(V - cv)).astype(np.float32)
        fine = SurfaceGrid(xs[0], ys[0], None, None, None, None, None, None)
        # dz at the material point seen at (x, y): the coarse dz grid is indexed by material coordinates.
        mx = ((U - xs[0]) / step_mm).astype(np.float32)
        my = ((V - ys[0]) / step_mm).astype(np.float32)
        dz = cv2.remap(d[..., 2], mx, my, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
        Z = fine.sample(h0, U, V, cv2.INTER_CUBIC) + dz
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
    # The rays still moving are kept compacted, re-compacted when a third of them have stopped.
    # float32 is ample while marching (4e-5 mm at 650 mm); the Newton steps below run in float64.
    o = origin.astype(np.float32)
    idx, tA = np.arange(len(t)), t.astype(np.float32)
    rx, ry, rz = (r[:, i].astype(np.float32) for i in range(3))
    inv_rate = (1.0 / rate).astype(np.float32)
    for _ in range(max_steps):
        x, y, z = o[0] + tA * rx, o[1] + tA * ry, o[2] + tA * rz
        g = z - grid.sample(grid.Z, x, y)
        tA += np.maximum(g, 0.0) * inv_rate
        moving = (g > 1e-3) & (z > z_back)
        if not moving.any():
            break
        if moving.mean() < 0.67:
            t[idx] = tA
            idx, tA, rx, ry, rz, inv_rate = (a[moving] for a in (idx, tA, rx, ry, rz, inv_rate))
    t[idx] = tA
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


def finish(image: np.ndarray, rng, noise: float, blur_px: float = 0.5, frames: int = 1) -> np.ndarray:
    """Sensor: slight blur, Gaussian noise (grey levels), 8-bit quantisation. frames > 1: that many frames of the
    same view (frames, h, w), each with its own noise, as a camera records a burst of a held pose."""
    image = cv2.GaussianBlur(image.astype(np.float32), (0, 0), blur_px) if blur_px else image
    shape = image.shape if frames == 1 else (frames, *image.shape)
    image = 255.0 * image + noise * rng.standard_normal(shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def render_face(rig: Rig, camera: Camera, grid: SurfaceGrid, albedo: np.ndarray, rays=None, rng=None,
                noise: float = 1.0, frames: int = 1) -> np.ndarray:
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
    return finish(image, rng or np.random.default_rng(0), noise, frames=frames)


def render_board(rig: Rig, camera: Camera, board_image: np.ndarray, board_px_per_mm: float, R_b, t_b, rays=None,
                 rng=None, noise: float = 1.0, margin_mm: float = 0.0, frames: int = 1) -> np.ndarray:
    """A calibration board (its image, plane z = 0 in board coordinates, with a white margin of `margin_mm`
    around the pattern) at pose X_left = R_b X_b + t_b."""
    rays = camera.rays(rig.image_size) if rays is None else rays
    n, c = R_b[:, 2], camera.centre
    t = ((t_b - c) @ n) / (rays @ n)
    X = c + t[..., None] * rays
    Xb = (X - t_b) @ R_b  # R_b^T (X - t_b)
    # Board pixel i covers [i, i + 1) / px_per_mm; remap puts pixel i's value at coordinate i.
    mx = ((Xb[..., 0] + margin_mm) * board_px_per_mm - 0.5).astype(np.float32)
    my = ((Xb[..., 1] + margin_mm) * board_px_per_mm - 0.5).astype(np.float32)
    white = cv2.remap(board_image.astype(np.float32) / 255.0, mx, my, cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0)
    image = np.where(white >= 0, 0.1 + 0.8 * white, 0.3) * np.where(t > 0, 1.0, 0.0)
    return finish(image, rng or np.random.default_rng(0), noise, frames=frames)


# ---------------------------------------------------------------- the real face: a triangle mesh


@dataclass
class MeshSurface:
    """A (deformed) triangle mesh in the face frame, with the material coordinates of every vertex: its position
    and unit normal on the actor's neutral (the speckle is attached to those)."""
    vertices: np.ndarray  # (n, 3) mm, face frame
    faces: np.ndarray  # (m, 3), normals toward +z (the viewer)
    material: np.ndarray  # (n, 3) the vertices' neutral positions
    material_normals: np.ndarray  # (n, 3)

    @classmethod
    def of(cls, neutral: np.ndarray, faces: np.ndarray, displacement=None) -> "MeshSurface":
        v = neutral if displacement is None else neutral + displacement
        return cls(v, faces, neutral, vertex_normals(neutral, faces))


def _remap_points(grid: np.ndarray, mx: np.ndarray, my: np.ndarray, interpolation=cv2.INTER_LINEAR) -> np.ndarray:
    """grid sampled at (mx, my) (grid cells, any length): cv2.remap over rows of 4096 (it takes maps < 32767)."""
    n, cols = mx.size, 4096
    rows = max(-(-n // cols), 1)
    fold = lambda a: np.pad(a.ravel().astype(np.float32), (0, rows * cols - n)).reshape(rows, cols)
    return cv2.remap(grid, fold(mx), fold(my), interpolation, borderMode=cv2.BORDER_REPLICATE).ravel()[:n]


@dataclass
class SolidSpeckle:
    """A speckle attached to the material in 3D (triplanar: three speckle images over the face-frame planes yz, xz,
    xy, blended by the material normal and renormalised), so that it is isotropic on the nose's sides as on the
    cheeks, with no parametrisation and its stretch."""
    lo: np.ndarray  # (3,) face-frame corner of the grids, mm
    planes: tuple  # speckle over (y, z), (x, z), (x, y): unit-variance Gaussian fields on GRID_MM grids

    @classmethod
    def of(cls, material: np.ndarray, seed: int, speckle_mm: float) -> "SolidSpeckle":
        lo, hi = material.min(0) - 5.0, material.max(0) + 5.0
        n = np.ceil((hi - lo) / GRID_MM).astype(int) + 1
        rng = np.random.default_rng([seed, 11])
        planes = []
        for a, b in ((1, 2), (0, 2), (0, 1)):
            field = cv2.GaussianBlur(rng.standard_normal((n[b], n[a])).astype(np.float32), (0, 0),
                                     speckle_mm / 2.5 / GRID_MM)
            planes.append(field / field.std())
        return cls(lo, tuple(planes))

    def albedo(self, p: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """Albedo (n,) at material points p (n, 3) with material normals (n, 3)."""
        g = (p - self.lo) / GRID_MM
        w = np.abs(normal) ** 4
        f = sum(w[:, k] * _remap_points(plane, g[:, a], g[:, b], cv2.INTER_CUBIC)
                for k, (plane, (a, b)) in enumerate(zip(self.planes, ((1, 2), (0, 2), (0, 1)))))
        f /= np.sqrt((w**2).sum(1))  # independent unit-variance fields: the blend keeps unit variance
        return 0.5 + 0.38 * np.tanh(1.5 * f)


def first_hits(camera: Camera, vertices: np.ndarray, faces: np.ndarray, rays: np.ndarray, pixels: np.ndarray):
    """The first triangle each ray from the camera centre meets. vertices (left frame), rays (n, 3) unit directions
    (left frame) that project at `pixels` (n, 2). Returns triangle (n,; -1: none), barycentrics (n, 3), distance
    t (n,) mm and whether the triangle faces the camera (n,).

    Triangles are binned by the pixels their projection covers (+1 px for the lens's curvature), every ray is
    intersected exactly (Moller-Trumbore) with the triangles of its pixel, and the nearest hit wins."""
    n = len(rays)
    tri_out, bary, t_out, front = np.full(n, -1), np.zeros((n, 3)), np.full(n, np.inf), np.zeros(n, bool)
    cell = np.rint(pixels).astype(np.int64)
    lo_c, hi_c = cell.min(0), cell.max(0)
    width = hi_c[0] - lo_c[0] + 1
    cid = (cell[:, 1] - lo_c[1]) * width + cell[:, 0] - lo_c[0]
    # A whole image in row order (render_mesh) needs no search: the cell is the ray.
    grid = len(cid) == width * (hi_c[1] - lo_c[1] + 1) and np.array_equal(cid, np.arange(len(cid)))
    if not grid:
        order = np.argsort(cid, kind="stable")
        sorted_cid = cid[order]
    P = camera.project(vertices)[faces]  # (m, 3, 2)
    # The cells a ray may fall in: its pixel rounded; a ray meets a triangle only where it projects inside it
    # (0.05 px of slack for the lens curving the triangle's edges and for rounding).
    slack = 0.05 if grid else 0.55
    lo = np.maximum(np.ceil(P.min(1) - slack).astype(np.int64), lo_c)
    hi = np.minimum(np.floor(P.max(1) + slack).astype(np.int64), hi_c)
    nx, ny = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0), np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    count = nx * ny
    tri = np.repeat(np.arange(len(faces)), count)
    k = np.arange(len(tri)) - np.repeat(np.cumsum(count) - count, count)
    cx, cy = lo[tri, 0] + k % nx[tri], lo[tri, 1] + k // nx[tri]
    c = (cy - lo_c[1]) * width + cx - lo_c[0]
    if grid:
        q = c
    else:
        first, last = np.searchsorted(sorted_cid, c, "left"), np.searchsorted(sorted_cid, c, "right")
        m = last - first
        tri = np.repeat(tri, m)
        q = order[np.repeat(first, m) + np.arange(len(tri)) - np.repeat(np.cumsum(m) - m, m)]
    # Moller-Trumbore with the camera centre o fixed: with s = o - v0 and n = e1 x e2, det = -d.n,
    # u = d.(e2 x s) / det, v = d.(s x e1) / det, t = e2.(s x e1) / det: per triangle three vectors and a
    # scalar, per pair three dot products.
    o = camera.centre
    v0 = vertices[faces[:, 0]]
    e1, e2 = vertices[faces[:, 1]] - v0, vertices[faces[:, 2]] - v0
    s_ = o - v0
    n_, a_, b_ = np.cross(e1, e2), np.cross(e2, s_), np.cross(s_, e1)
    c_ = np.einsum("ij,ij->i", e2, b_)
    dx, dy, dz = (np.ascontiguousarray(rays[:, i])[q] for i in range(3))

    def dot(vectors):  # d . vectors[tri], pair by pair (column by column: a sum over an axis of 3 is slow)
        x, y, z = (np.ascontiguousarray(vectors[:, i])[tri] for i in range(3))
        return dx * x + dy * y + dz * z

    det = -dot(n_)
    inv = 1.0 / np.where(np.abs(det) > 1e-12, det, 1e-12)
    u, v = dot(a_) * inv, dot(b_) * inv
    t = c_[tri] * inv
    eps = 1e-9
    ok = (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps) & (t > 0) & (np.abs(det) > 1e-12)
    q, tri, u, v, t, det = q[ok], tri[ok], u[ok], v[ok], t[ok], det[ok]
    # The nearest hit per ray (a z-buffer); of equal ones (a shared edge) the last in order wins.
    np.minimum.at(t_out, q, t)
    keep = t == t_out[q]
    q, tri, u, v, det = q[keep], tri[keep], u[keep], v[keep], det[keep]
    tri_out[q] = tri
    bary[q] = np.column_stack([1 - u - v, u, v])
    front[q] = det > 0  # det = -d . (e1 x e2) > 0: the normal points back at the camera
    return tri_out, bary, t_out, front


def render_mesh(rig: Rig, camera: Camera, surface: MeshSurface, speckle: SolidSpeckle, rays=None, rng=None,
                noise: float = 1.0, frames: int = 1) -> np.ndarray:
    """One camera's 8-bit image of the real face: the first triangle along every pixel's ray (self-occlusion by
    nose, brows and lips included), the speckle of its material point, diffuse shading with the interpolated
    normal; the eye and mouth openings, the mesh's back and the background dark and untextured.

    rays: camera.pixel_rays(image_size, s) (PIXEL_SAMPLES by default), or camera.rays(image_size) for the speckle
    at the pixels' centres alone. With parts, the speckle is averaged over them: each part's ray meets the plane of
    the triangle the centre's ray met, and the material point there is that triangle's (extrapolated a fraction of
    a pixel past its edge, where the smooth mesh's next triangle nearly agrees; an outline stays sampled at the
    centre)."""
    if rays is None:
        rays = camera.pixel_rays(rig.image_size, PIXEL_SAMPLES)
    centre, parts = (rays.centre, rays.parts) if isinstance(rays, PixelRays) else (rays, None)
    w, h = rig.image_size
    xs, ys = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    V = surface.vertices @ rig.face_R.T + rig.face_t
    tri, b, _, front = first_hits(camera, V, surface.faces, centre.reshape(-1, 3), np.column_stack([xs.ravel(), ys.ravel()]))
    seen = np.flatnonzero(front)
    f, bb = surface.faces[tri[seen]], b[seen]
    at = lambda values, weights=bb: np.einsum("ij,ijk->ik", weights, values[f])  # barycentric interpolation
    normals = at(surface.material_normals)
    if parts is None:
        albedo = speckle.albedo(at(surface.material), normals)
    else:
        v0 = V[f[:, 0]]
        e1, e2 = V[f[:, 1]] - v0, V[f[:, 2]] - v0
        n = np.cross(e1, e2)
        gram = np.stack([np.einsum("ij,ij->i", e1, e1), np.einsum("ij,ij->i", e1, e2), np.einsum("ij,ij->i", e2, e2)])
        det = gram[0] * gram[2] - gram[1] ** 2
        s_ = v0 - camera.centre
        albedo = np.zeros(len(seen))
        for part in parts:
            r = part.reshape(-1, 3)[seen]
            q = (np.einsum("ij,ij->i", n, s_) / np.einsum("ij,ij->i", n, r))[:, None] * r - s_  # on the plane, from v0
            a, c = np.einsum("ij,ij->i", q, e1), np.einsum("ij,ij->i", q, e2)
            u, v = (gram[2] * a - gram[1] * c) / det, (gram[0] * c - gram[1] * a) / det
            albedo += speckle.albedo(at(surface.material, np.column_stack([1 - u - v, u, v])), normals)
        albedo /= len(parts)
    nd = at(vertex_normals(surface.vertices, surface.faces))
    nd /= np.linalg.norm(nd, axis=1, keepdims=True)
    light = np.array([0.3, 0.5, 1.0]) / np.linalg.norm([0.3, 0.5, 1.0])  # face frame: from above, in front
    shade = 0.35 + 0.65 * np.clip(nd @ light, 0.0, 1.0)
    image = np.broadcast_to(0.08 + 0.02 * np.sin(0.05 * np.arange(w))[None, :], (h, w)).copy().ravel()
    image[(tri >= 0) & ~front] = 0.05  # the inside of the head, through the openings
    image[seen] = albedo * shade
    return finish(image.reshape(h, w), rng or np.random.default_rng(0), noise, frames=frames)


def closest_points(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, k: int = 24):
    """The closest point of a triangle mesh to every point (n, 3): signed distance (positive on the side the
    normals point to), triangle (n,) and barycentrics (n, 3); mesh.closest_points among the k triangles with the
    nearest centroids, signed by the side of the triangle found."""
    from ..io.mesh import closest_points as unsigned

    points = np.asarray(points, float)
    tri, bary, distance = unsigned(vertices, faces, points, candidates=k)
    corners = vertices[faces[tri]]  # (n, 3, 3)
    nearest = np.einsum("ij,ijk->ik", bary, corners)
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    sign = np.sign(np.einsum("ij,ij->i", points - nearest, normal))
    return np.where(sign == 0, 1.0, sign) * distance, tri, bary


@dataclass
class TrueMesh:
    """An actor's true neutral surface on the real-face phantom (face frame), as truth.h5 holds it."""
    vertices: np.ndarray
    faces: np.ndarray

    def border_distance(self, points: np.ndarray) -> np.ndarray:
        """Distance (mm) of points (face frame) to the nearest vertex on the mesh's borders: its outline and the
        rims of its eye and mouth openings."""
        from scipy.spatial import cKDTree

        e = np.sort(np.vstack([self.faces[:, [0, 1]], self.faces[:, [1, 2]], self.faces[:, [2, 0]]]), axis=1)
        edges, count = np.unique(e, axis=0, return_counts=True)
        return cKDTree(self.vertices[np.unique(edges[count == 1])]).query(np.asarray(points, float))[0]


# ---------------------------------------------------------------- the dataset


def board_poses(rig: Rig, board: Board, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """n board poses (R, t: board -> left frame) in front of both cameras, tilted up to 35 degrees."""
    rng = np.random.default_rng([seed, 3])
    centre = rig.face_t * np.array([1, 1, 0.95])
    width, height = board.squares_x * board.square_mm, board.squares_y * board.square_mm
    poses, tries = [], 0
    while len(poses) < n:
        # Bounded: at small image sizes the board barely fits (or never does) in both views; refuse instead of
        # drawing poses for ever.
        tries += 1
        if tries > 1000 * n or (tries > 2000 and not poses):
            w, h = rig.image_size
            raise ValueError(f"image size {w}x{h} px: the {board.kind} calibration board is in full view of both "
                             f"cameras in only {len(poses)} of {tries - 1} random poses (needs {n}); use a larger "
                             f"image size (320x256 or more)")
        angles = np.radians([rng.uniform(-35, 35), rng.uniform(-35, 35), rng.uniform(-15, 15)])
        R = cv2.Rodrigues(angles)[0]
        t = centre + rng.uniform([-40, -40, -60], [40, 40, 80]) - R @ np.array([width / 2, height / 2, 0])
        m = board.margin_mm
        # The whole printed board, margin included, must be in view: markers at the edge need their quiet zone.
        outline = np.array([[-m, -m, 0], [width + m, -m, 0], [-m, height + m, 0], [width + m, height + m, 0]])
        corners = np.vstack([board.corners_mm(), outline]) @ R.T + t
        ok = True
        for cam in (rig.left, rig.right):
            if (R[:, 2] @ (cam.centre - t)) >= 0:  # the board must face the camera (z into the board)
                ok = False
            px = cam.project(corners)
            w, h = rig.image_size
            if not ((px > 20).all() and (px[:, 0] < w - 20).all() and (px[:, 1] < h - 20).all()):
                ok = False
        if ok:
            poses.append((R, t))
    return poses


def _write_png(path: Path, image: np.ndarray) -> None:
    write_image(path, image, [cv2.IMWRITE_PNG_COMPRESSION, 6])


def head_motion(seed: int, degrees: float, mm: float):
    """A small rigid head motion (rotation R about the face's centre, translation t; face frame): random
    direction, the given size. Zero sizes give the identity."""
    rng = np.random.default_rng(seed)
    axis = rng.standard_normal(3)
    R = cv2.Rodrigues(np.radians(degrees) * axis / np.linalg.norm(axis))[0]
    direction = rng.standard_normal(3)
    return R, mm * direction / np.linalg.norm(direction)


def write_dataset(out, seed=default("phantom.seed"), actors=2, takes=default("phantom.takes"),
                  image_size=tuple(default("phantom.image_size")), noise=default("phantom.noise"),
                  n_boards=default("phantom.boards"), expression_names=tuple(default("phantom.expressions")),
                  variation=default("phantom.variation"), chessboard=True,
                  head_motion_deg=default("phantom.head_motion_deg"), head_motion_mm=default("phantom.head_motion_mm"),
                  log=None, face_model=default("phantom.face"), expression_shapes=None, camera=None,
                  pixel_samples: int = PIXEL_SAMPLES, frames: int = default("phantom.frames"),
                  frames_per_take: int = default("phantom.frames_per_take"), fps: float = default("phantom.fps"),
                  sequence_video: str = default("phantom.sequence_video")) -> None:
    """A capture session as a real rig writes it (layout in docs/phantom.md) and DIR/truth.h5. `actors`: a count
    (actor1, actor2, ...) or a list of names. head_motion_deg/mm: a rigid head motion per take of that size (off
    by default); the truth's displacement then includes it, and the motion is stored beside it. face_model: "ict"
    (the real face, facemodes.capture.ict_face; `expression_shapes` adds expressions {name: {kit shape: weight}}) or
    "procedural" (facemodes.capture.face and facemodes.capture.expressions: a simple, exactly known surface). camera: a
    camera_effects.CameraEffects (vignetting, gamma, contrast, lens blur, noise, JPEG; off by default) applied to
    every image. pixel_samples: the real face's texture averaged over pixel_samples^2 points of every pixel (1: at
    its centre alone, as the phantom rendered it until this option: docs/benchmarks.md compares them). frames: the
    frames of every image (a board view, the neutral's, each take's), each with its own sensor noise and camera
    effects; more than 1 writes each as a multi-page TIFF (left.tif, 01.tif, ...) that measurement averages.
    frames_per_take: 2 or more makes every take a sequence of that many frames (the real face only): TAKE/left/ and
    TAKE/right/ folders of frame000001.png, ...; frame f's expression weights and head motion are the take's times
    sin^2(pi f / (frames - 1)) (neutral, onset, apex at the middle frame, release, neutral), and its truth is the
    take's group TAKE/frameNNNNNN in truth.h5; fps is recorded. sequence_video 'lossless' or 'mp4' writes each
    side's frames as one video instead (TAKE/left.mkv and right.mkv, or .mp4; io.video.write_video)."""
    from ..progress import progress
    from .camera_effects import CameraEffects

    _check_options(face_model, expression_names, expression_shapes, noise, frames)
    if frames_per_take == 1 or frames_per_take < 0 or (frames_per_take and face_model != "ict"):
        raise ValueError(f"frames_per_take: 0 (still takes) or 2 or more on the real face (face ict), not "
                         f"{frames_per_take} on the {face_model} face")
    if frames_per_take and frames > 1:
        raise ValueError("frames (a burst of a still scene per image) and frames_per_take (a sequence) do not go "
                         "together")
    out = Path(out)
    say = log or (lambda message: None)
    camera = camera or CameraEffects()
    image_size = (int(image_size[0]), int(image_size[1]))  # width, height: any pair (the config holds a list)
    rig = make_rig(seed, image_size)
    boards = _boards(chessboard)
    # Every board's poses before anything is written: a size too small for them is refused with no file made.
    for i, (_, board) in enumerate(boards):
        board_poses(rig, board, n_boards, seed + i)
    names = [f"actor{a}" for a in range(1, actors + 1)] if isinstance(actors, int) else list(actors)
    bar = progress(total=len(boards) * n_boards + len(names) * (1 + len(expression_names) * takes
                                                                * max(1, frames_per_take)),
                   desc="phantom", unit="pair")  # one step per image pair rendered
    attrs = {"seed": seed, "noise_grey_levels": noise, "variation": variation, "head_motion_deg": head_motion_deg,
             "head_motion_mm": head_motion_mm, "expressions": list(expression_names), "face": face_model,
             "pixel_samples": pixel_samples if face_model == "ict" else 1, "frames": frames,
             "frames_per_take": frames_per_take, "fps": fps, "sequence_video": sequence_video,
             # the camera effects the images carry (docs/phantom.md)
             **{f"camera_{key}": -1 if value is None else value for key, value in camera.as_dict().items()}}
    # The session is one set: written in a temporary folder that then takes out's place, so a killed run leaves
    # the folder as it was and two runs never mix.
    with replacing_dir(out, check=_check_replaceable(out)) as tmp, writing_truth(tmp / "truth.h5", attrs) as truth:
        session = _Session(tmp, rig, {"left": rig.left, "right": rig.right},
                           {"left": rig.left.rays(image_size), "right": rig.right.rays(image_size)},
                           np.random.default_rng([seed, 5]), noise, frames, _view_writer(tmp, camera, seed), seed,
                           tuple(expression_names), takes, variation, head_motion_deg, head_motion_mm,
                           frames_per_take)
        if face_model == "ict":
            truth.kit_names(ict_face.kit().identity_names, ict_face.kit().expression_names)
        truth.rig({side: (cam.K, cam.dist) for side, cam in session.cams.items()}, rig.right.R, rig.right.T,
                  image_size, rig.face_R, rig.face_t)
        for i, (folder, board) in enumerate(boards):
            poses = _write_board_views(truth, session, folder, board, n_boards, seed + i, bar)
            say(f"{folder}: {poses} board poses")
        if face_model == "ict":  # the real face's texture is averaged over every pixel's area
            face_rays = {side: cam.pixel_rays(image_size, pixel_samples, session.rays[side]) if pixel_samples > 1
                         else session.rays[side] for side, cam in session.cams.items()}
        for a, actor in enumerate(names, start=1):
            if face_model == "ict":
                _write_ict_actor(truth, session, face_rays, a, actor, expression_shapes, bar)
            else:
                _write_procedural_actor(truth, session, a, actor, bar)
            say(f"{actor}: neutral and {len(expression_names) * takes} takes"
                + (" (real face)" if face_model == "ict" else ""))
        bar.close()
        if frames_per_take and sequence_video != "frames":
            _frames_as_videos(tmp, fps, sequence_video)


def _frames_as_videos(session: Path, fps: float, codec: str) -> None:
    """Every sequence take's left/ and right/ folders of frames replaced by one video each (io.video)."""
    import shutil

    from ..io.video import CODECS, write_video

    for folder in sorted(session.glob("actors/*/*/*/left")):
        for side in ("left", "right"):
            frames = sorted((folder.parent / side).glob("frame*.png"))
            write_video(folder.parent / f"{side}{CODECS[codec][1]}",
                        (cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in frames), fps, codec)
            shutil.rmtree(folder.parent / side)


def _check_replaceable(out: Path) -> bool:
    """Whether replacing_dir must check `out` (the session is replaced whole): a session with a manifest, or any
    other folder, holds nothing but its own files or is refused; a session written before manifests (its truth
    file says what it is) is replaced as it is."""
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out}: exists and is not a folder")
    return (out / MANIFEST).is_file() or not is_truth_file(out / "truth.h5")


def _check_options(face_model, expression_names, expression_shapes, noise, frames) -> None:
    """Refuse a session that cannot be made before anything is written."""
    if face_model not in ("ict", "procedural"):
        raise ValueError(f"phantom face must be ict or procedural, not {face_model!r}")
    for name in expression_names:
        if face_model == "ict":
            ict_face.recipe(name, expression_shapes)
        elif name not in expressions.EXPRESSIONS:
            raise ValueError(f"unknown expression {name!r}; the procedural phantom knows "
                             f"{', '.join(expressions.EXPRESSIONS)}")
    if not (np.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise: a finite number of grey levels >= 0, not {noise!r}")
    if not (isinstance(frames, (int, np.integer)) and 1 <= frames <= 1000):
        raise ValueError(f"frames: a whole number of frames per image, 1 to 1000, not {frames!r}")


def _boards(chessboard: bool) -> list[tuple[str, Board]]:
    """The calibration folders and their boards: the ChArUco board, and with `chessboard` a chessboard (11 x 11
    squares of 14 mm: 10 x 10 inner corners, what mrgingham wants)."""
    return [("calibration", Board())] + ([("calibration_chessboard", Board("chessboard", 11, 11, 14.0))]
                                         if chessboard else [])


def _view_writer(out: Path, camera, seed: int):
    """write_view(image, path): one image as the camera records it (camera effects), PATH (PNG), or its frames
    (frames, h, w) as PATH with .tif, one page each."""
    from .camera_effects import apply

    shoot = lambda image, path: apply(image, camera, seed, path.relative_to(out).as_posix())

    def write_view(image, path):
        if image.ndim == 2:
            _write_png(path, shoot(image, path))
            path.with_suffix(".tif").unlink(missing_ok=True)  # a burst left from an earlier session's run
            return
        tif = path.with_suffix(".tif")
        pages = [shoot(frame, tif.with_name(f"{tif.name}#{i}")) for i, frame in enumerate(image)]
        with replacing(tif) as tmp:
            if not cv2.imwritemulti(str(tmp), pages):
                raise OSError(f"{tif}: could not write the image")
        path.unlink(missing_ok=True)

    return write_view


@dataclass
class _Session:
    """What every image pair of a session is rendered and written with."""

    out: Path
    rig: Rig
    cams: dict  # {"left": Camera, "right": Camera}
    rays: dict  # {"left": (h, w, 3), "right": ...}: the rays through every pixel's centre
    rng: np.random.Generator  # the sensor noise, drawn image by image in the order they are rendered
    noise: float
    frames: int
    write_view: object  # write_view(image, path), _view_writer's
    seed: int
    expression_names: tuple
    takes: int
    variation: float
    head_motion_deg: float
    head_motion_mm: float
    frames_per_take: int = 0  # 0: still takes; else each take a sequence of this many frames

    def head_motion(self, a: int, name: str, take: int):
        return head_motion([self.seed, a, self.expression_names.index(name), take], self.head_motion_deg,
                           self.head_motion_mm)


def _write_board_views(truth, session: _Session, folder: str, board: Board, n_boards: int, seed: int, bar) -> int:
    """A calibration folder: its board.json, every pose's image pair and the truth of its poses and corners;
    returns the number of poses."""
    rig, out = session.rig, session.out
    ppm = 12.0
    texture = board.image(ppm)
    # Blur the board in its own plane by about 0.8 image pixel, so that sampling it at pixel centres does not
    # alias; a centrally symmetric blur does not move a chessboard corner.
    texture = cv2.GaussianBlur(texture, (0, 0), 0.8 * ppm * rig.face_t[2] / rig.left.K[0, 0])
    (out / folder).mkdir(parents=True, exist_ok=True)
    write_board_json(out / folder / "board.json", board)
    poses = board_poses(rig, board, n_boards, seed)
    # /board itself describes the main (ChArUco) board
    truth.board(folder, board.spec(), np.array([p[0] for p in poses]), np.array([p[1] for p in poses]),
                main=folder == "calibration")
    for i, (R_b, t_b) in enumerate(poses):
        for side, cam in session.cams.items():
            image = render_board(rig, cam, texture, ppm, R_b, t_b, session.rays[side], session.rng, session.noise,
                                 board.margin_mm, session.frames)
            session.write_view(image, out / folder / side / f"{i + 1:02d}.png")
            truth.corners(folder, side, i + 1, cam.project(board.corners_mm() @ R_b.T + t_b))
        bar.update()
    return len(poses)


def _head_in_left_frame(rig: Rig, R_h, t_h):
    """A rigid head motion of the face frame (X -> R_h X + t_h) in the left frame: X -> R X + t."""
    R = rig.face_R @ R_h @ rig.face_R.T
    return R, rig.face_R @ t_h + rig.face_t - R @ rig.face_t


def _write_procedural_actor(truth, session: _Session, a: int, actor: str, bar) -> None:
    """One procedural actor: its neutral, its images and every take's (`bar` counts the pairs). Actor number a (by
    position) has face shape and expressions seeded by a, as in the workflow."""
    rig, out = session.rig, session.out
    shape = face.actor_shape(a)
    neutral = face_grids(shape)
    # Speckles about 4.5 px across whatever the image size (3-6 px is what correlation wants).
    albedo = speckle_texture(shape, session.seed * 1000 + a, speckle_mm=4.5 * rig.face_t[2] / rig.left.K[0, 0])
    vertices, faces = face.face_mesh(20000, shape)
    truth.actor(actor, a, vertices @ rig.face_R.T + rig.face_t, faces, vertices)
    for side, cam in session.cams.items():
        path = out / "actors" / actor / "neutral" / f"{side}.png"
        session.write_view(render_face(rig, cam, neutral, albedo, session.rays[side], session.rng, session.noise,
                                       session.frames), path)
    bar.update()
    for name in session.expression_names:
        for take in range(session.takes):
            R_h, t_h = session.head_motion(a, name, take)

            def field(p, name=name, take=take, R_h=R_h, t_h=t_h):
                moved = p + expressions.displacement(p, name, shape, actor_seed=a, take=take,
                                                     variation=session.variation)
                return moved @ R_h.T + t_h - p

            grid = face_grids(shape, field, neutral=neutral)
            take_dir = out / "actors" / actor / name / f"take{take + 1}"
            for side, cam in session.cams.items():
                image = render_face(rig, cam, grid, albedo, session.rays[side], session.rng, session.noise,
                                    session.frames)
                session.write_view(image, take_dir / f"{side}.png")
            bar.update()
            truth.take(actor, name, f"take{take + 1}", field(vertices) @ rig.face_R.T,
                       *_head_in_left_frame(rig, R_h, t_h))


def _take_frames(frames_per_take: int, take_dir: Path):
    """A take's frames: (the share of the take's expression and head motion, the path of a side's image, the
    truth group under the take's): one still pair, or a sequence's frames from neutral through the apex (the
    middle frame) back to neutral."""
    if not frames_per_take:
        return [(1.0, lambda side: take_dir / f"{side}.png", "")]
    shares = np.sin(np.pi * np.arange(frames_per_take) / (frames_per_take - 1)) ** 2
    return [(float(share), lambda side, f=f: take_dir / side / f"frame{f + 1:06d}.png", f"/frame{f + 1:06d}")
            for f, share in enumerate(shares)]


def _partial_motion(R, t, share: float):
    """A share of a rigid motion: the rotation's angle and the translation scaled by `share`."""
    from scipy.spatial.transform import Rotation

    if share == 1.0:  # a still take's whole motion, exactly
        return R, t
    return Rotation.from_rotvec(share * Rotation.from_matrix(R).as_rotvec()).as_matrix(), share * np.asarray(t)


def _write_ict_actor(truth, session: _Session, rays, a: int, actor: str, custom, bar) -> None:
    """One real-face actor: its neutral (kit neutral + identity modes), its images and every take's (`bar` counts
    the pairs). `rays`: per camera, the rays the real face is rendered with (PixelRays when the texture is averaged
    over each pixel); `custom`: the expressions added to the kit's ({name: {kit shape: weight}})."""
    rig, out, seed = session.rig, session.out, session.seed
    k = ict_face.kit()
    w_id = ict_face.identity_weights(seed, a)
    vertices = ict_face.neutral(w_id)
    neutral = MeshSurface.of(vertices, k.faces)
    # Speckles about 4.5 px across whatever the image size (3-6 px is what correlation wants).
    speckle = SolidSpeckle.of(vertices, seed * 1000 + a, speckle_mm=4.5 * rig.face_t[2] / rig.left.K[0, 0])
    truth.actor(actor, a, vertices @ rig.face_R.T + rig.face_t, k.faces, vertices, uv=k.uv, identity_weights=w_id)
    for side, cam in session.cams.items():
        path = out / "actors" / actor / "neutral" / f"{side}.png"
        session.write_view(render_mesh(rig, cam, neutral, speckle, rays[side], session.rng, session.noise,
                                       session.frames), path)
    bar.update()
    for name in session.expression_names:
        index = zlib.crc32(name.encode())
        truth.actor_weights(actor, name, ict_face.expression_weights(name, seed, a, None, session.variation, index,
                                                                     custom))
        for take in range(session.takes):
            R_h, t_h = session.head_motion(a, name, take)
            w = ict_face.expression_weights(name, seed, a, take, session.variation, index, custom)
            take_dir = out / "actors" / actor / name / f"take{take + 1}"
            for share, path, group in _take_frames(session.frames_per_take, take_dir):
                R_f, t_f = _partial_motion(R_h, t_h, share)
                w_f = share * w
                moved = (vertices + ict_face.displacement(w_f)) @ R_f.T + t_f
                surface = MeshSurface(moved, k.faces, neutral.material, neutral.material_normals)
                for side, cam in session.cams.items():
                    image = render_mesh(rig, cam, surface, speckle, rays[side], session.rng, session.noise,
                                        session.frames)
                    session.write_view(image, path(side))
                bar.update()
                truth.take(actor, name, f"take{take + 1}{group}", (moved - vertices) @ rig.face_R.T,
                           *_head_in_left_frame(rig, R_f, t_f), expression_weights=w_f)
