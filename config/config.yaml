# facemodes configuration: every key is described, with its default, in src/facemodes/config.schema.yaml.
# Units: millimetres, seconds, hertz; MPa and t/mm^3 for the material.
#
# dataset: null runs on the embedded phantom (face.actors, phantom.*); set it to a capture session on disk
# (layout in docs/measurement-files.md), and optionally takes: config/takes.tsv to list its takes.
dataset: null
face:
  actors: [actor1, actor2]
phantom:
  seed: 0
  takes: 3
  image_size: [640, 512]
  noise: 1.0
  boards: 15
measure:
  step_px: 4
  subset_radius_px: 8
repair:
  target_nodes: 3000
modes:
  n_modes: 50
  solver: scipy
  boundary: clamped
thickness:
  # The fitted default (docs/modal-basis.md): 50 mm, 25 mm about the mouth (the schema's thickness.regions).
  default_mm: 50.0
  upper_mm: null
  above_nose_tip_mm: 5.0
  # up and front: found from each face (docs/modal-basis.md); a measured face is in the left camera's frame.
