from facemodes.config import arguments
from facemodes.io.provenance import provenance
from facemodes.surface import registration
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    reg = registration.register_file(snakemake.input.template, snakemake.input.mesh, snakemake.output.correspondence,
                                     attrs=provenance(snakemake.config), log=print,
                                     **arguments({"registration": snakemake.params.registration}, "register_file"))
    print(f"{100 * reg.valid.mean():.0f} % of the template's nodes on the measured face, median distance "
          f"{reg.report['median_distance_mm']:.3f} mm")
