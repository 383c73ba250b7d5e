"""Repair and remesh a measured neutral face into the FE surface (pymeshlab), and carry takes' displacements onto it.

The measured neutral (facemodes.measure.reconstruct) is a grid mesh with holes (eyes, brows, nostrils, shadowed or
untextured skin), a ragged border and tens of thousands of points. The modal basis needs one clean manifold
surface of a few thousand well-shaped triangles with a smooth border. Every step is a pymeshlab filter:

1. remove duplicated vertices and faces, null faces, small components; repair non-manifold edges and vertices;
2. optionally crop to a sphere around the face's centroid (`crop_radius_mm`);
3. close every hole shorter than `max_hole_fraction` of the longest border loop (by default every one: the
   outer border stays open), then fair each fill (biharmonic: :func:`fair`), so that it continues the skin's slope and curvature;
4. smooth the border loop (Laplacian along the border);
5. isotropic explicit remeshing to an edge length that gives the target node count (the length corrected from
   the count reached, each attempt a fresh remesh of the step-4 surface, until the count is within 2 %), then
   the slivers it leaves along the border removed (:func:`_remesh`), and the tiny holes it leaves where a slit
   was closed (:func:`close_small_holes`);
6. a final check: one component, manifold, one border loop, minimum angle.

Which FE nodes lie in filled holes: a node whose closest point on the step-4 surface lies on a fill face. Units
are the measured mesh's (mm, left camera frame).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from ..config import default
from ..io import mesh as meshlib
from ..io.fe_surface import read_filled_flags, write_fe_surface


class RepairError(ValueError):
    """A measured surface that cannot be repaired; the message names the file and the problem."""


@dataclass
class RepairReport:
    input_vertices: int
    input_faces: int
    components_removed: int
    holes_filled: list = field(default_factory=list)  # area of each filled hole, mm^2
    holes_left: int = 0
    border_loops: int = 0
    nodes: int = 0
    target_nodes: int = 0
    edge_length_mm: float = 0.0
    min_angle_deg: float = 0.0
    max_aspect_ratio: float = 0.0
    filled_nodes: int = 0

    def to_json(self) -> str:
        return json.dumps(self.__dict__, indent=2)


@dataclass
class Repaired:
    vertices: np.ndarray  # (n, 3) mm
    faces: np.ndarray  # (m, 3)
    in_filled_hole: np.ndarray  # (n,) bool
    report: RepairReport


def _mesh_arrays(ms):
    m = ms.current_mesh()
    return m.vertex_matrix().astype(float), m.face_matrix().astype(np.int64)


def aspect_ratios(vertices, faces) -> np.ndarray:
    """Longest edge over the smallest height, normalised so that an equilateral triangle has 1."""
    p = vertices[faces]
    lengths = np.linalg.norm(p[:, [1, 2, 0]] - p, axis=2)
    area = meshlib.face_areas(vertices, faces)
    longest = lengths.max(axis=1)
    return longest**2 / (2 * area) * (np.sqrt(3) / 2)


def _keep_largest_piece(ms, name: str, comparable: float = 0.25) -> None:
    """Keep the connected piece with the most triangles (the face; a size filter relative to the whole mesh's
    box removes every piece of two far apart). Two pieces of comparable size are refused: which is the face?"""
    import pymeshlab
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    v, f = _mesh_arrays(ms)
    rows = np.repeat(np.arange(len(f)), 3)
    incidence = sp.csr_matrix((np.ones(len(rows)), (rows, f.ravel())), shape=(len(f), len(v)))
    n, labels = connected_components(incidence @ incidence.T, directed=False)
    if n < 2:
        return
    sizes = np.bincount(labels, minlength=n)
    order = np.argsort(sizes)[::-1]
    if sizes[order[1]] > comparable * sizes[order[0]]:
        raise RepairError(f"{name}: {n} separate pieces, the two largest of {sizes[order[0]]} and "
                          f"{sizes[order[1]]} triangles: which is the face? (cut it out, or set "
                          f"repair.crop_radius_mm)")
    keep = labels == order[0]
    used = np.unique(f[keep])
    index = np.full(len(v), -1)
    index[used] = np.arange(len(used))
    ms.clear()
    ms.add_mesh(pymeshlab.Mesh(v[used], index[f[keep]]))


def repair(vertices, faces, target_nodes: int = default("repair.target_nodes"),
           max_hole_fraction: float = default("repair.max_hole_fraction"), crop_radius_mm=default("repair.crop_radius_mm"),
           min_component_faces: int = 50, border_smoothing_steps: int = 10, remesh_iterations: int = 10,
           feature_deg: float = 179.0, min_angle_deg: float = 22.0, name: str = "mesh", log=None) -> Repaired:
    """The FE surface of a measured mesh (vertices (n, 3) mm, faces (m, 3)); `name` (its file) starts every error
    message. `feature_deg` 179 lets the remesher treat no measured crease as a feature (noise would make many);
    `min_angle_deg` is what the sliver removal aims at; mesh.check_surface refuses a triangle under 1 degree."""
    import pymeshlab

    say = log or (lambda message: None)
    vertices, faces = np.asarray(vertices, float), np.asarray(faces, np.int64)
    if len(vertices) == 0 or len(faces) == 0:
        raise RepairError(f"{name}: the mesh is empty ({len(vertices)} vertices, {len(faces)} triangles)")
    if not 100 <= target_nodes <= 200000:
        raise RepairError(f"{name}: target node count {target_nodes} is out of range (100 to 200000)")
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise RepairError(f"{name}: {bad.sum()} vertices have NaN or infinite coordinates (first: vertex "
                          f"{np.flatnonzero(bad)[0]})")
    if len(meshlib.border_vertices(faces)) == 0:
        raise RepairError(f"{name}: the mesh has no border; a face surface to be clamped must have one")
    report = RepairReport(len(vertices), len(faces), 0, target_nodes=target_nodes)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertices, faces))
    ms.meshing_remove_duplicate_vertices()
    ms.meshing_remove_duplicate_faces()
    ms.meshing_remove_null_faces()
    before = ms.get_topological_measures()["connected_components_number"]
    ms.meshing_remove_connected_component_by_face_number(mincomponentsize=min_component_faces)
    ms.meshing_repair_non_manifold_edges()
    ms.meshing_repair_non_manifold_vertices()
    ms.meshing_remove_unreferenced_vertices()
    topo = ms.get_topological_measures()
    report.components_removed = before - topo["connected_components_number"]
    if ms.current_mesh().face_number() == 0:
        raise RepairError(f"{name}: nothing is left once components under {min_component_faces} faces are removed")
    if topo["connected_components_number"] > 1:  # keep the largest piece: the face
        _keep_largest_piece(ms, name)
        report.components_removed += topo["connected_components_number"] - 1
    if crop_radius_mm is not None:
        v, _ = _mesh_arrays(ms)
        c = v.mean(axis=0)
        ms.compute_selection_by_condition_per_vertex(
            condselect=f"(x-{c[0]:.6f})^2+(y-{c[1]:.6f})^2+(z-{c[2]:.6f})^2 > {float(crop_radius_mm) ** 2:.6f}")
        ms.meshing_remove_selected_vertices()
        if ms.current_mesh().face_number() == 0:
            raise RepairError(f"{name}: nothing is left within repair.crop_radius_mm = {crop_radius_mm} mm of its "
                              f"centroid")
        _keep_largest_piece(ms, name)
    v, f = _mesh_arrays(ms)
    loops = meshlib.border_loops(f)
    if not loops:
        raise RepairError(f"{name}: no border left after cleaning")
    longest = max(len(loop) for loop in loops)
    # Fill the holes (the outer border is the longest loop, and it stays open); fair each fill.
    ms.meshing_close_holes(maxholesize=max(3, min(longest - 1, int(max_hole_fraction * longest))), refinehole=True,
                           refineholeedgelen=pymeshlab.PureValue(_mean_edge(v, f)), newfaceselected=True,
                           selfintersection=False)
    v_filled, f_filled = _mesh_arrays(ms)
    fill_faces = ms.current_mesh().face_selection_array().astype(bool)
    ms.compute_selection_transfer_face_to_vertex(inclusive=False)  # inner fill vertices, not the rim
    inner = ms.current_mesh().vertex_selection_array().astype(bool)
    ms.set_selection_none()
    v_filled = fair(v_filled, f_filled, inner)
    ms.add_mesh(pymeshlab.Mesh(v_filled, f_filled))
    report.holes_filled = _fill_areas(v_filled, f_filled, fill_faces)
    # Smooth the border loop (positions along the border only).
    ms.compute_selection_from_mesh_border()
    ms.apply_coord_laplacian_smoothing(stepsmoothnum=border_smoothing_steps, boundary=True, cotangentweight=False,
                                       selected=True)
    ms.set_selection_none()
    smooth_v, smooth_f = _mesh_arrays(ms)
    area = meshlib.face_areas(smooth_v, smooth_f).sum()
    # Isotropic remeshing: equilateral triangles of edge L tile the area with about 2A / (sqrt(3) L^2) triangles,
    # i.e. half as many nodes; correct L from the count reached.
    length = np.sqrt(2 * area / (np.sqrt(3) * target_nodes))
    source = ms.current_mesh_id()
    best = None  # (miss, mesh id, edge length): the count can oscillate about the target, so the closest is kept
    for _ in range(5):
        ms.set_current_mesh(source)
        ms.generate_copy_of_current_mesh()
        _remesh(ms, length, remesh_iterations, feature_deg, min_angle_deg)
        n = ms.current_mesh().vertex_number()
        say(f"remesh with edge {length:.3f} mm: {n} nodes (target {target_nodes})")
        miss = abs(n / target_nodes - 1)
        if best is None or miss < best[0]:
            best = (miss, ms.current_mesh_id(), length)
        if miss < 0.02:
            break
        length *= np.sqrt(n / target_nodes)
    _, kept, used = best
    ms.set_current_mesh(kept)
    out_v, out_f = _mesh_arrays(ms)
    out_f = close_small_holes(out_v, out_f)
    # Which nodes lie in filled holes: their closest point on the filled surface is on a fill face.
    face_index, _, _ = meshlib.closest_points(smooth_v, smooth_f, out_v)
    in_fill = fill_faces[face_index]
    angles = meshlib.min_angles_deg(out_v, out_f)
    loops = meshlib.border_loops(out_f)
    report.nodes, report.edge_length_mm = len(out_v), float(used)
    report.min_angle_deg, report.max_aspect_ratio = float(angles.min()), float(aspect_ratios(out_v, out_f).max())
    report.border_loops, report.holes_left = len(loops), max(0, len(loops) - 1)
    report.filled_nodes = int(in_fill.sum())
    say(f"{len(report.holes_filled)} holes filled ({sum(report.holes_filled):.0f} mm^2), {report.nodes} nodes, "
        f"min angle {report.min_angle_deg:.1f} deg, {len(loops)} border loop(s)")
    try:
        meshlib.check_surface(out_v, out_f, name=f"{name} (repaired)", need_border=True)
    except meshlib.MeshError as exc:
        raise RepairError(str(exc)) from exc
    return Repaired(out_v, out_f, in_fill, report)


def close_small_holes(vertices, faces, max_edges: int = 30):
    """The remeshing leaves a few tiny holes (1-10 border edges) where a slit was (a mouth's); an FE model would
    hold those as border. Closed here without new nodes, so the face has one border: each hole's loop
    of border half-edges cut by ears, the best-shaped ear first, never along an edge the mesh has already (which
    would be non-manifold) nor across three points in a row (a 0 degree triangle, a 0 Hz mechanism of the shell;
    pymeshlab's hole closing made both beside the mouth). A pinched hole that cannot be closed so stays a border."""
    faces = np.asarray(faces, np.int64)
    loops = [list(loop) for loop in meshlib.border_loops(faces)]  # longest first: the outline
    if len(loops) <= 1:
        return faces
    edges = {tuple(sorted(e)) for e in faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).tolist()}
    new = []
    for loop in loops[1:]:
        if len(loop) > max_edges:
            continue
        cut = _ears(vertices, list(loop), edges)
        if cut is None:
            continue  # pinched: every way to close it joins two nodes joined already; it stays a border
        new += cut
    closed = np.concatenate([faces, np.array(new, np.int64).reshape(-1, 3)])
    # A hole of three points in a row (a T-junction the remeshing left) can only be closed by a 0-area triangle:
    # flipped away with its neighbour across the long edge, as the repair stage flips its slivers.
    return _flip_bad_triangles(vertices, closed, 1.0)


def _ears(vertices, loop, edges):
    """The triangles closing one hole's loop, best-shaped ear first, none along an edge in `edges` (which gains
    the new ones); None when the loop cannot be closed so."""
    added, new = set(), []
    while len(loop) > 3:
        best, best_angle = None, -1.0
        for i in range(len(loop)):
            a, b, c = loop[i - 1], loop[i], loop[(i + 1) % len(loop)]
            if tuple(sorted((a, c))) in edges:
                continue
            angle = meshlib.min_angles_deg(vertices, np.array([[c, b, a]]))[0]
            if angle > best_angle:
                best, best_angle = i, angle
        if best is None:
            edges -= added
            return None
        a, b, c = loop[best - 1], loop[best], loop[(best + 1) % len(loop)]
        new.append([c, b, a])
        added.add(tuple(sorted((a, c))))
        edges.add(tuple(sorted((a, c))))
        del loop[best]
    return new + [loop[::-1]]


def _remesh(ms, length, iterations, feature_deg, min_angle_deg):
    """Isotropic explicit remeshing to edge `length` (mm), then the short border edges it leaves (slivers along
    the border) merged, ears cut off and the result relaxed, until the smallest angle reaches `min_angle_deg` (5
    rounds at most)."""
    import pymeshlab

    def remesh(n):
        ms.meshing_isotropic_explicit_remeshing(iterations=n, targetlen=pymeshlab.PureValue(length),
                                                featuredeg=feature_deg, checksurfdist=True,
                                                maxsurfdist=pymeshlab.PureValue(0.02 * length))

    def cut_and_flip():
        """Ears (triangles with two border edges: slivers no remeshing removes) cut off, bad edges flipped;
        the smallest angle left."""
        v, f = _mesh_arrays(ms)
        edges, counts = meshlib.edges_of(f)
        border = {tuple(e) for e in edges[counts == 1]}
        sides = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 3, 2), axis=2)
        n_border = np.array([[tuple(e) in border for e in tri] for tri in sides]).sum(axis=1)
        if (n_border >= 2).any():
            ms.add_mesh(pymeshlab.Mesh(v, f[n_border < 2]))
            ms.meshing_remove_unreferenced_vertices()
            v, f = _mesh_arrays(ms)
        f = _flip_bad_triangles(v, f, min_angle_deg)
        ms.add_mesh(pymeshlab.Mesh(v, f))
        return meshlib.min_angles_deg(v, f).min()

    remesh(iterations)
    for _ in range(5):
        v, f = _mesh_arrays(ms)
        if meshlib.min_angles_deg(v, f).min() >= min_angle_deg or cut_and_flip() >= min_angle_deg:
            return
        ms.meshing_merge_close_vertices(threshold=pymeshlab.PureValue(0.6 * length))
        ms.meshing_remove_null_faces()
        ms.meshing_remove_duplicate_faces()
        ms.meshing_repair_non_manifold_edges()
        ms.meshing_repair_non_manifold_vertices()
        ms.meshing_remove_unreferenced_vertices()
        remesh(iterations)
    cut_and_flip()  # the last remeshing may have left a sliver of its own


