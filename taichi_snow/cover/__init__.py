"""The snow cover (scene section `cover:`): snow that lands and stays on the ground and on roofs.

- budget.py: how much snow each flake carries, in NumPy (whole quanta, so mass is exact);
- surface.py: the height map, the landing, the deposit and the sliding, in Taichi kernels;
- ceiling.py: the highest surface per tile of columns, so flakes above it skip the landing test;
- erosion.py: the wind lifting the cover and the flakes carrying it downwind (drift);
- maps.py: the h/h0 maps of the cover over the open ground's mean, with building outlines.
"""
