from facemodes.io.rig import read_rig
from facemodes.report import figures as report
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    report.plot_calibration(read_rig(snakemake.input.rig), snakemake.output.figure)
