"""Registration: a dense correspondence from a template face to an actor's FE surface, found with no hand-placed
landmark, so that every actor's takes can be carried onto one face (the population route, docs/population.md).

1. Rigid alignment. Each surface's own frame (facemodes.surface.face_frame: up, front) and nose tip give the first
   guesses, the actor's up taken in each of the four directions across its front; rigid ICP (Umeyama's closed form,
   scale held at 1) from each, and the guess that brings most nodes onto the surface is continued.
2. The template's shape modes, when it has them (the default template: the face model's identity modes), fitted
   with the rigid motion, point to plane, with a Gaussian prior on their weights (fit_shape_model).
3. Non-rigid ICP after Amberg, Romdhani and Vetter (2007): an affine transform per template node, neighbours'
   transforms tied by a stiffness that falls along a schedule, each node drawn to its closest point on the actor's
   surface and each measured vertex pulling the template's closest point. A node whose closest point lies on the
   actor's border (the template reaches past what was measured), in a filled hole, further than the trimming
   distance, or whose normal disagrees with the surface's, is not drawn: it follows its neighbours.
4. The correspondence: each registered template node's closest point on the actor's surface (triangle and
   barycentric weights), its distance, and whether it lies in a filled hole or past the measured border.

All lengths in mm. The template is any open triangle surface of a face in mm; the default is the face model's
generic neutral (ICT-FaceKit, vendored), remeshed as the repair stage remeshes a measured face (:func:`template`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..config import default
from ..io import mesh as meshlib

# The stiffness schedule (Amberg's alpha, relative to the data term of one node): stiff first, so that the
# template moves as a whole, then loose enough to follow the face's own shape.
STIFFNESS = (100.0, 50.0, 20.0, 10.0, 5.0, 2.0, 1.0, 0.5)
ITERATIONS_PER_STIFFNESS = 3
GUESS_ROUNDS = 8  # rigid ICP rounds that judge each first guess
MAX_NORMAL_ANGLE_DEG = 60.0
# How far a node's closest point may lie before the node is not drawn to it, mm: wide while the template is still
# rigidly aligned, narrow at the end.
TRIM_START_MM, TRIM_END_MM = 20.0, 5.0
# A registration whose median node distance to the actor's surface stays above this has not converged, mm.
CONVERGED_MEDIAN_MM = 1.0
MIN_DRAWN_SHARE = 0.3  # ... nor one where fewer of the template's nodes than this found the actor's surface


class RegistrationError(ValueError):
    """A template or actor surface that cannot be registered, or a registration that did not converge."""


@dataclass
class Similarity:
    scale: float
    rotation: np.ndarray  # (3, 3): template frame -> actor frame
    translation: np.ndarray  # (3,) mm

    def apply(self, points) -> np.ndarray:
        return self.scale * np.asarray(points, float) @ self.rotation.T + self.translation


@dataclass
class Registration:
    vertices: np.ndarray  # (n, 3) mm: the template registered onto the actor, actor's frame
    faces: np.ndarray  # (m, 3) the template's triangles
    face_index: np.ndarray  # (n,) the actor's triangle holding each node's closest point
    weights: np.ndarray  # (n, 3) its barycentric weights on that triangle
    distance_mm: np.ndarray  # (n,) from the registered node to the actor's surface
    in_filled_hole: np.ndarray  # (n,) bool: the node or its closest point lies in a filled hole
    past_border: np.ndarray  # (n,) bool: past the actor's measured border (its closest point on the border)
    similarity: Similarity  # the alignment before the non-rigid part (template -> actor)
    report: dict = field(default_factory=dict)

    @property
    def valid(self) -> np.ndarray:
        """The nodes whose correspondence is a measured point of the actor's face."""
        return ~(self.in_filled_hole | self.past_border)

    # As the correspondence file holds them (facemodes.io.correspondence.Correspondence): either serves the
    # population stage.
    @property
    def rotation(self) -> np.ndarray:
        return self.similarity.rotation

    @property
    def translation(self) -> np.ndarray:
        return self.similarity.translation

    def in_template_frame(self) -> np.ndarray:
        return (self.vertices - self.translation) @ self.rotation


def _frame(vertices, faces, name) -> np.ndarray:
    """Columns (the face's left, up, front) of a face surface in its mesh's frame."""
    from .face_frame import face_frame

    try:
        up, front = face_frame(vertices, faces, name)
    except ValueError:
        raise RegistrationError(f"{name}: no face surface (the way it looks and its up cannot be found from its "
                                f"shape)") from None
    return np.column_stack([np.cross(up, front), up, front])


