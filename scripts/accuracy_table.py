from facemodes.io.csv import write_table_page
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    actor = snakemake.wildcards.actor
    write_table_page(snakemake.input.table, snakemake.output.page, f"{actor}: accuracy against the phantom's truth (mm)",
                     "quantity: what is compared; where: which nodes; n: how many; RMS and maximum distance, mm.")
