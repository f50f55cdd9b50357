"""Exporting a run for other tools (`simulate --export DIR --format ply|npz|usd`, `--cover-obj`).

- frames.py: one file per frame, PLY points or an NPZ of the snapshot;
- usd.py: one USD stage (the extra `usd`: usd-core) with the snow, the air, the buildings, the
  terrain, the camera and the cover as time samples, and the cover as an OBJ mesh.
"""
