"""Real expression fields from the ICT-FaceKit face model (MIT licence), for benchmarks and the model fit's tests.

The kit (its `face.npz`, see its README) gives a neutral face and 53 ARKit-style expression shapes in cm. This
module makes what the pipeline would make of them: the narrow face area in mm, its openings (eyes, mouth) closed
and remeshed by the project's own repair stage (:func:`facemodes.surface.repair.repair`), and each expression's
displacement carried onto the FE nodes by the transfer stage (:func:`facemodes.surface.repair.transfer`), so that the nodes
in the filled openings are invalid, as they are for a measured take.

Expressions: the kit's shapes singly, and FACS-style combinations of them (:data:`COMBINATIONS`), each with takes
whose shape weights vary (relative standard deviation `variation`), as an actor's repeated takes would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# FACS-style combinations of the kit's shapes (the kit's README relates its shapes to action units).
COMBINATIONS = {
    "smile": ["mouthSmile_L", "mouthSmile_R", "cheekSquint_L", "cheekSquint_R"],  # AU6 + AU12
    "sad": ["browInnerUp_L", "browInnerUp_R", "mouthFrown_L", "mouthFrown_R"],  # AU1 + AU15
    "surprise": ["browInnerUp_L", "browInnerUp_R", "browOuterUp_L", "browOuterUp_R", "jawOpen"],  # AU1+2+26
    "anger": ["browDown_L", "browDown_R", "eyeSquint_L", "eyeSquint_R", "mouthPress_L", "mouthPress_R"],  # AU4+7+24
    "disgust": ["noseSneer_L", "noseSneer_R", "mouthUpperUp_L", "mouthUpperUp_R"],  # AU9 + AU10
    "pucker": ["mouthPucker"],  # AU18
    "cheek_puff": ["cheekPuff_L", "cheekPuff_R"],  # AU34
    "stretch": ["mouthStretch_L", "mouthStretch_R"],  # AU20
}


def shapes_of(expression: str) -> set[str]:
    """The kit's shapes an expression is made of: a combination's parts, or the single shape itself."""
    return set(COMBINATIONS.get(expression, [expression]))


def _with_other_sides(shapes: set[str]) -> set[str]:
    """The shapes and their other sides (mouthSmile_L and mouthSmile_R)."""
    return shapes | {s[:-2] + {"_L": "_R", "_R": "_L"}[s[-2:]] for s in shapes if s[-2:] in ("_L", "_R")}


def unseen_by(expressions, held_out: str, both_sides: bool = False) -> np.ndarray:
    """The fields (by expression name) that share no kit shape with `held_out`: what a model may learn from when
    `held_out` is an expression it did not see. Leaving out its name alone would keep the shapes it is made of
    (a combination is a sum of single shapes the kit also has), and then it would be seen. `both_sides`: the other
    side of each one-sided shape counts as the same shape (mouthSmile_R is left out with mouthSmile_L), for a model
    that learns from the fields' mirror images."""
    sides = _with_other_sides if both_sides else (lambda shapes: shapes)
    held = sides(shapes_of(held_out))
    return np.array([not (sides(shapes_of(e)) & held) for e in expressions])


@dataclass
class KitFields:
    vertices: np.ndarray  # (n, 3) mm, the FE surface
    faces: np.ndarray  # (m, 3)
    in_filled_hole: np.ndarray  # (n,) bool
    takes: list[str]  # "smile/take1", ... ; single shapes as "jawOpen/take1"
    displacement: np.ndarray  # (takes, n, 3) mm
    valid: np.ndarray  # (takes, n) bool

    @property
    def expressions(self) -> list[str]:
        return [t.split("/")[0] for t in self.takes]


def load_face_area(path):
    """The kit's narrow face area: neutral vertices (n, 3) mm, triangles (m, 3), expression deltas (53, n, 3) mm
    and their names."""
    d = np.load(path)
    n, q = int(d["narrow_vertices"]), int(d["narrow_polygons"])
    quads = d["polygons_quads"][:q].astype(np.int64)
    if quads.max() >= n:
        raise ValueError(f"{path}: the narrow face area's quads index vertices beyond it")
    triangles = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    return (10.0 * d["neutral"][:n].astype(float), triangles, 10.0 * d["expression_deltas"][:, :n].astype(float),
            [str(s) for s in d["expression_names"]])


def load_identity(path) -> np.ndarray:
    """The kit's identity modes (all of them, 100) on its narrow face area, (k, n, 3) mm, in the order of
    load_face_area's vertices (and of the vendored face model's, which keeps the first 30)."""
    d = np.load(path)
    return 10.0 * d["identity_deltas"][:, : int(d["narrow_vertices"])].astype(float)


def fe_fields(path, target_nodes: int = 3000, takes: int = 3, variation: float = 0.1, singles: bool = True,
              combinations: dict | None = None, seed: int = 0, log=None) -> KitFields:
    """The kit's expressions on an FE surface made by the repair stage (see the module's docstring).

    takes: takes per combination (weights w = 1 + variation * N(0, 1) per shape, clipped to [0.3, 1.5]); single
    shapes get one take of weight 1 when `singles`."""
    from . import repair

    v, f, deltas, names = load_face_area(path)
    fixed = fe_surface(v, f, target_nodes, name=str(path), log=log)
    rng = np.random.default_rng(seed)
    index = {name: i for i, name in enumerate(names)}
    combinations = COMBINATIONS if combinations is None else combinations
    labels, fields = [], []
    for expression, parts in combinations.items():
        for t in range(takes):
            w = np.clip(1 + variation * rng.standard_normal(len(parts)), 0.3, 1.5)
            labels.append(f"{expression}/take{t + 1}")
            fields.append(np.tensordot(w, deltas[[index[p] for p in parts]], axes=1))
    if singles:
        for name in names:
            labels.append(f"{name}/take1")
            fields.append(deltas[index[name]])
    valid_measured = np.ones(len(v), bool)
    out_d, out_v = [], []
    for field in fields:
        d, ok = repair.transfer(v, f, field, valid_measured, fixed.vertices, fixed.in_filled_hole)
        out_d.append(d)
        out_v.append(ok)
    return KitFields(fixed.vertices, fixed.faces, fixed.in_filled_hole, labels, np.array(out_d), np.array(out_v))


def fe_surface(vertices, faces, target_nodes: int = 3000, name: str = "mesh", log=None):
    """The FE surface (facemodes.surface.repair.Repaired) of a kit-topology face area (the raw kit's or a real-face
    phantom actor's neutral, mm): the repair stage to `target_nodes`, eyes and mouth closed, one border left."""
    from . import repair

    # The mouth opening is more than half the outer border long: fill holes up to 0.6 of it.
    return repair.repair(vertices, faces, target_nodes=target_nodes, max_hole_fraction=0.6, name=name, log=log)
