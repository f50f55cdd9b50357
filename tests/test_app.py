"""The demo's logic without a window: real-time stepping on a fake clock, the panel as data, and
hundreds of scene switches that leak nothing and never re-initialise Taichi."""
import math
import os

import numpy as np
import pytest
import taichi as ti
import yaml

from taichi_snow import runtime
from taichi_snow.render import window as app
from taichi_snow.render.window import MAX_FRAME_WALL, MAX_STEPS_PER_FRAME, DemoState, RealTime
from taichi_snow.render.ggui import GGUIDrawer

DT = 1.0 / 24
# Each switch builds a Simulation and a drawer in a fresh SNode tree, and Taichi compiles the field
# accessors (from_numpy, scalar writes) of every new tree: ~1 s a switch on the 2-core development
# machine (5 s under load). A leaked tree shows at once in the tree count (2 a switch, and Taichi's
# limit is 512 trees), so the default run switches 24 times; TAICHI_SNOW_SWITCHES=600 runs the long one.
SWITCHES = int(os.environ.get("TAICHI_SNOW_SWITCHES", "24"))
# Air switches of the switch test after its one grid Simulation (each grid Simulation compiles its
# own kernels, ~45 s for its first step on the loaded 2-core machine, so the test builds one and
# never steps it); the tree count shows a leak at once, as for the scene switches.
AIR_SWITCHES = int(os.environ.get("TAICHI_SNOW_AIR_SWITCHES", "6"))
BIG_SNOW = 200_000      # flakes of one scene, so that a leaked Simulation or drawer shows in the RSS


class FakeClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def frames(rt, clock, seconds, fps, dt=DT, paused=False):
    """Run `seconds` of frames at `fps` and return the steps of each."""
    out = []
    for _ in range(int(round(seconds * fps))):
        clock.now += 1.0 / fps
        out.append(rt.steps(dt, paused))
    return out


def test_steps_follow_the_clock_at_any_frame_rate():
    for fps in (30, 60, 144, 7):
        clock = FakeClock()
        rt = RealTime(1.0, clock)
        steps = frames(rt, clock, 4.0, fps)
        assert abs(sum(steps) * DT - 4.0) <= DT + 1e-9             # 4 s of wall time: 4 s simulated
        assert max(steps) <= math.ceil(DT ** -1 / fps) + 1
        assert rt.ratio == pytest.approx(1.0, abs=DT) and not rt.behind
        if fps > 24:
            assert 0 in steps                                        # some frames owe no step yet


def test_the_remainder_carries_over():
    clock = FakeClock()
    rt = RealTime(1.0, clock)
    wall = 0.0
    for _ in range(50):
        clock.now += 0.03
        wall += 0.03
        rt.steps(DT)
    total = sum(frames(rt, clock, 0, 1))                              # nothing more
    assert total == 0
    clock2 = FakeClock()
    rt2 = RealTime(1.0, clock2)
    done = 0
    for k in range(1, 51):
        clock2.now += 0.03
        done += rt2.steps(DT)
        assert done == math.floor(k * 0.03 / DT + 1e-9)               # never drifts from the clock


def test_speed_scales_simulated_time():
    for speed in (0.25, 2.0):
        clock = FakeClock()
        rt = RealTime(speed, clock)
        steps = frames(rt, clock, 3.0, 60)
        assert abs(sum(steps) * DT - 3.0 * speed) <= DT + 1e-9
        assert rt.ratio == pytest.approx(speed, abs=DT)


def test_a_slow_machine_falls_behind_instead_of_spiralling():
    clock = FakeClock()
    rt = RealTime(1.0, clock)
    steps = frames(rt, clock, 5.0, 2)                                # 0.5 s frames: over the wall cap
    assert steps == [int(MAX_FRAME_WALL / DT + 1e-9)] * 10           # each frame credits 0.25 s, no more
    assert rt.behind and rt.capped and rt.ratio == pytest.approx(0.5, abs=0.01)
    assert "BEHIND" in rt.describe()
    fast = RealTime(4.0, clock)                                      # 4x at 4 fps: 24 steps owed a frame
    steps = frames(fast, clock, 3.0, 4)
    assert max(steps) == MAX_STEPS_PER_FRAME and fast.behind
    steps = frames(fast, clock, 2.0, 60)                             # the machine keeps up again
    assert max(steps) <= 4 and not fast.behind and "BEHIND" not in fast.describe()


def test_pause_owes_nothing():
    clock = FakeClock()
    rt = RealTime(1.0, clock)
    assert sum(frames(rt, clock, 2.0, 60, paused=True)) == 0
    assert frames(rt, clock, 1.0 / 60, 60) == [0]                    # no burst after the pause


