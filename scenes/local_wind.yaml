name: local_wind
description: Only the air inside a central box is pushed; the wind there grows over time (seed 3.2.3)
seed: 3
time:   {dt: 0.041667, substeps: 1}
domain: {cells: [13, 8, 13], spacing: 4.0, sides: periodic, fixed_layers: [bottom, top]}
air:    {model: particles, reach: 2.0, repulsion: 2.0}
snow:   {count: 1000, reach: 1.0, fall_speed: 1.0, reaction: 0.05}
wind:
  - {type: local, box: {min: [16, 4, 16], max: [36, 20, 36]}, velocity: [0, 0, 6.0], relax: 4.0,
     gust: {period: 6.0, amplitude: 0.3}}
