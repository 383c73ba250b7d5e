"""Expression transfer: one actor's expression played on another actor's face, through the population's template.

The expression is a take of the population (ACTOR/EXPRESSION/TAKE), or an actor's expression mean (ACTOR/EXPRESSION:
the mean of its takes' coordinates). It is rebuilt from its coordinates in the population's basis on the
template's nodes: smooth, and whole where the source actor was not measured. It is then carried onto the target
actor's FE nodes through the target's correspondence (facemodes.surface.population.onto_actor), and turned into
the target's frame. This is displacement transfer, after deformation transfer (Sumner and Popovic 2004), with the
template's correspondence in place of hand-placed markers. It is written as the avatar files are
(docs/avatar-files.md): the target's face with the expression as an avatar PLY and VTU, and a glTF with the
expression as its one morph target and the viewer page playing it, as one set."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..coding import projection as coding
from ..io.atomic import replacing_all
from ..io.avatar import write_avatar_ply, write_avatar_vtu
from ..io.glb import write_glb


def expression_rows(takes, name: str, source=None) -> list[int]:
    """The row of take `name` (ACTOR/EXPRESSION/TAKE), or the rows of ACTOR/EXPRESSION's takes."""
    takes = list(takes)
    if name in takes:
        return [takes.index(name)]
    rows = [i for i, t in enumerate(takes) if t.startswith(name + "/") and t.count("/") == 2]
    if not rows or name.count("/") != 1:
        raise ValueError(f"{source or 'the coordinates'}: no take {name!r} (give ACTOR/EXPRESSION/TAKE, or "
                         f"ACTOR/EXPRESSION for the mean of its takes; the first takes are "
                         f"{', '.join(takes[:3])})")
    return rows


def expression_coordinates(coordinates, takes, name: str, source=None) -> np.ndarray:
    """The coordinates of take `name` (ACTOR/EXPRESSION/TAKE), or the mean of ACTOR/EXPRESSION's takes."""
    return np.asarray(coordinates)[expression_rows(takes, name, source)].mean(axis=0)


def population_prior(shapes, M, frequency_hz, takes, displacement, valid, actor: str, source=None):
    """The prior on an actor's coordinates in the population's basis (shapes (k, n, 3), M, its frequencies) from
    the other actors' takes (the population's take names, displacement (takes, n, 3) mm and valid): those takes
    coded with the shell's strain energy filling their own gaps, and their coordinates' mean and covariance
    (coding.projection.coordinate_prior)."""
    from ..io.displacements import take_actor

    others = [i for i, t in enumerate(takes) if take_actor(t) != actor]
    if len(others) < 2:
        raise ValueError(f"{source or 'the takes'}: the prior needs other actors' takes than {actor}'s, and there "
                         f"are {len(others)}")
    learned = coding.project(shapes, M, np.asarray(displacement)[others], np.asarray(valid)[others],
                             energy=coding.PRIOR_ENERGY, frequency_hz=frequency_hz)
    return coding.coordinate_prior(learned.coordinates)


def recoded_with_prior(shapes, M, frequency_hz, takes, displacement, valid, name: str, source=None) -> np.ndarray:
    """The coordinates of expression `name` (as expression_coordinates), its takes coded with the prior of the
    other actors' takes (population_prior; the arguments are its)."""
    from ..io.displacements import take_actor

    takes = list(takes)
    rows = expression_rows(takes, name, source)
    prior = population_prior(shapes, M, frequency_hz, takes, displacement, valid, take_actor(takes[rows[0]]),
                             source)
    fit = coding.project(shapes, M, np.asarray(displacement)[rows], np.asarray(valid)[rows], prior=prior)
    return fit.coordinates.mean(axis=0)


