name: drift
description: An 8 m cube in a boundary-layer wind of 4 m/s at 10 m over snow, an hour of snowfall in a minute, with erosion - the windward pile, the horseshoe scour round the windward corners and along the sides, side drifts beyond it and the lee drift
seed: 11
time:   {dt: 0.041667}
# 80 m along the wind, 24 m high, 56 m across: periodic, the wake 6 H long before it comes round
domain: {cells: [20, 6, 14], spacing: 4.0, sides: periodic}
# the grid air on 1 m cells: 8 cells across the cube's height, as the cube's validation needs
air:    {model: grid, cell: 1.0, advection: maccormack}
# 400 000 flakes: about 100 settle on each 1 m column in the hour, so single columns scatter by ~0.1 h0
snow:   {count: 400000, fall_speed: 1.0}
wind:
  # u* = 0.15 m/s over z0 = 2e-4 m (snow): 0.8 of the erosion threshold in the open, above it where the wind speeds up
  - {type: boundary_layer, speed: 4.0, height: 10.0, roughness: 2.0e-4}
buildings:
  - {box: {min: [24, 0, 24], max: [32, 8, 32]}}
cover:  {cell: 1.0, rate: 3.0, accelerate: 60, erosion: {friction_threshold: 0.19}}
camera: {position: [70, 30, 84], lookat: [30, 2, 28], fov: 45}
