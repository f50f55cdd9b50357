name: sealed
description: The four sides are fixed and snow falls only near the centre; it drags the air down, which spreads along the ground, so the snow fans out like a skirt (seed 3.2.6)
seed: 6
time:   {dt: 0.041667, substeps: 1, integrator: paper}
domain: {cells: [13, 8, 13], spacing: 4.0, sides: walls, fixed_layers: [bottom, top]}
air:    {model: particles, reach: 2.0, repulsion: 2.0}
snow:   {count: 1000, reach: 1.0, fall_speed: 1.0, reaction: 1.0,
         spawn: {min: [22, 28, 22], max: [30, 32, 30]}, initial: column}
