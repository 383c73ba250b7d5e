from facemodes.io.displacements import gather_displacements, read_displacements, write_displacements
from facemodes.io.provenance import provenance
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    d = gather_displacements([read_displacements(p) for p in snakemake.input.takes], provenance(snakemake.config),
                             names=snakemake.input.takes)
    write_displacements(snakemake.output.displacements, d)
    print(f"{len(d.takes)} takes on {d.displacement.shape[1]} nodes")
