from facemodes.report import figures
from facemodes.scripting import logged

# A time series of every mode is unreadable: the first six unless report.coordinate_modes says.
MODES = 6

with logged(snakemake.log[0]):
    time_s, labels, confidence = figures.series_figure_file(snakemake.input.series, snakemake.output.figure,
                                                           snakemake.input.statistics,
                                                           snakemake.params.modes or MODES)
    print(figures.readings(time_s, labels))
