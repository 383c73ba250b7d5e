from facemodes.coding import projection as coding
from facemodes.config import arguments
from facemodes.io.provenance import provenance
from facemodes.scripting import logged
from facemodes.io.coordinates import write_coordinates

with logged(snakemake.log[0]):
    p, d, basis = coding.project_files(snakemake.input.modes, [snakemake.input.displacement],
                                       **arguments({"coding": snakemake.params.coding}, "project"))
    takes = d.takes
    write_coordinates(snakemake.output.coordinates, p, takes, basis.frequency_hz,
                      provenance(snakemake.config, modes_mesh_sha256=basis.provenance["mesh_sha256"]))
    for take, r, v, c in zip(takes, p.residual, p.valid_fraction, p.condition):
        print(f"{take}: residual {100 * r:.1f} %, valid {100 * v:.0f} %, condition {c:.3g}")
