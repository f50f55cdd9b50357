"""The scene schema, declared once: every key's type, default, bounds and meaning.

The dataclasses (model.py) take their defaults from here, the validator (validate.py) its types,
bounds and defaults, and the key tables of ``scenes/README.md`` are made from it
(tables.py: ``python -m taichi_snow.scene.tables --write``).
"""
from __future__ import annotations

from dataclasses import dataclass

from .. import limits, snowfall
from ..air import MODELS as _air_registry

INTEGRATORS = ("paper", "stable")
SIDES = ("periodic", "walls", "open")
LAYERS = ("bottom", "top")
AIR_MODELS = _air_registry.keys()   # the registered air models (air/__init__.py), live: a registered one is valid
ADVECTIONS = ("semi-lagrangian", "maccormack")
SLIPS = ("free", "no-slip")
TURBULENCE = ("none", "smagorinsky", "mixing_length")
# Blackadar's (1962) asymptotic mixing length for a neutral atmospheric layer, 0.00027 G / f: about
# 40 m for a geostrophic wind G of 15 m/s at mid-latitudes (f = 1e-4 1/s)
MIXING_LIMIT = 40.0
# C_s of the eddy viscosity in the momentum (the default with turbulence: smagorinsky): Lilly's 0.17
# (isotropic turbulence) is too dissipative in sheared flow near walls; 0.1 is Deardorff's (1970)
# channel value, and 0.10-0.12 what the AIJ guidelines and Tominaga et al. (2008) use round buildings
WALL_SMAGORINSKY = 0.1
INITIAL = ("column", "spawn")
WIND_TYPES = ("global", "local", "boundary_layer")
QUALITIES = ("fast", "balanced", "accurate")
MAX_WIND_SOURCES = 32   # each global source owns one bit of a per-particle mask

REQUIRED = object()     # a key that must be given
# The default camera, as multiples of the domain's size (for the default domain: [80, 40, 110]
# looking at [26, 12, 26]): a view from the +x/+z side that frames the whole domain.
CAMERA_POSITION = (80 / 52, 40 / 32, 110 / 52)
CAMERA_LOOKAT = (0.5, 12 / 32, 0.5)


@dataclass(frozen=True)
class Key:
    """One scene key. ``kind`` names the converter in validate.py; ``gt``.. ``le`` bound a number
    or integer; ``options`` are the words of a ``choice``; ``shown`` overrides how the README
    shows the default (for defaults derived from other keys); ``note`` adds to the type column."""
    name: str
    kind: str
    default: object
    meaning: str
    unit: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    options: tuple = ()
    shown: str | None = None
    note: str = ""

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def bounds(self) -> dict:
        return {k: v for k, v in (("gt", self.gt), ("ge", self.ge), ("lt", self.lt), ("le", self.le))
                if v is not None}


