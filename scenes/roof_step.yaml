name: roof_step
description: A low flat roof against a taller building, the wind blowing from the low roof toward the step (a boundary-layer wind of 4 m/s at 10 m over snow), an hour of snowfall in a minute, with erosion - the snow piles on the low roof against the step, and the high roof's windward edge is scoured
seed: 12
time:   {dt: 0.041667}
# 96 m along the wind, 32 m high, 56 m across: periodic
domain: {cells: [24, 8, 14], spacing: 4.0, sides: periodic}
# 1 m cells: 8 across the 8 m step
air:    {model: grid, cell: 1.0, advection: maccormack}
snow:   {count: 400000, fall_speed: 1.0}
wind:
  # u* = 0.15 m/s over z0 = 2e-4 m (snow): 0.8 of the erosion threshold in the open
  - {type: boundary_layer, speed: 4.0, height: 10.0, roughness: 2.0e-4}
buildings:
  - {box: {min: [16, 0, 18], max: [40, 4, 38]}}    # the low roof, 4 m up, 24 m along the wind
  - {box: {min: [40, 0, 18], max: [52, 12, 38]}}   # the high roof, 12 m: an 8 m step facing the wind
cover:  {cell: 1.0, rate: 3.0, accelerate: 60, erosion: {friction_threshold: 0.19}}
camera: {position: [84, 38, 88], lookat: [36, 4, 28], fov: 45}
