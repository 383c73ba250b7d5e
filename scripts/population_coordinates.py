from facemodes import config as cfg
from facemodes.coding import projection as coding
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    config = cfg.validate({**snakemake.config, "coding": snakemake.params.coding})
    p, d, _ = coding.project_file(snakemake.input.modes, [snakemake.input.displacements],
                                  snakemake.output.coordinates, config, table=snakemake.output.table)
    print(f"{len(d.takes)} takes, {p.coordinates.shape[1]} coordinates each")