def scenes(tmp_path):
    """Four small scenes in one folder: plain, a building, a mover with reaction, and a broken one."""
    base = {"domain": {"cells": [6, 4, 6], "spacing": 2.0}, "snow": {"count": 20, "reaction": 0.0}}
    docs = {
        "a_plain": {**base, "name": "plain"},
        "b_building": {**base, "name": "building",
                       "buildings": [{"box": {"min": [4, 0, 4], "max": [8, 4, 8]}}],
                       "wind": [{"type": "global", "velocity": [-2.0, 0.0, 0.0], "relax": 1.0, "fraction": 0.2}]},
        "c_mover": {**base, "name": "mover", "snow": {"count": BIG_SNOW, "reaction": 0.1},
                    "movers": [{"path": [[2, 4, 6], [10, 4, 6]], "speed": 2.0}]},
    }
    for name, doc in docs.items():
        (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(doc))
    (tmp_path / "d_broken.yaml").write_text("name: broken\nsnow: {count: -1}\n")
    return sorted(tmp_path.glob("*.yaml"))


def labels(rows, kind):
    return [r[1] for r in rows if r[0] == kind]


def test_panel_shows_compiled_out_controls_as_off(tmp_path):
    paths = scenes(tmp_path)
    state = DemoState(paths[0], clock=FakeClock())
    try:
        rows = state.panel_rows()
        assert "reaction: off in this scene (compiled out)" in labels(rows, "text")
        assert "wind: off in this scene (compiled out)" in labels(rows, "text")
        assert "reaction" not in labels(rows, "slider") and "wind strength" not in labels(rows, "slider")
        state.key("3")                                                # the mover scene reacts
        rows = state.panel_rows()
        assert "reaction" in labels(rows, "slider")
        assert not any("reaction: off" in t for t in labels(rows, "text"))
        slider = next(r for r in rows if r[0] == "slider" and r[1] == "reaction")
        slider[6](0.15)
        assert float(state.sim.snow.alpha_b[None]) == pytest.approx(0.15)
        state.key("2")                                                # the building scene has wind
        rows = state.panel_rows()
        wind = next(r for r in rows if r[0] == "slider" and r[1] == "wind strength")
        wind[6](2.0)
        assert float(state.sim.wind.strength[None]) == pytest.approx(2.0)
    finally:
        state.close()


def test_demo_state_steps_with_the_clock(tmp_path):
    paths = scenes(tmp_path)
    clock = FakeClock()
    state = DemoState(paths[0], clock=clock, speed=2.0)
    try:
        dt = state.sim.dt
        for _ in range(30):
            clock.now += 1.0 / 30
            state.advance()
        assert state.sim.steps_done * dt == pytest.approx(2.0, abs=dt)   # 1 s of wall at 2x
        state.key(" ")                                               # paused: the clock owes nothing
        clock.now += 5.0
        assert state.advance() == 0
        state.key(" ")
        clock.now += 1.0 / 30
        assert state.advance() <= 1
    finally:
        state.close()


