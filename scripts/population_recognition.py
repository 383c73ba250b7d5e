from facemodes.coding import population
from facemodes.report import figures as report
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    accuracy, confusion, order, per_actor, spread = population.population_recognition_file(
        snakemake.input.coordinates, snakemake.output.table, snakemake.output.spread)
    report.plot_confusion(confusion, order, snakemake.output.figure, title="Leave one actor out")
    report.plot_spread(spread, snakemake.output.spread_figure)
    print(f"leave-one-actor-out accuracy: {100 * accuracy:.1f} % (" + ", ".join(
        f"{a} {100 * v:.0f} %" for a, v in per_actor.items()) + ")")
    for e, share in zip(spread.expressions, spread.person_share):
        print(f"{e}: {100 * share:.0f} % of its spread is the person")
