"""The `taichi-snow` command line: run, render, screenshots, check, simulate, bake, scenes, schema, bench.

Errors are one line on stderr, never a traceback: a bad scene prints PATH:LINE: key: reason and a bad
flag `taichi-snow: --flag: reason` (exit 2); a diverged simulation exits 3; Ctrl-C exits 130; anything
unexpected prints its type and message and exits 1 (`--debug` shows the traceback).
"""
import argparse
import json
import math
import sys
import tempfile
import traceback
from pathlib import Path

from . import backends, data
from .scene import Scene, SceneError

HEADLESS_FRAMES = 480   # 20 s of snow at the seed's 24 steps/s: long enough for each scene's effect

# Upper bounds on what a flag may ask for, checked before anything is allocated.
MAX_STEPS = 10_000_000     # ~4.6 days simulated at the seed's dt; hours of wall time even at the seed's size
MAX_FRAMES = 1_000_000     # 11.6 hours of video at 24 fps
MAX_THREADS = 1024         # far above any CPU this runs on; Taichi takes it as cpu_max_num_threads
MIN_SIDE = 16              # pixels; the largest frame is the render package's (render.MAX_SIDE, MAX_PIXELS)
MAX_SPEED = 100.0          # playback: 100 s simulated per second shown
MAX_TRADE_SECONDS = 24 * 3600.0   # bench trade --seconds: a simulated day per scene and point
MAX_WINDS = 4096           # bake: directions x speeds, or a rose's rows
# The canvas keeps per pixel an RGB float colour (3 x 4 bytes), a depth and a coverage float (4 + 4)
# and five float layers (5 x 4), and the output image is RGB uint8 (3 bytes).
CANVAS_BYTES_PER_PIXEL = 3 * 4 + 4 + 4 + 5 * 4
OUTPUT_BYTES_PER_PIXEL = 3
LONG_RUN = 2000            # steps: progress is shown from here on even when stderr is not a terminal
EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 2, 3, 130

BENCHES = {
    "trade": "speed/accuracy: every knob's cost (ms/step) against four errors (long: about an hour)",
    "stability": "where each integrator stops being safe, on a dt x alpha and a dt x b grid",
    "features": "what each optional feature (reaction, building, mover, winds, viscosity, walls) costs",
    "speed": "phases, sizes, scaling, peers, memory and rendering (--quick: small sizes only)",
    "validate": "the grid air against published results: Ghia's cavity, a free stream, a cube's wake",
}


class FlagError(Exception):
    """A command-line value that cannot be used: printed as `taichi-snow: FLAG: reason`, exit 2."""

    def __init__(self, flag, reason):
        super().__init__(f"{flag}: {reason}")
        self.flag, self.reason = flag, reason


# -- scenes by name or path --------------------------------------------------------------------
def scene_file(arg) -> str:
    """A scene argument: a file here, else a shipped scene's name (FlagError listing them when it is
    neither and looks like a name)."""
    p = Path(arg)
    if p.is_file() or p.suffix or len(p.parts) > 1:
        return str(arg)                     # a path: Scene.load reports a missing file in scene words
    try:
        return str(data.scene_path(str(arg)))
    except KeyError:
        raise FlagError("SCENE", f"{arg!r} is neither a file here nor a shipped scene "
                                 f"(shipped: {', '.join(data.scene_names())})") from None


def load_scene(arg) -> Scene:
    return Scene.load(scene_file(arg))


def scene_for(args) -> Scene:
    """The command's scene with ``--air`` and ``--count`` applied: ``air.model`` and ``snow.count`` set
    before the file is validated, so the grid keys the scene does not set take their defaults and the
    scene's size is checked (limits.py) with the file's lines, as if the file said so."""
    given = {"air.model": getattr(args, "air_model", None), "snow.count": getattr(args, "count", None)}
    return Scene.load(scene_file(args.scene), overrides={k: v for k, v in given.items() if v is not None} or None)


def _check_built_size(scene):
    from .limits import check_scene
    problem = check_scene(scene)           # a flag or a preset can make a scene too big to build
    if problem:
        raise SceneError(scene.source, None, *problem)


# -- flag checks (before anything is allocated) ------------------------------------------------
def _count(flag, value, lo, hi):
    if value is None:
        return
    if value < lo:
        raise FlagError(flag, f"must be >= {lo}, got {value}")
    if value > hi:
        raise FlagError(flag, f"must be <= {hi:,}, got {value:,}")


