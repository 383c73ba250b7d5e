from facemodes.surface import repair
from facemodes.io.provenance import provenance
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    fraction = repair.transfer_file(snakemake.input.mesh, snakemake.input.neutral, snakemake.input.take,
                                    snakemake.output.displacements, snakemake.params.name,
                                    max_distance_mm=snakemake.params.repair["max_distance_mm"],
                                    attrs=provenance(snakemake.config))
    print(f"{snakemake.params.name}: {100 * fraction:.0f} % of the FE nodes measured")
