from facemodes import config as cfg
from facemodes.fem import write_calculix_deck
from facemodes.mesh import read_surface
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    vertices, faces = read_surface(snakemake.input.mesh)
    info = write_calculix_deck(snakemake.output.deck, vertices, faces, cfg.validate(snakemake.config))
    print(f"{info['n_nodes']} nodes, {info['n_elements']} {info['element']} elements")
