from facemodes import config as cfg
from facemodes.fem import write_calculix_deck
from facemodes.mesh import read_face_surface
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    config = cfg.validate(snakemake.config)
    vertices, faces = read_face_surface(snakemake.input.mesh, need_border=config["modes"]["boundary"] != "free")
    info = write_calculix_deck(snakemake.output.deck, vertices, faces, config)
    print(f"{info['n_nodes']} nodes, {info['n_elements']} {info['element']} elements")