def _check_size(size):
    from .limits import available_bytes
    from .render import MAX_PIXELS, MAX_SIDE      # the largest frame both renderers draw
    w, h = size
    if not (MIN_SIDE <= w <= MAX_SIDE and MIN_SIDE <= h <= MAX_SIDE):
        raise FlagError("--size", f"each side must be {MIN_SIDE} to {MAX_SIDE} pixels, got {w}x{h}")
    if w * h > MAX_PIXELS:
        raise FlagError("--size", f"at most {MAX_PIXELS:,} pixels, got {w}x{h} = {w * h:,}")
    need = w * h * (CANVAS_BYTES_PER_PIXEL + OUTPUT_BYTES_PER_PIXEL)
    have = available_bytes()
    if have and need > have:
        raise FlagError("--size", f"{w}x{h} needs about {need / 2**30:.1f} GiB for the image buffers; "
                                  f"this machine has {have / 2**30:.1f} GiB")


def check_flags(args):
    """Every size a flag controls, against its bound, before the command allocates anything."""
    _count("--steps", getattr(args, "steps", None), 0, MAX_STEPS)
    _count("--frames", getattr(args, "frames", None), 1, MAX_FRAMES)
    _count("--max-frames", getattr(args, "max_frames", None), 1, MAX_FRAMES)
    _count("--every", getattr(args, "every", None), 1, MAX_STEPS)
    _count("--threads", getattr(args, "threads", None), 1, MAX_THREADS)
    _count("--workers", getattr(args, "workers", None), 1, MAX_THREADS)
    _count("--directions", getattr(args, "directions", None), 1, MAX_WINDS)
    if getattr(args, "size", None) is not None:
        _check_size(args.size)
    for flag, name, hi in (("--speed", "speed", MAX_SPEED), ("--budget-ms", "budget_ms", math.inf),
                           ("--seconds", "seconds", MAX_TRADE_SECONDS)):
        v = getattr(args, name, None)
        if v is not None and not (v > 0 and v <= hi and math.isfinite(v)):
            raise FlagError(flag, f"must be a number > 0{'' if hi == math.inf else f' and <= {hi:g}'}, got {v}")
    for flag, name, exts in (("--cover-out", "cover_out", (".png", ".npy")), ("--cover-plot", "cover_plot", (".png",)),
                             ("--cover-obj", "cover_obj", (".obj",))):
        v = getattr(args, name, None)
        if v and Path(v).suffix.lower() not in exts:
            raise FlagError(flag, f"{v}: must end in {' or '.join(exts)}")
    if getattr(args, "export_air", False):
        if not getattr(args, "export", None):
            raise FlagError("--export-air", "needs --export DIR --format usd")
        if args.format != "usd":
            raise FlagError("--export-air", f"only with --format usd (--format {args.format} always holds the air)")
    if getattr(args, "video", None):
        from .render import VIDEO_EXTS
        if Path(args.video).suffix.lower() not in VIDEO_EXTS:
            raise FlagError("--video", f"{args.video}: must end in {' or '.join(VIDEO_EXTS)}")
    _check_extras(args)


# Optional dependencies (pyproject.toml's extras) that only some flags need: extra -> its module.
EXTRAS = {"usd": "pxr", "video": "imageio_ffmpeg", "plot": "matplotlib", "ray": "ray"}


def _need_extra(flag, extra):
    """FlagError naming the pip command when the extra's module is not installed."""
    import importlib.util
    if importlib.util.find_spec(EXTRAS[extra]) is None:
        raise FlagError(flag, f"needs the extra: pip install 'taichi-snow[{extra}]'")


def _check_extras(args):
    if getattr(args, "command", None) == "bake" and (args.workers > 1 or args.address):
        _need_extra("--workers" if args.workers > 1 else "--address", "ray")
    if getattr(args, "export", None) and getattr(args, "format", None) == "usd":
        _need_extra("--format usd", "usd")
    if getattr(args, "video", None) and Path(args.video).suffix.lower() == ".mp4":
        _need_extra("--video", "video")
    for flag in ("--cover-plot", "--plot"):
        if getattr(args, flag[2:].replace("-", "_"), None):
            _need_extra(flag, "plot")


