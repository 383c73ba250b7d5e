from facemodes.io.provenance import provenance
from facemodes.surface import population
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    takes = population.population_takes_file(snakemake.input.template, snakemake.input.mesh, snakemake.input.takes,
                                              snakemake.output.displacements, attrs=provenance(snakemake.config))
    print(f"{len(takes.takes)} takes on the population's face")