def _flip_bad_triangles(vertices, faces, min_angle_deg):
    """Flip the longest edge of every triangle under `min_angle_deg` when that raises the smaller of the two
    triangles' minimum angles (an obtuse sliver the remesher left, typically at a vertex of bad valence)."""
    faces = faces.copy()
    angles = meshlib.min_angles_deg(vertices, faces)
    for t in np.flatnonzero(angles < min_angle_deg):
        tri = faces[t]
        p = vertices[tri]
        k = int(np.argmax(np.linalg.norm(p[[1, 2, 0]] - p, axis=1)))  # edge tri[k] - tri[k+1]
        a, b, c = tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]
        other = np.flatnonzero((faces == a).any(1) & (faces == b).any(1))
        other = other[other != t]
        if len(other) != 1:
            continue  # a border edge: nothing to flip
        o = other[0]
        d = faces[o][(faces[o] != a) & (faces[o] != b)][0]
        if ((faces == c).any(1) & (faces == d).any(1)).any():
            continue  # c and d are joined already: the flip would make that edge non-manifold
        new = np.array([[a, d, c], [d, b, c]])  # keeps the orientation of (a, b, c)
        before = min(angles[t], angles[o])
        after = meshlib.min_angles_deg(vertices, new).min()
        # The pair's normal (a 0-area sliver has none of its own: its neighbour's then).
        q = vertices[faces[o]]
        normal = np.cross(p[1] - p[0], p[2] - p[0]) + np.cross(q[1] - q[0], q[2] - q[0])
        turned = np.cross(vertices[new[:, 1]] - vertices[new[:, 0]], vertices[new[:, 2]] - vertices[new[:, 0]]) @ normal
        if after > before and (turned > 0).all():
            faces[t], faces[o] = new
            angles[[t, o]] = meshlib.min_angles_deg(vertices, new)
    return faces


