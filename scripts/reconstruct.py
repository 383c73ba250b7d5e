from pathlib import Path

from facemodes.config import arguments
from facemodes.measure import reconstruct
from facemodes.io.provenance import provenance
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    rec = reconstruct.measure_neutral(snakemake.input.rig, snakemake.input.left, snakemake.input.right,
                                      Path(snakemake.output.mesh).parent, colmap=True,
                                      attrs=provenance(snakemake.config), log=print,
                                      **arguments({"measure": snakemake.params.measure}, "measure_neutral"))
    print(f"{rec.valid.sum()} of {len(rec.valid)} grid points measured")
