"""The real face: ICT-FaceKit's face area (light-stage scans of real people on one topology), vendored in
facemodes/data/ict_face.npz (MIT licence beside it; scripts/vendor_ict_face.py regenerates it from the kit).

An actor's neutral is the kit's neutral plus its identity modes with weights drawn from N(0, 1); an expression is a
named combination of the kit's ARKit-style expression shapes (weights in [0, 1], after the FACS relations in the
kit's README), which every actor makes in its own way (each shape's weight scaled by its own factor) and every take
varies again. Face frame as in facemodes.capture.face (x the actor's left, y up, z toward the viewer), mm; the origin sits
on the midline, mid-height of the face area, 25 mm behind the nose tip (about where the procedural face has it).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1] / "data" / "ict_face.npz"
NOSE_TIP_Z_MM = 25.0

# Expressions as FACS units made of the kit's shapes (kit README: AU1 = browInnerUp, AU2 = browOuterUp, AU4 =
# browDown, AU6 = cheekSquint, AU12 = mouthSmile, AU15 = mouthFrown, AU26 = jawOpen; and after ARKit: AU5 eyeWide,
# AU7 eyeSquint, AU9 noseSneer, AU10 mouthUpperUp, AU16 mouthLowerDown, AU17 mouthShrugLower, AU20 mouthStretch,
# AU24 mouthPress, AU43/45 eyeBlink). `_LR` stands for both halves, each drawn on its own per actor and take.
EXPRESSIONS: dict[str, dict[str, float]] = {
    # AU6 + AU12 (Duchenne smile), lids narrowed a little.
    "smile": {"mouthSmile_LR": 0.8, "cheekSquint_LR": 0.6, "eyeSquint_LR": 0.3, "mouthDimple_LR": 0.2},
    # AU1 + AU4 + AU15 + AU17.
    "sad": {"browInnerUp_LR": 0.7, "browDown_LR": 0.3, "mouthFrown_LR": 0.7, "mouthShrugLower": 0.4,
            "mouthPress_LR": 0.2},
    # AU1 + AU2 + AU5 + AU26: the jaw drops, the mouth opens.
    "surprise": {"browInnerUp_LR": 0.8, "browOuterUp_LR": 0.8, "eyeWide_LR": 0.6, "jawOpen": 0.35},
    # AU4 + AU5 + AU7 + AU24 (+ AU9).
    "anger": {"browDown_LR": 0.8, "eyeWide_LR": 0.2, "eyeSquint_LR": 0.5, "mouthPress_LR": 0.6,
              "noseSneer_LR": 0.3},
    # AU9 + AU10 + AU15 + AU16, brows lowered.
    "disgust": {"noseSneer_LR": 0.8, "mouthUpperUp_LR": 0.6, "mouthFrown_LR": 0.3, "mouthLowerDown_LR": 0.3,
                "cheekSquint_LR": 0.3, "browDown_LR": 0.3},
    # AU1 + AU2 + AU4 + AU5 + AU20 + AU26.
    "fear": {"browInnerUp_LR": 0.8, "browOuterUp_LR": 0.4, "browDown_LR": 0.3, "eyeWide_LR": 0.7,
             "mouthStretch_LR": 0.6, "jawOpen": 0.2},
    # AU45: both eyes closed.
    "blink": {"eyeBlink_LR": 1.0},
    # AU26 + AU27: the mouth wide open.
    "jaw_drop": {"jawOpen": 0.6, "mouthStretch_LR": 0.2},
    # AU18 + AU22: lips pushed forward and rounded.
    "pucker": {"mouthPucker": 0.8, "mouthFunnel": 0.3},
}
ACTOR_SPREAD = 0.15  # an actor's own way of making an expression: every shape's weight scaled by N(1, 0.15)


@dataclass(frozen=True)
class Kit:
    neutral: np.ndarray  # (n, 3) mm, face frame
    faces: np.ndarray  # (m, 3) triangles (each kit quad split in two), normals toward +z
    uv: np.ndarray  # (n, 2) the kit's texture coordinates
    identity_names: tuple[str, ...]
    identity: np.ndarray  # (k, n, 3) mm
    expression_names: tuple[str, ...]
    expression: np.ndarray  # (53, n, 3) mm


@lru_cache(maxsize=1)
def kit() -> Kit:
    """The vendored face area (loaded once)."""
    with np.load(DATA) as d:
        neutral = d["neutral_mm"].astype(np.float64)
        quads = d["quads"].astype(np.int64)
        identity = d["identity_int16"].astype(np.float64) * float(d["identity_scale_mm"])
        expression = d["expression_int16"].astype(np.float64) * float(d["expression_scale_mm"])
        ids, names, uv = [str(s) for s in d["identity_names"]], [str(s) for s in d["expression_names"]], d["uv"]
    lo, hi = neutral.min(0), neutral.max(0)
    neutral = neutral - np.array([0.0, (lo[1] + hi[1]) / 2, hi[2] - NOSE_TIP_Z_MM])
    faces = np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    return Kit(neutral, faces, uv.astype(np.float64), tuple(ids), identity, tuple(names), expression)


def recipe(expression: str, custom: dict | None = None) -> dict[str, float]:
    """The kit shapes and nominal weights of an expression, `_LR` expanded to both halves. `custom` adds or
    overrides named expressions ({name: {shape: weight}})."""
    table = {**EXPRESSIONS, **(custom or {})}
    if expression not in table:
        raise ValueError(f"unknown expression {expression!r}; the real-face phantom knows {', '.join(table)}")
    names = kit().expression_names
    out = {}
    for shape, weight in table[expression].items():
        for s in ([shape[:-3] + "_L", shape[:-3] + "_R"] if shape.endswith("_LR") else [shape]):
            if s not in names:
                raise ValueError(f"expression {expression!r}: the kit has no shape {s!r}")
            out[s] = float(weight)
    return out


def identity_weights(seed: int, actor: int) -> np.ndarray:
    """Actor number `actor`'s identity weights, N(0, 1) (as the kit samples them), drawn by the dataset seed."""
    return np.random.default_rng([seed, actor, 13]).standard_normal(len(kit().identity_names))


