from facemodes.surface import registration
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    t = registration.template_file(snakemake.output.mesh, snakemake.params.repair["target_nodes"])
    print(f"the default template: {len(t.vertices)} nodes, {int(t.in_filled_hole.sum())} in filled openings")
