"""Baking a season of snow: a scene run under many winds, on one machine or a Ray cluster, combined into
one cover (`taichi-snow bake`).

- rose.py: the winds (a rose's CSV, or K even directions) and the scene turned and scaled to each;
- one_run.py: one wind's run, in any process, and the scene's hash that keys it;
- driver.py: the runs in this process or as Ray tasks, written as they land, skipped when done;
- combine.py: the runs combined (the expected and the deepest cover, the map, the roofs' loads);
- roofs.py: which building's roof each column is, and the loads on each.
"""
