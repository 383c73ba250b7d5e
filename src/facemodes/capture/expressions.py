"""Smooth, anatomically placed expression displacement fields on the procedural face (the phantom's truth).

Each expression is a sum of smooth vector bumps placed at the face's features (mouth corners, cheeks, lips, brows,
jaw), in the face's own frame (x = the actor's left, y up, z toward the viewer; see facemodes.capture.face), in mm, up to
about 10 mm, tapered to zero before the outline so that a clamped border can represent them. An actor's version of
an expression scales each bump by its own factor; each take varies that again by `variation` (relative) and moves
every bump by about `shift_mm`, so per-actor statistics over takes have a real spread.
"""

from __future__ import annotations

import numpy as np

from .face import FaceShape, feature_layout, outline_scale

EXPRESSIONS = ("smile", "sad", "surprise", "anger", "disgust")


def _bumps(expression: str, shape: FaceShape) -> list[tuple]:
    """(x0, y0, sx, sy, dx, dy, dz, mirrored) per bump; mirrored bumps also act at -x0 with dx negated."""
    L = feature_layout(shape)
    m, hw, brow, eye_x, eye_y = L["mouth"], L["mouth_hw"], L["brow_y"], L["eye_x"], L["eye_y"]
    chin, cheek, tip = L["chin"], L["cheek_y"], L["tip"]
    table = {
        # Mouth corners up, out and back; cheeks pushed up and forward; lower lids raised.
        "smile": [(hw, m, 11, 9, 3.5, 5.5, -2.5, True), (38, cheek, 16, 14, 1.0, 3.0, 2.5, True),
                  (0, m + 6, 12, 5, 0.0, 1.0, -1.0, False), (eye_x, eye_y - 10, 10, 6, 0.0, 1.5, 0.5, True)],
        # Mouth corners down, inner brows up and together, chin raised, lower lip pushed out.
        "sad": [(hw, m, 10, 9, 0.0, -4.0, -1.0, True), (14, brow, 9, 7, -1.0, 3.5, 0.5, True),
                (0, chin + 15, 16, 10, 0.0, 2.0, 1.5, False), (0, m - 6, 12, 5, 0.0, 1.0, 2.0, False)],
        # Brows and forehead up, jaw dropped, mouth corners drawn in.
        "surprise": [(30, brow, 18, 8, 0.0, 7.0, 0.5, True), (0, brow + 25, 40, 15, 0.0, 3.0, 0.0, False),
                     (0, chin + 20, 30, 18, 0.0, -8.0, -2.0, False), (hw, m, 8, 8, -2.0, -3.0, 0.0, True)],
        # Brows down and together, nostrils flared, lips pressed, chin raised.
        "anger": [(18, brow - 2, 12, 7, -2.5, -4.0, 1.0, True), (shape.nose_width_mm / 2, tip - 5, 6, 6, 1.5, 1.5, 0.5, True),
                  (0, m + 5, 14, 5, 0.0, -1.5, 0.5, False), (0, m - 5, 14, 5, 0.0, 1.5, 1.0, False),
                  (0, chin, 20, 10, 0.0, 1.0, 0.0, False)],
        # Upper lip raised, nose wrinkled up, cheeks raised, inner brows lowered, mouth corners down and out.
        "disgust": [(0, m + 5, 14, 5, 0.0, 3.0, 1.0, False), (shape.nose_width_mm / 2, tip - 3, 7, 7, 0.5, 2.0, 0.5, True),
                    (32, cheek, 14, 12, 0.0, 2.0, 1.0, True), (16, brow - 2, 12, 7, -1.5, -3.0, 0.5, True),
                    (hw, m, 9, 8, 1.0, -2.0, -0.5, True)],
    }
    if expression not in table:
        raise ValueError(f"unknown expression {expression!r}; the phantom knows {', '.join(EXPRESSIONS)}")
    return table[expression]


def border_taper(x, y, shape: FaceShape = FaceShape()) -> np.ndarray:
    """1 inside the face, falling smoothly to 0 at 95 % of the outline's radius: the clamped border stays still."""
    v, ax = outline_scale(np.asarray(y, float), shape)
    r = np.sqrt((np.asarray(x, float) / ax) ** 2 + v**2)
    t = np.clip((r - 0.7) / 0.25, 0.0, 1.0)
    return 1.0 - t * t * (3 - 2 * t)


def displacement(vertices, expression: str, shape: FaceShape = FaceShape(), actor_seed: int = 0,
                 take: int | None = None, variation: float = 0.08, shift_mm: float = 1.0) -> np.ndarray:
    """Displacement (n, 3) mm at the neutral `vertices` (face frame) for an actor's expression.

    take None gives the actor's nominal expression; take = 0, 1, ... gives that take's deterministic variation.
    """
    x, y = vertices[:, 0], vertices[:, 1]
    index = EXPRESSIONS.index(expression) if expression in EXPRESSIONS else len(EXPRESSIONS)
    bumps = _bumps(expression, shape)
    # The actor's own way of making the expression: every bump scaled by +-15 %.
    actor = np.random.default_rng([actor_seed, index, 0])
    actor_scale = 1 + 0.15 * actor.standard_normal(len(bumps))
    if take is None:
        take_scale, take_shift = np.ones(len(bumps)), np.zeros((len(bumps), 2))
    else:
        rng = np.random.default_rng([actor_seed, index, 1, take])
        take_scale = 1 + variation * rng.standard_normal(len(bumps))
        take_shift = shift_mm * rng.standard_normal((len(bumps), 2))
    d = np.zeros((len(vertices), 3))
    for (x0, y0, sx, sy, dx, dy, dz, mirrored), a, (ox, oy) in zip(bumps, actor_scale * take_scale, take_shift):
        for side in (1, -1) if mirrored else (1,):
            g = np.exp(-0.5 * (((x - side * x0 - ox) / sx) ** 2 + ((y - y0 - oy) / sy) ** 2))
            d += a * g[:, None] * np.array([side * dx, dy, dz])
    return d * border_taper(x, y, shape)[:, None]
