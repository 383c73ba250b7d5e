"""Repair and remesh a measured neutral face into the FE surface (pymeshlab), and carry takes' displacements onto it.

The measured neutral (facemodes.reconstruct) is a grid mesh with holes (eyes, brows, nostrils, shadowed or
untextured skin), a ragged border and tens of thousands of points. The modal basis needs one clean manifold
surface of a few thousand well-shaped triangles with a smooth border. Every step is a pymeshlab filter:

1. remove duplicated vertices and faces, null faces, small components; repair non-manifold edges and vertices;
2. optionally crop to a sphere around the face's centroid (`crop_radius_mm`);
3. close every hole shorter than `max_hole_fraction` of the longest border loop (the outer border stays open),
   then fair each fill: the fill's inner vertices relaxed by Laplacian smoothing with the rim fixed, which gives
   a smooth membrane-like patch that meets the skin around it;
4. smooth the border loop (Laplacian along the border);
5. isotropic explicit remeshing to an edge length that gives the target node count (two corrections of the
   length, each a fresh remesh of the step-4 surface, so the count lands within a few per cent);
6. a final check: one component, manifold, one border loop, minimum angle.

Which FE nodes lie in filled holes: a node whose closest point on the step-4 surface lies on a fill face. Units
are the measured mesh's (mm, left camera frame).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from . import mesh as meshlib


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


def repair(vertices, faces, target_nodes: int = 3000, max_hole_fraction: float = 0.5, crop_radius_mm=None,
           min_component_faces: int = 50, fill_smoothing_steps: int = 60, border_smoothing_steps: int = 10,
           remesh_iterations: int = 10, feature_deg: float = 179.0, min_angle_deg: float = 20.0, name: str = "mesh", log=None) -> Repaired:
    import pymeshlab

    say = log or (lambda message: None)
    vertices, faces = np.asarray(vertices, float), np.asarray(faces, np.int64)
    if len(vertices) == 0 or len(faces) == 0:
        raise RepairError(f"{name}: the mesh is empty ({len(vertices)} vertices, {len(faces)} triangles)")
    if not 100 <= target_nodes <= 200000:
        raise RepairError(f"{name}: target node count {target_nodes} is out of range (100 to 200000)")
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
        ms.meshing_remove_connected_component_by_diameter(mincomponentdiag=pymeshlab.PercentageValue(50))
        report.components_removed += topo["connected_components_number"] - 1
    if crop_radius_mm is not None:
        v, _ = _mesh_arrays(ms)
        c = v.mean(axis=0)
        ms.compute_selection_by_condition_per_vertex(
            condselect=f"(x-{c[0]:.6f})^2+(y-{c[1]:.6f})^2+(z-{c[2]:.6f})^2 > {float(crop_radius_mm) ** 2:.6f}")
        ms.meshing_remove_selected_vertices()
        ms.meshing_remove_connected_component_by_diameter(mincomponentdiag=pymeshlab.PercentageValue(50))
    v, f = _mesh_arrays(ms)
    loops = meshlib.border_loops(f)
    if not loops:
        raise RepairError(f"{name}: no border left after cleaning")
    longest = max(len(loop) for loop in loops)
    # Fill the holes (the outer border is the longest loop, and it stays open); fair each fill.
    ms.meshing_close_holes(maxholesize=max(3, int(max_hole_fraction * longest)), refinehole=True,
                           refineholeedgelen=pymeshlab.PureValue(_mean_edge(v, f)), newfaceselected=True,
                           selfintersection=False)
    v_filled, f_filled = _mesh_arrays(ms)
    fill_faces = ms.current_mesh().face_selection_array().astype(bool)
    ms.compute_selection_transfer_face_to_vertex(inclusive=False)  # inner fill vertices, not the rim
    ms.apply_coord_laplacian_smoothing(stepsmoothnum=fill_smoothing_steps, boundary=False, cotangentweight=False,
                                       selected=True)
    ms.set_selection_none()
    v_filled, f_filled = _mesh_arrays(ms)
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
    for attempt in range(5):
        ms.set_current_mesh(source)
        ms.generate_copy_of_current_mesh()
        _remesh(ms, length, remesh_iterations, feature_deg, min_angle_deg)
        n = ms.current_mesh().vertex_number()
        say(f"remesh with edge {length:.3f} mm: {n} nodes (target {target_nodes})")
        if abs(n / target_nodes - 1) < 0.02:
            break
        length *= np.sqrt(n / target_nodes)
    out_v, out_f = _mesh_arrays(ms)
    # Which nodes lie in filled holes: their closest point on the filled surface is on a fill face.
    face_index, _, _ = meshlib.closest_points(smooth_v, smooth_f, out_v)
    in_fill = fill_faces[face_index]
    angles = meshlib.min_angles_deg(out_v, out_f)
    loops = meshlib.border_loops(out_f)
    report.nodes, report.edge_length_mm = len(out_v), float(length)
    report.min_angle_deg, report.max_aspect_ratio = float(angles.min()), float(aspect_ratios(out_v, out_f).max())
    report.border_loops, report.holes_left = len(loops), max(0, len(loops) - 1)
    report.filled_nodes = int(in_fill.sum())
    say(f"{len(report.holes_filled)} holes filled ({sum(report.holes_filled):.0f} mm^2), {report.nodes} nodes, "
        f"min angle {report.min_angle_deg:.1f} deg, {len(loops)} border loop(s)")
    meshlib.check_surface(out_v, out_f, name=f"{name} (repaired)", need_border=True)
    return Repaired(out_v, out_f, in_fill, report)


def _remesh(ms, length, iterations, feature_deg, min_angle_deg):
    """Isotropic explicit remeshing to edge `length` (mm), then the short border edges it leaves (slivers along
    the border) merged, ears cut off and the result relaxed, until the smallest angle reaches `min_angle_deg` (5
    rounds at most)."""
    import pymeshlab

    def remesh(n):
        ms.meshing_isotropic_explicit_remeshing(iterations=n, targetlen=pymeshlab.PureValue(length),
                                                featuredeg=feature_deg, checksurfdist=True,
                                                maxsurfdist=pymeshlab.PureValue(0.02 * length))

    remesh(iterations)
    for _ in range(5):
        v, f = _mesh_arrays(ms)
        if meshlib.min_angles_deg(v, f).min() >= min_angle_deg:
            break
        # An ear (a triangle with two border edges) is a sliver no remeshing removes: cut it off.
        edges, counts = meshlib.edges_of(f)
        border = {tuple(e) for e in edges[counts == 1]}
        sides = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 3, 2), axis=2)
        n_border = np.array([[tuple(e) in border for e in tri] for tri in sides]).sum(axis=1)
        if (n_border >= 2).any():
            ms.add_mesh(pymeshlab.Mesh(v, f[n_border < 2]))
            ms.meshing_remove_unreferenced_vertices()
        ms.meshing_merge_close_vertices(threshold=pymeshlab.PureValue(0.6 * length))
        ms.meshing_remove_null_faces()
        ms.meshing_remove_duplicate_faces()
        ms.meshing_repair_non_manifold_edges()
        ms.meshing_repair_non_manifold_vertices()
        ms.meshing_remove_unreferenced_vertices()
        remesh(iterations)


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
