"""The snow cover (scene section `cover:`): snow that lands and stays on the ground and on roofs.

budget.py says, in NumPy, how much snow each flake carries; surface.py holds the height map and
runs the landing, the deposit and the sliding in Taichi kernels.
"""
