"""Benchmarks (`taichi-snow bench ...`); their results are under docs/results/.

- trade.py: the speed/accuracy trade over the trade points; lee.py: its lee-field metrics;
  cover_trade.py: its cover column, the h/h0 maps of the boundary-layer scenes against the finest run;
- stability.py: the stability map over dt and the repulsion;
- features.py: what each optional feature costs;
- speed.py: raw speed and the phases' profile; roofline.py: each grid phase against its bytes' floor;
  timing.py: median timing helpers;
- solvers.py: the pressure solvers side by side;
- validation.py: the grid air against published results (cavity, cube);
  layer_cube.py: the cube in the boundary-layer wind, through a scene; fetch.py: an empty open fetch
  against the log law;
- drift_pattern.py: a cover map's zones round a box in the field test's terms, and a roof step's drift
  against the codes; snowdrift_cube.py: the snowdrift round a 1 m cube in Tominaga's setup.
"""
