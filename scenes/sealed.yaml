name: sealed
description: The four sides are fixed and snow falls only near the centre; it drags the air down, which spreads along the ground, so the snow fans out like a skirt (seed 3.2.6)
seed: 6
time:   {dt: 0.041667, substeps: 1}
domain: {cells: [13, 8, 13], spacing: 4.0, sides: walls, fixed_layers: [bottom, top]}
air:    {model: particles, reach: 2.0, repulsion: 2.0, viscosity: 1.0,
         smagorinsky: 0.17}   # on --air grid: subgrid eddies disperse the flakes (Lilly's C_s; scenes/README)
snow:   {count: 1000, reach: 1.0, fall_speed: 1.0, reaction: 0.03,   # the column is dense: alpha_b b sum(w2) dt must stay well below 1
         spawn: {min: [23, 28, 23], max: [29, 32, 29]}, initial: column}
