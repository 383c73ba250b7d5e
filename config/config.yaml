# facemodes configuration: every key is described, with its default, in src/facemodes/config.schema.yaml.
# Units: millimetres, seconds, hertz; MPa and t/mm^3 for the material.
face:
  actors: [actor1, actor2]
  nodes: 3000
phantom:
  seed: 0
  takes: 3
  image_size: [640, 512]
  noise: 1.0
  boards: 15
modes:
  n_modes: 50
  solver: scipy
  boundary: clamped
thickness:
  default_mm: 1.0
  upper_mm: 3.0
  above_nose_tip_mm: 5.0