def fair(vertices, faces, free) -> np.ndarray:
    """Biharmonic fairing: the `free` vertices (a hole's fill) placed where the squared umbrella Laplacian
    vanishes, every other vertex fixed. The fill then continues the slope and curvature of the skin around it (a
    thin plate), where Laplacian smoothing would pull it flat like a membrane. pymeshlab has no such filter."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    free = np.asarray(free, bool)
    if not free.any():
        return vertices
    n = len(vertices)
    edges, _ = meshlib.edges_of(faces)
    A = sp.coo_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]])),
                      shape=(n, n)).tocsr()
    degree = np.asarray(A.sum(axis=1)).ravel()
    L = sp.diags(degree) - A
    L2 = (L @ L).tocsr()
    I, B = np.flatnonzero(free), np.flatnonzero(~free)
    out = vertices.copy()
    out[I] = np.column_stack([spsolve(L2[I][:, I].tocsc(), -L2[I][:, B] @ vertices[B, k]) for k in range(3)])
    return out


def _mean_edge(v, f) -> float:
    edges, _ = meshlib.edges_of(f)
    return float(np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1).mean())


def _fill_areas(v, f, fill_faces) -> list:
    """Area of each filled hole: connected groups of fill faces."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    idx = np.flatnonzero(fill_faces)
    if len(idx) == 0:
        return []
    sub = f[idx]
    # Faces sharing a vertex belong to the same fill.
    rows = np.repeat(np.arange(len(sub)), 3)
    incidence = sp.csr_matrix((np.ones(len(rows)), (rows, sub.ravel())), shape=(len(sub), len(v)))
    n, labels = connected_components(incidence @ incidence.T, directed=False)
    areas = np.bincount(labels, weights=meshlib.face_areas(v, sub), minlength=n)
    return sorted((float(a) for a in areas), reverse=True)


