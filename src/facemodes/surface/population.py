"""Every actor on one face: an actor's takes carried onto the template's nodes through its correspondence, and the
population's face (the mean of the registered actors, in the template's frame) with all their takes on it. The
population's face and takes are then an FE surface and a displacements file like any actor's: the modes, coding
and report stages read them as the actor named `population` (docs/population.md).

A take on the template is the actor's displacement at each node's corresponding point (barycentric on the
actor's FE triangle), turned from the actor's frame into the template's by the registration's rigid alignment, so
that one direction means the same on every actor (up is up, forward is forward). A node is valid only where the
correspondence is a measured point of the face and the take was measured at all three corners around it.
Take names gain the actor in front: smile/take1 of actor2 is actor2/smile/take1."""

from __future__ import annotations

import numpy as np

from ..config import default
from ..io import mesh as meshlib

POPULATION = "population"  # the population's folder in results/, and its name where an actor's would be


class PopulationError(ValueError):
    """Takes, correspondences or a template that do not belong together."""


def carry(correspondence, actor_faces, displacement, valid) -> tuple[np.ndarray, np.ndarray]:
    """Takes (t, actor nodes, 3) mm with their validity (t, actor nodes), on the actor's FE surface of triangles
    `actor_faces`, carried onto the template's nodes: (t, template nodes, 3) mm in the template's frame, and
    (t, template nodes) bool."""
    c = correspondence
    displacement, valid = np.asarray(displacement, float), np.asarray(valid, bool)
    corners = np.asarray(actor_faces, np.int64)[np.asarray(c.face_index, np.int64)]  # (n, 3)
    d = np.where(valid[..., None], displacement, 0.0)
    on = np.einsum("nj,tnjc->tnc", c.weights, d[:, corners])
    ok = c.valid[None] & valid[:, corners].all(axis=2)
    on = on @ c.rotation  # row vectors: the rotation turns the template's frame into the actor's, this undoes it
    return np.where(ok[..., None], on, 0.0), ok


def carry_file(correspondence_path, actor_surface, displacements_path, out, actor: str, attrs=None) -> float:
    """`facemodes carry`: an actor's displacements file (on its FE surface) as a displacements file on the
    template's nodes, its takes named ACTOR/expression/take. Returns the valid share of the nodes."""
    from ..io.correspondence import read_correspondence
    from ..io.displacements import MESH_KEY, Displacements, read_displacements, write_displacements
    from ..io.modes import mesh_sha256

    c = read_correspondence(correspondence_path)
    vertices, faces = meshlib.read_surface(actor_surface)
    if c.attrs.get("actor_sha256") not in (None, mesh_sha256(vertices, faces)):
        raise PopulationError(f"{correspondence_path}: registered onto another surface than {actor_surface}")
    if len(c.face_index) and c.face_index.max() >= len(faces):
        raise PopulationError(f"{correspondence_path}: its triangles run past the {len(faces)} of {actor_surface}")
    d = read_displacements(displacements_path, len(vertices), mesh_sha256(vertices, faces), str(actor_surface))
    if "/" in actor or not actor:
        raise PopulationError(f"actor name {actor!r}: a name of one folder, without '/'")
    on, ok = carry(c, faces, d.displacement, d.valid)
    names = [f"{actor}/{t}" for t in d.takes]
    write_displacements(out, Displacements(on, ok, names, {
        "correspondence": str(correspondence_path), "displacements": str(displacements_path), "actor": actor,
        MESH_KEY: str(c.attrs.get("template_sha256", "")), **(attrs or {})}))
    return float(ok.mean())


def population_face(correspondences) -> np.ndarray:
    """The population's face: the mean over actors of each registered template in the template's frame (n, 3) mm."""
    shapes = [c.in_template_frame() for c in correspondences]
    if len({s.shape for s in shapes}) > 1:
        raise PopulationError("the correspondences register templates of different sizes")
    return np.mean(shapes, axis=0)


def _template(template_path):
    """The template's vertices, triangles, filled-hole flags (none known: all False) and checksum."""
    from ..io.fe_surface import read_filled_flags_if_any
    from ..io.modes import mesh_sha256

    tv, tf = meshlib.read_surface(template_path)
    filled = read_filled_flags_if_any(template_path)
    return tv, tf, np.zeros(len(tv), bool) if filled is None else filled, mesh_sha256(tv, tf)


def population_face_file(template_path, correspondence_paths, out, attrs=None) -> np.ndarray:
    """`facemodes population-face`: the population's face (population_face) from every actor's correspondence
    file, as an FE surface set (PLY with the template's filled-hole flags, report, VTU). Its own rule, apart from
    the takes: a take added to an actor changes no face, and no modal basis."""
    from ..io.correspondence import read_correspondence
    from ..io.fe_surface import write_fe_surface

    tv, tf, filled, sha = _template(template_path)
    cs = [read_correspondence(p) for p in correspondence_paths]
    for c, p in zip(cs, correspondence_paths):
        if c.attrs.get("template_sha256") != sha or not np.array_equal(c.faces, tf):
            raise PopulationError(f"{p}: registers another template than {template_path}")
    face = population_face(cs)
    write_fe_surface(out, face, tf, filled, {"template": str(template_path), "nodes": len(face), **(attrs or {}),
                                             "correspondences": [str(p) for p in correspondence_paths]})
    return face


def population_takes_file(template_path, face_path, carried_paths, out, attrs=None):
    """`facemodes population-takes`: every actor's carried takes (facemodes carry, on the template) as one
    displacements file on the population's face. Returns the Displacements written."""
    from ..io.displacements import MESH_KEY, gather_displacements, read_displacements, write_displacements
    from ..io.modes import mesh_sha256

    tv, tf, _, sha = _template(template_path)
    face, faces = meshlib.read_surface(face_path)
    if not np.array_equal(faces, tf):
        raise PopulationError(f"{face_path}: not a population face of {template_path} (other triangles)")
    parts = [read_displacements(p, len(tv), sha, str(template_path)) for p in carried_paths]
    gathered = gather_displacements(parts, names=carried_paths)
    gathered.attrs.update({MESH_KEY: mesh_sha256(face, faces), "template": str(template_path), **(attrs or {})})
    write_displacements(out, gathered)
    return gathered


def onto_actor(correspondence, template_field, actor_vertices,
               max_distance_mm: float = default("registration.max_distance_mm")):
    """A field on the template's nodes ((..., template nodes, 3) mm, template frame; e.g. an expression
    synthesised from population coordinates) on an actor's FE nodes (actor frame): each node takes the field at
    its closest point on the actor's registered template, turned into the actor's frame. Returns (field (...,
    actor nodes, 3) mm, valid (actor nodes,): the node lies within `max_distance_mm` of the registered template
    and its closest point is not past the measured border)."""
    c = correspondence
    face_index, weights, distance = meshlib.closest_points(c.vertices, c.faces, actor_vertices)
    corners = c.faces[face_index]
    field = np.einsum("nj,...njc->...nc", weights, np.asarray(template_field, float)[..., corners, :])
    valid = (distance <= max_distance_mm) & (~c.past_border[corners]).all(axis=1)
    return field @ c.rotation.T, valid