def transfer_files(modes_path, coordinates_path, name: str, correspondence_path, surface_path, out_folder,
                   rig_path=None, left_path=None, right_path=None, takes_path=None, log=None):
    """`facemodes transfer-expression`: expression `name` of the population (a take, or an actor's expression
    mean) on the target actor's face (its FE surface `surface_path`, its correspondence `correspondence_path`),
    written in `out_folder` as NAME.ply, NAME.vtu (the avatar PLY and VTU: the target's face with the expression
    as displacement), transfer.glb (the expression as a morph target; textured by the target's neutral left image
    when `rig_path`, `left_path` and `right_path` are given) and transfer.html (the viewer page), as one set.
    With `takes_path` (the population's takes on its face, facemodes population-takes), the expression's takes are
    coded again with the other actors' coordinates as a prior (recoded_with_prior).
    Returns (the displacement on the target's nodes (n, 3) mm, the share of its nodes the template covers)."""
    from ..io.coordinates import read_coordinates
    from ..io.correspondence import read_correspondence
    from ..io.mesh import read_surface
    from ..io.modes import mesh_sha256, read_modes
    from ..surface.population import onto_actor
    from . import gltf, viewer
    from .avatar import texture_coordinates

    say = log or (lambda message: None)
    basis = read_modes(modes_path)
    projected, takes = read_coordinates(coordinates_path)
    if projected.coordinates.shape[1] > basis.n_modes:
        raise ValueError(f"{coordinates_path}: {projected.coordinates.shape[1]} coordinates, but {modes_path} has "
                         f"{basis.n_modes} modes: not the population's basis they were projected in")
    if takes_path is None:
        x = expression_coordinates(projected.coordinates, takes, name, coordinates_path)
    else:
        from ..io.displacements import read_displacements

        fields = read_displacements(takes_path, len(basis.vertices), mesh_sha256(basis.vertices, basis.faces),
                                    str(modes_path))
        missing = sorted(set(takes) - set(fields.takes))
        if missing:
            raise ValueError(f"{takes_path}: has no take {missing[0]!r} of {coordinates_path} (not the takes they "
                             f"were projected from)")
        order = [list(fields.takes).index(t) for t in takes]
        k = projected.coordinates.shape[1]
        x = recoded_with_prior(basis.shapes[:k], basis.mass_translational, basis.frequency_hz[:k], takes,
                               fields.displacement[order], fields.valid[order], name, takes_path)
    field = coding.synthesize(basis.shapes[:len(x)], x[None])[0]
    c = read_correspondence(correspondence_path)
    if len(c.vertices) != len(basis.vertices):
        raise ValueError(f"{correspondence_path}: registers a template of {len(c.vertices)} nodes, the population's "
                         f"basis {modes_path} has {len(basis.vertices)}")
    vertices, faces = read_surface(surface_path)
    if c.attrs.get("actor_sha256") not in (None, mesh_sha256(vertices, faces)):
        raise ValueError(f"{correspondence_path}: registered onto another surface than {surface_path}")
    moved, covered = onto_actor(c, field, vertices)
    stem = name.replace("/", "_")
    say(f"{name} onto {surface_path}: largest displacement {np.linalg.norm(moved, axis=1).max():.2f} mm, "
        f"{100 * covered.mean():.0f} % of the nodes under the measured template")
    if rig_path is not None:
        from ..io.rig import read_rig
        from ..measure.reconstruct import read_image_pair

        rig = read_rig(rig_path)
        image, _ = read_image_pair(left_path, right_path, rig, rig_path)
        uv = texture_coordinates(vertices, rig.left.K, rig.left.dist, tuple(rig.image_size))
    else:  # untextured: a plain grey skin
        image, uv = np.full((4, 4), 180, np.uint8), np.full((len(vertices), 2), 0.5)
    model = gltf.glb_bytes(vertices, faces, uv, image, moved[None], [stem], {stem: np.array([1.0])})
    folder = Path(out_folder)
    paths = [folder / f"{stem}.ply", folder / f"{stem}.vtu", folder / "transfer.glb", folder / "transfer.html"]
    with replacing_all(*paths) as (ply, vtu, glb, page):
        write_avatar_ply(ply, vertices, faces, moved)
        write_avatar_vtu(vtu, vertices, faces, moved)
        write_glb(glb, model)
        viewer.write_viewer(page, model, f"{name} on {Path(surface_path).parent.name or 'the target'}")
    return moved, float(covered.mean())
