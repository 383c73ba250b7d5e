from pathlib import Path

from facemodes.capture import camera_effects, phantom
from facemodes.scripting import logged

with logged(snakemake.log[0]):
    p = snakemake.params.phantom
    phantom.write_dataset(Path(snakemake.output.truth).parent, seed=p["seed"], actors=snakemake.params.actors,
                          takes=p["takes"], image_size=tuple(p["image_size"]), noise=p["noise"],
                          n_boards=p["boards"], expression_names=p["expressions"], variation=p["variation"],
                          head_motion_deg=p["head_motion_deg"], head_motion_mm=p["head_motion_mm"], log=print,
                          face_model=p["face"], expression_shapes=p["expression_shapes"],
                          camera=camera_effects.from_config(p))
