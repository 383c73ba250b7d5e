from pathlib import Path

from facemodes.measure import track
from facemodes.io.provenance import provenance
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    m = snakemake.params.measure
    result = track.measure_take(snakemake.input.rig, Path(snakemake.input.grid).parent, snakemake.input.left,
                                snakemake.input.right, snakemake.output.take, radius=m["subset_radius_px"],
                                zncc_min=m["zncc_min"], attrs=provenance(snakemake.config), log=print)
