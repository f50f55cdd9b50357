name: global_wind
description: 20% of the air is driven toward a 4 m/s wind to the left; in time all the air follows (seed 3.2.2)
seed: 2
time:   {dt: 0.041667, substeps: 1}
domain: {cells: [13, 8, 13], spacing: 4.0, sides: periodic, fixed_layers: [bottom, top]}
air:    {model: particles, reach: 2.0, repulsion: 2.0}
snow:   {count: 1000, reach: 1.0, fall_speed: 1.0, reaction: 0.05}
wind:
  - {type: global, velocity: [-4.0, 0, 0], relax: 1.0, fraction: 0.2}