# Every section of a scene, in file order. "wind", "buildings" and "movers" are lists of such
# mappings; "box", "sphere" and "gust" are the small mappings used inside them.
SECTIONS = {
    "": (
        Key("name", "string", REQUIRED, "Short name, used for output files and window titles.",
            note="not empty"),
        Key("description", "string", "", "Free text."),
        Key("seed", "integer", 0, "Seeds every random choice (which air feels global wind, snow positions, "
            "respawn places, `air.model: none` jitter), so a scene replays the same way, bit for bit, on any "
            "number of threads.", ge=0),
        Key("quality", "choice", None, "A measured preset applied when the simulation is built: `fast` = the "
            "`paper` step on the particle air at the scene's spacing; `balanced` = the grid air on 4 m cells "
            "with MacCormack advection (`stable` snow); `accurate` = the same on 2 m cells. See the README's "
            "\"Presets\" for what each costs and how close each comes to the fluid. The CLI's `--quality` "
            "overrides it.", options=QUALITIES),
    ),
    "time": (
        Key("dt", "number", 1 / 24, "Time advanced per frame.", unit="s", gt=0, shown="`1/24` (0.041667)"),
        Key("substeps", "integer", 1, "Solver steps per frame; each advances `dt / substeps`.",
            ge=1, le=limits.MAX_SUBSTEPS),
        Key("integrator", "choice", "stable", "`stable` floors w1's distance, integrates the drag, the "
            "reaction and `velocity` winds exactly, and adapts the substeps (CFL 0.2 spacing, repulsion "
            "stiffness, viscosity, movers never jumping past the collision distance); `substeps` is then a "
            "minimum. It stays finite in every case of the extremes tests and costs about 1.2x `paper`. "
            "`paper` is the thesis's explicit step (docs/model.md, 2.6-2.13) exactly: cheaper, but it can "
            "diverge (a strong reaction in a closed box, a long `dt`).", options=INTEGRATORS),
    ),
    "domain": (
        Key("cells", "cells", (13, 8, 13), "Lattice cells along x, y, z."),
        Key("spacing", "number", 4.0, "Air lattice spacing. The domain is `[0, cells * spacing]`.", unit="m", gt=0),
        Key("sides", "choice", "periodic", "`periodic`: what leaves through a side face comes back through the "
            "opposite one (x and z). `walls`: the four side faces are sealed with fixed particles (on the grid, "
            "free-slip walls). `open` (grid air, with a `boundary_layer` wind): the wind enters through the "
            "side faces it blows into (the profile imposed), leaves through the others (zero normal gradient, "
            "the outflow balanced to the inflow) and runs along the rest (symmetry planes); a flake that "
            "leaves is gone with its snow (the mass balance's `left`) and falls again as new snowfall.",
            options=SIDES),
        Key("fixed_layers", "layers", LAYERS, "Lattice layers made of fixed (never moving) air particles: the "
            "ground and/or the lid. May be empty `[]`; each name at most once."),
    ),
    "air": (
        Key("model", "choice", "particles", "`particles`: the air is a lattice of particles that push on each "
            "other and carry the wind. `grid`: an incompressible fluid on a staggered (MAC) grid over the domain, with a "
            "pressure projection; the snow reads the wind by interpolation (see \"Air on a grid\" and the "
            "keys below marked \"used only by `model: grid`\"). `none`: the conventional foil for comparison - "
            "no air; the snow falls at `snow.fall_speed` with seeded random jitter of amplitude `jitter`.",
            options=AIR_MODELS),
        Key("reach", "number", 2.0, "Kernel radius of the air particles (`r_e = reach * spacing`).",
            unit="multiple of `spacing`", gt=0),
        Key("repulsion", "number", 2.0, "Strength (alpha) of the pressure-like repulsion between air particles.",
            unit="1/s^2", ge=0),
        Key("viscosity", "number", 0.0, "Not in the thesis. A pairwise smoothing of the air's velocity, "
            "`du_i = dt * nu / sigma * sum_j (u_j - u_i) w2(r_ij)` with `sigma` the lattice mean of `sum w2`; "
            "it conserves momentum exactly. The lattice with `reach: 2` is an unstable equilibrium (measured: "
            "still air at rest heats up to 1.6 m/s rms after about 8 s, from float rounding alone); "
            "`viscosity: 2` keeps it at rest. It also fills wakes, so the building scene leaves it at 0.",
            unit="1/s", ge=0),
        Key("jitter", "number", 0.3, "Amplitude of the seeded random jitter in the velocity the snow is dragged "
            "toward; used only by `model: none`.", unit="m/s", ge=0),
        Key("cell", "number", None, "Used only by `model: grid`. The grid's cell size: `n_a = max(1, round(size_a "
            "/ cell))` cells along each axis, each `h_a = size_a / n_a` (so the grid covers the domain exactly). "
            "The default gives one cell per air particle: the particle model's resolution at a like-for-like "
            "cost. See \"Air on a grid\".", unit="m", gt=0, shown="`domain.spacing`"),
        Key("advection", "choice", "semi-lagrangian", "Used only by `model: grid`. How the grid carries its "
            "velocity: `semi-lagrangian` (one backward trace, stable at any step, numerically diffusive) or "
            "`maccormack` (a forward and a backward trace and a clamped correction: second order, sharper wakes, "
            "two traces per face instead of one).", options=ADVECTIONS),
        Key("kinematic_viscosity", "number", 0.0, "Used only by `model: grid`. The air's kinematic viscosity "
            "nu (molecular air: 1.5e-5). Integrated explicitly; the substeps adapt to its stability limit. "
            "Not `viscosity`, the particle model's smoothing rate (1/s), which the grid ignores.",
            unit="m^2/s", ge=0),
        Key("slip", "choice", "free", "Used only by `model: grid`. The tangential condition on building and "
            "mover faces: `free` (the air slides along them) or `no-slip` (it takes the solid's velocity). The "
            "domain's walls, ground and lid are always free-slip.", options=SLIPS),
        Key("turbulence", "choice", None, "Used only by `model: grid`. The eddies smaller than a cell in the "
            "air's momentum: `none`; `smagorinsky`: the eddy viscosity `nu_t = (C_s * Delta)^2 * |S|` "
            "(`Delta` the cell's size, `|S|` the resolved strain rate); or `mixing_length`: "
            "`nu_t = l^2 * |S|` with `l` the larger of `C_s * Delta` and Blackadar's mixing length "
            "`kappa d / (1 + kappa d / mixing_limit)`, `d` the distance to the nearest wall (the ground, a "
            "roof, a building's side, the terrain), so a layer the grid cannot resolve keeps its log law. "
            "No flux through the walls (the boundary-layer wind's wall function gives their stress). See "
            "\"The boundary-layer wind\".",
            options=TURBULENCE, shown="`mixing_length` under a `boundary_layer` wind, else `none`"),
        Key("smagorinsky", "number", None, "Used only by `model: grid`. The Smagorinsky constant C_s: of the "
            "eddy viscosity (`turbulence: smagorinsky`) and of the snow's dispersion by the eddies smaller "
            "than a cell: each flake also takes the random walk of a tracer of diffusivity `K = nu_t`, 0 in "
            "still or uniform air. `0.17` is Lilly's value for isotropic turbulence (the sealed scene sets it); "
            "`0.1` Deardorff's for sheared flow near walls. `0` switches the walk off (compiled out); it must "
            "be > 0 with `turbulence: smagorinsky`. See \"Air on a grid\".", ge=0,
            shown="`0.1` with `turbulence: smagorinsky` or `mixing_length`, else `0`"),
        Key("mixing_limit", "number", MIXING_LIMIT, "Used only by `turbulence: mixing_length`. Blackadar's "
            "asymptotic mixing length, the largest eddy far from the walls: `0.00027 G / f` in the atmosphere "
            "(about 40 m); for a channel of half-height `delta`, about `0.14 delta` (Nikuradse).", unit="m", gt=0),
        Key("tolerance", "number", 1e-3, "Used only by `model: grid`. The pressure solve stops when the "
            "largest `|div u|` of any fluid cell is at most this.", unit="1/s", gt=0),
        Key("max_iterations", "integer", 200, "Used only by `model: grid`. The pressure solve's iteration cap "
            "(the solve stops there even above `tolerance`; `divergence_max` in the stats says how far).",
            ge=1, le=10000),
    ),
    "snow": (
        Key("count", "integer", 1000, "Number of snow particles. `0` is allowed (air only). The scene's memory "
            "(flakes, air, grids) is estimated at load time and must fit this machine's memory.",
            ge=0, note=f"at most {limits.MAX_PARTICLES}"),
        Key("reach", "number", 1.0, "Radius within which a snow particle feels the air: "
            "`r_e = reach * spacing`.", unit="multiple of `spacing`", gt=0),
        Key("fall_speed", "number", 1.0, "Terminal speed in still air. It sets the drag coefficient "
            "`b = g / (fall_speed * n * pi * r_e^3 / 3)` with `n = 1 / spacing^3` (air particles per m^3) and "
            "`r_e = snow.reach * spacing`.", unit="m/s", gt=0),
        Key("drag", "number", None, "The drag coefficient `b` given directly. Give `fall_speed` **or** `drag`, "
            "not both; giving `drag` alone leaves `fall_speed` unset (`None`).", ge=0),
        Key("concentration", "number", None, "The airborne snow's mass in a cubic metre of air. The flakes share "
            "it, so each pushes back on the air (eq. 2.13) with `alpha_b = concentration * A * fall / (count * "
            "rho_air * spacing^3)` (`A * fall`: the volume the flakes fall through, the spawn box's footprint times "
            "the mean height they fall), and the flake count only samples the snow. Heavy snowfall is ~6e-4; "
            "`0` switches the reaction off. Give `concentration` **or** `reaction`, not both.", unit="kg/m^3",
            ge=0, shown="the snowfall's, `cover.density * cover.rate / fall_speed` (without a cover, its "
            "defaults: 2 cm/h at 100 kg/m^3, 5.6e-4 kg/m^3 at 1 m/s)"),
        Key("reaction", "number", None, "Coefficient alpha_b of eq. 2.13 per flake, as the seed gives it: how "
            "strongly each snow particle pushes back on the air it moves through, so that more flakes push "
            "harder. `0` switches the reaction off. Give `reaction` **or** `concentration`, not both.", ge=0,
            shown="from `concentration`"),
        Key("collision_distance", "number", None, "A snow particle this close to a fixed particle (ground, "
            "building, mover, wall) has hit it and respawns.", unit="m", ge=0, shown="half of `domain.spacing`"),
        Key("spawn", "box", None, "Where snow respawns after touching the ground or colliding with a building, "
            "mover or wall particle. Must lie inside `[0, cells * spacing]` (touching the faces is fine) and "
            "must not lie wholly inside a building.", note="inside the domain",
            shown="the top layer: `{min: [0, size_y - spacing, 0], max: size}`"),
        Key("initial", "choice", "column", "Where the starting snow is. `column`: spread over the spawn box's "
            "x-z footprint at all heights from 0 up to `spawn.max.y`, so the sky is already full at frame 0. "
            "`spawn`: inside the spawn box only.", options=INITIAL),
    ),
    "wind": (
        Key("type", "choice", REQUIRED, "`global`: acts on a seeded random `fraction` of the free (non-fixed) "
            "air particles, chosen once. `local`: acts on every air particle that is currently inside the "
            "region. `boundary_layer`: the wind of the atmosphere's surface layer, the log law "
            "`U(y) = speed * ln((y + roughness) / roughness) / ln((height + roughness) / roughness)` along "
            "`direction`, over rough ground (see \"The boundary-layer wind\"); at most one per scene.",
            options=WIND_TYPES),
        Key("speed", "number", None, "Used only by `boundary_layer` (and required there): the mean wind speed "
            "at `height`.", unit="m/s", gt=0, shown="-"),
        Key("height", "number", 10.0, "Used only by `boundary_layer`: the reference height of `speed` over "
            "the ground (10 m is the meteorological standard).", unit="m", gt=0, shown="`10.0` (boundary_layer)"),
        Key("roughness", "number", 0.03, "Used only by `boundary_layer`: the aerodynamic roughness length z0 "
            "of the ground and of every solid face (0.03 m: open flat terrain; 2e-4 m: fresh snow; 0.5-1 m: "
            "suburbs and towns). The walls take the log law's stress at the first cell (a wall function).",
            unit="m", gt=0, shown="`0.03` (boundary_layer)"),
        Key("direction", "vec3", (1.0, 0.0, 0.0), "Used only by `boundary_layer`: where the wind blows to, "
            "horizontal (y = 0); normalised.", shown="`[1, 0, 0]` (boundary_layer)"),
        Key("force", "vec3", None, "A constant acceleration added to the chosen air.", unit="m/s^2", shown="-"),
        Key("velocity", "vec3", None, "A target wind speed: the air is driven toward it with "
            "`f = (velocity - u) / relax`, where `u` is the particle's velocity.", unit="m/s", shown="-"),
        Key("relax", "number", 1.0, "Relaxation time of `velocity`; smaller is stiffer. Only used with "
            "`velocity` (allowed, and ignored, with `force`).", unit="s", gt=0),
        Key("fraction", "number", 0.2, "Share of the free air a `global` source acts on. Not allowed on `local`.",
            ge=0, le=1),
        Key("box", "box", None, "Region of a `local` source. Not allowed on `global`. May reach outside the "
            "domain, but must overlap it.", shown="-"),
        Key("sphere", "sphere", None, "Region of a `local` source (instead of `box`). Not allowed on `global`. "
            "Must overlap the domain.", shown="-"),
        Key("gust", "gust", None, "Makes the source pulse: its `force` or `velocity` is scaled by "
            "`1 + amplitude * sin(2*pi*t / period)`. `period` (> 0, s) and `amplitude` (>= 0) are both "
            "required."),
    ),
    "buildings": (
        Key("box", "box", None, "A block. Must lie inside `[0, cells * spacing]` (touching faces is fine, "
            "e.g. standing on the ground at y = 0). Give `box` **or** `mesh`.", note="inside the domain",
            shown="-"),
        Key("mesh", "string", None, "A building's mesh file (OBJ, STL, PLY, glTF/GLB, OFF: whatever trimesh "
            "reads), relative to the scene file; metres, y up. It must be watertight (an open mesh is repaired "
            "with a warning where trimesh can close it) and, once placed, lie inside the domain and below the "
            "spawn box. See \"Meshes and terrain\".", shown="-"),
        Key("position", "vec3", None, "Used only with `mesh`: where the file's origin goes.", unit="m",
            shown="`[0, 0, 0]`"),
        Key("scale", "number", None, "Used only with `mesh`: a uniform scale of the file's coordinates.",
            gt=0, shown="`1`"),
        Key("rotate", "number", None, "Used only with `mesh`: a turn about the vertical (y) axis through the "
            "file's origin, counter-clockwise seen from above.", unit="degrees", shown="`0`"),
    ),
    "terrain": (
        Key("heightmap", "string", None, "A greyscale image (8- or 16-bit PNG, ...) laid over the whole x-z "
            "footprint as the cover's maps show it: x to the right, z up the image; black is 0, white "
            "`height`. It is stretched over the footprint whatever its aspect ratio (a square terrain tool's map "
            "on a 48 x 42 m domain too); `check` shows the metres per pixel along x and z. Give `heightmap` "
            "**or** `mesh`.", shown="-"),
        Key("height", "number", 8.0, "Used only with `heightmap`: the height of white.", unit="m", gt=0),
        Key("mesh", "string", None, "A terrain mesh (any format trimesh reads; it may be an open surface): the "
            "ground is its highest surface over each point, 0 where it has none.", shown="-"),
    ),
    "movers": (
        Key("path", "path", REQUIRED, "Polyline to follow, starting at the first point. Every point must lie "
            "inside the domain (on a periodic axis the path may run from face to face).", unit="m"),
        Key("speed", "number", REQUIRED, "Speed along the path.", unit="m/s", gt=0),
        Key("loop", "bool", True, "`true`: after the last point, restart at the first. When the path spans a "
            "periodic axis end to end (e.g. x from 0 to 52) the restart is seamless. `false`: stop at the last "
            "point."),
        Key("radius", "number", 0.0, "`0`: a single particle. Larger: fill a sphere of this radius with extra "
            "controlled particles on the lattice spacing, all moving together. Around every path point the "
            "sphere must fit inside the domain on its closed axes (y, and x and z with `sides: walls`).",
            unit="m", ge=0),
    ),
    "camera": (
        Key("position", "vec3", None, "Eye position (for the default domain: `[80, 40, 110]`).", unit="m",
            shown="`size * [1.54, 1.25, 2.12]`"),
        Key("lookat", "vec3", None, "Point looked at (default domain: `[26, 12, 26]`). It must differ from "
            "`position`, and the view must not run straight along the up (y) axis.", unit="m",
            shown="`size * [0.5, 0.375, 0.5]`"),
        Key("fov", "number", 45.0, "Vertical field of view.", unit="degrees", gt=0, lt=180),
    ),
    "cover": (
        Key("cell", "number", 1.0, "The cover's height map: columns of this size over the domain's x-z "
            "footprint (`m_a = max(1, round(size_a / cell))` along x and z, so the columns tile it exactly).",
            unit="m", gt=0),
        Key("rate", "number", snowfall.DEFAULT_RATE_CM_H, "Snowfall: the depth that open flat ground gains in calm air, in steady "
            "state, whatever `snow.count` is (each flake carries the share that makes it so; see \"How "
            "snow lands\"). 1-3 cm/h is moderate snowfall.", unit="cm per hour of snowfall", gt=0),
        Key("accelerate", "number", 60.0, "One simulated second counts as this many seconds of snowfall "
            "(the default fits an hour of snowfall into a minute of simulation). The air and the flakes "
            "move in real time; only the snow they leave is scaled.", gt=0),
        Key("density", "number", snowfall.DEFAULT_DENSITY, "Density of the settled snow (fresh snow: 50-150): the cover's mass "
            "in the stats (`cover_mass_kg`) is its volume times this.", unit="kg/m^3",
            ge=20, le=917),
        Key("repose", "number", 40.0, "Angle of repose: where the snow's surface is steeper than this (or "
            "its face at a roof's edge is), snow slides downhill, conserving mass, until it is not. "
            "`90` switches sliding off.", unit="degrees", gt=0, le=90),
        Key("initial_depth", "number", 0.0, "Snow already lying at the start: this depth on every column's "
            "top surface (the ground, the roofs, the terrain; not the sheltered ground under a mesh roof), in "
            "whole quanta. With `erosion` the wind moves it.", unit="m", ge=0),
        Key("snowfall", "bool", True, "Whether the flakes bring new snow. `false`: they fall and carry what "
            "the wind lifts, but bring none of their own, so only the laid snow (`initial_depth`) moves: a "
            "ground blizzard. `rate` still sets the quantum.", ),
        Key("erosion", "erosion", None, "The wind lifts the cover where it blows faster than `threshold` "
            "near the surface, and the lifted snow travels on flakes and lands again downwind (see \"Erosion "
            "and drift\"). Absent: no erosion (nothing of it is built), and every flake that lands stays.",
            shown="none"),
    ),
    "erosion": (
        Key("threshold", "number", 5.0, "The near-surface wind speed above which the cover is lifted, and "
            "below which landing flakes settle only in part (`1 - (U / threshold)^2` of them). 5 m/s at "
            "the sampling height is a friction velocity of about 0.2 m/s, the middle of the 0.15-0.25 m/s "
            "that snowdrift models use for fresh snow. Give this or `friction_threshold`, not both.",
            unit="m/s", gt=0, shown="`5.0`, unless `friction_threshold` is given"),
        Key("friction_threshold", "number", None, "The threshold as the literature gives it: the friction "
            "velocity u*t (0.15-0.25 m/s for fresh snow) at which the wind lifts the cover. It is compared "
            "with the near-surface u* of the log law, under a `boundary_layer` wind the wall function's own "
            "(its `roughness`), else over snow (0.1 mm); it stands for the speed `threshold` that gives that "
            "u* at the sampling height.", unit="m/s", gt=0, shown="-"),
        Key("rate", "number", 7e-4, "The erosion coefficient A of the Tominaga-type flux "
            "`A * rho_air * (u*^2 - u*t^2)` (kg/m^2/s), with the friction velocities `u*` from the "
            "near-surface wind by the log law over snow (roughness 0.1 mm). `0` lifts nothing.", ge=0),
    ),
    "watchdog": (
        Key("max_speed", "number", None, "Any air or snow particle faster than this counts as diverged "
            "(`simulate` exits 3). Left out, the simulation derives a bound from the scene's winds, movers and "
            "fall speed.", unit="m/s", gt=0, shown="derived from the scene"),
    ),
    "box": (
        Key("min", "vec3", REQUIRED, "Lower corner.", unit="m"),
        Key("max", "vec3", REQUIRED, "Upper corner, `>= min` on every axis.", unit="m"),
    ),
    "sphere": (
        Key("center", "vec3", REQUIRED, "Centre.", unit="m"),
        Key("radius", "number", REQUIRED, "Radius.", unit="m", gt=0),
    ),
    "gust": (
        Key("period", "number", REQUIRED, "Period of the pulse.", unit="s", gt=0),
        Key("amplitude", "number", REQUIRED, "Relative amplitude of the pulse.", ge=0),
    ),
}
LISTS = ("wind", "buildings", "movers")   # sections that are lists of mappings
TOP_SECTIONS = ("time", "domain", "air", "snow", "wind", "buildings", "movers", "camera", "watchdog", "cover",
                "terrain")


def keys(section: str) -> dict:
    """{name: Key} of one section ("" for the top level)."""
    return {k.name: k for k in SECTIONS[section]}


def default(dotted: str):
    """The default of ``section.key`` (``"seed"`` for a top-level key); None for required keys."""
    section, _, name = dotted.rpartition(".")
    d = keys(section)[name].default
    return None if d is REQUIRED else d


def allowed(section: str) -> tuple:
    """Every key a section may hold (the top level also holds the sections)."""
    names = tuple(k.name for k in SECTIONS[section])
    return names + TOP_SECTIONS if section == "" else names
