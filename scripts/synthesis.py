from pathlib import Path

import numpy as np

from facemodes import avatar, calibrate, coding
from facemodes.mesh import write_surface
from facemodes.modes_file import read_modes
from facemodes.reconstruct import read_image_pair
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    basis = read_modes(snakemake.input.modes)
    stats = coding.read_statistics(snakemake.input.statistics)
    rig = calibrate.read_rig(snakemake.input.rig)
    # The FE mesh is in the left camera's frame: the calibrated left camera maps the neutral image onto it.
    image, _ = read_image_pair(snakemake.input.left, snakemake.input.right, rig, snakemake.input.rig)
    out = Path(snakemake.output.avatar)
    out.mkdir(parents=True, exist_ok=True)
    uv = avatar.texture_coordinates(basis.vertices, rig["left"]["K"], rig["left"]["dist"], tuple(rig["image_size"]))
    displacements = {}
    for name, c in zip(stats.expressions, stats.mean):
        d = coding.synthesize(basis.shapes, c)
        displacements[name] = d
        write_surface(out / f"{name}.ply", basis.vertices + d, basis.faces, point_data={"displacement": d})
        avatar.write_textured_obj(out / f"{name}.obj", basis.vertices + d, basis.faces, uv, image)
        avatar.write_animation(out, basis.vertices, basis.faces, d, name=name)
        print(f"{name}: largest displacement {np.linalg.norm(d, axis=1).max():.2f} mm")
    avatar.plot_avatars(snakemake.output.figure, basis.vertices, basis.faces, displacements,
                        avatar.vertex_grey(uv, image))
