from facemodes.coding import projection as coding
from facemodes.io.displacements import read_displacements
from facemodes.io.modes import read_modes
from facemodes.io.provenance import provenance
from facemodes.scripting import logged
from facemodes.io.coordinates import write_coordinates

with logged(snakemake.log[0]):
    basis = read_modes(snakemake.input.modes)
    d = read_displacements(snakemake.input.displacement, n_vertices=len(basis.vertices))
    cfg = snakemake.params.coding
    p = coding.project(basis.shapes, basis.mass_translational, d.displacement, d.valid,
                       tikhonov=cfg["tikhonov"], method=cfg["method"])
    write_coordinates(snakemake.output.coordinates, p, d.takes, basis.frequency_hz,
                             provenance(snakemake.config, modes_mesh_sha256=basis.provenance["mesh_sha256"]))
    for take, r, v, c in zip(d.takes, p.residual, p.valid_fraction, p.condition):
        print(f"{take}: residual {100 * r:.1f} %, valid {100 * v:.0f} %, condition {c:.3g}")
