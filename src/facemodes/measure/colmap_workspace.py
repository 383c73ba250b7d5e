"""The measured neutral as a COLMAP workspace (layout and use: docs/colmap-workspace.md).

What COLMAP can do, pycolmap does: the cameras (OpenCV's model), the stereo rig and the image poses, the sparse
model and its binary files, the undistortion of the images and of the model (PINHOLE cameras, COLMAP's dense
layout with its patch-match.cfg and fusion.cfg), reading depth maps back and the fusion into fused.ply. What it
cannot: the depth and normal maps are rendered here from the measured grid mesh, and the normal maps are written
here, in COLMAP's planar layout (pycolmap's NormalMap.from_array copies an (H, W, 3) array into planar storage as
it is, which scrambles the channels).

Conventions. Units mm; the world frame is the left camera's (OpenCV: x right, y down, z forward); the right camera
is X_right = R X_left + T, held in the model as a COLMAP rig (left the reference sensor) with one frame. COLMAP puts
pixel centres at half-integers where OpenCV puts them at integers, so a principal point or an observation gains 0.5
px. Depth maps hold z in each camera's frame; pixel (row, col) of a depth or normal map belongs to the ray through
image point (col, row) of the undistorted camera, which is how COLMAP's own PatchMatch and fusion read them (its
multi-view stereo leaves the half-pixel offset of its sparse models aside); normals are unit vectors in the
camera's frame, toward the camera. 0 marks a pixel with no measurement.
"""

from __future__ import annotations

import contextlib
import copy
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from ..io.atomic import replacing_dir
from ..io.colmap import MARKER, read_colmap_array, read_ply, write_colmap_array, write_marker
from ..io.neutral import Reconstruction, grid_mesh
from ..io.rig import Rig
LEFT_ID, RIGHT_ID = 1, 2  # camera, image and sensor ids of the two cameras; rig and frame id 1


class PatchMatchUnavailable(RuntimeError):
    """COLMAP's PatchMatch stereo needs a CUDA build of pycolmap and a GPU."""


def _pycolmap():
    try:
        import pycolmap
    except ImportError as exc:  # pragma: no cover - pycolmap is there where this module is used
        raise ImportError("the COLMAP workspace needs pycolmap: pip install pycolmap (or pycolmap-cuda12 for "
                          "PatchMatch on a GPU)") from exc
    return pycolmap


# ---------------------------------------------------------------- cameras and the sparse model


def colmap_camera(K, dist, image_size, camera_id: int):
    """A pycolmap camera from an OpenCV camera matrix and distortion: OPENCV for k1 k2 p1 p2 (k3 = 0), FULL_OPENCV
    for k1 k2 p1 p2 k3 [k4 k5 k6] (the rational model, as OpenCV's 8 coefficients)."""
    pycolmap = _pycolmap()
    K = np.asarray(K, float)
    d = np.asarray(dist, float).ravel()
    if K.shape != (3, 3) or abs(K[0, 1]) > 1e-9 * abs(K[0, 0]):
        raise ValueError(f"camera matrix {K.tolist()}: expected 3 x 3 without skew")
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2] + 0.5, K[1, 2] + 0.5  # COLMAP: pixel centres at half-integers
    if len(d) == 4 or (len(d) == 5 and d[4] == 0.0):
        model, params = "OPENCV", [fx, fy, cx, cy, *d[:4]]
    elif len(d) in (5, 8):
        model, params = "FULL_OPENCV", [fx, fy, cx, cy, *np.pad(d, (0, 8 - len(d)))]
    else:
        raise ValueError(f"distortion {d.tolist()}: COLMAP takes 4, 5 or 8 OpenCV coefficients (k1 k2 p1 p2 "
                         f"[k3 [k4 k5 k6]]), not {len(d)}")
    w, h = (int(v) for v in image_size)
    return pycolmap.Camera(camera_id=camera_id, model=model, width=w, height=h, params=params)


def _rig_pose(rig: Rig):
    R, T = np.asarray(rig.R, float), np.asarray(rig.T, float).ravel()
    if R.shape != (3, 3) or T.shape != (3,):
        raise ValueError("rig: R must be 3 x 3 and T of 3 values")
    return R, T