def check_surface(vertices, faces, name: str) -> None:
    """Refuse what is no face-sized open surface in mm: a closed or empty mesh, one in other units."""
    if len(vertices) < 10 or len(faces) < 10:
        raise RegistrationError(f"{name}: {len(vertices)} vertices and {len(faces)} triangles are no face surface")
    try:
        meshlib.check_face_size(vertices, name)
    except meshlib.MeshError as exc:
        raise RegistrationError(str(exc)) from exc
    if not np.isfinite(vertices).all():
        raise RegistrationError(f"{name}: vertices with NaN or infinite coordinates")
    if len(meshlib.border_vertices(faces)) == 0:
        raise RegistrationError(f"{name}: a closed surface (no border), not a face's open surface")


def umeyama(source, target, weights=None, scaling: bool = True) -> Similarity:
    """The similarity (scale, rotation, translation) taking `source` points closest to `target` points in the
    weighted least-squares sense (Umeyama 1991); `scaling` False: scale 1 (a rigid motion)."""
    w = np.ones(len(source)) if weights is None else np.asarray(weights, float)
    w = w / w.sum()
    mu_s, mu_t = w @ source, w @ target
    s, t = source - mu_s, target - mu_t
    cov = (t * w[:, None]).T @ s
    u, d, vt = np.linalg.svd(cov)
    sign = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rotation = u @ sign @ vt
    variance = w @ (s**2).sum(axis=1)
    scale = float(np.trace(np.diag(d) @ sign) / variance) if scaling else 1.0
    return Similarity(scale, rotation, mu_t - scale * rotation @ mu_s)


class _Target:
    """The actor's surface as the ICP steps query it: closest points, and whether each lies on its border."""

    def __init__(self, vertices, faces, in_filled_hole=None):
        self.vertices, self.faces = np.asarray(vertices, float), np.asarray(faces, np.int64)
        n = len(self.vertices)
        self.filled = np.zeros(n, bool) if in_filled_hole is None else np.asarray(in_filled_hole, bool)
        edges = np.sort(np.concatenate([self.faces[:, [0, 1]], self.faces[:, [1, 2]], self.faces[:, [2, 0]]]), axis=1)
        keys, counts = np.unique(edges[:, 0] * n + edges[:, 1], return_counts=True)
        self._border_edges = keys[counts == 1]
        self._n = n
        cross = np.cross(self.vertices[self.faces[:, 1]] - self.vertices[self.faces[:, 0]],
                         self.vertices[self.faces[:, 2]] - self.vertices[self.faces[:, 0]])
        self.face_normals = cross / np.maximum(np.linalg.norm(cross, axis=1, keepdims=True), 1e-12)
        self.vertex_normals = meshlib.vertex_normals(self.vertices, self.faces)

    def closest(self, points):
        face_index, weights, distance = meshlib.closest_points(self.vertices, self.faces, points)
        points_on = np.einsum("ij,ijk->ik", weights, self.vertices[self.faces[face_index]])
        return face_index, weights, distance, points_on

    def on_border(self, face_index, weights, tolerance=1e-6) -> np.ndarray:
        """Whether each closest point lies on a border edge of the surface (a point past the border projects there)."""
        corners = self.faces[face_index]
        out = np.zeros(len(face_index), bool)
        for k, (a, b) in enumerate([(1, 2), (2, 0), (0, 1)]):  # the edge opposite corner k
            on_edge = weights[:, k] <= tolerance
            lo, hi = np.minimum(corners[:, a], corners[:, b]), np.maximum(corners[:, a], corners[:, b])
            out |= on_edge & np.isin(lo * self._n + hi, self._border_edges)
        return out


def _drawn(target: _Target, points, normals, trim_mm):
    """The closest points and which nodes are drawn to them (inside the border, near enough, normals agreeing)."""
    face_index, weights, distance, points_on = target.closest(points)
    agree = np.einsum("ij,ij->i", normals, target.face_normals[face_index]) >= np.cos(np.radians(MAX_NORMAL_ANGLE_DEG))
    # A filled hole's surface is the repair's guess, not the face: nothing is drawn to it.
    measured = ~target.filled[target.faces[face_index]].any(axis=1)
    drawn = (~target.on_border(face_index, weights)) & (distance <= trim_mm) & agree & measured
    return points_on, drawn, distance, target.face_normals[face_index]


