from facemodes import config as cfg
from facemodes.coding import model_fit
from facemodes.fem.modal_basis import write_calculix_deck
from facemodes.io.mesh import read_face_surface
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    config = cfg.validate(snakemake.config)
    if "model" in snakemake.input.keys():  # modes.fit: the actor's fitted model over the configuration
        config = model_fit.apply_fragment(config, model_fit.read_fragment(snakemake.input.model))
    vertices, faces = read_face_surface(snakemake.input.mesh, need_border=config["modes"]["boundary"] != "free")
    info = write_calculix_deck(snakemake.output.deck, vertices, faces, config)
    print(f"{info['n_nodes']} nodes, {info['n_elements']} {info['element']} elements ({info['element_reason']})")