def sparse_model(rig: Rig, reconstruction: Reconstruction, left_name: str = "left.png",
                 right_name: str = "right.png"):
    """The calibrated rig and the measured points as a pycolmap.Reconstruction with the original (distorted)
    cameras: a rig of two sensors (left the reference, the right at R, T), one frame at the world origin, the
    two images, and every valid point with its observations in both, which are its projections by each camera."""
    pycolmap = _pycolmap()
    size = rig.image_size
    left = colmap_camera(rig.left.K, rig.left.dist, size, LEFT_ID)
    right = colmap_camera(rig.right.K, rig.right.dist, size, RIGHT_ID)
    R, T = _rig_pose(rig)
    model = pycolmap.Reconstruction()
    model.add_camera(left)
    model.add_camera(right)
    stereo = pycolmap.Rig(rig_id=1)
    stereo.add_ref_sensor(left.sensor_id)
    stereo.add_sensor(right.sensor_id, pycolmap.Rigid3d(pycolmap.Rotation3d(R), T))
    model.add_rig(stereo)

    X = np.asarray(reconstruction.points, float)[np.asarray(reconstruction.valid, bool)]
    X = X[np.isfinite(X).all(axis=1)]
    xl, xr = left.img_from_cam(X), right.img_from_cam(X @ R.T + T)  # NaN behind a camera
    w, h = size
    seen = lambda x: np.isfinite(x).all(axis=1) & (x[:, 0] >= 0) & (x[:, 0] <= w) & (x[:, 1] >= 0) & (x[:, 1] <= h)
    keep = seen(xl) & seen(xr)
    X, xl, xr = X[keep], xl[keep], xr[keep]

    images = []
    for image_id, camera, name, xy in ((LEFT_ID, left, left_name, xl), (RIGHT_ID, right, right_name, xr)):
        image = pycolmap.Image(name=name, keypoints=xy, camera_id=camera.camera_id, image_id=image_id)
        image.frame_id = 1
        images.append(image)
    frame = pycolmap.Frame(frame_id=1)
    frame.rig_id = stereo.rig_id
    for image in images:
        frame.add_data_id(image.data_id)
    frame.rig_from_world = pycolmap.Rigid3d()  # the world frame is the left camera's
    model.add_frame(frame)
    for image in images:
        model.add_image(image)
    for i, x in enumerate(X):
        model.add_point3D(x, pycolmap.Track([pycolmap.TrackElement(LEFT_ID, i), pycolmap.TrackElement(RIGHT_ID, i)]))
    model.update_point_3d_errors()
    return model


# ---------------------------------------------------------------- depth and normal maps


