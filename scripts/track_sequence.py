from pathlib import Path

from facemodes.config import arguments
from facemodes.measure import compiled, track
from facemodes.io.provenance import provenance
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    compiled.limit_threads(snakemake.threads)
    frames = list(zip(snakemake.input.left, snakemake.input.right))
    n = track.measure_sequence(snakemake.input.rig, Path(snakemake.input.grid).parent,
                               Path(snakemake.input.left[0]).parent, snakemake.output.take, snakemake.params.fps,
                               attrs=provenance(snakemake.config), log=print, frames=frames,
                               **arguments({"measure": snakemake.params.measure}, "measure_sequence"))
    print(f"{n} frames tracked")
