name: mover
description: One controlled air particle crosses the still air; snow near it is pushed and its wake stirs the air (seed 3.2.5)
seed: 5
time:   {dt: 0.041667, substeps: 1}
domain: {cells: [13, 8, 13], spacing: 4.0, sides: periodic, fixed_layers: [bottom, top]}
air:    {model: particles, reach: 2.0, repulsion: 2.0, viscosity: 1.0,   # damps the lattice's own instability, so the wake stands out
         kinematic_viscosity: 2.0}   # on --air grid: damps the stirring of the flakes' reaction, so the wake stands out
snow:   {count: 1000, reach: 1.0, fall_speed: 1.0, reaction: 0.05, collision_distance: 2.0}
movers:
  - {path: [[0, 12, 26], [52, 12, 26]], speed: 8.0, loop: true, radius: 0.0}
