"""A sequence take replayed on the actor's avatar: each frame's displacement projected on the avatar's morph targets
(the first E semantic modes, as in avatar.semantic_avatar), the weights keyed at the frames' times as one glTF
animation, and the viewer page with a time slider over it. Files: docs/avatar-files.md."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from ..coding import projection as coding


@dataclass
class Replay:
    """A sequence's frames as avatar weights."""

    take: str  # the sequence take, expression/take
    time_s: np.ndarray  # (F,) s, the frames' times
    weights: np.ndarray  # (F, E) each frame's semantic coordinates (the morph weights)
    residual: np.ndarray  # (F,) each frame's relative misfit with those weights, mass norm over its measured nodes
    coverage: np.ndarray  # (F,) the share of the FE nodes measured in the frame
    labels: list[str] | None = None  # (F,) each frame's recognised expression (with the actor's statistics)
    confidence: np.ndarray | None = None  # (F,)

    def facts(self) -> dict:
        """What the .glb records of the sequence (extras.facemodes.sequence), which the viewer shows per frame."""
        facts = {"take": self.take, "time_s": [float(t) for t in self.time_s],
                 "residual": [float(r) for r in self.residual], "coverage": [float(c) for c in self.coverage]}
        if self.labels is not None:
            facts |= {"expression": [str(x) for x in self.labels],
                      "confidence": [float(c) for c in self.confidence]}
        return facts


def sequence_replay(targets, M, displacements, statistics=None, coordinates=None) -> Replay:
    """The frames of one sequence take (Displacements of its frames, with their times: facemodes transfer of a
    sequence take) as weights on the morph targets (E, n, 3): least squares over each frame's measured nodes.
    With the actor's statistics and the frames' coordinates in its modal basis, each frame's expression
    (coding.projection.recognize_frames)."""
    from ..io.displacements import take_frame

    d = displacements
    if "frame_time_s" not in d.attrs:
        raise ValueError("the displacements are not a sequence take's frames (no frame times: facemodes transfer of "
                         "a sequence take writes them)")
    time_s = np.asarray(json.loads(d.attrs["frame_time_s"]), float)
    takes = {take_frame(t)[0] for t in d.takes}
    if len(takes) != 1 or len(time_s) != len(d.takes):
        raise ValueError(f"the displacements hold {len(takes)} sequence takes and {len(time_s)} frame times for "
                         f"{len(d.takes)} frames: replay one sequence take")
    if np.any(np.diff(time_s) <= 0):
        raise ValueError("the frames' times do not increase")
    fit = coding.project(np.asarray(targets, float), M, d.displacement, d.valid)
    labels = confidence = None
    if statistics is not None:
        labels, confidence = coding.recognize_frames(np.asarray(coordinates, float), statistics)
        labels = list(labels)
    return Replay(takes.pop(), time_s, fit.coordinates, fit.residual, d.valid.mean(axis=1), labels, confidence)


def replay_files(modes_path, semantic_path, sequence_path, rig_path, left_path, right_path, glb, viewer_page,
                 statistics_path=None, coordinates_path=None, title: str = "facemodes replay", log=None) -> Replay:
    """`facemodes replay` and the workflow's replay rule: a sequence take's frames (its displacements file) played
    on the actor's avatar (its modes' FE surface, its semantic basis' first E modes as morph targets, textured by
    the neutral's left image): `glb` with the expressions' animations and the sequence's, `viewer_page` with its
    time slider. With the actor's statistics and the sequence's coordinates file (facemodes project of its
    frames), the page names each frame's expression."""
    from ..io.atomic import replacing_all
    from ..io.coordinates import read_coordinates
    from ..io.glb import write_glb
    from ..io.semantic import read_semantic
    from . import gltf, viewer
    from .avatar import neutral_texture, semantic_targets

    say = log or (lambda message: None)
    basis, d = coding.read_basis_and_takes(modes_path, [sequence_path])
    names, principal, semantic_shapes = read_semantic(semantic_path)
    if principal.shape[1] != len(basis.vertices):
        raise ValueError(f"{semantic_path}: {principal.shape[1]} nodes, {modes_path}'s mesh has "
                         f"{len(basis.vertices)}")
    M = basis.mass_translational
    targets = semantic_targets(names, principal, semantic_shapes, M)
    statistics = coordinates = None
    if (statistics_path is None) != (coordinates_path is None):
        raise ValueError("the frames' expressions need both the actor's statistics and the sequence's coordinates")
    if statistics_path is not None:
        from ..io.statistics import read_statistics

        statistics = read_statistics(statistics_path)
        projection, frames = read_coordinates(coordinates_path)
        if list(frames) != list(d.takes):
            raise ValueError(f"{coordinates_path}: its frames are not {sequence_path}'s")
        coordinates = projection.coordinates
    try:
        replay = sequence_replay(targets, M, d, statistics, coordinates)
    except ValueError as exc:
        raise ValueError(f"{sequence_path}: {exc}") from None
    say(f"{replay.take}: {len(replay.time_s)} frames over {replay.time_s[-1] - replay.time_s[0]:.2f} s on "
        f"{len(targets)} semantic coordinates, replay error median {100 * np.median(replay.residual):.1f} % "
        f"(max {100 * replay.residual.max():.1f} %)")
    image, uv = neutral_texture(basis, rig_path, left_path, right_path)
    expressions = dict(zip(names, coding.project(targets, M, principal).coordinates))
    model = gltf.glb_bytes(basis.vertices, basis.faces, uv, image, targets, names, expressions,
                           sequence=(replay.take, replay.time_s, replay.weights, replay.facts()))
    with replacing_all(glb, viewer_page) as (glb_tmp, page_tmp):  # the two appear together, or neither does
        write_glb(glb_tmp, model)
        viewer.write_viewer(page_tmp, model, title)
    return replay
