name: drift
description: An 8 m cube in a steady 4.5 m/s wind, an hour of snowfall in a minute, with erosion - drifts in its lee and at its windward face, bare ground where the flow speeds up along its sides
seed: 11
time:   {dt: 0.041667}
domain: {cells: [13, 8, 13], spacing: 4.0, sides: periodic, fixed_layers: [bottom, top]}
# the grid air on 2 m cells (the `accurate` preset's air): at 4 m the cube is two cells wide and its wake a smear
air:    {model: grid, cell: 2.0, advection: maccormack}
snow:   {count: 40000, fall_speed: 1.0, reaction: 0.02}
wind:
  - {type: global, velocity: [4.5, 0, 0], relax: 5.0, fraction: 1.0}   # 0.9 of the erosion threshold in the open
buildings:
  - {box: {min: [18, 0, 22], max: [26, 8, 30]}}
cover:  {cell: 1.0, rate: 3.0, accelerate: 60, erosion: {threshold: 5.0}}
camera: {position: [58, 30, 78], lookat: [24, 2, 26], fov: 45}
