from facemodes import config as cfg
from facemodes.atomic import replacing_all
from facemodes.fem import build_modal_basis
from facemodes.mesh import read_face_surface
from facemodes.modes_file import write_modes, write_vtu
from facemodes.provenance import provenance
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    config = cfg.validate(snakemake.config)
    vertices, faces = read_face_surface(snakemake.input.mesh, need_border=config["modes"]["boundary"] != "free")
    basis = build_modal_basis(vertices, faces, config, log=print)
    with replacing_all(snakemake.output.modes, snakemake.output.vtu) as (modes_tmp, vtu_tmp):  # one set
        write_modes(modes_tmp, basis, provenance(config, mesh_file=snakemake.input.mesh))
        write_vtu(vtu_tmp, basis)
    print(f"{basis.n_modes} modes, {basis.frequency_hz[0]:.1f} to {basis.frequency_hz[-1]:.1f} Hz")