def transfer(measured_vertices, measured_faces, displacement, valid, fe_vertices, in_filled_hole,
             max_distance_mm: float = default("repair.max_distance_mm")):
    """A take's displacement carried from the measured neutral mesh to the FE nodes: each node takes the
    barycentric interpolation at its closest point on the measured mesh. A node is valid for the take only when it
    is not in a filled hole, lies within `max_distance_mm` of the measured surface, and all three measured
    vertices around its closest point were tracked. Returns (displacement (n, 3) mm, valid (n,) bool); a
    sequence's frames at once with displacement (frames, m, 3) and valid (frames, m): (frames, n, 3), (frames, n)."""
    return carry(transfer_weights(measured_vertices, measured_faces, fe_vertices, in_filled_hole, max_distance_mm),
                 displacement, valid)


@dataclass
class TransferWeights:
    """Where each FE node reads a take of the measured mesh: the three measured vertices about its closest point,
    their barycentric weights, and whether the node may be measured at all (not in a filled hole, near the
    measured surface). Computed once for every take (or frame) of one neutral."""

    corners: np.ndarray  # (n, 3) measured vertex indices
    weights: np.ndarray  # (n, 3)
    measurable: np.ndarray  # (n,) bool


def transfer_weights(measured_vertices, measured_faces, fe_vertices, in_filled_hole,
                     max_distance_mm: float = default("repair.max_distance_mm")) -> TransferWeights:
    """The FE nodes' closest points on the measured neutral mesh, as transfer() reads takes through them."""
    face_index, weights, distance = meshlib.closest_points(measured_vertices, measured_faces, fe_vertices)
    return TransferWeights(measured_faces[face_index], weights,
                           ~np.asarray(in_filled_hole, bool) & (distance <= max_distance_mm))


