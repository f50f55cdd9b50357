name: storm
description: Six hours of heavy snowfall (8 cm an hour) in a boundary-layer wind of 4.5 m/s at 10 m over snow, round a barn, a house, a tower and a snow fence, in a minute - a third of a metre on open ground, a metre against the windward walls, drifts in the lees and behind the fence, the ground scoured round the corners
seed: 13
time:   {dt: 0.041667}
# 96 m along the wind, 32 m high, 64 m across: periodic
domain: {cells: [24, 8, 16], spacing: 4.0, sides: periodic}
# 1 m cells: 7-16 across the buildings' heights
air:    {model: grid, cell: 1.0, advection: maccormack}
snow:   {count: 300000, fall_speed: 1.0}
wind:
  # u* = 0.17 m/s over z0 = 2e-4 m (snow): 0.8 of the threshold in the open, above it where the wind speeds up
  - {type: boundary_layer, speed: 4.5, height: 10.0, roughness: 2.0e-4}
buildings:
  - {box: {min: [20, 0, 8], max: [36, 7, 22]}}     # the barn, 16 m along the wind, 7 m high
  - {box: {min: [22, 0, 38], max: [32, 6, 50]}}    # the house, 6 m
  - {box: {min: [54, 0, 28], max: [62, 16, 36]}}   # the tower, 16 m
  - {box: {min: [76, 0, 6], max: [77, 2, 30]}}     # a snow fence, 2 m high, across the wind
cover:  {cell: 1.0, rate: 8.0, accelerate: 360, erosion: {friction_threshold: 0.21}}
# low, upwind of the barn's windward corner: its windward pile, the scour round the corner, the tower beyond
camera: {position: [4, 7, -6], lookat: [26, 0.5, 14], fov: 55}
