from pathlib import Path

from facemodes.config import arguments
from facemodes.measure import track
from facemodes.io.provenance import provenance
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    result = track.measure_take(snakemake.input.rig, Path(snakemake.input.grid).parent, snakemake.input.left,
                                snakemake.input.right, snakemake.output.take, attrs=provenance(snakemake.config),
                                log=print, **arguments({"measure": snakemake.params.measure}, "measure_take"))
