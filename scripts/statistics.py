from facemodes import config as cfg
from facemodes.coding import projection as coding
from facemodes.report import figures as report
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    config = cfg.validate({**snakemake.config, "coding": snakemake.params.coding})
    stats, (order, _, _), (ks, natural, semantic, held_out) = coding.statistics_files(
        snakemake.input.modes, [snakemake.input.displacements], config, snakemake.output.statistics,
        snakemake.output.table, snakemake.output.semantic, projected=snakemake.input.coordinates)
    report.plot_coordinates(stats, snakemake.output.coordinates_figure, snakemake.params.figures["coordinate_modes"])
    report.plot_truncation(ks, {"natural modes": natural, "semantic modes, each take held out": held_out,
                                "semantic modes, in-sample (made from these takes)": semantic},
                           snakemake.output.truncation_figure)
    for line in coding.summary_lines(ks, len(order), natural, semantic, held_out):
        print(line)
