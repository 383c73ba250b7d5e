from facemodes.coding import projection as coding
from facemodes.io.provenance import provenance
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    p, takes, frequency_hz = coding.gather_coordinates(snakemake.input.takes)
    coding.write_coordinates(snakemake.output.coordinates, p, takes, frequency_hz, provenance(snakemake.config))
    coding.write_coordinates_csv(snakemake.output.table, p, takes)
    print(f"{len(takes)} takes, {p.coordinates.shape[1]} coordinates each")
