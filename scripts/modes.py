from facemodes import config as cfg
from facemodes.coding import model_fit
from facemodes.io.fragment import read_fragment
from facemodes.fem.modal_basis import modes_file, needs_takes
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    # The sections this rule declares as params (so that changing one reruns it), over the rest of the config.
    p = snakemake.params
    config = cfg.validate({**snakemake.config, "modes": p.modes, "material": p.material, "thickness": p.thickness})
    if "model" in snakemake.input.keys():  # modes.fit: the actor's fitted model over the configuration
        config = model_fit.apply_fragment(config, read_fragment(snakemake.input.model))
    # The rule is given the takes whenever the basis might learn from them (a fit may choose one that does not).
    takes = [snakemake.input.displacements] if needs_takes(config) else None
    basis = modes_file(snakemake.input.mesh, snakemake.output.modes, config, takes, vtu=snakemake.output.vtu,
                       log=print)
    print(f"{basis.n_modes} modes, {basis.frequency_hz.min():.3g} to {basis.frequency_hz.max():.3g} Hz")