def initial_alignments(template_vertices, template_faces, actor_vertices, actor_faces,
                       names=("template", "actor surface")) -> list[Similarity]:
    """The first guesses: the template's frame turned onto the actor's, nose tip on nose tip, no scaling; the
    actor's up taken as each of the four directions across its front (a cropped face is about as wide as tall,
    and its frame's up is then a guess: the ICP that follows says which fits)."""
    a_t = _frame(template_vertices, template_faces, names[0])
    a_a = _frame(actor_vertices, actor_faces, names[1])
    tip_t = template_vertices[np.argmax(template_vertices @ a_t[:, 2])]
    tip_a = actor_vertices[np.argmax(actor_vertices @ a_a[:, 2])]
    guesses = []
    for quarter in range(4):
        c, s = np.cos(quarter * np.pi / 2), np.sin(quarter * np.pi / 2)
        turned = a_a @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        rotation = turned @ a_t.T
        guesses.append(Similarity(1.0, rotation, tip_a - rotation @ tip_t))
    return guesses


def rigid_icp(template_vertices, template_faces, target: "_Target", start: Similarity, iterations: int = 30,
              trim_mm: float = TRIM_START_MM) -> tuple[Similarity, int]:
    """ICP from `start`: the rigid motion that brings the template's nodes onto the actor's surface, and how many
    of them it brings within TRIM_END_MM of it."""
    current = start
    normals = meshlib.vertex_normals(template_vertices, template_faces)
    drawn = np.zeros(len(template_vertices), bool)
    for i in range(iterations):
        points = current.apply(template_vertices)
        trim = trim_mm * (1.0 - i / iterations) + TRIM_END_MM * (i / iterations)
        points_on, drawn, _, _ = _drawn(target, points, normals @ current.rotation.T, trim)
        if drawn.sum() < 10:
            break
        # Rigid: with its scale free, ICP on a template larger than the measured face shrinks it into the border
        # (every node then finds the surface); the non-rigid step takes the face's size.
        step = umeyama(points[drawn], points_on[drawn], scaling=False)
        current = Similarity(current.scale, step.rotation @ current.rotation,
                             step.rotation @ current.translation + step.translation)
    return current, int(drawn.sum())


def fit_shape_model(mean, modes, faces, target: _Target, start: Similarity, iterations: int = 30,
                    prior_mm: float = 1.0) -> tuple[np.ndarray, Similarity, np.ndarray]:
    """A template that comes with a shape model (its mean (n, 3) and identity modes (k, n, 3), mm, template frame)
    fitted to the actor's surface: the rigid motion and the modes' weights together, by Gauss-Newton steps on the
    point-to-plane distances to the closest points (a Gaussian prior on the weights, N(0, 1), against residuals
    of `prior_mm`). Point to plane for the motion too: a closest point says how far the surface is, not which of
    its points corresponds, and a point-to-point rigid step would pin the template where it first landed (the
    face's shape, through the modes, is what says where along the surface it belongs). Returns (the fitted
    template's vertices in the template frame, the rigid motion, the weights)."""
    from scipy.spatial.transform import Rotation

    k = len(modes)
    weights = np.zeros(k)
    current = start
    basis = np.asarray(modes, float).reshape(k, -1).T  # (3n, k)
    by_node = basis.reshape(-1, 3, k)
    for i in range(iterations):
        points = current.apply(mean + (basis @ weights).reshape(-1, 3))
        trim = TRIM_START_MM * (1 - i / iterations) + TRIM_END_MM * (i / iterations)
        points_on, drawn, _, normals_on = _drawn(target, points, meshlib.vertex_normals(points, faces), trim)
        if drawn.sum() < 10:
            break
        # Linearised about the drawn nodes' centroid: a small turn w moves a node by w x (p - c), a shift by t,
        # the weights by R B dw; each row is that motion along the surface's normal at its closest point.
        p, q, normal = points[drawn], points_on[drawn], normals_on[drawn]
        centre = p.mean(axis=0)
        turned_modes = np.einsum("ij,njk->nik", current.rotation, by_node[drawn])
        jacobian = np.hstack([np.cross(p - centre, normal), normal, np.einsum("nc,nck->nk", normal, turned_modes)])
        residual = np.einsum("nc,nc->n", normal, q - p)
        normal_matrix = jacobian.T @ jacobian
        normal_matrix[6:, 6:] += prior_mm**2 * np.eye(k)
        rhs = jacobian.T @ residual
        rhs[6:] -= prior_mm**2 * weights
        step = np.linalg.solve(normal_matrix + 1e-9 * np.eye(6 + k), rhs)
        turn = Rotation.from_rotvec(step[:3]).as_matrix()
        current = Similarity(current.scale, turn @ current.rotation,
                             turn @ (current.translation - centre) + centre + step[3:6])
        weights = weights + step[6:]
    return mean + (basis @ weights).reshape(-1, 3), current, weights


