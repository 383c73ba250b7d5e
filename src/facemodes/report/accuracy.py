"""The phantom's measurements judged against its ground truth (truth.h5): the true rig, each actor's true surface,
the skin both cameras see, distances to the true surface and true displacements, and the workflow's accuracy
table. A later stage than capture: it reads what the phantom wrote and what the measurement made of it."""

from __future__ import annotations

import cv2
import numpy as np

from ..capture import expressions, face
from ..capture.phantom import Camera, TrueMesh, cast, closest_points, face_grids, first_hits, head_motion
from ..io.truth import read_actor, read_face_pose, read_session, read_take
from ..io.rig import Rig


def actor_truth(truth_path, actor: str):
    """An actor's true neutral surface, to pass to distance_to_surface and visible_skin: its FaceShape on the
    procedural face, its TrueMesh (face frame) on the real face."""
    truth = read_actor(truth_path, actor)
    if read_session(truth_path)["face"] == "ict":
        return TrueMesh(truth["vertices_face_frame"], truth["faces"])
    return face.actor_shape(truth["number"])


def seen_by_both(rig: Rig, vertices_left: np.ndarray, faces: np.ndarray, points_left: np.ndarray,
                 tol_mm: float = 0.05) -> np.ndarray:
    """Which points (n, 3) on a mesh (left frame) both cameras see: the first front-facing surface along each
    camera's ray toward the point is the point itself. `rig` in the rig file's layout."""
    X = np.asarray(points_left, float)
    out = np.ones(len(X), bool)
    for cam in _cameras(rig):
        towards = X - cam.centre
        distance = np.linalg.norm(towards, axis=1)
        _, _, t, front = first_hits(cam, vertices_left, faces, towards / distance[:, None], cam.project(X))
        out &= front & (np.abs(t - distance) < tol_mm)
    return out


def view_angles(rig: Rig, face_R: np.ndarray, face_t: np.ndarray, mesh: "TrueMesh",
                pixels_left: np.ndarray) -> np.ndarray:
    """The larger of the two cameras' angles (degrees) between the ray and the true surface's normal at the point
    each left-image pixel (n, 2) sees on the real face (NaN where it sees none): how obliquely the rig sees it."""
    left, right = _cameras(rig)
    V = mesh.vertices @ face_R.T + face_t
    pts = np.asarray(pixels_left, float).reshape(-1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-10)
    norm = cv2.undistortPoints(pts.reshape(-1, 1, 2), left.K, left.dist, None, np.eye(3), np.eye(3), crit).reshape(-1, 2)
    rays = np.column_stack([norm, np.ones(len(norm))])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    tri, _, t, front = first_hits(left, V, mesh.faces, rays, pts)
    out = np.full(len(pts), np.nan)
    seen = np.flatnonzero(tri >= 0)
    p = V[mesh.faces[tri[seen]]]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    X = t[seen, None] * rays[seen]
    to_right = X - right.centre
    to_right /= np.linalg.norm(to_right, axis=1, keepdims=True)
    cos = np.minimum(-(n * rays[seen]).sum(1), -(n * to_right).sum(1))
    out[seen] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return out


def _cameras(rig: Rig) -> tuple[Camera, Camera]:
    left = Camera(np.asarray(rig.left.K, float), np.asarray(rig.left.dist, float), np.eye(3), np.zeros(3))
    right = Camera(np.asarray(rig.right.K, float), np.asarray(rig.right.dist, float),
                   np.asarray(rig.R, float), np.asarray(rig.T, float).ravel())
    return left, right


def _visible_mesh(left: Camera, right: Camera, vertices, faces, pixels_left, tol_mm) -> np.ndarray:
    pts = np.asarray(pixels_left, float).reshape(-1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-10)
    norm = cv2.undistortPoints(pts.reshape(-1, 1, 2), left.K, left.dist, None, np.eye(3), np.eye(3), crit).reshape(-1, 2)
    rays = np.column_stack([norm, np.ones(len(norm))])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    tri, _, t, front = first_hits(left, vertices, faces, rays, pts)
    seen = np.flatnonzero(front)
    X = t[seen, None] * rays[seen]
    towards = X - right.centre
    distance = np.linalg.norm(towards, axis=1)
    _, _, t_r, front_r = first_hits(right, vertices, faces, towards / distance[:, None], right.project(X))
    out = np.zeros(len(pts), bool)
    out[seen] = front_r & (np.abs(t_r - distance) < tol_mm)
    return out


