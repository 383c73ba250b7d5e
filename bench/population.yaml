# The population benchmark's session (bench/population.py): six real-face actors, six expressions, three takes,
# 1280 x 1024, measured on an 8 px grid with 16 px subsets (the demo's grid and subset size in mm at twice the
# resolution). `dataset` is given on the command line (--config dataset=SESSION).
face:
  actors: [actor1, actor2, actor3, actor4, actor5, actor6]
phantom:
  expressions: [smile, sad, surprise, anger, disgust, fear]
  takes: 3
  image_size: [1280, 1024]
measure:
  step_px: 8
  subset_radius_px: 16
