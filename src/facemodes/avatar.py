"""Synthesis for an avatar: coordinates to a full, hole-free expression surface on the actor's FE mesh, textured
from the actor's neutral image, and a short animation from neutral to the expression."""

from __future__ import annotations

import contextlib
from pathlib import Path

import cv2
import numpy as np

from .atomic import replacing, replacing_all


def texture_coordinates(vertices_left, K, dist, image_size) -> np.ndarray:
    """UV (n, 2) in [0, 1] of vertices (left camera frame, mm) in the left image: OBJ's v runs upward."""
    px = cv2.projectPoints(np.asarray(vertices_left, float).reshape(-1, 1, 3), np.zeros(3), np.zeros(3), np.asarray(K, float),
                           np.asarray(dist, float))[0].reshape(-1, 2)
    w, h = image_size
    return np.column_stack([(px[:, 0] + 0.5) / w, 1.0 - (px[:, 1] + 0.5) / h])


def write_textured_obj(path, vertices, faces, uv, texture_image) -> None:
    """OBJ + MTL + PNG texture beside it (path.mtl, path.png), so the avatar looks like the actor."""
    path = Path(path)
    tex_path, mtl_path = path.with_suffix(".png"), path.with_suffix(".mtl")
    lines = [f"# facemodes avatar, mm\nmtllib {mtl_path.name}\nusemtl skin"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in uv]
    lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in np.asarray(faces) + 1]
    with replacing_all(tex_path, mtl_path, path) as (tex_tmp, mtl_tmp, obj_tmp):  # the three files are one set
        if not cv2.imwrite(str(tex_tmp), texture_image):
            raise OSError(f"{tex_path}: could not write the texture")
        mtl_tmp.write_text(f"newmtl skin\nKa 1 1 1\nKd 1 1 1\nmap_Kd {tex_path.name}\n")
        obj_tmp.write_text("\n".join(lines) + "\n")


def write_animation(folder, vertices, faces, displacement, frames: int = 12, name: str = "expression") -> dict:
    """Neutral to expression in `frames` steps: an XDMF time series (ParaView) and a GIF preview (front view,
    coloured by displacement magnitude). Returns the paths written."""
    import meshio

    from .report import _pyplot, face_frame

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    xdmf = folder / f"{name}.xdmf"
    steps = np.linspace(0.0, 1.0, frames)
    # The XDMF file and its heavy data are one set; meshio puts the heavy data in the working folder, named after
    # the XDMF file (the set's temporary names agree on that): write from inside `folder`, then name the final one.
    with replacing_all(xdmf, folder / f"{name}.h5") as (tmp, heavy):
        with contextlib.chdir(folder), meshio.xdmf.TimeSeriesWriter(tmp.name) as writer:
            writer.write_points_cells(vertices, [("triangle", np.asarray(faces))])
            for s in steps:
                writer.write_data(float(s), point_data={"displacement": s * displacement})
        tmp.write_text(tmp.read_text().replace(heavy.name, f"{name}.h5"))

    plt = _pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    frame = face_frame(vertices)
    magnitude = np.linalg.norm(displacement, axis=1)
    fig, ax = plt.subplots(figsize=(3.6, 4.4))
    ax.set_axis_off()

    def draw(i):
        ax.clear()
        ax.set_axis_off()
        xy = (vertices + steps[i] * displacement - vertices.mean(axis=0)) @ frame[:2].T
        ax.tripcolor(xy[:, 0], xy[:, 1], faces, steps[i] * magnitude, shading="gouraud", cmap="magma",
                     vmin=0, vmax=max(magnitude.max(), 1e-9))
        ax.set_aspect("equal")
        ax.set_title(f"{name}: {100 * steps[i]:.0f} %", fontsize=9)

    gif = folder / f"{name}.gif"
    with replacing(gif) as tmp_gif:
        FuncAnimation(fig, draw, frames=frames).save(tmp_gif, writer=PillowWriter(fps=6))
    plt.close(fig)
    return {"xdmf": xdmf, "h5": folder / f"{name}.h5", "gif": gif}


def vertex_grey(uv, texture_image, blur_px: float = 4.0) -> np.ndarray:
    """The texture's grey value at every vertex (bilinear), 0-1, low-passed first: a mesh vertex samples the skin's
    tone (eyes, brows, lips), not single speckles."""
    h, w = texture_image.shape[:2]
    texture_image = cv2.GaussianBlur(texture_image.astype(np.float32), (0, 0), blur_px) if blur_px else texture_image
    mx = (uv[:, 0] * w - 0.5).astype(np.float32)[:, None]
    my = ((1 - uv[:, 1]) * h - 0.5).astype(np.float32)[:, None]
    return cv2.remap(texture_image.astype(np.float32), mx, my, cv2.INTER_LINEAR).ravel() / 255.0


def plot_avatars(path, vertices, faces, displacements: dict, grey) -> None:
    """Front views of the textured avatar, neutral and one per expression (a picture, not a renderer)."""
    from .report import _pyplot, _save, face_frame

    plt = _pyplot()
    frame = face_frame(vertices)
    items = [("neutral", np.zeros_like(vertices))] + list(displacements.items())
    fig, axes = plt.subplots(1, len(items), figsize=(2.6 * len(items), 3.4), squeeze=False)
    light = frame.T @ np.array([0.3, 0.5, 1.0]) / np.linalg.norm([0.3, 0.5, 1.0])  # from above, in front
    for ax, (name, d) in zip(axes[0], items):
        moved = vertices + d
        normals = np.zeros_like(moved)
        fn = np.cross(moved[faces[:, 1]] - moved[faces[:, 0]], moved[faces[:, 2]] - moved[faces[:, 0]])
        for corner in range(3):
            np.add.at(normals, faces[:, corner], fn)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        if normals @ frame[2] @ np.ones(len(normals)) < 0:
            normals = -normals
        shade = 0.3 + 0.7 * np.clip(normals @ light, 0, 1)
        xy = (moved - vertices.mean(axis=0)) @ frame[:2].T
        ax.tripcolor(xy[:, 0], xy[:, 1], faces, grey * shade, shading="gouraud", cmap="gray", vmin=0, vmax=1)
        ax.set_aspect("equal")
        ax.set_axis_off()
        ax.set_title(name, fontsize=10)
    _save(fig, path)
    plt.close(fig)
