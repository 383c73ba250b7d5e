from facemodes.surface import repair
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    r = snakemake.params.repair
    repaired = repair.repair_file(snakemake.input.neutral, snakemake.output.mesh, target_nodes=r["target_nodes"],
                                  max_hole_fraction=r["max_hole_fraction"], crop_radius_mm=r["crop_radius_mm"],
                                  log=print)
    print(repaired.report.to_json())
