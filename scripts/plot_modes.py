from facemodes import report
from facemodes.atomic import replacing_all
from facemodes.modes_file import read_modes
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    basis = read_modes(snakemake.input.modes)
    with replacing_all(snakemake.output.shapes, snakemake.output.frequencies) as (shapes, frequencies):  # one set
        report.plot_mode_shapes(basis, shapes)
        report.plot_frequencies(basis, frequencies, label=snakemake.wildcards.actor)
