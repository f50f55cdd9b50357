"""The lid-driven cavity's centreline velocities of Ghia, Ghia & Shin (1982), the reference the grid
air is validated against (taichi_snow.bench.validation, tests/test_grid_validation.py).

Source: U. Ghia, K. N. Ghia and C. T. Shin, "High-Re solutions for incompressible flow using the
Navier-Stokes equations and a multigrid method", J. Comput. Phys. 48 (1982) 387-411:
  Table I:  u / U along the vertical line through the cavity's centre (x = L/2), at the y / L below;
  Table II: v / U along the horizontal line through the centre (y = L/2), at the x / L below.
Their solution is a vorticity-stream function, coupled strongly implicit multigrid one on a uniform
129 x 129 grid (Re = 100 and 1000); the 17 points are grid points of it, listed here from the bottom
wall up (Table I) and from the left wall right (Table II); the lid moves in +x at y = L.

Transcribed from two independent public copies that agree digit for digit except where said:
  - barbagroup/cuIBM, validation-data/cavity-GGS82.txt (Re 100, 1000, 5000, 10000);
  - FlorianRohm/masters_thesis, code/2D/auxiliary/ghiaResults.py (Table I, Re = 100);
  and five further copies in public solvers' test data (Python, C++, Rust, C), all equal to the above.
  The one disagreement: cuIBM gives v(x = 0.5) = 0.02426 at Re = 1000, every other copy 0.02526;
  0.02526 is kept (4 copies to 1). It does not change any error reported here by more than 0.001.
"""
import numpy as np

CITATION = ("Ghia, Ghia & Shin 1982, J. Comput. Phys. 48:387-411, "
            "Tables I and II (129 x 129 grid)")

# Table I: y / L of the points on the vertical centreline, bottom wall to lid.
Y = np.array([0.0000, 0.0547, 0.0625, 0.0703, 0.1016, 0.1719, 0.2813, 0.4531, 0.5000,
              0.6172, 0.7344, 0.8516, 0.9531, 0.9609, 0.9688, 0.9766, 1.0000])

# Table I: u / U at Y.
U = {
    100: np.array([0.00000, -0.03717, -0.04192, -0.04775, -0.06434, -0.10150, -0.15662,
                   -0.21090, -0.20581, -0.13641, 0.00332, 0.23151, 0.68717, 0.73722,
                   0.78871, 0.84123, 1.00000]),
    1000: np.array([0.00000, -0.18109, -0.20196, -0.22220, -0.29730, -0.38289, -0.27805,
                    -0.10648, -0.06080, 0.05702, 0.18719, 0.33304, 0.46604, 0.51117,
                    0.57492, 0.65928, 1.00000]),
}

# Table II: x / L of the points on the horizontal centreline, left wall to right wall.
X = np.array([0.0000, 0.0625, 0.0703, 0.0781, 0.0938, 0.1563, 0.2266, 0.2344, 0.5000,
              0.8047, 0.8594, 0.9063, 0.9453, 0.9531, 0.9609, 0.9688, 1.0000])

# Table II: v / U at X.
V = {
    100: np.array([0.00000, 0.09233, 0.10091, 0.10890, 0.12317, 0.16077, 0.17507, 0.17527,
                   0.05454, -0.24533, -0.22445, -0.16914, -0.10313, -0.08864, -0.07391,
                   -0.05906, 0.00000]),
    1000: np.array([0.00000, 0.27485, 0.29012, 0.30353, 0.32627, 0.37095, 0.33075, 0.32235,
                    0.02526, -0.31966, -0.42665, -0.51550, -0.39188, -0.33714, -0.27669,
                    -0.21388, 0.00000]),
}

REYNOLDS = tuple(sorted(U))
