name: roof_step
description: A two-level flat roof in a steady 4.5 m/s wind blowing from the low roof toward the high one, with erosion - the snow piles on the low roof against the step
seed: 12
time:   {dt: 0.041667}
domain: {cells: [13, 8, 13], spacing: 4.0, sides: periodic, fixed_layers: [bottom, top]}
air:    {model: grid, cell: 2.0, advection: maccormack}   # 2 m cells: the step is 3 cells high
snow:   {count: 40000, fall_speed: 1.0, reaction: 0.02}
wind:
  - {type: global, velocity: [4.5, 0, 0], relax: 5.0, fraction: 1.0}
buildings:
  - {box: {min: [8, 0, 16], max: [28, 6, 36]}}     # the low roof, 6 m up, 20 m along the wind
  - {box: {min: [28, 0, 16], max: [38, 12, 36]}}   # the high roof, 12 m: a 6 m step facing the wind
cover:  {cell: 1.0, rate: 3.0, accelerate: 60, erosion: {threshold: 5.0}}
camera: {position: [60, 34, 80], lookat: [24, 4, 26], fov: 45}