# -- commands ----------------------------------------------------------------------------------
def _summary(scene) -> str:
    from . import layout, snowfall
    solids = None
    if scene.has_meshes or scene.terrain is not None:    # the surfaces the snow falls onto, as Simulation
        from .geometry.solids import Solids
        solids = Solids.build(scene)
    mass = snowfall.describe(scene, solids)
    scene = snowfall.resolve(scene, solids)
    lay = layout.build(scene)
    c = lay.counts()
    d = scene.domain
    from . import air as air_models, config
    feats = config.features(scene, lay)
    model = air_models.spec(scene.air.model)      # its own line of the summary
    size = " x ".join(f"{s:g}" for s in d.size)
    return "\n".join([
        f"scene: {scene.name}  ({scene.source})",
        f"  {scene.description}" if scene.description else "  (no description)",
        f"domain: {size} m, cells {list(d.cells)}, spacing {d.spacing:g} m, sides {d.sides}, "
        f"fixed layers {list(d.fixed_layers) or 'none'}" + model.LAYERS_NOTE,
        f"time: dt {scene.time.dt:g} s x {scene.time.substeps} substeps, integrator {scene.time.integrator}",
        model.summary(scene, c),
        f"snow particles: {scene.snow.count}",
        mass,
        f"features: {', '.join(feats)}",
    ] + _terrain_summary(scene))


def _terrain_summary(scene) -> list:
    """The terrain's lines of `check`: a heightmap's metres per pixel on each axis (and a warning where
    it is stretched much more along one), a terrain mesh's file."""
    t = scene.terrain
    if t is None:
        return []
    if t.heightmap is None:
        return [f"terrain: mesh {t.mesh}"]
    from .geometry import terrain
    heights, _ = terrain.read_heightmap(t.heightmap, t.height)     # read and checked by Scene.load
    return [f"terrain: heightmap {t.heightmap}, white = {t.height:g} m"] + terrain.describe(heights.shape,
                                                                                           scene.domain.size)


def cmd_check(args) -> int:
    print(_summary(scene_for(args)))
    return 0


def cmd_scenes(args) -> int:
    for name in data.scene_names():
        scene = Scene.load(data.scene_path(name))
        print(f"{name:12s} {scene.description or '(no description)'}")
    return 0


def cmd_schema(args) -> int:
    from .scene.json_schema import generate
    print(json.dumps(generate(), indent=2))
    return 0


def _ensure_runtime(args, precision="f32"):
    """Start Taichi with --threads before any Simulation is built (a no-op without the flag)."""
    if getattr(args, "threads", None) is not None:
        from . import runtime
        runtime.ensure(args.arch, precision, threads=args.threads)


def _prepare(args):
    """The scene with --integrator, --quality or --budget-ms applied (quality resolved here, before
    any Simulation), and the precision to use."""
    from . import presets
    scene = scene_for(args)
    if getattr(args, "integrator", None):
        scene = scene.replace(**{"time.integrator": args.integrator})
    if getattr(args, "quality", None):
        scene = scene.replace(quality=args.quality)
    scene = presets.resolve(scene)
    precision = "f32"
    _ensure_runtime(args, precision)
    if getattr(args, "budget_ms", None):
        from .bench.timing import time_point
        trade = presets.load_trade()
        # a budget stays on the scene's air model: on the grid it picks among the grid's measured points,
        # rescaled by the particle seed point's cost here, as the table's costs are
        grid = {"air": "grid"} if scene.air.model == "grid" else {}
        if grid and not presets.budget_candidates(trade, **grid):
            raise FlagError("--budget-ms", "the shipped trade table has no measured grid-air points to pick from "
                                           "(`taichi-snow bench trade` measures them)")
        seed_ms = time_point(scene, dict(presets.BY_ID[presets.SEED].knobs, **({"air": "particles"} if grid else {})),
                             arch=args.arch)
        pick = presets.pick_for_budget(trade, args.budget_ms, seed_ms, **grid)
        say = lambda m: print(m, file=sys.stderr)   # noqa: E731
        if not pick.fits:
            cheapest = min(p["ms_per_step"] for p in presets.budget_candidates(trade, **grid)) * pick.scale
            say(f"budget {args.budget_ms:g} ms/step: nothing measured fits (the cheapest needs "
                f"{cheapest:.2f} ms here); using the fastest")
        say(f"budget {args.budget_ms:g} ms/step: picked '{pick.point['name']}' (about {pick.ms_here:.2f} "
            f"ms/step here, lee error {pick.point['lee_error']:.3f}; this machine runs the seed point at "
            f"{seed_ms:.2f} ms/step)")
        scene, precision = presets.configure(scene, pick.knobs), pick.precision
    _check_built_size(scene)
    return scene, precision


