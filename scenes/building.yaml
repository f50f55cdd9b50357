name: building
description: Global wind to the left around a 5 wide, 1 deep, 5 high block (seed 3.2.4)
seed: 7
time:   {dt: 0.041667, substeps: 1}
domain: {cells: [13, 8, 13], spacing: 4.0, sides: periodic, fixed_layers: [bottom, top]}
air:    {model: particles, reach: 2.0, repulsion: 2.0}
snow:   {count: 1000, reach: 1.0, fall_speed: 1.0, reaction: 0.05, collision_distance: 2.0}
wind:
  - {type: global, velocity: [-4.0, 0, 0], relax: 1.0, fraction: 0.2}
buildings:
  - {box: {min: [24, 0, 16], max: [28, 20, 36]}}   # 1 lattice cell along the wind, 5 across, 5 high
