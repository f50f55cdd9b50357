"""The seed's particle air (`air.model: particles`), one implementation of the air interface (air/base.py).

- particle_air.py: ParticleAir, the free particles, the repulsion (2.6-2.10), the flakes' drag
  and reaction over snow-air pairs (2.11, 2.13) and the near-surface wind for the cover;
- lattice.py: the initial layout of every particle, in NumPy (free, layers, walls, buildings,
  movers) and the flakes' first positions;
- movers.py: the mover particles, placed on their paths (paths.py) every substep;
- weights.py: the two weight functions w1 (2.1) and w2 (2.3).
"""