from facemodes import config as cfg
from facemodes.coding import model_fit
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    config = cfg.validate(snakemake.config)
    model_fit.fit_model_file(snakemake.input.mesh, [snakemake.input.displacements], snakemake.output.model, config,
                             **cfg.arguments(config, "fit_model_file"), figure=snakemake.output.figure,
                             title=f"{snakemake.wildcards.actor}: coding error against k",
                             source=snakemake.wildcards.actor, log=print)
