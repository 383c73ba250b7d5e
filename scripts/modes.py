from facemodes import config as cfg
from facemodes.coding import model_fit
from facemodes.io.atomic import replacing_all
from facemodes.fem.modal_basis import build_modal_basis, needs_takes
from facemodes.io.mesh import read_face_surface
from facemodes.io.displacements import read_displacements_files
from facemodes.io.modes import mesh_sha256, write_modes, write_vtu
from facemodes.io.provenance import provenance
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    # The sections this rule declares as params (so that changing one reruns it), over the rest of the config.
    p = snakemake.params
    config = cfg.validate({**snakemake.config, "modes": p.modes, "material": p.material, "thickness": p.thickness})
    if "model" in snakemake.input.keys():  # modes.fit: the actor's fitted model over the configuration
        config = model_fit.apply_fragment(config, model_fit.read_fragment(snakemake.input.model))
    vertices, faces = read_face_surface(snakemake.input.mesh, need_border=config["modes"]["boundary"] != "free")
    takes = None
    if needs_takes(config):  # softened along the actor's takes, or learning directions from them
        d = read_displacements_files([snakemake.input.displacements], len(vertices), mesh_sha256(vertices, faces),
                                     snakemake.input.mesh)
        takes = d.displacement * d.valid[..., None]
    basis = build_modal_basis(vertices, faces, config, log=print, deformations=takes)
    with replacing_all(snakemake.output.modes, snakemake.output.vtu) as (modes_tmp, vtu_tmp):  # one set
        write_modes(modes_tmp, basis, provenance(config, mesh_file=snakemake.input.mesh))
        write_vtu(vtu_tmp, basis)
    print(f"{basis.n_modes} modes, {basis.frequency_hz.min():.3g} to {basis.frequency_hz.max():.3g} Hz")
