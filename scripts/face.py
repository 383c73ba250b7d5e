from facemodes import face
from facemodes.mesh import write_surface
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    vertices, faces = face.face_mesh(snakemake.params.nodes, face.actor_shape(snakemake.params.seed))
    write_surface(snakemake.output.mesh, vertices, faces)
    print(f"{snakemake.wildcards.actor}: {len(vertices)} nodes, {len(faces)} triangles")
