from facemodes.report import accuracy
from facemodes.io.csv import ACCURACY_COLUMNS, write_table
from facemodes.io.displacements import read_displacements
from facemodes.io.fe_surface import read_filled_flags
from facemodes.io.mesh import read_surface, read_triangles
from facemodes.io.modes import mesh_sha256
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    actor = snakemake.wildcards.actor
    neutral, _ = read_triangles(snakemake.input.neutral)
    fe_vertices, fe_faces = read_surface(snakemake.input.mesh)
    filled = read_filled_flags(snakemake.input.mesh)
    d = read_displacements(snakemake.input.displacements, n_vertices=len(fe_vertices),
                           mesh_sha256=mesh_sha256(fe_vertices, fe_faces), against=snakemake.input.mesh)
    rows = accuracy.accuracy(snakemake.input.truth, actor, neutral, fe_vertices, filled, d)
    write_table(snakemake.output.table, ACCURACY_COLUMNS, [[r[k] for k in ACCURACY_COLUMNS] for r in rows])
    for r in rows:
        print(f"{r['quantity']}, {r['where']}: RMS {r['rms_mm']:.4f} mm, max {r['max_mm']:.3f} mm (n = {r['n']})")
