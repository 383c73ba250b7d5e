from facemodes.coding import projection as coding
from facemodes.report import figures as report
from facemodes.io.csv import write_table
from facemodes.scripting import logged
from facemodes.io.coordinates import read_coordinates

with logged(snakemake.log[0]):
    p, takes = read_coordinates(snakemake.input.coordinates)
    names = [t.split("/")[0] for t in takes]
    accuracy, confusion, order = coding.leave_one_take_out(p.coordinates, names)
    write_table(snakemake.output.table, ["true", *order], [[t, *row] for t, row in zip(order, confusion.tolist())],
                comment=f"leave-one-take-out accuracy {accuracy:.4f}")
    report.plot_confusion(confusion, order, snakemake.output.figure)
    print(f"leave-one-take-out accuracy: {100 * accuracy:.1f} %")
