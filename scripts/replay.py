from facemodes.report import replay
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    i, o, w = snakemake.input, snakemake.output, snakemake.wildcards
    replay.replay_files(i.modes, i.semantic, i.displacement, i.rig, i.left, i.right, o.glb, o.viewer,
                        i.statistics, i.coordinates, title=f"facemodes replay: {w.actor} {w.expression}/{w.take}",
                        log=print)
