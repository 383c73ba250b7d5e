from facemodes.coding import projection as coding
from facemodes.report import figures as report
from facemodes.io.displacements import read_displacements
from facemodes.io.modes import read_modes
from facemodes.io.provenance import provenance
from facemodes.scripting import logged
from facemodes.io.coordinates import read_coordinates
from facemodes.io.semantic import write_semantic
from facemodes.io.statistics import write_statistics

with logged(snakemake.log[0]):
    basis = read_modes(snakemake.input.modes)
    p, takes = read_coordinates(snakemake.input.coordinates)
    d = read_displacements(snakemake.input.displacements, n_vertices=len(basis.vertices),
                           mesh_sha256=basis.provenance["mesh_sha256"], against=f"{snakemake.input.modes}'s mesh")
    if sorted(takes) != sorted(d.takes):
        raise ValueError(f"{snakemake.input.coordinates} and {snakemake.input.displacements} hold different takes")
    rows = [d.takes.index(t) for t in takes]  # the fields in the coordinates' order of takes
    stats, (order, means, semantic_shapes), (ks, natural, semantic, held_out) = coding.actor_summary(
        basis.shapes, basis.mass_translational, p.coordinates, takes, d.displacement[rows], d.valid[rows])
    write_statistics(snakemake.output.statistics, snakemake.output.table, stats, basis.frequency_hz,
                     provenance(snakemake.config))
    report.plot_coordinates(stats, snakemake.output.coordinates_figure, snakemake.params.figures["coordinate_modes"])
    write_semantic(snakemake.output.semantic, order, means, semantic_shapes, provenance(snakemake.config))
    report.plot_truncation(ks, {"natural modes": natural, "semantic modes, each take held out": held_out,
                                "semantic modes, in-sample (made from these takes)": semantic},
                           snakemake.output.truncation_figure)
    for line in coding.summary_lines(ks, len(order), natural, semantic, held_out):
        print(line)
