from facemodes.io.provenance import provenance
from facemodes.surface import population
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    share = population.carry_file(snakemake.input.correspondence, snakemake.input.mesh,
                                  snakemake.input.displacements, snakemake.output.displacements,
                                  snakemake.wildcards.actor, attrs=provenance(snakemake.config))
    print(f"{100 * share:.0f} % of the template's nodes measured over the takes")
