from facemodes.report import figures as report
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    actor = snakemake.wildcards.actor
    report.csv_table_html(snakemake.input.table, snakemake.output.page, f"{actor}: accuracy against the phantom's truth (mm)",
                          "quantity: what is compared; where: which nodes; n: how many; RMS and maximum distance, mm.")
