"""The face's own frame, found from its surface: the direction it looks (front) and its up.

The shell model places its regions from the nose tip along these (the mouth's region below it, a mixed border's
free chin, the mirror plane's first guess), so a wrong frame gives another model silently. A measured face comes
in the left camera's frame (rows run down it, it looks back at the camera: up -y, front -z), the kit's face model
and a phantom's truth in their own (+y, +z); the surface says which:

- front: the area-weighted mean normal of the surface, signed so that the face bulges along it (the surface's
  centroid lies in front of its outer border's);
- up: across front, the surface's longest extent (a face is taller than wide), signed so that the face is wider
  30-50 mm above the nose tip (the eyes, the temples) than 30-50 mm below it (the mouth, the chin).

Each is rounded to the nearest axis of the mesh's frame: a head turned or tilted by a few degrees keeps the
frame a user would write by hand, and a face turned 40 degrees or more from every axis is refused rather than
guessed.
"""

from __future__ import annotations

import numpy as np

from ..io.mesh import border_loops

MAX_TURN_DEG = 40.0  # how far the face's own front may lie from the nearest axis of the mesh's frame
_AXES = np.eye(3)


def _nearest_axis(direction, exclude=None) -> np.ndarray:
    d = np.array(direction, float)
    if exclude is not None:
        d[exclude] = 0.0
    k = int(np.argmax(np.abs(d)))
    return _AXES[k] * np.sign(d[k])


def face_frame(vertices, faces, name: str = "surface") -> tuple[np.ndarray, np.ndarray]:
    """(up, front) of a face surface in its mesh's frame, each an axis (see the module's docstring).
    Raises ValueError naming `name` when the surface gives no frame (no border, or a face turned between axes)."""
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    loops = border_loops(f)
    if not loops:
        raise ValueError(f"{name}: a closed surface has no face frame (no border); set thickness.up and "
                         "thickness.front")
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    centroid = (area[:, None] * v[f].mean(axis=1)).sum(axis=0) / area.sum()
    normal = cross.sum(axis=0)  # twice the area-weighted mean normal
    normal /= np.linalg.norm(normal)
    outline = v[np.asarray(max(loops, key=len))]
    front = normal * np.sign((centroid - outline.mean(axis=0)) @ normal)
    front_axis = _nearest_axis(front)
    turn = float(np.degrees(np.arccos(np.clip(front @ front_axis, -1.0, 1.0))))
    if turn >= MAX_TURN_DEG:
        raise ValueError(f"{name}: the face looks along {np.round(front, 2).tolist()}, {turn:.0f} degrees from the "
                         f"nearest axis of its frame (at most {MAX_TURN_DEG:g}): set thickness.up and "
                         "thickness.front")
    k = int(np.argmax(np.abs(front_axis)))
    across = v - centroid
    across -= np.outer(across @ front_axis, front_axis)
    _, vectors = np.linalg.eigh(across.T @ across)
    up_axis = _nearest_axis(vectors[:, -1], exclude=k)
    tip = v[np.argmax(v @ front_axis)]
    height = (v - tip) @ up_axis
    side = (v - tip) @ np.cross(up_axis, front_axis)

    def width(low, high):
        inside = (height > low) & (height < high)
        return float(np.ptp(side[inside])) if inside.sum() > 2 else 0.0

    if width(-50.0, -30.0) > width(30.0, 50.0):
        up_axis = -up_axis
    return up_axis, front_axis


def configured_frame(vertices, faces, thickness_cfg: dict) -> tuple[np.ndarray, np.ndarray]:
    """thickness.up and thickness.front as configured, each one left null found from the face."""
    up, front = thickness_cfg.get("up"), thickness_cfg.get("front")
    if up is None or front is None:
        found_up, found_front = face_frame(vertices, faces)
        up = found_up if up is None else up
        front = found_front if front is None else front
    return np.asarray(up, float), np.asarray(front, float)