def _stiffness_matrix(faces, n) -> sp.csr_matrix:
    """Amberg's M (x) G: one row block per template edge, the difference of its two nodes' affine transforms."""
    edges = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1), axis=0)
    e = len(edges)
    cols = np.concatenate([4 * edges[:, :1] + np.arange(4), 4 * edges[:, 1:] + np.arange(4)], axis=1)
    rows = np.concatenate([np.arange(4 * e).reshape(e, 4)] * 2, axis=1)
    values = np.concatenate([np.ones((e, 4)), -np.ones((e, 4))], axis=1)
    return sp.csr_matrix((values.ravel(), (rows.ravel(), cols.ravel())), shape=(4 * e, 4 * n))


def _pulled(target: _Target, points, faces, trim_mm):
    """The actor's side of the data term: each measured vertex (not in a filled hole) pulls the closest point of
    the template as it now lies, when that point is inside the template's border, near enough and the normals
    agree. Without it a node is only ever drawn along the surface's normal, and a face wider than the template
    keeps the template's width (its cheeks' nodes lie short of where they belong). Returns (template triangles,
    barycentric weights, the pulling vertices)."""
    template = _Target(points, faces)
    keep = ~target.filled
    face_index, weights, distance, _ = template.closest(target.vertices[keep])
    agree = np.einsum("ij,ij->i", template.face_normals[face_index], target.vertex_normals[keep]) >= np.cos(
        np.radians(MAX_NORMAL_ANGLE_DEG))
    ok = (~template.on_border(face_index, weights)) & (distance <= trim_mm) & agree
    return face_index[ok], weights[ok], target.vertices[keep][ok]


def nonrigid_icp(vertices, faces, target: _Target, stiffness=STIFFNESS, iterations=ITERATIONS_PER_STIFFNESS,
                 both_ways: bool = True, log=None) -> tuple[np.ndarray, dict]:
    """The template's nodes (already aligned) moved onto the actor's surface by Amberg's optimal-step non-rigid ICP,
    with the actor's vertices pulling the template too (`both_ways`, :func:`_pulled`): (registered vertices (n, 3),
    a report of its steps)."""
    from scipy.sparse.linalg import splu

    say = log or (lambda message: None)
    # In units of the template's own size about its centroid: the affine transforms' linear part then weighs
    # as its translation (600 mm from the camera, a tiny turn would move a node far at no stiffness cost).
    centre = np.asarray(vertices, float).mean(axis=0)
    size = float(np.sqrt(((np.asarray(vertices, float) - centre) ** 2).sum(axis=1).mean()))
    v = (np.asarray(vertices, float) - centre) / size
    n = len(v)
    stiff = _stiffness_matrix(faces, n)
    stiff_normal = (stiff.T @ stiff).tocsc()
    rows = np.repeat(np.arange(n), 4)
    cols = np.arange(4 * n)
    homogeneous = np.column_stack([v, np.ones(n)])
    D = sp.csr_matrix((homogeneous.ravel(), (rows, cols)), shape=(n, 4 * n))
    X = np.tile(np.vstack([np.eye(3), np.zeros((1, 3))]), (n, 1))  # (4n, 3): the identity at every node
    points = v.copy()
    steps = []
    total = len(stiffness) * iterations
    for s, alpha in enumerate(stiffness):
        for i in range(iterations):
            done = (s * iterations + i) / max(total - 1, 1)
            trim = TRIM_START_MM * (1 - done) + TRIM_END_MM * done
            points_on, drawn, distance, _ = _drawn(target, centre + size * points,
                                                   meshlib.vertex_normals(points, faces), trim)
            points_on = (points_on - centre) / size
            w = drawn.astype(float)
            W = sp.diags(w)
            A = alpha**2 * stiff_normal + (D.T @ W @ D)
            b = np.asarray(D.T @ (w[:, None] * points_on))
            if both_ways:
                tri, bary, pulling = _pulled(target, centre + size * points, faces, trim)
                corners = faces[tri]  # (m, 3)
                m = len(tri)
                B = sp.csr_matrix(((bary[:, :, None] * homogeneous[corners]).ravel(),
                                   (np.repeat(np.arange(m), 12), (4 * corners[:, :, None] + np.arange(4)).ravel())),
                                  shape=(m, 4 * n))
                A = A + B.T @ B
                b = b + np.asarray(B.T @ ((pulling - centre) / size))
            # A is symmetric positive definite: a symmetric ordering and no pivoting factor it faster than COLAMD.
            X = splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True}).solve(b)
            moved = np.asarray(D @ X)
            change = size * float(np.sqrt(((moved - points) ** 2).sum(axis=1).mean()))
            points = moved
            steps.append({"stiffness": alpha, "drawn": int(drawn.sum()), "median_distance_mm":
                          float(np.median(distance[drawn])) if drawn.any() else float("nan"), "change_mm": change})
        say(f"non-rigid ICP, stiffness {alpha:g}: {steps[-1]['drawn']} of {n} nodes drawn, median distance "
            f"{steps[-1]['median_distance_mm']:.3f} mm")
    return centre + size * points, {"steps": steps}


