from facemodes.report import avatar
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    i, o = snakemake.input, snakemake.output
    avatar.avatar_files(i.modes, i.semantic, i.displacements, i.rig, i.left, i.right, o.avatar, o.glb, o.viewer,
                        o.figure, o.fields, title=f"facemodes avatar: {snakemake.wildcards.actor}", log=print)
