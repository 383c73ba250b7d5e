"""The phantom's ground truth, DIR/truth.h5 (HDF5): the true rig, boards, each actor's true neutral surface and every
take's true displacement. Layout: docs/phantom.md. Written by facemodes.capture.phantom.write_dataset as it renders
(TruthFile, one part at a time), read by the accuracy against the truth (facemodes.report.accuracy)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import h5py
import numpy as np

from .atomic import replacing
from .format import Datasets, Description, Format, hdf5_attributes, open_hdf5, plain
from .rig import Camera, Rig
from .header import is_format, write_header

TRUTH_FORMAT = "facemodes-phantom-truth"
TRUTH_VERSION = 1
UNITS = "mm, left camera frame (x right, y down, z forward)"


class TruthFile:
    """The truth file being written: one method per part, plain arrays in (mm, px, left camera frame)."""

    def __init__(self, f: h5py.File):
        self._f = f

    def kit_names(self, identity_modes, expression_shapes) -> None:
        """The real face's kit: the names of its identity modes and expression shapes, in the weights' order."""
        self._f["identity_modes"] = np.array(identity_modes, dtype=h5py.string_dtype())
        self._f["expression_shapes"] = np.array(expression_shapes, dtype=h5py.string_dtype())

    def rig(self, cameras: dict, R, T, image_size, face_R, face_t) -> None:
        """cameras: {"left": (K, dist), "right": (K, dist)}; R, T: the right camera's pose; face_R, face_t: the face's
        frame in the left camera's."""
        f = self._f
        for side, (K, dist) in cameras.items():
            f[f"rig/{side}/K"], f[f"rig/{side}/dist"] = K, dist
        f["rig/R"], f["rig/T"] = R, T
        f["rig/image_size"] = np.array(image_size)
        f["rig/face_R"], f["rig/face_t"] = face_R, face_t

    def board(self, folder: str, spec: dict, R, t, main: bool = False) -> None:
        """A calibration folder's board (Board.spec) and its poses (X_left = R X_board + t per view); the `main`
        board's spec goes on /board too."""
        g = self._f.create_group(f"board/{folder}")
        for key, value in spec.items():
            g.attrs[key] = value
            if main:
                self._f["board"].attrs[key] = value
        g["R"], g["t"] = R, t

    def corners(self, folder: str, side: str, view: int, px) -> None:
        """The true projections (px) of a board view's inner corners in one camera; views count from 1."""
        self._f[f"board/{folder}/corners_px/{side}/{view:02d}"] = px

    def actor(self, actor: str, number: int, vertices, faces, vertices_face_frame, uv=None,
              identity_weights=None) -> None:
        """An actor's true neutral surface (left frame, and its face frame); the real face's uv and identity."""
        g = self._f.create_group(f"actors/{actor}")
        g.attrs["number"] = number  # with the seed, draws the actor's face and its ways of making expressions
        if identity_weights is not None:
            g["identity_weights"] = identity_weights
        g["neutral/vertices"] = vertices
        g["neutral/faces"] = faces
        g["neutral/vertices_face_frame"] = vertices_face_frame
        if uv is not None:
            g["neutral/uv"] = uv

    def actor_weights(self, actor: str, expression: str, weights) -> None:
        """The real face: the actor's own weights of the kit's expression shapes for an expression."""
        self._f[f"actors/{actor}/{expression}/actor_weights"] = weights

    def take(self, actor: str, expression: str, take: str, displacement, head_R, head_t,
             expression_weights=None) -> None:
        """A take's true displacement of every true neutral vertex (left frame, head motion included) and its
        rigid head motion (X -> head_R X + head_t)."""
        g = self._f.create_group(f"actors/{actor}/{expression}/{take}")
        g["displacement"] = displacement
        if expression_weights is not None:
            g["expression_weights"] = expression_weights
        g["head_R"], g["head_t"] = head_R, head_t


@contextlib.contextmanager
def writing_truth(path, attrs: dict) -> Iterator[TruthFile]:
    """The truth file at `path`, written part by part inside the block, with root attributes `attrs` (seed, face,
    expressions, ...); it appears when the block succeeds (atomic), not at all when it fails."""
    with replacing(path) as tmp, h5py.File(tmp, "w") as f:
        write_header(f.attrs, TRUTH_FORMAT, TRUTH_VERSION, {**attrs, "units": UNITS})
        yield TruthFile(f)


def is_truth_file(path) -> bool:
    """Whether `path` is a phantom truth file (of any version): what tells an earlier session from a user's folder."""
    try:
        with open_hdf5(path) as f:
            return f.attrs.get("format") == TRUTH_FORMAT
    except ValueError:
        return False


