"""Regenerates the README's pictures: python bench/figures.py (writes docs/figures/)."""

from pathlib import Path

import cv2
import numpy as np

from facemodes import config
from facemodes.capture import ict_face, phantom
from facemodes.fem import modal_basis as fem
from facemodes.report import figures as report

OUT = Path(__file__).resolve().parents[1] / "docs" / "figures"


def phantom_pair():
    """The real-face phantom (actor 1 of seed 0): its neutral from both cameras and its surprise."""
    rig = phantom.make_rig(0, (640, 512))
    vertices, faces = ict_face.actor_mesh(0, 1)
    neutral = phantom.MeshSurface.of(vertices, faces)
    speckle = phantom.SolidSpeckle.of(vertices, 1, speckle_mm=4.5 * rig.face_t[2] / rig.left.K[0, 0])
    d = ict_face.displacement(ict_face.expression_weights("surprise", 0, 1, 0))
    surprise = phantom.MeshSurface(vertices + d, faces, neutral.material, neutral.material_normals)
    rng = np.random.default_rng(0)
    left_rays = rig.left.pixel_rays(rig.image_size, phantom.PIXEL_SAMPLES)  # the left camera's two images share them
    images = [phantom.render_mesh(rig, rig.left, neutral, speckle, left_rays, rng=rng),
              phantom.render_mesh(rig, rig.right, neutral, speckle, rng=rng),
              phantom.render_mesh(rig, rig.left, surprise, speckle, left_rays, rng=rng)]
    labels = ["neutral, left", "neutral, right", "surprise, left"]
    for image, label in zip(images, labels):
        cv2.putText(image, label, (12, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, 255, 2, cv2.LINE_AA)
    cv2.imwrite(str(OUT / "phantom_pair.png"), np.hstack(images))


def modes_figure():
    """The package default model's first modes on the real-face phantom's actor 1, repaired to 3,000 nodes as the
    workflow's repair stage has it (eyes and mouth closed)."""
    from facemodes.surface import facekit

    vertices, faces = ict_face.actor_mesh(0, 1)
    fixed = facekit.fe_surface(vertices, faces, 3000, name="actor1")
    basis = fem.build_modal_basis(fixed.vertices, fixed.faces, config.load(), n_modes=12, solver="scipy")
    report.plot_mode_shapes(basis, OUT / "mode_shapes.png")
    report.plot_frequencies(basis, OUT / "frequencies.png")


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    phantom_pair()
    modes_figure()