def register(template_vertices, template_faces, actor_vertices, actor_faces, template_filled=None,
             actor_filled=None, max_distance_mm: float = default("registration.max_distance_mm"),
             stiffness=STIFFNESS, both_ways: bool = True,
             shape_modes=None, names=("template", "actor surface"), log=None) -> Registration:
    """The template registered onto the actor's surface (both in mm; template in any frame, actor in its own):
    rigid alignment, the template's shape modes when it has them ((k, n, 3) mm: fit_shape_model), then non-rigid
    ICP (see the module's docstring). `names` start the errors' messages."""
    tv, tf = np.asarray(template_vertices, float), np.asarray(template_faces, np.int64)
    av, af = np.asarray(actor_vertices, float), np.asarray(actor_faces, np.int64)
    check_surface(tv, tf, names[0])
    check_surface(av, af, names[1])
    target = _Target(av, af, actor_filled)
    # Each first guess a few rounds (enough to tell the right up from the wrong ones), the best one to the end.
    fits = [rigid_icp(tv, tf, target, guess, iterations=GUESS_ROUNDS)
            for guess in initial_alignments(tv, tf, av, af, names)]
    similarity = rigid_icp(tv, tf, target, max(fits, key=lambda fit: fit[1])[0], trim_mm=TRIM_END_MM * 2)[0]
    if shape_modes is not None and len(shape_modes):
        tv, similarity, _ = fit_shape_model(tv, np.asarray(shape_modes, float), tf, target, similarity)
    points, report = nonrigid_icp(similarity.apply(tv), tf, target, stiffness=stiffness, both_ways=both_ways, log=log)
    face_index, weights, distance, _ = target.closest(points)
    past = target.on_border(face_index, weights) | (distance > max_distance_mm)
    filled = target.filled[af[face_index]].any(axis=1)
    if template_filled is not None:
        filled |= np.asarray(template_filled, bool)
    inside = ~past
    median = float(np.median(distance[inside])) if inside.any() else float("inf")
    report.update(similarity_scale=similarity.scale, median_distance_mm=median, share_inside=float(inside.mean()))
    if inside.mean() < MIN_DRAWN_SHARE or median > CONVERGED_MEDIAN_MM:
        raise RegistrationError(f"{names[0]} onto {names[1]}: the registration did not converge: "
                                f"{100 * inside.mean():.0f} % of the template's nodes on the actor's "
                                f"surface, median distance {median:.2f} mm (needs at least "
                                f"{100 * MIN_DRAWN_SHARE:.0f} % and at most {CONVERGED_MEDIAN_MM:g} mm)")
    return Registration(points, tf, face_index, weights, distance, filled, past, similarity, report)


# ---------------------------------------------------------------- the template, and the files of this stage

# The default template says so in its report, and which face model's identity modes come with it.
TEMPLATE_MODEL = "ict-facekit"


