"""The measured trade points, the quality presets made of them, and the per-step budget pick.

Pure settings: no Taichi, no Simulation. A trade point is a stable id, a display label and its
knobs (integrator, substeps, air spacing over the same domain, precision, reaction, seed offset,
air model, and for the grid air its cell size and advection scheme). `configure` applies knobs to a scene; `resolve` applies a scene's `quality`. The
costs and errors of every point, measured by `taichi-snow bench trade`, ship as package data
(taichi_snow/data/trade.json); `pick_for_budget` chooses among them, given the seed point's cost
timed on this machine by the caller (the CLI), so nothing here runs a simulation.

Every point pins its integrator, so that a change of the scene default never changes what a point
(and the measured table) means.
"""
import json
from dataclasses import dataclass, field

from . import data


@dataclass(frozen=True)
class Point:
    id: str            # stable: the trade table, the presets and the tests name points by it
    label: str         # for tables and plots
    knobs: dict = field(default_factory=dict)


def grid_knobs(cell, advection):
    """A grid-air point: the air on cells of `cell` metres, the snow's integrator pinned (stable)."""
    return {"integrator": "stable", "air": "grid", "cell": float(cell), "advection": advection}


POINTS = [
    Point("seed", "seed: paper, 4 m, 1 substep", {"integrator": "paper"}),
    Point("paper_2sub", "paper, 2 substeps", {"integrator": "paper", "substeps": 2}),
    Point("paper_4sub", "paper, 4 substeps", {"integrator": "paper", "substeps": 4}),
    Point("stable_4m", "stable, 4 m", {"integrator": "stable"}),
    Point("paper_no_reaction", "paper, no reaction", {"integrator": "paper", "reaction": False}),
    Point("paper_other_seed", "paper, 4 m, other seed", {"integrator": "paper", "seed": 1}),
    Point("paper_2m", "paper, 2 m", {"integrator": "paper", "spacing": 2.0}),
    Point("stable_2m", "stable, 2 m", {"integrator": "stable", "spacing": 2.0}),
    Point("conventional", "conventional (air: none)", {"integrator": "paper", "air": "none"}),
    Point("paper_f64", "paper, 4 m, f64", {"integrator": "paper", "precision": "f64"}),
    Point("grid_4m_sl", "grid, 4 m, semi-Lagrangian", grid_knobs(4.0, "semi-lagrangian")),
    Point("grid_4m_mc", "grid, 4 m, MacCormack", grid_knobs(4.0, "maccormack")),
    Point("grid_2m_sl", "grid, 2 m, semi-Lagrangian", grid_knobs(2.0, "semi-lagrangian")),
    Point("grid_2m_mc", "grid, 2 m, MacCormack", grid_knobs(2.0, "maccormack")),
]
# The lee reference: the finest grid run, a fluid solution (its convergence: bench trade's `reference_check`).
# It was the particle model's finest run (paper, 2 m, 8 substeps, f64) before the grid air existed.
REFERENCE = Point("reference", "reference: grid, 1 m, MacCormack", grid_knobs(1.0, "maccormack"))
BY_ID = {p.id: p for p in POINTS + [REFERENCE]}

PRESETS = {   # quality -> point id, chosen from the measured Pareto front; see docs/trade.md, "Presets"
    "fast": "seed",
    "balanced": "grid_4m_mc",    # the seed's cost, the air 2.5x closer to the fluid (bench trade, idle)
    "accurate": "grid_2m_mc",
}
SEED = "seed"   # the point a machine times to rescale the measured costs (--budget-ms)


def configure(scene, knobs):
    """The scene with a point's knobs applied (the physical domain stays the same). `precision`
    is not a scene key: the caller hands it to the Simulation."""
    ch = {}
    if "integrator" in knobs:
        ch["time.integrator"] = knobs["integrator"]
    if "substeps" in knobs:
        ch["time.substeps"] = knobs["substeps"]
    if "spacing" in knobs:
        s = knobs["spacing"]
        ch["domain.cells"] = tuple(int(round(x / s)) for x in scene.domain.size)
        ch["domain.spacing"] = s
    if knobs.get("reaction") is False:
        ch["snow.reaction"] = 0.0
    if "air" in knobs:
        ch["air.model"] = knobs["air"]
    if "cell" in knobs:
        ch["air.cell"] = float(knobs["cell"])
    if "advection" in knobs:
        ch["air.advection"] = knobs["advection"]
    if "seed" in knobs:
        ch["seed"] = scene.seed + knobs["seed"]
    return scene.replace(**ch) if ch else scene


def preset_knobs(quality):
    """The knobs a quality preset applies to a scene (its point's, less precision)."""
    return {k: v for k, v in BY_ID[PRESETS[quality]].knobs.items() if k != "precision"}


def resolve(scene):
    """The scene with its `quality` applied and set to None; unchanged when quality is None."""
    if scene.quality is None:
        return scene
    return configure(scene.replace(quality=None), preset_knobs(scene.quality))


def load_trade():
    """The measured trade table shipped with the package (taichi_snow/data/trade.json)."""
    return json.loads(data.trade_text())


def air_model(knobs) -> str:
    """The air model a point's knobs give (particles unless they say otherwise)."""
    return knobs.get("air", "particles")


def budget_candidates(trade, air="particles"):
    """The measured points a budget may pick: not the reference, and only points of the air model
    `air` (default particles: a budget does not switch a scene's air model; the air-less foil is
    never a candidate)."""
    return [p for p in trade["points"] if p["id"] != trade["reference"] and air_model(p["knobs"]) == air]


@dataclass(frozen=True)
class Pick:
    point: dict        # the trade table's row
    scale: float       # this machine and scene / the measuring machine and building scene
    fits: bool         # False: nothing fits, this is the fastest

    @property
    def ms_here(self):
        return self.point["ms_per_step"] * self.scale

    @property
    def precision(self):
        return self.point["knobs"].get("precision", "f32")

    @property
    def knobs(self):
        return {k: v for k, v in self.point["knobs"].items() if k != "precision"}


def pick_for_budget(trade, budget_ms, seed_ms_here, air="particles"):
    """The most accurate measured point (lowest lee error) of the air model `air` whose cost,
    rescaled by the seed point's cost here (seed_ms_here, timed by the caller on the user's scene),
    fits budget_ms per step; the fastest when none fits."""
    pts = budget_candidates(trade, air)
    seed = next(p for p in trade["points"] if p["id"] == SEED)
    scale = seed_ms_here / seed["ms_per_step"]
    fits = [p for p in pts if p["ms_per_step"] * scale <= budget_ms]
    if not fits:
        return Pick(min(pts, key=lambda p: p["ms_per_step"]), scale, False)
    return Pick(min(fits, key=lambda p: p["lee_error"]), scale, True)