@contextlib.contextmanager
def _open(path) -> Iterator[Datasets]:
    """The truth file's datasets, its storage checked on opening (Datasets)."""
    with open_hdf5(path) as f:
        if not is_format(f.attrs, TRUTH_FORMAT, TRUTH_VERSION):
            raise ValueError(f"{path}: not a facemodes phantom truth file of version {TRUTH_VERSION}")
        yield Datasets(f, path)


def _read(d: Datasets, shapes: dict, optional=()) -> dict:
    """The datasets `shapes` names ({name: dims}), their shapes checked before any is read, the numbers finite;
    those in `optional` when present."""
    present = [name for name, dims in shapes.items() if d.expect(name, dims, optional=name in optional)]
    return {name: d.read(name, finite=True) for name in present}


def truth_rig(path) -> Rig:
    """The phantom's true rig, to measure with it directly."""
    with _open(path) as d:
        r = _read(d, {"rig/image_size": (2,), "rig/left/K": (3, 3), "rig/left/dist": ("left distortion",),
                      "rig/right/K": (3, 3), "rig/right/dist": ("right distortion",), "rig/R": (3, 3),
                      "rig/T": (3,)})
    return Rig(tuple(int(v) for v in r["rig/image_size"]), Camera(r["rig/left/K"], r["rig/left/dist"]),
               Camera(r["rig/right/K"], r["rig/right/dist"]), r["rig/R"], r["rig/T"], "phantom truth")


def read_face_pose(path) -> tuple[np.ndarray, np.ndarray]:
    """(face_R, face_t): the face's own frame to the left camera's, X_left = face_R X_face + face_t."""
    with _open(path) as d:
        r = _read(d, {"rig/face_R": (3, 3), "rig/face_t": (3,)})
    return r["rig/face_R"], r["rig/face_t"]


def read_session(path) -> dict:
    """The root attributes: seed, face ("ict" or "procedural"; files before it: procedural), expressions,
    variation, head_motion_deg, head_motion_mm, noise, frames, camera_*."""
    with _open(path) as d:
        session = {k: plain(v) for k, v in d.f.attrs.items()}
    session.setdefault("face", "procedural")
    return session


def read_actor(path, actor: str) -> dict:
    """An actor's truth: number, vertices (left frame), faces, vertices_face_frame, and on the real face uv and
    identity_weights."""
    g = f"actors/{actor}"
    with _open(path) as d:
        group = d.f.get(g)
        if not isinstance(group, h5py.Group) or "number" not in group.attrs:
            raise ValueError(f"{path}: no actor {actor!r} (a group /{g} with its number attribute)")
        d.expect(f"{g}/neutral/faces", ("m", 3), "integer")
        r = _read(d, {f"{g}/neutral/vertices": ("n", 3), f"{g}/neutral/faces": ("m", 3),
                      f"{g}/neutral/vertices_face_frame": ("n", 3), f"{g}/neutral/uv": ("n", 2),
                      f"{g}/identity_weights": ("w",)}, optional=(f"{g}/neutral/uv", f"{g}/identity_weights"))
        d.indices(f"{g}/neutral/faces", r[f"{g}/neutral/faces"], "n")
        number = int(group.attrs["number"])
    return {"number": number, **{name.rsplit("/", 1)[1]: values for name, values in r.items()}}


def read_take(path, actor: str, expression: str, take: str) -> dict:
    """A take's truth: displacement (per true neutral vertex, left frame), head_R, head_t, and on the real face
    expression_weights."""
    g = f"actors/{actor}/{expression}/{take}"
    with _open(path) as d:
        d.expect(f"actors/{actor}/neutral/vertices", ("n", 3))  # the displacement's rows: one per neutral vertex
        r = _read(d, {f"{g}/displacement": ("n", 3), f"{g}/head_R": (3, 3), f"{g}/head_t": (3,),
                      f"{g}/expression_weights": ("w",)}, optional=(f"{g}/expression_weights",))
    return {name.rsplit("/", 1)[1]: values for name, values in r.items()}


# ---------------------------------------------------------------- what `facemodes info` says of it


def _describe_truth(path) -> Description:
    rig = truth_rig(path)
    with _open(path) as d:
        f = d.f
        actors = list(f["actors"]) if "actors" in f else []
        # An actor's groups are its neutral and its expressions; an expression's groups are its takes.
        takes = sum(isinstance(t, h5py.Group) for a in actors for e, g in f[f"actors/{a}"].items()
                    if e != "neutral" and isinstance(g, h5py.Group) for t in g.values())
    return [f"{len(actors)} actors ({', '.join(actors)}), {takes} takes; rig {rig.image_size[0]} x "
            f"{rig.image_size[1]} px, baseline {rig.baseline_mm:.1f} mm"], hdf5_attributes(path)


FORMATS = (Format(TRUTH_FORMAT, "phantom ground truth", _describe_truth, recorded="hdf5"),)
