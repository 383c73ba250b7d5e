import os

from facemodes import coding, report
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    p, takes = coding.read_coordinates(snakemake.input.coordinates)
    names = [t.split("/")[0] for t in takes]
    accuracy, confusion, order = coding.leave_one_take_out(p.coordinates, names)
    lines = ["true," + ",".join(order)] + [f"{t}," + ",".join(str(c) for c in row) for t, row in zip(order, confusion)]
    tmp = snakemake.output.table + ".tmp"
    with open(tmp, "w") as f:
        f.write(f"# leave-one-take-out accuracy {accuracy:.4f}\n" + "\n".join(lines) + "\n")
    os.replace(tmp, snakemake.output.table)
    report.plot_confusion(confusion, order, snakemake.output.figure)
    print(f"leave-one-take-out accuracy: {100 * accuracy:.1f} %")
