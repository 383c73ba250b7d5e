from pathlib import Path

from facemodes.measure import reconstruct
from facemodes.io.provenance import provenance
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    m = snakemake.params.measure
    rec = reconstruct.measure_neutral(snakemake.input.rig, snakemake.input.left, snakemake.input.right,
                                      Path(snakemake.output.mesh).parent, step=m["step_px"],
                                      radius=m["subset_radius_px"], zncc_min=m["zncc_min"], colmap=True,
                                      near_mm=m["near_mm"], far_mm=m["far_mm"], min_coverage=m["min_coverage"],
                                      attrs=provenance(snakemake.config), log=print)
    print(f"{rec.valid.sum()} of {len(rec.valid)} grid points measured")
