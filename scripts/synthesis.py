from pathlib import Path

import numpy as np

from facemodes.coding import projection as coding
from facemodes.measure import calibrate
from facemodes.report import avatar, gltf as avatar_gltf, viewer
from facemodes.io.displacements import read_displacements
from facemodes.io.modes import read_modes
from facemodes.measure.reconstruct import read_image_pair
from facemodes.scripting import logged
from facemodes.io.semantic import read_semantic

with logged(snakemake.log[0]):
    basis = read_modes(snakemake.input.modes)
    names, principal, semantic_shapes = read_semantic(snakemake.input.semantic)
    d = read_displacements(snakemake.input.displacements, n_vertices=len(basis.vertices),
                           mesh_sha256=basis.provenance["mesh_sha256"], against=f"{snakemake.input.modes}'s mesh")
    rig = calibrate.read_rig(snakemake.input.rig)
    M = basis.mass_translational
    # The best coding the actor has: its semantic basis, whose first E vectors span its E mean expressions.
    body = avatar.semantic_avatar(names, principal, semantic_shapes, M, d.displacement, d.valid, d.takes)
    natural = coding.synthesize(basis.shapes, coding.project(basis.shapes, M, principal).coordinates)
    for e, name in enumerate(body.expressions):
        print(f"{name}: {body.n_coordinates} semantic coordinates, largest displacement "
              f"{np.linalg.norm(body.displacement[e], axis=1).max():.2f} mm (measured mean "
              f"{np.linalg.norm(principal[e], axis=1).max():.2f} mm; {basis.n_modes} natural modes "
              f"{np.linalg.norm(natural[e], axis=1).max():.2f} mm), error {100 * body.error[e]:.2f} %")
    print(f"takes coded with {body.n_coordinates} semantic coordinates: median error "
          f"{100 * np.median(body.take_residual):.1f} %")

    # The FE mesh is in the left camera's frame: the calibrated left camera maps the neutral image onto it.
    image, _ = read_image_pair(snakemake.input.left, snakemake.input.right, rig, snakemake.input.rig)
    out = Path(snakemake.output.avatar)
    out.mkdir(parents=True, exist_ok=True)
    uv = avatar.texture_coordinates(basis.vertices, rig["left"]["K"], rig["left"]["dist"], tuple(rig["image_size"]))
    avatar.write_texture(out / "texture.png", image)
    grey = avatar.vertex_grey(uv, image)
    for e, name in enumerate(body.expressions):
        field = body.displacement[e]
        avatar.write_avatar_ply(out / f"{name}.ply", basis.vertices, basis.faces, field)
        avatar.write_textured_obj(out / f"{name}.obj", basis.vertices + field, basis.faces, uv, out / "texture.png")
        avatar.write_animation(out, basis.vertices, basis.faces, field, name=name,
                               note=f"{body.n_coordinates} semantic coordinates")
        avatar.write_front_view(out / f"{name}.png", basis.vertices, basis.faces, grey, field)
    avatar.plot_avatars(snakemake.output.figure, basis.vertices, basis.faces, body, grey)
    avatar.plot_fields(snakemake.output.fields, basis.vertices, basis.faces, body, d.displacement, d.valid)
    glb = avatar_gltf.write_glb(snakemake.output.glb, basis.vertices, basis.faces, uv, image, body.targets, names,
                                {name: body.coordinates[e] for e, name in enumerate(names)},
                                avatar.gltf_extras(body))
    viewer.write_viewer(snakemake.output.viewer, glb, f"facemodes avatar: {snakemake.wildcards.actor}")
