from facemodes import report
from facemodes.modes_file import read_modes
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    basis = read_modes(snakemake.input.modes)
    report.plot_mode_shapes(basis, snakemake.output.shapes)
    report.plot_frequencies(basis, snakemake.output.frequencies, label=snakemake.wildcards.actor)