def _resume(args):
    from .simulation import Simulation
    for flag, name in (("--integrator", "integrator"), ("--quality", "quality"), ("--budget-ms", "budget_ms"),
                       ("--seed", "seed"), ("--air", "air_model"), ("--count", "count")):
        if getattr(args, name, None) is not None:
            raise FlagError(flag, "cannot be combined with --resume (the checkpoint fixes the scene)")
    scene = load_scene(args.scene)
    if not Path(args.resume).is_file():
        raise FlagError("--resume", f"{args.resume}: no such file")
    _ensure_runtime(args)
    sim = Simulation.load(args.resume, arch=args.arch)
    if sim.scene.name != scene.name:
        sim.close()
        raise FlagError("--resume", f"{args.resume} continues scene {sim.scene.name!r}, not {scene.name!r}")
    return sim


def _progress(args, steps):
    """A tqdm bar on stderr on a terminal, or for a long run (never with --json unless on a terminal)."""
    tty = sys.stderr.isatty()
    return tty or (steps >= LONG_RUN and not args.json)


def _advance(sim, steps, show):
    """sim.step in chunks: the first step alone (it compiles), then the rest, with a progress bar."""
    if steps < 1:
        return
    sim.step(1)
    rest = steps - 1
    if not show:
        if rest:
            sim.step(rest)
        return
    from tqdm import tqdm
    chunk = max(1, rest // 200)
    with tqdm(total=steps, initial=1, desc=sim.scene.name, unit="step", file=sys.stderr,
              mininterval=0.5 if sys.stderr.isatty() else 10.0) as bar:
        while rest:
            n = min(chunk, rest)
            sim.step(n)
            bar.update(n)
            rest -= n


def _check_cover_flags(args, scene):
    for flag, name in (("--cover-out", "cover_out"), ("--cover-plot", "cover_plot"), ("--cover-obj", "cover_obj")):
        if getattr(args, name, None) and scene.cover is None:
            raise FlagError(flag, f"the scene {scene.name!r} has no snow cover (add a `cover:` section)")


def _usd_path(args, scene) -> str:
    return str(Path(args.export) / f"{scene.name}.usd")


def _export(sim, args):
    """Run --steps with --export: a frame at the start, every --every steps and at the end; PLY or
    NPZ files as they come, or one USD stage saved at the end (also when the run stops early, e.g.
    diverged: then it holds the frames before the failing step)."""
    start = sim.steps_done
    if args.format == "usd":
        from .export.usd import UsdWriter
        writer = UsdWriter(_usd_path(args, sim.scene), sim.scene, sim.dt, export_air=args.export_air)
        emit = writer.add_frame
    else:
        from .export.frames import write_frame
        writer = None
        emit = lambda step, snap: write_frame(snap, args.export, step, args.format)   # noqa: E731
    try:
        emit(start, sim.snapshot())
        for k in range(1, args.steps + 1):
            sim.step(1)
            if k % args.every == 0 or k == args.steps:
                emit(start + k, sim.snapshot())
    except BaseException:
        if writer is not None and writer.frames:
            try:
                writer.close()
            except Exception:       # the run's own error is the one to report
                pass
        raise
    if writer is not None:
        writer.close()


def cmd_simulate(args) -> int:
    if args.resume:
        sim = _resume(args)
        scene = sim.scene
        _check_cover_flags(args, scene)
    else:
        scene, precision = _prepare(args)
        _check_cover_flags(args, scene)
        from .simulation import Simulation
        sim = Simulation(scene, arch=args.arch, seed=args.seed, precision=precision)
    usd = None
    with sim:
        if args.export:
            _export(sim, args)
        else:
            _advance(sim, args.steps, _progress(args, args.steps))
        stats = sim.stats()
        if args.export and args.format == "usd":
            usd = _usd_path(args, scene)
        if args.out:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            sim.save(args.out)
        if args.cover_out or args.cover_plot or args.cover_obj:
            from .cover import maps
            snap = sim.snapshot()
            if args.cover_out:
                maps.write_height(args.cover_out, snap["cover_depth"])
            if args.cover_plot:
                maps.plot_depth(args.cover_plot, snap, scene, sim.cover.open)
            if args.cover_obj:
                from .export.usd import write_cover_obj
                write_cover_obj(args.cover_obj, snap, scene)
    if args.json:
        print(json.dumps(stats))
    else:
        v = stats["snow_mean_velocity"]
        print(f"{scene.name}: {stats['steps']} steps, {stats['sim_time_s']:.2f} s simulated on {stats['arch']}, "
              f"{stats['wall_ms_per_step']:.2f} ms/step")
        print(f"  snow mean velocity ({v[0]:+.3f}, {v[1]:+.3f}, {v[2]:+.3f}) m/s, respawned "
              f"{stats['snow_respawned_ground']} at the ground, {stats['snow_respawned_collision']} by collision")
        print(f"  air max speed {stats['air_max_speed']:.3f} m/s, finite {stats['finite']}")
        if "grid_cells" in stats:          # the grid air's own stats
            print(f"  grid {' x '.join(str(n) for n in stats['grid_cells'])}: divergence max "
                  f"{stats['divergence_max']:.3g}, rms {stats['divergence_rms']:.3g} 1/s after projection, "
                  f"{stats['pressure_iterations']:.1f} pressure iterations per solve")
        if "cover_mean_depth_m" in stats:
            print(f"  cover: mean {100 * stats['cover_mean_depth_m']:.2f} cm on open ground, max "
                  f"{100 * stats['cover_max_depth_m']:.2f} cm, {stats['cover_volume_m3']:.3g} m^3, "
                  f"{stats['snow_deposited']} flakes settled")
        if args.out:
            print(f"wrote checkpoint {args.out}")
        if usd:
            print(f"wrote {usd}")
        if args.cover_obj:
            print(f"wrote {args.cover_obj}")
    if not stats["finite"]:
        print(f"{scene.name}: the state is not finite", file=sys.stderr)
        return EXIT_DIVERGED
    return 0


def _size(text):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 1280x720, got {text!r}") from None
    return w, h


def _options(args, scene=None):
    """The render options of the view flags; ``--slice-height`` is checked against the scene's domain."""
    from .render import RenderOptions
    height = getattr(args, "slice_height", None)
    if height is not None and scene is not None:
        top = float(scene.domain.size[1])
        if not 0 <= height <= top:
            raise FlagError("--slice-height", f"must lie in the domain's height [0, {top:g}] m, got {height:g}")
    return RenderOptions(show_air=args.show_air, show_vectors=args.vectors, show_wind=not args.no_wind,
                         show_cover=not args.no_cover, slice_height=height)


def _render(scene, frames, out, video, every, renderer, size, arch, options, progress=True, precision="f32"):
    from .render import Camera, render_run
    from .simulation import Simulation
    with Simulation(scene, arch=arch, precision=precision) as sim:
        name, n = render_run(sim, Camera.for_scene(scene), options, frames, out_png=out, video=video,
                             every=every, renderer=renderer, size=size, say=lambda m: print(m, file=sys.stderr),
                             progress=progress)
    return name, n


def cmd_render(args) -> int:
    scene = scene_for(args)
    _ensure_runtime(args)
    out = args.out or (None if args.video else f"{scene.name}.png")
    options = _options(args, scene)
    name, n = _render(scene, args.frames, out, args.video, args.every, args.renderer, args.size,
                      args.arch, options)
    if out:
        print(f"wrote {out} ({name})")
    if args.video:
        print(f"wrote {args.video}: {n} frames ({name})")
    return 0


def cmd_screenshots(args) -> int:
    paths = sorted(Path(args.scenes).glob("*.yaml"))
    for p in paths:
        out = Path(args.dir) / f"{p.stem}.png"
        scene = Scene.load(p)
        name, _ = _render(scene, args.frames, str(out), None, 1, args.renderer, args.size, args.arch,
                          _options(args, scene))
        print(f"wrote {out} ({name}, {args.frames} steps)")
    return 0


def cmd_run(args) -> int:
    from .render.window import display_available
    scene, precision = _prepare(args)   # a bad scene fails here, before any window
    options = _options(args, scene)
    reason = None if display_available() else "no display (DISPLAY is not set)"
    if reason is None:
        from .render import vulkan_available
        if not vulkan_available():
            reason = "no Vulkan device for the GGUI window"
    if reason is None:
        from .render.window import Demo
        Demo(scene_file(args.scene), arch=args.arch, size=args.size, first=scene, precision=precision,
             speed=args.speed).run(max_frames=args.max_frames, screenshot=args.screenshot)
        if args.screenshot:
            print(f"wrote {args.screenshot}")
        return 0
    # headless: the file the user named, else a fresh folder of our own (never a tracked file)
    out = args.screenshot or str(Path(tempfile.mkdtemp(prefix="taichi-snow-")) / f"{scene.name}.png")
    print(f"{reason}: rendering {scene.name} headless instead", file=sys.stderr)
    _render(scene, args.max_frames or HEADLESS_FRAMES, out, None, 1, "auto", args.size, args.arch,
            options, progress=False, precision=precision)
    print(f"wrote {out}")
    return 0


def _speeds(text):
    """--speeds S1,S2,...: reference speeds >= 0."""
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give numbers separated by commas, e.g. 3,5,8") from None
    if not v or any(not (math.isfinite(x) and x >= 0) for x in v):
        raise argparse.ArgumentTypeError(f"{text!r}: every speed must be a number >= 0")
    return v


def cmd_bake(args) -> int:
    from .bake import driver, rose
    scene = scene_for(args)
    if scene.cover is None:
        raise FlagError("SCENE", f"the scene {scene.name!r} has no snow cover to bake (add a `cover:` section)")
    _check_built_size(scene)
    try:
        rose.reference(scene)          # the wind to turn: there is one, and it blows along the ground
    except ValueError as e:
        raise FlagError("SCENE", str(e)) from None
    if args.rose:
        if args.speeds:
            raise FlagError("--speeds", "goes with --directions (a rose gives each wind its speed)")
        winds = rose.read(args.rose)
    else:
        try:
            winds = rose.even(scene, args.directions, args.speeds)
        except ValueError as e:
            raise FlagError("--speeds", str(e)) from None
    if len(winds) > MAX_WINDS:
        raise FlagError("--speeds" if args.speeds else "--rose", f"{len(winds)} winds: at most {MAX_WINDS:,}")
    say = lambda m: print(m, file=sys.stderr)   # noqa: E731
    try:
        info = driver.bake(scene, winds, args.steps, args.out, workers=args.workers, threads=args.threads,
                           address=args.address, cover_obj=args.cover_obj, say=say)
    except driver.ThreadsError as e:
        raise FlagError("--threads", str(e)) from None
    print(f"{scene.name}: {len(winds)} winds of {args.steps} steps in {info['wall_s']:.1f} s; expected cover "
          f"{100 * info['open_mean_depth_m']:.2f} cm on open ground, deepest {100 * info['max_depth_m']:.2f} cm "
          f"over the winds; wrote {args.out}")
    return 0


def cmd_bench(args) -> int:
    say = lambda m: print(m, file=sys.stderr)   # noqa: E731
    if args.which == "trade" and args.cover:
        from .bench import cover_trade
        _, table = cover_trade.run(json_path=args.json, md_path=args.md, say=say)
        print(table)
    elif args.which == "trade":
        from .bench import trade
        _, table = trade.run(json_path=args.json, plot_path=args.plot, md_path=args.md, seconds=args.seconds,
                             say=say)
        print(table)
    elif args.which == "features":
        from .bench import features
        _, table = features.run(json_path=args.json, md_path=args.md, say=say)
        print(table)
    elif args.which == "stability":
        from .bench import stability
        stability.run(json_path=args.json, plot_path=args.plot, say=say)
    elif args.which == "validate":
        from .bench import validation
        _, table = validation.run(args.json, args.md, args.plot, quick=args.quick, say=say)
        print(table)
    else:
        from .bench import speed
        _, table = speed.run(json_path=args.json, plot_path=args.plot, md_path=args.md, quick=args.quick,
                             arch=args.arch, say=say)
        print(table)
    return 0


# -- the parser --------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line (the usage is one `--help` away)."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def scene_flags(q):
    """The flags that change the scene file's keys before it is validated (scene_for)."""
    from .scene import AIR_MODELS
    q.add_argument("--air", dest="air_model", choices=AIR_MODELS, help="override air.model; the grid's keys "
                   "keep the scene's values or their defaults (scenes/README.md, \"Air on a grid\")")
    q.add_argument("--count", type=int, metavar="N", help="override snow.count: the flakes sample the snowfall, "
                   "whose mass in the air stays the scene's unless it gives snow.reaction per flake")


def tuning(q):
    scene_flags(q)
    q.add_argument("--integrator", choices=["paper", "stable"], help="override time.integrator")
    q.add_argument("--quality", choices=["fast", "balanced", "accurate"], help="a measured preset")
    q.add_argument("--budget-ms", type=float, help="pick the most accurate measured setting that fits")


def threads_flag(q):
    q.add_argument("--threads", type=int, help="CPU threads for Taichi (cpu_max_num_threads); "
                                               "results are the same bytes on any number")


def view_flags(q):
    q.add_argument("--arch", choices=backends.ARCHS, default="cpu")
    q.add_argument("--size", type=_size, default=(1280, 720), help="WIDTHxHEIGHT, default 1280x720")
    q.add_argument("--show-air", action="store_true", help="show the air particles")
    q.add_argument("--vectors", action="store_true", help="show snow velocity vectors")
    q.add_argument("--no-wind", action="store_true", help="grid air: do not draw the wind arrows")
    q.add_argument("--no-cover", action="store_true", help="scenes with a cover: do not draw the snow lying "
                   "on the ground and the roofs (it is still simulated)")
    q.add_argument("--slice-height", type=float, metavar="M", help="grid air: height of the wind arrows' "
                   "horizontal slice, m (default: half the tallest building, else a quarter of the domain)")


COMMANDS = {
    "check": "validate a scene and print a summary",
    "simulate": "run a scene headless (statistics, checkpoints, particle export)",
    "run": "the interactive demo (a headless screenshot where there is no display)",
    "render": "render frames headless to PNG, GIF or MP4",
    "screenshots": "regenerate screenshots/<scene>.png for every scene",
    "scenes": "list the shipped scenes",
    "schema": "print the scenes' JSON Schema (for editors: taichi-snow schema > scene.schema.json)",
    "bench": "benchmarks: " + ", ".join(BENCHES),
    "bake": "run a scene under many winds (a rose) and combine their snow covers into one",
}
SCENE_HELP = "a scene file, or the name of a shipped scene (see `taichi-snow scenes`)"


def build_parser() -> argparse.ArgumentParser:
    debug = argparse.ArgumentParser(add_help=False)
    debug.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show the traceback of an unexpected error")
    p = _Parser(prog="taichi-snow", description=__doc__.split("\n\n")[0], parents=[debug],
                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name, func, **kw):
        q = sub.add_parser(name, help=COMMANDS[name], description=COMMANDS[name], parents=[debug], **kw)
        q.set_defaults(func=func)
        return q

    c = command("check", cmd_check)
    c.add_argument("scene", help=SCENE_HELP)
    scene_flags(c)
    s = command("simulate", cmd_simulate)
    s.add_argument("scene", help=SCENE_HELP)
    s.add_argument("--steps", type=int, default=240)
    s.add_argument("--arch", choices=backends.ARCHS, default="cpu")
    s.add_argument("--seed", type=int, default=None)
    s.add_argument("--json", action="store_true", help="print one JSON object of statistics")
    s.add_argument("--out", metavar="STATE.npz", help="write a checkpoint (continue it with --resume)")
    s.add_argument("--resume", metavar="STATE.npz", help="continue a checkpoint written by --out")
    threads_flag(s)
    tuning(s)
    s.add_argument("--export", metavar="DIR", help="write particle frames (kind, velocity) to DIR")
    s.add_argument("--format", choices=["ply", "npz", "usd"], default="ply",
                   help="ply, npz: files per frame; usd: one stage DIR/<scene>.usd (docs/rendering.md: USD export)")
    s.add_argument("--every", type=int, default=1, help="export every K steps")
    s.add_argument("--export-air", action="store_true", help="usd: add the free air particles (/World/Air)")
    s.add_argument("--cover-out", metavar="F.png|F.npy", help="write the cover's height map at the end "
                   "(16-bit PNG in mm, or NumPy metres; rows along z)")
    s.add_argument("--cover-plot", metavar="F.png", help="draw the ground's snow over the open-ground mean (h/h0)")
    s.add_argument("--cover-obj", metavar="F.obj", help="write the cover's surface at the end as an OBJ mesh "
                   "(each column's base + depth at its centre)")

    r = command("run", cmd_run)
    r.add_argument("scene", nargs="?", default=data.DEFAULT_SCENE, help=SCENE_HELP + f"; default {data.DEFAULT_SCENE}")
    r.add_argument("--max-frames", type=int, default=None, help="quit after N frames")
    r.add_argument("--screenshot", help="save the last frame to this PNG (headless: default a new temporary folder)")
    r.add_argument("--speed", type=float, default=1.0, help="playback: simulated seconds per wall second, default 1")
    view_flags(r)
    threads_flag(r)
    tuning(r)
    d = command("render", cmd_render)
    d.add_argument("scene", help=SCENE_HELP)
    d.add_argument("--frames", type=int, default=240, help="simulation steps to run")
    d.add_argument("--out", help="PNG of the last frame (default SCENE_NAME.png here, without --video)")
    d.add_argument("--video", help="FILE.gif or FILE.mp4")
    d.add_argument("--every", type=int, default=1, help="a video frame every K steps")
    d.add_argument("--renderer", choices=["auto", "ggui", "canvas"], default="auto")
    view_flags(d)
    threads_flag(d)
    scene_flags(d)
    c = command("screenshots", cmd_screenshots)
    c.add_argument("--scenes", default=str(data.scenes_dir()), help="folder of scenes (default: the shipped ones)")
    c.add_argument("--dir", default="screenshots")
    c.add_argument("--frames", type=int, default=HEADLESS_FRAMES)
    c.add_argument("--renderer", choices=["auto", "ggui", "canvas"], default="auto")
    view_flags(c)
    k = command("bake", cmd_bake)
    k.add_argument("scene", help=SCENE_HELP)
    k.add_argument("--steps", type=int, required=True, help="steps of each wind's run")
    k.add_argument("--out", required=True, metavar="DIR", help="where the runs and the combined cover go")
    g = k.add_mutually_exclusive_group(required=True)
    g.add_argument("--directions", type=int, metavar="K", help="K bearings evenly spaced from the scene's own "
                   "wind, equally weighted")
    g.add_argument("--rose", metavar="ROSE.csv", help="a wind per row: from_deg,speed,frequency (bearings "
                   "clockwise from north = +z)")
    k.add_argument("--speeds", type=_speeds, metavar="S1,S2,...", help="with --directions: these reference "
                   "speeds at every bearing (default the scene's)")
    k.add_argument("--workers", type=int, default=1, help="runs at once (more than one: on Ray, the extra ray)")
    k.add_argument("--address", help="an existing Ray cluster: auto, or ray://host:port")
    k.add_argument("--cover-obj", metavar="F.obj", help="also write the expected cover as an OBJ mesh")
    threads_flag(k)
    k.set_defaults(arch="cpu")
    scene_flags(k)
    command("scenes", cmd_scenes)
    command("schema", cmd_schema)
    b = command("bench", cmd_bench, epilog="benchmarks:\n" + "\n".join(f"  {k:10s} {v}" for k, v in BENCHES.items()),
                formatter_class=argparse.RawDescriptionHelpFormatter)
    b.add_argument("which", choices=list(BENCHES), metavar="WHICH", help="one of: " + ", ".join(BENCHES))
    b.add_argument("--json", help="write the results as JSON")
    b.add_argument("--plot", help="write the plot as PNG")
    b.add_argument("--md", help="write the table as Markdown")
    b.add_argument("--seconds", type=float, default=20.0, help="trade: simulated seconds sampled per scene")
    b.add_argument("--quick", action="store_true", help="speed, validate: smaller sizes only")
    b.add_argument("--cover", action="store_true", help="trade: only its cover column, the h/h0 maps of the "
                   "boundary-layer scenes against the finest run's (long: about an hour)")
    b.add_argument("--arch", default="cpu", choices=backends.ARCHS,
                   help="speed: the Taichi backend (a GPU adds 10M flakes)")
    return p


def _one_line(text) -> str:
    return " ".join(str(text).split())


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    err = lambda m: print(m, file=sys.stderr)   # noqa: E731
    try:
        check_flags(args)
        return args.func(args)
    except SceneError as e:          # a scene's, or a bake's rose
        err(_one_line(e))
        return EXIT_BAD_INPUT
    except FlagError as e:
        err(f"taichi-snow: {_one_line(e)}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        err("taichi-snow: interrupted")
        return EXIT_INTERRUPTED
    except Exception as e:
        watchdog = sys.modules.get(f"{__package__}.watchdog")   # loaded whenever a Simulation was
        if watchdog is not None and isinstance(e, watchdog.SimulationDiverged):
            where = getattr(args, "scene", None) or f"bench {getattr(args, 'which', args.command)}"
            err(f"{where}: {_one_line(e)}")
            return EXIT_DIVERGED
        if getattr(args, "debug", False):
            traceback.print_exc()
        err(f"taichi-snow: error: {type(e).__name__}: {_one_line(e)} (rerun with --debug for the traceback)")
        return 1


if __name__ == "__main__":
    sys.exit(main())
