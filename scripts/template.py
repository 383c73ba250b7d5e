from facemodes.surface import registration
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    t = registration.template_file(snakemake.output.mesh, snakemake.params.repair["target_nodes"],
                                   snakemake.params.source)
    print(f"the template ({snakemake.params.source or 'the default'}): {len(t.vertices)} nodes, "
          f"{int(t.in_filled_hole.sum())} in filled openings")
