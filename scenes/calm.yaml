name: calm
description: No wind, no reaction; the air stays still and the snow falls straight down (seed 3.2.1)
seed: 1
time:   {dt: 0.041667, substeps: 1}
domain: {cells: [13, 8, 13], spacing: 4.0, sides: periodic, fixed_layers: [bottom, top]}
air:    {model: particles, reach: 2.0, repulsion: 2.0, viscosity: 2.0}   # see scenes/README.md: the bare lattice is unstable
snow:   {count: 1000, reach: 1.0, fall_speed: 1.0, reaction: 0.0}
