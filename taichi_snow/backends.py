"""The Taichi backends and precisions a Simulation can run on, named once (no Taichi here, so the
command line lists them without starting Taichi; runtime.py maps them to Taichi's)."""
ARCHS = ("cpu", "gpu", "cuda", "vulkan", "metal")
PRECISIONS = ("f32", "f64")