def visible_skin(rig: Rig, face_R: np.ndarray, face_t: np.ndarray, shape: face.FaceShape,
                 pixels_left: np.ndarray, tol_mm: float = 0.05) -> np.ndarray:
    """Which left-image pixels (n, 2) see the true neutral face's skin (not eyes, brows, lips or nostrils) at a point
    that the right camera sees too: the part of the face a stereo measurement can reach, against which its coverage
    is counted. `rig` in the rig file's layout (truth_rig). `shape`: the actor's FaceShape or TrueMesh (actor_truth);
    on the real face every front-facing surface point is skin (its openings are holes)."""
    left = Camera(np.asarray(rig.left.K, float), np.asarray(rig.left.dist, float), np.eye(3), np.zeros(3))
    right = Camera(np.asarray(rig.right.K, float), np.asarray(rig.right.dist, float),
                   np.asarray(rig.R, float), np.asarray(rig.T, float).ravel())
    if isinstance(shape, TrueMesh):
        return _visible_mesh(left, right, shape.vertices @ face_R.T + face_t, shape.faces, pixels_left, tol_mm)
    grid = face_grids(shape)
    pts = np.asarray(pixels_left, float).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-10)
    norm = cv2.undistortPoints(pts, left.K, left.dist, None, np.eye(3), np.eye(3), crit).reshape(-1, 2)
    rays = np.column_stack([norm, np.ones(len(norm))])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    origin = face_R.T @ (left.centre - face_t)
    rays_f = (rays @ face_R)[:, None, :]
    t, hit = cast(grid, origin, rays_f)
    X = origin + t[:, 0, None] * rays_f[:, 0]  # face frame
    skin = hit[:, 0] & (face.regions(X[:, 0], X[:, 1], shape) == face.REGIONS["skin"])
    # The right camera sees the point when its own ray toward it meets the surface there first.
    origin_r = face_R.T @ (right.centre - face_t)
    towards = X - origin_r
    distance = np.linalg.norm(towards, axis=1)
    t_r, hit_r = cast(grid, origin_r, (towards / distance[:, None])[:, None, :])
    return skin & hit_r[:, 0] & (np.abs(t_r[:, 0] - distance) < tol_mm)


def distance_to_surface(points_left: np.ndarray, face_R: np.ndarray, face_t: np.ndarray,
                        shape: face.FaceShape) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (mm) of points (left camera frame) to the true neutral surface, along its normal to first
    order, and the points in the face's frame. `shape`: the actor's FaceShape or TrueMesh (actor_truth); on a mesh
    the distance is the exact distance to its closest point, signed by its side."""
    pf = (np.asarray(points_left) - face_t) @ face_R
    if isinstance(shape, TrueMesh):
        return closest_points(pf, shape.vertices, shape.faces)[0], pf
    eps = 1e-3
    x, y = pf[:, 0], pf[:, 1]
    gx = (face.height(x + eps, y, shape) - face.height(x - eps, y, shape)) / (2 * eps)
    gy = (face.height(x, y + eps, shape) - face.height(x, y - eps, shape)) / (2 * eps)
    return (pf[:, 2] - face.height(x, y, shape)) / np.sqrt(1 + gx**2 + gy**2), pf


def aligned_distance(points_left: np.ndarray, face_R: np.ndarray, face_t: np.ndarray, mesh: TrueMesh,
                     iterations: int = 15) -> tuple[np.ndarray, float, float]:
    """The points' signed distance (mm) to the true mesh after the rigid motion that best fits them to it (ICP,
    point to closest point, Kabsch steps): the measured shape's error apart from its frame's. A calibrated rig's
    frame is turned and shifted from the true one by the calibration's error (a few hundredths of a degree move the
    sides of a face by tens of micrometres); the measurement's frame is the rig's, so this is the error of the
    shape, not of the frame.
    Returns the distances, the motion's angle (degrees) and its translation (mm)."""
    from scipy.spatial.transform import Rotation

    points = (np.asarray(points_left, float) - face_t) @ face_R  # the face frame, the mesh's
    moved, rotation, shift = points, Rotation.identity(), np.zeros(3)
    for _ in range(iterations):
        _, tri, bary = closest_points(moved, mesh.vertices, mesh.faces)
        nearest = np.einsum("ij,ijk->ik", bary, mesh.vertices[mesh.faces[tri]])
        rotation = Rotation.align_vectors(nearest - nearest.mean(0), points - points.mean(0))[0]  # Kabsch
        shift = nearest.mean(0) - rotation.apply(points.mean(0))
        moved = rotation.apply(points) + shift
    angle = float(np.degrees(rotation.magnitude()))
    return closest_points(moved, mesh.vertices, mesh.faces)[0], angle, float(np.linalg.norm(shift))


def true_displacement(truth_path, actor: str, expression: str, take: str, points_left: np.ndarray) -> np.ndarray:
    """The phantom's true displacement (mm, left frame) of the material points at `points_left` on the true
    neutral (the expression field and any head motion, as write_dataset rendered them)."""
    return true_displacement_field(truth_path, actor, expression, take)(points_left)


