from pathlib import Path

from facemodes.capture import camera_effects, phantom
from facemodes.config import arguments
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    p = snakemake.params.phantom
    phantom.write_dataset(Path(snakemake.output.truth).parent, actors=snakemake.params.actors, log=print,
                          camera=camera_effects.from_config(p), **arguments({"phantom": p}, "write_dataset"))