def neutral(weights: np.ndarray) -> np.ndarray:
    """An actor's neutral vertices (n, 3), mm, face frame."""
    k = kit()
    return k.neutral + np.tensordot(np.asarray(weights, float), k.identity, axes=1)


def expression_weights(expression: str, seed: int, actor: int, take: int | None = None, variation: float = 0.08,
                       index: int = 0, custom: dict | None = None) -> np.ndarray:
    """Weights (53,) of the kit's expression shapes for an actor's expression: nominal weights scaled by the actor's
    own factors (N(1, ACTOR_SPREAD)), and, for take = 0, 1, ..., by that take's (N(1, variation)); clipped to
    [0, 1]. take None: the actor's nominal expression. `index` tells expressions apart in the seeds."""
    names = kit().expression_names
    w = np.zeros(len(names))
    r = recipe(expression, custom)
    shapes = sorted(r, key=names.index)
    nominal = np.array([r[s] for s in shapes])
    scale = 1 + ACTOR_SPREAD * np.random.default_rng([seed, actor, index, 0]).standard_normal(len(shapes))
    if take is not None:
        scale = scale * (1 + variation * np.random.default_rng([seed, actor, index, 1, take]).standard_normal(len(shapes)))
    w[[names.index(s) for s in shapes]] = np.clip(nominal * scale, 0.0, 1.0)
    return w


def displacement(weights: np.ndarray) -> np.ndarray:
    """The displacement (n, 3) mm of every vertex for expression-shape weights (53,): the kit's linear model."""
    return np.tensordot(np.asarray(weights, float), kit().expression, axes=1)


def actor_mesh(seed: int, actor: int) -> tuple[np.ndarray, np.ndarray]:
    """Actor number `actor`'s true neutral (vertices (n, 3) mm face frame, triangles), as the phantom of that seed
    renders it."""
    return neutral(identity_weights(seed, actor)), kit().faces


def take_displacements(points: np.ndarray, seed: int, actor: int, expressions, takes: int, variation: float = 0.08,
                       custom: dict | None = None) -> dict[str, np.ndarray]:
    """The true displacement fields of an actor's takes at points on (or next to) its neutral surface, e.g. the
    nodes of an FE surface remeshed from actor_mesh: {expression: (takes, n, 3)} mm, face frame, the same
    fields write_dataset renders (no head motion). Between the kit's vertices the field is linear on the closest
    triangle, as rendered."""
    from ..io.mesh import closest_points

    vertices, faces = actor_mesh(seed, actor)
    tri, bary, _ = closest_points(vertices, faces, np.asarray(points, float), candidates=24)
    corners = faces[tri]
    out = {}
    for name in expressions:
        index = zlib.crc32(name.encode())
        fields = []
        for take in range(takes):
            d = displacement(expression_weights(name, seed, actor, take, variation, index, custom))
            fields.append(np.einsum("ij,ijk->ik", bary, d[corners]))
        out[name] = np.array(fields)
    return out