def carry(through: TransferWeights, displacement, valid):
    """A take's (or frames') displacement on the measured vertices carried through `through` (transfer())."""
    corners = through.corners
    valid = np.asarray(valid, bool)
    d = np.where(valid[..., None], displacement, 0.0)
    out = np.einsum("ij,...ijk->...ik", through.weights, d[..., corners, :])
    ok = through.measurable & valid[..., corners].all(axis=-1)
    out[~ok] = 0.0
    return out, ok


def repair_file(neutral_path, out, target_nodes: int = default("repair.target_nodes"),
                max_hole_fraction: float = default("repair.max_hole_fraction"),
                crop_radius_mm=default("repair.crop_radius_mm"), log=None) -> Repaired:
    """`facemodes repair`: the measured neutral mesh to the FE surface (PLY, with its report and its VTU copy beside
    it, one set: facemodes.io.fe_surface)."""
    try:
        vertices, faces = meshlib.read_triangles(neutral_path)
        if len(vertices) and np.isfinite(vertices).all():
            meshlib.check_face_size(vertices, str(neutral_path))
    except meshlib.MeshError as exc:
        raise RepairError(str(exc)) from exc
    repaired = repair(vertices, faces, target_nodes=target_nodes, max_hole_fraction=max_hole_fraction,
                      crop_radius_mm=crop_radius_mm, name=str(neutral_path), log=log)
    write_fe_surface(out, repaired.vertices, repaired.faces, repaired.in_filled_hole, asdict(repaired.report))
    return repaired


