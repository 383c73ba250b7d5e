from facemodes.report import figures as report
from facemodes.io.atomic import replacing_all
from facemodes.io.modes import read_modes
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    basis = read_modes(snakemake.input.modes)
    with replacing_all(snakemake.output.shapes, snakemake.output.frequencies) as (shapes, frequencies):  # one set
        report.plot_mode_shapes(basis, shapes)
        report.plot_frequencies(basis, frequencies, label=snakemake.wildcards.actor)
