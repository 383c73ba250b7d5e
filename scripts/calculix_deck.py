from facemodes import config as cfg
from facemodes import model_fit
from facemodes.fem import write_calculix_deck
from facemodes.mesh import read_surface
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    vertices, faces = read_surface(snakemake.input.mesh)
    config = cfg.validate(snakemake.config)
    if "model" in snakemake.input.keys():  # modes.fit: the actor's fitted model over the configuration
        config = model_fit.apply_fragment(config, model_fit.read_fragment(snakemake.input.model))
    info = write_calculix_deck(snakemake.output.deck, vertices, faces, config)
    print(f"{info['n_nodes']} nodes, {info['n_elements']} {info['element']} elements")