def transfer_file(fe_surface, neutral_mesh, take_file, out, take_name: str,
                  max_distance_mm: float = default("repair.max_distance_mm"),
                  attrs: dict | None = None) -> float:
    """`facemodes transfer`: one take file (per measured vertex) to a displacements file of one take on the FE
    surface's nodes. A sequence take file gives one take per frame, named TAKE_NAME#000001, ..., with the frames'
    times (attribute `frame_time_s`, JSON, s). Returns the valid fraction (over every frame)."""
    import json

    import h5py

    from ..io.displacements import FRAME_MARK, MESH_KEY, Displacements, write_displacements
    from ..io.header import is_format
    from ..io.modes import mesh_sha256
    from ..io.take import SEQUENCE_FORMAT, SEQUENCE_VERSION, read_sequence_track, read_track

    fe_vertices, fe_faces = meshlib.read_surface(fe_surface)
    filled = read_filled_flags(fe_surface)
    measured_vertices, measured_faces = meshlib.read_triangles(neutral_mesh)
    try:
        with h5py.File(take_file, "r") as f:
            sequence = is_format(f.attrs, SEQUENCE_FORMAT, SEQUENCE_VERSION)
    except OSError:
        sequence = False  # read_track names what is wrong with it
    take = read_sequence_track(take_file) if sequence else read_track(take_file)
    if take.displacement.shape[-2] != len(measured_vertices):
        raise RepairError(f"{take_file}: {take.displacement.shape[-2]} vertices, but the neutral {neutral_mesh} has "
                          f"{len(measured_vertices)}: the take was tracked from another neutral")
    d, ok = transfer(measured_vertices, measured_faces, take.displacement, take.valid, fe_vertices, filled,
                     max_distance_mm)
    named = {"take_file": str(take_file), "fe_surface": str(fe_surface), MESH_KEY: mesh_sha256(fe_vertices, fe_faces)}
    if sequence:
        names = [f"{take_name}{FRAME_MARK}{i + 1:06d}" for i in range(len(d))]
        named["frame_time_s"] = json.dumps([float(t) for t in take.time_s])
    else:
        names = [take_name]
    write_displacements(out, Displacements(d, ok, names, {**named, **(attrs or {})}))
    return float(ok.mean())
