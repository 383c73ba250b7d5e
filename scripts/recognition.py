from facemodes.coding import projection as coding
from facemodes.report import figures as report
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    accuracy, confusion, order, _ = coding.recognition_file(snakemake.input.coordinates, snakemake.output.table)
    report.plot_confusion(confusion, order, snakemake.output.figure)
    print(f"leave-one-take-out accuracy: {100 * accuracy:.1f} %")
