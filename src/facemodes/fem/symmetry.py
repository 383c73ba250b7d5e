"""The face's mirror plane, and displacement fields mirrored through it.

A face is nearly symmetric about its mid-plane, and so are the motions its muscles make: an actor's left-sided
expression, mirrored, is close to the right-sided one. Softening the shell along the takes' mirror images as well
(modes.softening_mirrored) lets a take teach the model its other side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..io.mesh import closest_points


# Room for a face's own asymmetry, not for a wrong frame (a face mirrored across its vertical or its depth).
MAX_RESIDUAL_MM = 2.0


@dataclass(frozen=True)
class MirrorPlane:
    point: np.ndarray  # (3,) mm, on the plane
    normal: np.ndarray  # (3,) unit, the face's left-right direction
    residual_mm: float  # median distance from a reflected node to the surface

    def reflect(self, points):
        points = np.asarray(points, float)
        return points - 2.0 * ((points - self.point) @ self.normal)[..., None] * self.normal


def _mean_edge(vertices, faces) -> float:
    e = vertices[faces] - vertices[np.roll(faces, 1, axis=1)]
    return float(np.linalg.norm(e, axis=2).mean())


def mirror_plane(vertices, faces, up, front, iterations: int = 50, keep: float = 0.8) -> MirrorPlane:
    """The plane the surface is most nearly symmetric about, started from the plane through its centroid normal to
    up x front (the face's configured frame) and refined by iterative closest points, point to plane: each node
    reflected and paired with its closest point on the surface, the plane's normal and offset moved by Gauss-Newton
    on the pairs' distances along the surface normal, over the `keep` closest pairs (a face area's border is not
    symmetric). Raises ValueError when the surface is not nearly symmetric about it (a wrong up or front, or not a
    face)."""
    vertices, faces = np.asarray(vertices, float), np.asarray(faces)
    n = np.cross(np.asarray(up, float), np.asarray(front, float))
    if np.linalg.norm(n) < 1e-9:
        raise ValueError("thickness.up and thickness.front are parallel: no left-right direction to mirror across")
    n /= np.linalg.norm(n)
    c = float(vertices.mean(axis=0) @ n)
    p = vertices[faces]
    face_normals = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    face_normals /= np.maximum(np.linalg.norm(face_normals, axis=1, keepdims=True), 1e-300)  # a sliver: no normal
    edge = _mean_edge(vertices, faces)
    for _ in range(iterations):
        side = vertices @ n - c
        reflected = vertices - 2.0 * side[:, None] * n
        face, weights, distance = closest_points(vertices, faces, reflected)
        q = np.einsum("ij,ijk->ik", weights, vertices[faces[face]])
        m = face_normals[face]
        pairs = distance <= np.quantile(distance, keep)
        e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        # d reflected / d (n + a e1 + b e2, c): -2 (e.x) n - 2 (n.x - c) e, and 2 n
        J = np.stack([np.einsum("ij,ij->i", -2.0 * (vertices @ e)[:, None] * n - 2.0 * side[:, None] * e, m)
                      for e in (e1, e2)] + [2.0 * (m @ n)], axis=1)
        r = np.einsum("ij,ij->i", reflected - q, m)
        step, *_ = np.linalg.lstsq(J[pairs], -r[pairs], rcond=None)
        n_new = n + step[0] * e1 + step[1] * e2
        n_new /= np.linalg.norm(n_new)
        c += step[2]
        moved = np.linalg.norm(n_new - n) + abs(step[2]) / max(edge, 1e-12)
        n = n_new
        if moved < 1e-3:  # below, the closest faces and the trimmed pairs jitter
            break
    plane = MirrorPlane(n * c, n, 0.0)
    _, _, distance = closest_points(vertices, faces, plane.reflect(vertices))
    plane = MirrorPlane(plane.point, plane.normal, float(np.median(distance)))
    if plane.residual_mm > MAX_RESIDUAL_MM:
        raise ValueError(f"the surface is not mirror-symmetric about any plane near the one normal to thickness.up x "
                         f"thickness.front: reflected nodes lie {plane.residual_mm:.2g} mm from it (median; at most "
                         f"{MAX_RESIDUAL_MM:g} mm for a face): check thickness.up and thickness.front")
    return plane


def mirrored(vertices, faces, fields, plane: MirrorPlane, valid=None):
    """Displacement fields (takes, n, 3) mm mirrored through `plane`: at each node, the reflection of the field
    interpolated at the node's mirror point on the surface. Returns (fields, valid (takes, n)); a node is valid
    where its mirror point lies on the surface (within two mean edges) and the three nodes around it are valid
    (`valid`: the fields' own masks, default all); invalid nodes are 0."""
    vertices, faces = np.asarray(vertices, float), np.asarray(faces)
    fields = np.asarray(fields, float)
    valid = np.ones(fields.shape[:2], bool) if valid is None else np.asarray(valid, bool)
    face, weights, distance = closest_points(vertices, faces, plane.reflect(vertices))
    corners = faces[face]  # (n, 3)
    H = np.eye(3) - 2.0 * np.outer(plane.normal, plane.normal)
    out = np.einsum("ij,tijk->tik", weights, np.where(valid[..., None], fields, 0.0)[:, corners]) @ H
    ok = (distance <= 2.0 * _mean_edge(vertices, faces))[None] & valid[:, corners].all(axis=2)
    out[~ok] = 0.0
    return out, ok
