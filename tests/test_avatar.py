"""Synthesis for an avatar: the surface, its texture from the neutral image, the animation."""

import cv2
import meshio
import numpy as np

from facemodes import avatar, expressions, face, phantom


def test_textured_obj_and_animation(tmp_path):
    rig = phantom.make_rig(0, (320, 256))
    shape = face.actor_shape(1)
    v, f = face.face_mesh(500, shape)
    d = expressions.displacement(v, "smile", shape, actor_seed=1)
    image = phantom.render_face(rig, rig.left, phantom.face_grids(shape), phantom.speckle_texture(shape, 1))
    left = v @ rig.face_R.T + rig.face_t
    uv = avatar.texture_coordinates(left, rig.left.K, rig.left.dist, rig.image_size)
    assert uv.min() > 0 and uv.max() < 1  # the whole face is in the image
    avatar.write_textured_obj(tmp_path / "smile.obj", left + d @ rig.face_R.T, f, uv, image)
    text = (tmp_path / "smile.obj").read_text()
    assert text.count("\nv ") == len(v) and text.count("\nvt ") == len(v) and text.count("\nf ") == len(f)
    assert "map_Kd smile.png" in (tmp_path / "smile.mtl").read_text()
    assert cv2.imread(str(tmp_path / "smile.png"), cv2.IMREAD_GRAYSCALE).shape == (256, 320)
    # The nose tip's texture coordinate points at the nose tip in the image.
    tip = np.argmax(v[:, 2])
    px = rig.left.project(left[tip : tip + 1])[0]
    assert np.allclose([uv[tip, 0] * 320 - 0.5, (1 - uv[tip, 1]) * 256 - 0.5], px, atol=1e-6)

    paths = avatar.write_animation(tmp_path / "anim", v, f, d, frames=5, name="smile")
    assert paths["gif"].stat().st_size > 1000
    with meshio.xdmf.TimeSeriesReader(paths["xdmf"]) as reader:
        points, cells = reader.read_points_cells()
        times = [reader.read_data(k)[0] for k in range(reader.num_steps)]
        _, last, _ = reader.read_data(reader.num_steps - 1)
    assert times == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert np.allclose(last["displacement"], d) and np.allclose(points, v)
    assert not list((tmp_path / "anim").glob(".*"))  # no temporary left
