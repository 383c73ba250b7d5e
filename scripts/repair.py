from facemodes.config import arguments
from facemodes.surface import repair
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    repaired = repair.repair_file(snakemake.input.neutral, snakemake.output.mesh, log=print,
                                  **arguments({"repair": snakemake.params.repair}, "repair_file"))
    print(repaired.report.to_json())
