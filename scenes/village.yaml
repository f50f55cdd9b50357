name: village
description: Three houses with pitched roofs (mesh buildings) on gentle hills (a heightmap) in a gusty wind, the snow cover on - steep roofs shed their snow, shallow ones keep it, the lee of the hills and the houses holds more
seed: 5
time:   {dt: 0.041667}
domain: {cells: [24, 12, 24], spacing: 2.0, sides: periodic, fixed_layers: [bottom, top]}
air:    {model: grid, cell: 2.0, advection: maccormack}
snow:   {count: 30000, fall_speed: 1.0, reaction: 0.02, collision_distance: 0.25}   # the snow meets the meshes at 0.25 m
wind:
  - {type: global, velocity: [3.5, 0, 1.0], relax: 4.0, fraction: 1.0, gust: {period: 6.0, amplitude: 0.5}}
terrain: {heightmap: village/hills.png, height: 3.0}           # made by tools/make_village.py
buildings:
  - {mesh: village/house_steep.obj, position: [16, -0.3, 26], rotate: 0}     # 50 degree roof: sheds
  - {mesh: village/house_low.obj, position: [33, -0.3, 34], rotate: 30}      # 22 degree roof: keeps its snow
  - {mesh: village/barn.obj, position: [28, -0.3, 20], rotate: -15}          # 35 degree roof
cover:  {cell: 0.5, rate: 3.0, accelerate: 60, erosion: {threshold: 5.0}}
camera: {position: [60, 15, 64], lookat: [25, 2, 25], fov: 45}     # low enough to see the hills
