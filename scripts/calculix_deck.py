from facemodes import config as cfg
from facemodes.coding import model_fit
from facemodes.io.fragment import read_fragment
from facemodes.fem.modal_basis import deck_file
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    config = cfg.validate(snakemake.config)
    if "model" in snakemake.input.keys():  # modes.fit: the actor's fitted model over the configuration
        config = model_fit.apply_fragment(config, read_fragment(snakemake.input.model))
    info = deck_file(snakemake.input.mesh, snakemake.output.deck, config)
    print(f"{info['n_nodes']} nodes, {info['n_elements']} {info['element']} elements ({info['element_reason']})")
