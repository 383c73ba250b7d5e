from facemodes.coding import projection as coding
from facemodes.report import figures as report
from facemodes.io.atomic import replacing
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    p, takes = coding.read_coordinates(snakemake.input.coordinates)
    names = [t.split("/")[0] for t in takes]
    accuracy, confusion, order = coding.leave_one_take_out(p.coordinates, names)
    lines = ["true," + ",".join(order)] + [f"{t}," + ",".join(str(c) for c in row) for t, row in zip(order, confusion)]
    with replacing(snakemake.output.table) as tmp:
        tmp.write_text(f"# leave-one-take-out accuracy {accuracy:.4f}\n" + "\n".join(lines) + "\n")
    report.plot_confusion(confusion, order, snakemake.output.figure)
    print(f"leave-one-take-out accuracy: {100 * accuracy:.1f} %")
