from pathlib import Path

import cv2
import h5py
import numpy as np

from facemodes import avatar, coding, phantom
from facemodes.mesh import write_surface
from facemodes.modes_file import read_modes
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    actor = snakemake.wildcards.actor
    basis = read_modes(snakemake.input.modes)
    stats = coding.read_statistics(snakemake.input.statistics)
    session = Path(snakemake.input.session)
    # Until the measurement stages land, the FE mesh is in the face's frame: the phantom's truth places it.
    rig = phantom.truth_rig(session / "truth.h5")
    with h5py.File(session / "truth.h5") as f:
        R, t = f["rig/face_R"][()], f["rig/face_t"][()]
    image = cv2.imread(str(session / "actors" / actor / "neutral" / "left.png"), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise FileNotFoundError(f"{session / 'actors' / actor / 'neutral' / 'left.png'}: missing or unreadable")
    out = Path(snakemake.output.avatar)
    out.mkdir(parents=True, exist_ok=True)
    neutral_left = basis.vertices @ R.T + t
    uv = avatar.texture_coordinates(neutral_left, rig["left"]["K"], rig["left"]["dist"], tuple(rig["image_size"]))
    displacements = {}
    for name, c in zip(stats.expressions, stats.mean):
        d = coding.synthesize(basis.shapes, c)
        displacements[name] = d
        write_surface(out / f"{name}.ply", basis.vertices + d, basis.faces, point_data={"displacement": d})
        avatar.write_textured_obj(out / f"{name}.obj", (basis.vertices + d) @ R.T + t, basis.faces, uv, image)
        avatar.write_animation(out, basis.vertices, basis.faces, d, name=name)
        print(f"{name}: largest displacement {np.linalg.norm(d, axis=1).max():.2f} mm")
    avatar.plot_avatars(snakemake.output.figure, basis.vertices, basis.faces, displacements,
                        avatar.vertex_grey(uv, image))
