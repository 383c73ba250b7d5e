from facemodes import config as cfg
from facemodes.coding import projection as coding
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    config = cfg.validate({**snakemake.config, "coding": snakemake.params.coding})
    p, d, _ = coding.project_file(snakemake.input.modes, [snakemake.input.displacement],
                                  snakemake.output.coordinates, config)
    for take, r, v, c in zip(d.takes, p.residual, p.valid_fraction, p.condition):
        print(f"{take}: residual {100 * r:.1f} %, valid {100 * v:.0f} %, condition {c:.3g}")
