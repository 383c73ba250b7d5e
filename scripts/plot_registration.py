from facemodes.io.correspondence import read_correspondence
from facemodes.report import figures
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    c = read_correspondence(snakemake.input.correspondence)
    figures.plot_registration(c, snakemake.output.figure, title=f"Template registered onto {snakemake.wildcards.actor}")
