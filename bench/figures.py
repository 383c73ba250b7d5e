"""Regenerates the README's pictures: python bench/figures.py (writes docs/figures/)."""

from pathlib import Path

import cv2
import numpy as np

from facemodes import config, expressions, face, fem, phantom, report

OUT = Path(__file__).resolve().parents[1] / "docs" / "figures"


def phantom_pair():
    rig = phantom.make_rig(0, (640, 512))
    shape = face.actor_shape(1)
    neutral = phantom.face_grids(shape)
    albedo = phantom.speckle_texture(shape, 1)
    surprise = phantom.face_grids(shape, lambda p: expressions.displacement(p, "surprise", shape, actor_seed=1),
                                  neutral=neutral)
    rng = np.random.default_rng(0)
    images = [phantom.render_face(rig, rig.left, neutral, albedo, rng=rng),
              phantom.render_face(rig, rig.right, neutral, albedo, rng=rng),
              phantom.render_face(rig, rig.left, surprise, albedo, rng=rng)]
    labels = ["neutral, left", "neutral, right", "surprise, left"]
    for image, label in zip(images, labels):
        cv2.putText(image, label, (12, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, 255, 2, cv2.LINE_AA)
    cv2.imwrite(str(OUT / "phantom_pair.png"), np.hstack(images))


def modes_figure():
    cfg = config.load()
    v, f = face.face_mesh(3000, face.actor_shape(1))
    basis = fem.modal_basis(v, f, fem.thickness_from_config(v, f, cfg["thickness"]), n_modes=12)
    report.plot_mode_shapes(basis, OUT / "mode_shapes.png")
    report.plot_frequencies(basis, OUT / "frequencies.png")


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    phantom_pair()
    modes_figure()
