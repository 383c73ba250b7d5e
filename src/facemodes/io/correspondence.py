"""The correspondence file (HDF5): a template face registered onto one actor's FE surface, node by node, with the
registered template beside it as a surface (CORRESPONDENCE.ply, mm, actor's frame), the two written as one set.
Layout: docs/population.md. Made by facemodes.surface.registration.register_file."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .atomic import replacing_all
from .format import Datasets, Description, Format, hdf5_attributes, open_hdf5
from .header import write_header

FORMAT = "facemodes-correspondence"
FORMAT_VERSION = 1


class CorrespondenceFileError(ValueError):
    """A correspondence file that is missing, malformed or belongs to another template or actor."""


@dataclass
class Correspondence:
    vertices: np.ndarray  # (n, 3) mm: the template registered onto the actor, in the actor's frame
    faces: np.ndarray  # (m, 3): the template's triangles
    face_index: np.ndarray  # (n,) the actor's FE triangle holding each node's corresponding point
    weights: np.ndarray  # (n, 3) barycentric weights of that point on the triangle
    distance_mm: np.ndarray  # (n,) from the registered node to the actor's surface
    in_filled_hole: np.ndarray  # (n,) bool: the node, or its point on the actor, lies in a filled hole
    past_border: np.ndarray  # (n,) bool: past the actor's measured border
    rotation: np.ndarray  # (3, 3) the template's frame turned into the actor's (the rigid alignment)
    translation: np.ndarray  # (3,) mm
    attrs: dict = field(default_factory=dict)  # template_sha256, actor_sha256, ...

    @property
    def valid(self) -> np.ndarray:
        """The nodes whose corresponding point is a measured point of the actor's face."""
        return ~(self.in_filled_hole | self.past_border)

    def in_template_frame(self) -> np.ndarray:
        """The registered template taken back into the template's frame (the rigid alignment undone): the actor's
        face shape on the template's nodes, comparable across actors."""
        return (self.vertices - self.translation) @ self.rotation


def surface_path(path) -> Path:
    """The registered template beside a correspondence file: C.h5 -> C.ply."""
    return Path(path).with_suffix(".ply")


def write_correspondence(path, c: Correspondence) -> None:
    """The file and the registered template's PLY beside it, as one set."""
    from .mesh import write_surface

    with replacing_all(path, surface_path(path)) as (tmp, tmp_ply):
        with h5py.File(tmp, "w") as f:
            write_header(f.attrs, FORMAT, FORMAT_VERSION, c.attrs)
            for name, value in [("vertices", c.vertices), ("faces", c.faces), ("face_index", c.face_index),
                                ("weights", c.weights), ("distance_mm", c.distance_mm),
                                ("in_filled_hole", c.in_filled_hole), ("past_border", c.past_border),
                                ("rotation", c.rotation), ("translation", c.translation)]:
                f.create_dataset(name, data=value, track_times=False)
            for name in ("vertices", "distance_mm", "translation"):
                f[name].attrs["units"] = "mm"
        write_surface(tmp_ply, c.vertices, c.faces)


def read_correspondence(path) -> Correspondence:
    """Read and check a correspondence file (facemodes.surface.registration checks it against the actor's
    surface it is used with)."""
    path = Path(path)
    if not path.is_file():
        raise CorrespondenceFileError(f"{path}: no such correspondence file")
    with open_hdf5(path, CorrespondenceFileError) as f:
        if f.attrs.get("format") != FORMAT:
            raise CorrespondenceFileError(f"{path}: not a correspondence file (its format is "
                                          f"{f.attrs.get('format')!r}, expected {FORMAT!r})")
        d = Datasets(f, path, CorrespondenceFileError)
        for name, dims, kind in [("vertices", ("n", 3), "number"), ("faces", ("m", 3), "integer"),
                                 ("face_index", ("n",), "integer"), ("weights", ("n", 3), "number"),
                                 ("distance_mm", ("n",), "number"), ("in_filled_hole", ("n",), "bool"),
                                 ("past_border", ("n",), "bool"), ("rotation", (3, 3), "number"),
                                 ("translation", (3,), "number")]:
            d.expect(name, dims, kind)
        values = {name: d.read(name, finite=kind == "number") for name, kind in
                  [("vertices", "number"), ("faces", ""), ("face_index", ""), ("weights", "number"),
                   ("distance_mm", "number"), ("in_filled_hole", ""), ("past_border", ""),
                   ("rotation", "number"), ("translation", "number")]}
        d.indices("faces", values["faces"], "n")
        attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()}
    values["in_filled_hole"] = values["in_filled_hole"].astype(bool)
    values["past_border"] = values["past_border"].astype(bool)
    return Correspondence(**values, attrs=attrs)


def _describe(path) -> Description:
    c = read_correspondence(path)
    ok = c.valid
    return [f"a template of {len(c.vertices)} nodes registered onto an actor's surface"
            f"{' of ' + str(c.attrs['actor_nodes']) + ' nodes' if 'actor_nodes' in c.attrs else ''}",
            f"{100 * ok.mean():.0f} % of the nodes on the measured face ({int(c.past_border.sum())} past its border, "
            f"{int(c.in_filled_hole.sum())} in filled holes)",
            f"distance to the actor's surface: median {np.median(c.distance_mm[ok]) if ok.any() else 0:.3g} mm, "
            f"largest {c.distance_mm[ok].max() if ok.any() else 0:.3g} mm"], hdf5_attributes(path)


FORMATS = (Format(FORMAT, "correspondence (template registered onto an actor)", _describe, recorded="hdf5"),)
