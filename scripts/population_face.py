from facemodes.io.provenance import provenance
from facemodes.surface import population
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    face = population.population_face_file(snakemake.input.template, snakemake.input.correspondences,
                                           snakemake.output.mesh, attrs=provenance(snakemake.config))
    print(f"the population's face: the mean of {len(snakemake.input.correspondences)} actors, {len(face)} nodes")