def template(target_nodes: int = default("repair.target_nodes"), source=None):
    """The template, remeshed to `target_nodes` as the repair stage remeshes a measured face (its openings closed
    and flagged; facemodes.surface.repair.Repaired): by default the face model's generic neutral (ICT-FaceKit's
    face area, vendored; face frame, mm), else the mesh file `source` (a lab's own template: an open triangle
    surface of a face in mm, refused in one line when it is not)."""
    from .repair import repair

    if source is None:
        from ..capture import ict_face

        kit = ict_face.kit()
        return repair(kit.neutral, kit.faces, target_nodes=target_nodes, crop_radius_mm=None, name="the face model")
    try:
        vertices, faces = meshlib.read_surface(source)
    except meshlib.MeshError as exc:
        raise RegistrationError(str(exc)) from exc
    check_surface(vertices, faces, f"{source} (template)")
    _frame(vertices, faces, f"{source} (template)")
    return repair(vertices, faces, target_nodes=target_nodes, crop_radius_mm=None, name=str(source))


def template_shape_modes(vertices, n_modes: int) -> np.ndarray:
    """The face model's first `n_modes` identity modes (k, n, 3) mm at the default template's nodes (each node
    takes the mode at its closest point on the model's neutral)."""
    from ..capture import ict_face

    kit = ict_face.kit()
    face_index, weights, _ = meshlib.closest_points(kit.neutral, kit.faces, vertices)
    corners = kit.faces[face_index]
    return np.einsum("nj,knjc->knc", weights, kit.identity[:n_modes][:, corners])


def template_file(out, target_nodes: int = default("repair.target_nodes"), source=None):
    """`facemodes template`: the template (:func:`template`) as an FE surface set (PLY with its filled-hole flags,
    report, VTU; facemodes.io.fe_surface). Only the default template's report names the face model whose shape
    modes the registration fits."""
    from dataclasses import asdict

    from ..io.fe_surface import write_fe_surface

    t = template(target_nodes, source)
    named = ({"template": "the face model's generic neutral (ICT-FaceKit face area)", "shape_model": TEMPLATE_MODEL}
             if source is None else {"template": str(source)})
    write_fe_surface(out, t.vertices, t.faces, t.in_filled_hole, {**named, **asdict(t.report)})
    return t


def _read_surface_and_flags(path, what: str):
    from ..io.fe_surface import read_filled_flags_if_any, read_repair_report, report_path

    try:
        vertices, faces = meshlib.read_surface(path)
    except meshlib.MeshError as exc:
        raise RegistrationError(str(exc)) from exc
    filled = read_filled_flags_if_any(path)
    report = read_repair_report(path) if report_path(path).is_file() else {}
    check_surface(vertices, faces, f"{path} ({what})")
    return vertices, faces, filled, report


def register_file(template_path, actor_path, out, shape_modes: int = default("registration.shape_modes"),
                  max_distance_mm: float = default("registration.max_distance_mm"), attrs=None, log=None):
    """`facemodes register`: the template registered onto an actor's FE surface, written as a correspondence file
    with the registered template's PLY beside it (facemodes.io.correspondence). The default template's face-model
    modes (its report names the model) are fitted first, `shape_modes` of them (0: none)."""
    from ..io.correspondence import Correspondence, write_correspondence
    from ..io.modes import mesh_sha256

    tv, tf, t_filled, t_report = _read_surface_and_flags(template_path, "template")
    av, af, a_filled, _ = _read_surface_and_flags(actor_path, "actor surface")
    modes = (template_shape_modes(tv, shape_modes)
             if shape_modes and t_report.get("shape_model") == TEMPLATE_MODEL else None)
    reg = register(tv, tf, av, af, t_filled, a_filled, max_distance_mm=max_distance_mm, shape_modes=modes,
                   names=(f"{template_path} (template)", f"{actor_path} (actor surface)"), log=log)
    write_correspondence(out, Correspondence(
        reg.vertices, reg.faces, reg.face_index, reg.weights, reg.distance_mm, reg.in_filled_hole, reg.past_border,
        reg.similarity.rotation, reg.similarity.translation, {
            "template": str(template_path), "actor_surface": str(actor_path),
            "template_sha256": mesh_sha256(tv, tf), "actor_sha256": mesh_sha256(av, af), "actor_nodes": len(av),
            "shape_modes": 0 if modes is None else len(modes),
            "median_distance_mm": reg.report["median_distance_mm"], **(attrs or {})}))
    return reg
