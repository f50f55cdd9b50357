"""Quality presets and the per-step budget, both picked from the measured trade (bench/trade.json).

A preset names a point of `taichi-snow bench trade`; applying it applies that point's knobs
(integrator, substeps, air spacing over the same domain) to a scene.
"""
import json
from pathlib import Path

from .bench.trade import POINTS, REFERENCE, configure

TRADE_JSON = Path(__file__).resolve().parents[1] / "bench" / "trade.json"
PRESETS = {   # chosen from the measured Pareto front; see README "Presets"
    "fast": "seed: paper, 4 m, 1 substep",
    "balanced": "stable, 4 m",
    "accurate": "stable, 2 m",
}
_KNOBS = dict(POINTS + [REFERENCE])


def apply(scene, quality):
    """The scene with the preset's knobs; precision is left to the Simulation."""
    if quality is None:
        return scene
    knobs = {k: v for k, v in _KNOBS[PRESETS[quality]].items() if k != "precision"}
    return configure(scene, knobs)


def load_trade(path=TRADE_JSON):
    if not Path(path).exists():
        raise FileNotFoundError(f"{path} is missing: run `taichi-snow bench trade --json {path}` first")
    return json.loads(Path(path).read_text())


def pick_for_budget(scene, budget_ms, path=TRADE_JSON, arch="cpu", say=print):
    """The most accurate measured point (lowest lee error) whose cost, rescaled to this machine
    and this scene by timing the seed configuration here, fits budget_ms per step."""
    from .simulation import Simulation
    from .bench.timing import time_steps
    trade = load_trade(path)
    pts = [p for p in trade["points"] if p["name"] != trade["reference"] and p["knobs"].get("air") != "none"]
    seed_pt = next(p for p in pts if p["name"] == PRESETS["fast"])
    sim = Simulation(configure(scene, {}), arch=arch)
    _, here_ms, _ = time_steps(sim, steps=10, repeats=5)
    sim.close()
    scale = here_ms / seed_pt["ms_per_step"]
    fits = [p for p in pts if p["ms_per_step"] * scale <= budget_ms]
    if not fits:
        say(f"budget {budget_ms:g} ms/step: nothing measured fits (the cheapest needs "
            f"{min(p['ms_per_step'] for p in pts) * scale:.2f} ms here); using the fastest")
        fits = [min(pts, key=lambda p: p["ms_per_step"])]
    best = min(fits, key=lambda p: p["lee_error"])
    say(f"budget {budget_ms:g} ms/step: picked '{best['name']}' (about {best['ms_per_step'] * scale:.2f} ms/step "
        f"here, lee error {best['lee_error']:.3f}; this machine runs the seed point at {here_ms:.2f} ms/step)")
    knobs = {k: v for k, v in best["knobs"].items()}
    return configure(scene, {k: v for k, v in knobs.items() if k != "precision"}), knobs.get("precision", "f32")
