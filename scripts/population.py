from facemodes.io.provenance import provenance
from facemodes.surface import population
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    face, takes = population.population_file(snakemake.input.template, snakemake.input.correspondences,
                                             snakemake.input.takes, snakemake.output.mesh,
                                             snakemake.output.displacements, attrs=provenance(snakemake.config))
    print(f"the population's face: {len(face)} nodes; {len(takes.takes)} takes")