def true_displacement_field(truth_path, actor: str, expression: str, take: str):
    """true_displacement as a function of the points (left frame), the truth read once. On the real face the truth
    holds every true neutral vertex's displacement; between vertices it is linear on the triangle, as rendered."""
    session, truth = read_session(truth_path), read_actor(truth_path, actor)
    if session["face"] == "ict":
        V, F = truth["vertices"], truth["faces"]
        d = read_take(truth_path, actor, expression, take)["displacement"]

        def field(points_left):
            _, tri, bary = closest_points(points_left, V, F)
            return (bary[:, :, None] * d[F[tri]]).sum(1)

        return field
    a = truth["number"]
    R, t = read_face_pose(truth_path)
    variation = float(session["variation"])
    deg, mm, seed = float(session["head_motion_deg"]), float(session["head_motion_mm"]), int(session["seed"])
    expression_names = [str(e) for e in session["expressions"]]
    k = int(take.removeprefix("take")) - 1
    R_h, t_h = head_motion([seed, a, expression_names.index(expression), k], deg, mm)

    def field(points_left):
        p = (np.asarray(points_left, float) - t) @ R
        moved = p + expressions.displacement(p, expression, face.actor_shape(a), actor_seed=a, take=k,
                                             variation=variation)
        return (moved @ R_h.T + t_h - p) @ R.T

    return field


def accuracy(truth_path, actor: str, neutral_points: np.ndarray, fe_vertices: np.ndarray, in_filled_hole: np.ndarray,
             displacements) -> list[dict]:
    """The measurement chain against the phantom's truth, for one actor: the measured neutral's and the FE
    surface's distance to the true surface (mm), and every transferred take's displacement error at the valid
    FE nodes (mm). Rows of (quantity, where, n, rms_mm, max_mm)."""
    R, t = read_face_pose(truth_path)
    shape = actor_truth(truth_path, actor)

    def row(quantity, where, e):
        e = np.abs(np.asarray(e, float))
        return {"quantity": quantity, "where": where, "n": int(len(e)),
                "rms_mm": float(np.sqrt(np.mean(e**2))) if len(e) else float("nan"),
                "max_mm": float(e.max()) if len(e) else float("nan")}

    rows = [row("neutral distance to the true surface", "measured points",
                distance_to_surface(neutral_points, R, t, shape)[0])]
    d_fe, _ = distance_to_surface(fe_vertices, R, t, shape)
    rows.append(row("FE surface distance to the true surface", "measured nodes", d_fe[~in_filled_hole]))
    rows.append(row("FE surface distance to the true surface", "nodes in filled holes", d_fe[in_filled_hole]))
    for k, take in enumerate(displacements.takes):
        expression, name = take.split("/")
        truth = true_displacement(truth_path, actor, expression, name, fe_vertices)
        ok = displacements.valid[k]
        rows.append(row("displacement error", f"{take}: valid nodes ({100 * ok.mean():.0f} %)",
                        np.linalg.norm(displacements.displacement[k][ok] - truth[ok], axis=1)))
    return rows


def registration_errors(truth_path, actor: str, correspondence, template_vertices, fe_vertices, fe_faces,
                        inside_mm: float = 10.0):
    """The default template registered onto an actor's measured FE surface, against the truth file's actor
    (correspondence_errors on its true neutral, which the truth holds in the model's vertex order)."""
    return correspondence_errors(read_actor(truth_path, actor)["vertices"], correspondence, template_vertices,
                                 fe_vertices, fe_faces, inside_mm)


def correspondence_errors(true_vertices, correspondence, template_vertices, fe_vertices, fe_faces,
                          inside_mm: float = 10.0):
    """The default template registered onto a face of the face model's topology (`true_vertices`, in the model's
    vertex order, the FE surface's frame): each node's registered position to its true corresponding point (the
    node's place on the face model's neutral, the same barycentric place on that face). Returns (errors (n,) mm,
    judged (n,) bool: nodes on the model's surface (not in its filled openings) whose correspondence is a
    measured point more than `inside_mm` inside the FE surface's border)."""
    from scipy.spatial import cKDTree

    from ..capture import ict_face
    from ..io.mesh import border_vertices
    from ..io.mesh import closest_points as closest_on_mesh

    kit = ict_face.kit()
    face_index, weights, distance = closest_on_mesh(kit.neutral, kit.faces, template_vertices)
    true = np.einsum("nj,njc->nc", weights, np.asarray(true_vertices, float)[kit.faces[face_index]])
    errors = np.linalg.norm(correspondence.vertices - true, axis=1)
    depth = cKDTree(fe_vertices[border_vertices(fe_faces)]).query(true)[0]
    return errors, (distance < 0.5) & correspondence.valid & (depth > inside_mm)