def test_scene_switches_leak_nothing_and_never_reinit(tmp_path, monkeypatch):
    """SWITCHES scene switches and resets in one process, each with its GGUI drawer's fields (no
    window needed): the SNode trees stay bounded (Taichi allows 512 a process), and so does the
    memory (a leaked mover scene would keep ~17 MB: 200k flakes' state and the drawer's copies; the
    rest of the growth is Taichi's compiled accessors, ~3 MB a switch); a broken scene leaves the
    current one running, and Taichi is never re-initialised."""
    paths = scenes(tmp_path)
    calls = []
    monkeypatch.setattr(ti, "reset", lambda *a, **k: calls.append("reset"))
    monkeypatch.setattr(ti, "init", lambda *a, **k: calls.append("init"))
    prog = ti.lang.impl.get_runtime().prog
    state = DemoState(paths[0], clock=FakeClock(), make_drawer=GGUIDrawer)
    try:
        keys = "123r"
        trees, rss = [], []
        for k in range(SWITCHES):
            state.key(keys[k % len(keys)])
            if k == min(8, SWITCHES // 4):
                trees.append(prog.get_snode_tree_size())
                rss.append(_rss_mb())
        trees.append(prog.get_snode_tree_size())
        rss.append(_rss_mb())
        assert state.loads == SWITCHES + 1
        assert trees[1] <= trees[0] + 2, trees                       # freed trees are reused
        per_switch = (rss[1] - rss[0]) / (SWITCHES - 1 - min(8, SWITCHES // 4))
        assert per_switch < 10.0, rss    # a leaked 200k-flake mover scene keeps ~17 MB; measured 3-6 MB
        state.key("4")                                               # the broken scene: the last one stays
        assert "snow.count" in state.message and state.loads == SWITCHES + 1
        assert state.sim.scene.name in ("plain", "building", "mover")
        state.sim.step(2)
        assert state.sim.stats()["finite"]
    finally:
        state.close()
    assert calls == []
    assert runtime.on_cpu()


def _rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2 ** 20


def row(rows, kind, label):
    return next(r for r in rows if r[0] == kind and r[1] == label)


def test_air_switch_rebuilds_the_scene_and_resets_keep_it(tmp_path):
    """The panel's air buttons rebuild the current scene on another model (the old Simulation and
    drawer closed: the SNode trees stay bounded over many switches); a reset keeps the choice, a
    scene switch takes the file's model; on grid air the slice slider moves the drawn slice."""
    from taichi_snow.render import Camera
    from taichi_snow.render.canvas import CanvasRenderer
    paths = scenes(tmp_path)
    state = DemoState(paths[1], clock=FakeClock(), make_drawer=lambda sim: CanvasRenderer(sim, 160, 90))
    prog = ti.lang.impl.get_runtime().prog
    try:
        rows = state.panel_rows()
        assert "air model: particles" in labels(rows, "text")
        assert labels(rows, "button")[-2:] == ["air: grid", "air: none"]
        assert "wind slice: off in this scene (no grid air)" in labels(rows, "text")
        row(rows, "button", "air: none")[2]()
        assert state.sim.scene.air.model == "none" and state.sim.air.name == "none"
        assert state.loads == 2 and state.views == 1                  # rebuilt; the camera stays
        rows = state.panel_rows()
        assert "air particles: off in this scene (none)" in labels(rows, "text")
        assert "repulsion alpha" not in labels(rows, "slider") and "air: particles" in labels(rows, "button")
        state.key("r")                                                # a reset keeps the panel's model
        assert state.sim.scene.air.model == "none" and state.views == 2
        state.key("1")                                                # another scene: the file's model
        assert state.sim.scene.air.model == "particles" and state.air_model is None
        state.key("2")
        assert state.set_air("grid") and state.sim.air.name == "grid"
        rows = state.panel_rows()
        assert any(t.startswith("air: grid 6 x 4 x 6") for t in labels(rows, "text"))
        slider = row(rows, "slider", "slice height (m)")
        assert slider[3] == pytest.approx(2.0) and slider[5] == pytest.approx(8.0)   # half the block; the top
        cam = Camera.for_scene(state.scene)
        seen = []
        for height in (1.0, 7.0):
            slider[6](height)
            assert state.options.slice_height == height
            img = state.drawer.render(cam, state.options)
            seen.append((state.drawer.last_slice["y"], img))
        assert [y for y, _ in seen] == [pytest.approx(1.0), pytest.approx(7.0)]   # cell centres, h = 2 m
        assert not np.array_equal(seen[0][1], seen[1][1])
        with pytest.raises(ValueError, match="unknown air model"):
            state.set_air("fluid")
        trees = [prog.get_snode_tree_size()]                          # the grid's Simulation and drawer live
        for k in range(AIR_SWITCHES):
            assert state.set_air(("particles", "none")[k % 2])
        trees.append(prog.get_snode_tree_size())
        assert trees[1] <= trees[0], trees                            # the grid's trees were freed, and reused
        state.sim.step(2)
        assert state.sim.stats()["finite"]
    finally:
        state.close()


def test_panel_shows_the_cover_and_its_toggle(tmp_path):
    """A scene with a cover: its mean and max depth (as stats() gives them) and a toggle; a scene
    without one: a line saying so."""
    base = {"domain": {"cells": [4, 3, 4], "spacing": 2.0}, "snow": {"count": 20, "reaction": 0.0},
            "air": {"model": "none"}}
    (tmp_path / "a_cover.yaml").write_text(yaml.safe_dump({**base, "name": "cover", "cover": {"cell": 1.0}}))
    (tmp_path / "b_bare.yaml").write_text(yaml.safe_dump({**base, "name": "bare"}))
    state = DemoState(tmp_path / "a_cover.yaml", clock=FakeClock())
    try:
        c = state.sim.cover
        depth = np.zeros(c.shape)
        depth[1:3, 2:5] = 0.12
        c.top.from_numpy(np.round(depth / c.dq).astype(np.int32))
        rows = state.panel_rows()
        st = state.sim.stats()
        line = f"cover: mean {100 * st['cover_mean_depth_m']:.1f} cm  max {100 * st['cover_max_depth_m']:.1f} cm"
        assert line in labels(rows, "text") and st["cover_max_depth_m"] == pytest.approx(0.12, rel=1e-3)
        toggle = next(r for r in rows if r[0] == "checkbox" and r[1] == "snow cover")
        assert toggle[2] == "show_cover" and state.options.show_cover
        state.key("2")
        rows = state.panel_rows()
        assert "snow cover: off in this scene (no cover: section)" in labels(rows, "text")
        assert not any(t.startswith("cover:") for t in labels(rows, "text"))
    finally:
        state.close()


def test_the_frame_times_add_up_to_the_frame():
    """The panel's frame line: sim + draw + present + other is the frame's time, each a moving average."""
    from taichi_snow.render.window import FrameTimes
    t = FrameTimes()
    for _ in range(200):                      # a steady frame: 20 + 5 + 70 + 2 ms
        for part, s in (("sim", 0.020), ("draw", 0.005), ("present", 0.070), ("other", 0.002)):
            t.add(part, s)
    assert t.ms == pytest.approx({"sim": 20.0, "draw": 5.0, "present": 70.0, "other": 2.0}, rel=1e-6)
    assert t.describe() == "frame    97 ms = sim 20 + draw 5 + present 70 + other 2"