def render_maps(points: np.ndarray, triangles: np.ndarray, K: np.ndarray, cam_from_world: np.ndarray,
                size) -> tuple[np.ndarray, np.ndarray]:
    """Depth (H, W) and normal (H, W, 3) maps of a triangle mesh seen by a pinhole camera: K (COLMAP's, pixel
    centres at half-integers), cam_from_world 3 x 4, size (width, height). Pixel (row, col) holds the nearest
    triangle along the ray through image point (col, row), as COLMAP's multi-view stereo reads a depth map: its z
    in the camera frame (exact: the ray meets the triangle's plane) and the triangle's unit normal in the camera
    frame, turned toward the camera. Pixels that see no triangle hold 0."""
    w, h = (int(v) for v in size)
    K = np.asarray(K, float)
    M = np.asarray(cam_from_world, float)
    depth = np.zeros((h, w), np.float32)
    normal = np.zeros((h, w, 3), np.float32)
    tris = np.asarray(triangles, np.int64).reshape(-1, 3)
    if len(tris) == 0:
        return depth, normal
    P = np.asarray(points, float) @ M[:, :3].T + M[:, 3]
    A, B, C = P[tris[:, 0]], P[tris[:, 1]], P[tris[:, 2]]
    n = np.cross(B - A, C - A)
    length = np.linalg.norm(n, axis=1)
    ok = np.isfinite(n).all(axis=1) & (length > 0) & (np.minimum(np.minimum(A[:, 2], B[:, 2]), C[:, 2]) > 0)
    tris, A, n, length = tris[ok], A[ok], n[ok], length[ok]
    n /= length[:, None]
    n[np.einsum("ij,ij->i", n, A) > 0] *= -1  # toward the camera (which sits at the origin)
    offset = np.einsum("ij,ij->i", n, A)  # the plane: n . X = offset
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (P @ K.T)[:, :2] / P[:, 2:3]
    ua, ub, uc = uv[tris[:, 0]], uv[tris[:, 1]], uv[tris[:, 2]]
    lo = np.maximum(np.floor(np.minimum(np.minimum(ua, ub), uc)), 0).astype(np.int64)  # the integer points
    hi = np.minimum(np.ceil(np.maximum(np.maximum(ua, ub), uc)), [w - 1, h - 1]).astype(np.int64)  # around it
    extent = hi - lo + 1
    area2 = (ub[:, 0] - ua[:, 0]) * (uc[:, 1] - ua[:, 1]) - (ub[:, 1] - ua[:, 1]) * (uc[:, 0] - ua[:, 0])
    live = (extent > 0).all(axis=1) & (np.abs(area2) > 1e-12)
    # Triangles grouped by box size (rounded up to powers of two), so that each batch's candidate grid is small.
    box = 2 ** np.ceil(np.log2(np.maximum(extent, 1))).astype(np.int64)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    pix_all, z_all, tri_all = [np.zeros(0, np.int64)], [np.zeros(0)], [np.zeros(0, np.int64)]
    for bw, bh in np.unique(box[live], axis=0):
        group = np.flatnonzero(live & (box[:, 0] == bw) & (box[:, 1] == bh))
        for t in np.array_split(group, max(1, len(group) * bw * bh // 1_000_000)):
            cols = lo[t, 0, None, None] + np.arange(bw)[None, None, :]
            rows = lo[t, 1, None, None] + np.arange(bh)[None, :, None]
            cols, rows = np.broadcast_arrays(cols, rows)
            inbox = (cols <= hi[t, 0, None, None]) & (rows <= hi[t, 1, None, None])
            a, b, c = (u[t][:, :, None, None] for u in (ua, ub, uc))
            s = area2[t, None, None]
            # Barycentric coordinates by edge functions; a point on a shared edge goes to both triangles.
            l0 = ((b[:, 0] - cols) * (c[:, 1] - rows) - (b[:, 1] - rows) * (c[:, 0] - cols)) / s
            l1 = ((c[:, 0] - cols) * (a[:, 1] - rows) - (c[:, 1] - rows) * (a[:, 0] - cols)) / s
            l2 = 1.0 - l0 - l1
            inside = inbox & (l0 >= -1e-9) & (l1 >= -1e-9) & (l2 >= -1e-9)
            k, i, j = np.nonzero(inside)
            rr, cc, tk = rows[k, i, j], cols[k, i, j], t[k]
            ray = np.column_stack([(cc - cx) / fx, (rr - cy) / fy, np.ones(len(cc))])
            z = offset[tk] / np.einsum("ij,ij->i", n[tk], ray)
            good = np.isfinite(z) & (z > 0)
            pix_all.append(rr[good] * w + cc[good])
            z_all.append(z[good])
            tri_all.append(tk[good])
    pix, z, tk = np.concatenate(pix_all), np.concatenate(z_all), np.concatenate(tri_all)
    order = np.lexsort((z, pix))  # per pixel, the nearest first
    pix, z, tk = pix[order], z[order], tk[order]
    first = np.r_[True, pix[1:] != pix[:-1]][: len(pix)]
    depth.reshape(-1)[pix[first]] = z[first]
    normal.reshape(-1, 3)[pix[first]] = n[tk[first]]
    return depth, normal


# ---------------------------------------------------------------- fusion


def fusion_options(**overrides):
    """StereoFusionOptions for a two-view workspace: COLMAP's defaults but a point from 2 pixels (COLMAP's
    default of 5 suits many views; a pixel of one camera and its partner in the other is all a pair has)."""
    pycolmap = _pycolmap()
    options = pycolmap.StereoFusionOptions()
    options.min_num_pixels = 2
    # One thread: COLMAP's parallel fusion gives a slightly different cloud from run to run from the same maps;
    # one thread makes it reproducible, at a few seconds per neutral.
    options.num_threads = 1
    for key, value in overrides.items():
        setattr(options, key, value)
    return options


# ---------------------------------------------------------------- the workspace


def _replaceable(directory: Path) -> bool:
    return directory.is_dir() and (not any(directory.iterdir()) or (directory / MARKER).is_file())


def _replacing_dir(directory: Path):
    """The workspace is written as a folder set (facemodes.io.atomic.replacing_dir): an existing `directory` is
    replaced only if it is empty or an earlier such workspace."""
    directory = Path(directory)
    if directory.exists() and not _replaceable(directory):
        raise FileExistsError(f"{directory}: exists and is not a facemodes COLMAP workspace (no {MARKER}); "
                              f"not replacing it")
    return replacing_dir(directory, check=False, manifest=False)


def _check_image(image: np.ndarray, size, side: str) -> np.ndarray:
    image = np.asarray(image)
    w, h = size
    if image.shape[:2] != (h, w):
        raise ValueError(f"{side} image: {image.shape[1]}x{image.shape[0]} px, the rig's are {w}x{h}")
    if image.dtype != np.uint8 and image.dtype != np.uint16:
        raise ValueError(f"{side} image: {image.dtype} pixels; expected 8 or 16 bit")
    return image


def _check_name(name: str) -> str:
    if not name or Path(name).name != name or Path(name).suffix.lower() not in {".png", ".jpg", ".jpeg", ".tif",
                                                                               ".tiff"}:
        raise ValueError(f"image name {name!r}: expected a plain file name ending .png, .jpg or .tif")
    return name


# A glog information line: "I20261217 08:30:33.076480 139867336342400 undistorters.cc:166] ...".
GLOG_INFO = re.compile(r"^I\d{8} ")


@contextlib.contextmanager
def _colmap_output(say):
    """COLMAP's own lines (glog on file descriptor 2, progress on 1) kept off the terminal: its warnings and errors
    go to `say`, its information lines (options, timings; with timestamps, so no file of the workspace keeps them:
    a workspace made twice is the same bytes) are dropped. Python's streams are flushed first so that nothing of
    theirs is caught."""
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    with tempfile.TemporaryFile("w+") as caught:
        saved = {fd: os.dup(fd) for fd in (1, 2)}
        try:
            for fd in saved:
                os.dup2(caught.fileno(), fd)
            yield
        finally:
            for fd, copy_ in saved.items():
                os.dup2(copy_, fd)
                os.close(copy_)
            caught.seek(0)
            for line in caught.read().splitlines():
                if line.strip() and not GLOG_INFO.match(line):
                    say(f"COLMAP: {line.strip()}")


def write_workspace(directory, rig: Rig, left_image: np.ndarray, right_image: np.ndarray,
                    reconstruction: Reconstruction, left_name: str = "left.png", right_name: str = "right.png",
                    fuse: bool = True, fusion: dict | None = None, log=None) -> Path:
    """Write the measured neutral as a COLMAP workspace at `directory` (layout: docs/colmap-workspace.md) and
    return its path. `left_image`, `right_image`: the original (distorted) images the rig saw, grey or BGR;
    `reconstruction`: facemodes.measure.reconstruct.reconstruct's result from them. The images and the sparse model are
    undistorted by pycolmap (PINHOLE cameras), the depth and normal maps are rendered from the measured grid mesh,
    and with `fuse` pycolmap.stereo_fusion makes fused.ply from them (`fusion`: StereoFusionOptions to change,
    over fusion_options()). Everything is written in a temporary directory beside `directory`, which then takes
    its place; an existing `directory` is replaced only if it is empty or an earlier such workspace."""
    pycolmap = _pycolmap()
    say = log or (lambda message: None)
    directory = Path(directory)
    size = tuple(int(v) for v in rig.image_size)
    left_image = _check_image(left_image, size, "left")
    right_image = _check_image(right_image, size, "right")
    names = (_check_name(left_name), _check_name(right_name))
    if names[0] == names[1]:
        raise ValueError(f"the two images need different names, not both {left_name!r}")
    valid = np.asarray(reconstruction.valid, bool)
    triangles = grid_mesh(valid, tuple(reconstruction.grid_shape))
    if not valid.any() or len(triangles) == 0:
        raise ValueError("the reconstruction has no valid points to mesh: nothing to write")
    model = sparse_model(rig, reconstruction, *names)

    with _replacing_dir(directory) as tmp:
        distorted = tmp / "distorted"
        (distorted / "images").mkdir(parents=True)
        (distorted / "sparse").mkdir()
        for name, image in zip(names, (left_image, right_image)):
            if not cv2.imwrite(str(distorted / "images" / name), image):
                raise OSError(f"{distorted / 'images' / name}: could not write the image")
        model.extract_colors_for_all_images(distorted / "images")
        model.write_binary(distorted / "sparse")
        # COLMAP's image undistorter: images/, sparse/ (PINHOLE), stereo/ with patch-match.cfg and fusion.cfg.
        with _colmap_output(say):
            pycolmap.undistort_images(tmp, distorted / "sparse", distorted / "images")
        for script in ("run-colmap-geometric.sh", "run-colmap-photometric.sh"):
            (tmp / script).unlink(missing_ok=True)  # they would run PatchMatch over the measured maps
        undistorted = pycolmap.Reconstruction(tmp / "sparse")
        say(f"sparse model: {undistorted.num_points3D()} points, mean reprojection error "
            f"{undistorted.compute_mean_reprojection_error():.2g} px")

        depth_range = {}
        for image in undistorted.images.values():
            camera = undistorted.camera(image.camera_id)
            depth, normal = render_maps(reconstruction.points, triangles, camera.calibration_matrix(),
                                        image.cam_from_world().matrix(), (camera.width, camera.height))
            seen = depth > 0
            depth_range[image.name] = [float(depth[seen].min()), float(depth[seen].max())] if seen.any() else None
            lo, hi = depth_range[image.name] or (0.0, 0.0)
            pycolmap.DepthMap.from_array(depth, lo, hi).write(tmp / "stereo/depth_maps" / f"{image.name}.geometric.bin")
            write_colmap_array(tmp / "stereo/normal_maps" / f"{image.name}.geometric.bin", normal)
            say(f"{image.name}: {int(seen.sum())} pixels of depth")

        fused = None
        if fuse:
            options = fusion_options(**(fusion or {}))
            with _colmap_output(say):
                pycolmap.stereo_fusion(tmp / "fused.ply", tmp, input_type="geometric", options=options,
                                       output_type="ply")
            fused = len(read_ply(tmp / "fused.ply")["x"])
            say(f"fused.ply: {fused} points")

        R, T = _rig_pose(rig)
        write_marker(tmp, {
            "units": "mm; world frame = the left camera's (x right, y down, z forward)",
            "images": {"left": names[0], "right": names[1]}, "image_size": list(size),
            "rig": {"R": R.tolist(), "T": T.tolist(), "backend": rig.backend},
            "points": int(undistorted.num_points3D()), "valid_points": int(valid.sum()),
            "triangles": len(triangles), "depth_range_mm": depth_range,
            "depth_maps": "stereo/depth_maps/NAME.geometric.bin: z in the camera's frame, mm; 0 = none",
            "normal_maps": "stereo/normal_maps/NAME.geometric.bin: unit normals, camera frame, toward it",
            "pixel_convention": "map pixel (row, col) = the ray through image point (col, row) of the undistorted "
                                "camera, as COLMAP's PatchMatch and fusion read it",
            "fused_points": fused, "pycolmap": pycolmap.__version__})
    say(f"COLMAP workspace: {directory}")
    return directory


# ---------------------------------------------------------------- PatchMatch (CUDA only)


def patch_match_seed(workspace, options=None, geometric: bool = True) -> dict[str, np.ndarray]:
    """Run COLMAP's PatchMatch stereo on the workspace's undistorted images and return its depth maps (mm, z in
    each camera's frame, 0 where filtered), by image name: an alternative seed to SGBM's. It runs in a scratch
    copy, so the measured maps in the workspace stay as they are. `options`: pycolmap.PatchMatchOptions (default:
    COLMAP's, with a pixel kept when its one source image agrees, since a pair has no more). Needs a CUDA build of
    pycolmap and a GPU: PatchMatchUnavailable otherwise."""
    pycolmap = _pycolmap()
    if not getattr(pycolmap, "has_cuda", False):
        raise PatchMatchUnavailable(
            f"COLMAP's PatchMatch stereo needs CUDA, and this pycolmap {pycolmap.__version__} was built without "
            f"it ({getattr(pycolmap, 'COLMAP_build', 'no build information')}): install a CUDA build (pip install "
            f"pycolmap-cuda12) on a machine with an NVIDIA GPU, or use the measured depth maps in "
            f"{Path(workspace) / 'stereo' / 'depth_maps'}")
    workspace = Path(workspace)
    for part in ("images", "sparse", "stereo/patch-match.cfg"):
        if not (workspace / part).exists():
            raise FileNotFoundError(f"{workspace}: no {part}; not a COLMAP workspace (write_workspace makes one)")
    if options is None:
        options = pycolmap.PatchMatchOptions()
        options.filter_min_num_consistent = 1
    else:
        options = copy.copy(options)
    options.geom_consistency = geometric
    kind = "geometric" if geometric else "photometric"
    names = [line.strip() for line in (workspace / "stereo/fusion.cfg").read_text().splitlines() if line.strip()]
    with tempfile.TemporaryDirectory(prefix="patch-match-") as scratch:
        scratch = Path(scratch)
        shutil.copytree(workspace / "images", scratch / "images")
        shutil.copytree(workspace / "sparse", scratch / "sparse")
        for sub in ("depth_maps", "normal_maps", "consistency_graphs"):
            (scratch / "stereo" / sub).mkdir(parents=True)
        for cfg in ("patch-match.cfg", "fusion.cfg"):
            shutil.copy(workspace / "stereo" / cfg, scratch / "stereo" / cfg)
        pycolmap.patch_match_stereo(scratch, options=options)
        return {name: read_colmap_array(scratch / "stereo/depth_maps" / f"{name}.{kind}.bin") for name in names}
