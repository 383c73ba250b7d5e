from facemodes import config as cfg
from facemodes.coding import projection as coding
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    config = cfg.validate({**snakemake.config, "coding": snakemake.params.coding})
    p, d, _ = coding.project_file(snakemake.input.modes, [snakemake.input.displacement],
                                  snakemake.output.coordinates, config, series=snakemake.output.series)
    print(f"{len(d.takes)} frames coded, residual median {100 * float(sorted(p.residual)[len(p.residual) // 2]):.1f} %")
