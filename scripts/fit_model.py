from facemodes import config as cfg
from facemodes.coding import model_fit
from facemodes.io.displacements import read_displacements
from facemodes.io.mesh import check_surface, read_surface
from facemodes.io.modes import mesh_sha256
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    config = cfg.validate(snakemake.config)
    vertices, faces = read_surface(snakemake.input.mesh)
    check_surface(vertices, faces, snakemake.input.mesh, need_border=True)
    d = read_displacements(snakemake.input.displacements, n_vertices=len(vertices),
                           mesh_sha256=mesh_sha256(vertices, faces), against=snakemake.input.mesh)
    ks = [k for k in (20, 50, 100, 200) if k <= config["modes"]["n_modes"]] or [config["modes"]["n_modes"]]
    fit = model_fit.fit_model(vertices, faces, d.displacement, d.valid, d.expressions, config, ks=ks, log=print)
    model_fit.write_fragment(snakemake.output.model, fit, source=snakemake.wildcards.actor)
    curves = model_fit.compare(vertices, faces, d.displacement, d.valid,
                               {model_fit.fitted_label(fit): fit.config, "default model": config,
                                "package 0.2's model (1 mm, upper 3 mm)":
                                    model_fit.apply_fragment(config, model_fit.PACKAGE_0_2_MODEL)},
                               sorted({5, 10, *ks}), expressions=d.expressions)
    model_fit.plot_comparison(sorted({5, 10, *ks}), curves, snakemake.output.figure,
                              title=f"{snakemake.wildcards.actor}: coding error against k",
                              note=fit.softening.get("regime"))
    print(f"fitted {fit.params}; held out: {fit.cross_validated}; basis: {fit.softening.get('chosen')}")
    if fit.softening.get("regime"):
        print(fit.softening["regime"])
