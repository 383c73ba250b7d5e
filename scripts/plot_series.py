from facemodes.report import figures
from facemodes.scripting import logged

# A time series of every mode is unreadable: the first six unless report.coordinate_modes says.
MODES = 6

with logged(snakemake.log[0]):
    time_s, labels, confidence = figures.series_figure_file(snakemake.input.series, snakemake.output.figure,
                                                           snakemake.input.statistics,
                                                           snakemake.params.modes or MODES)
    runs = [(labels[0], time_s[0])] + [(b, t) for a, b, t in zip(labels, labels[1:], time_s[1:]) if a != b]
    print("read as " + ", ".join(f"{name} from {t:.2f} s" for name, t in runs))
