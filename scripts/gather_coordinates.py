from facemodes.io.provenance import provenance
from facemodes.scripting import logged
from facemodes.io.coordinates import gather_coordinates, write_coordinates, write_coordinates_csv

with logged(snakemake.log[0]):
    p, takes, frequency_hz = gather_coordinates(snakemake.input.takes)
    write_coordinates(snakemake.output.coordinates, p, takes, frequency_hz, provenance(snakemake.config))
    write_coordinates_csv(snakemake.output.table, p, takes)
    print(f"{len(takes)} takes, {p.coordinates.shape[1]} coordinates each")
