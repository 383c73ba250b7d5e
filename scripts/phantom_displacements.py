from facemodes import expressions, face
from facemodes.displacements import Displacements, write_displacements
from facemodes.mesh import read_surface
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    cfg, seed = snakemake.params.phantom, snakemake.params.seed
    vertices, _ = read_surface(snakemake.input.mesh)
    shape = face.actor_shape(seed)
    fields, takes = [], []
    for name in cfg["expressions"]:
        for take in range(cfg["takes"]):
            fields.append(expressions.displacement(vertices, name, shape, actor_seed=seed, take=take,
                                                   variation=cfg["variation"]))
            takes.append(f"{name}/take{take + 1}")
    write_displacements(snakemake.output.displacements,
                        Displacements(fields, True, takes, {"source": "phantom truth (facemodes.expressions)"}))
    print(f"{len(takes)} takes on {len(vertices)} vertices")
