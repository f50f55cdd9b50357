"""The `taichi-snow` command line: run, render, screenshots, check, simulate.

Scene errors print one line, PATH:LINE: key: reason, and exit with code 2.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .scene import Scene, SceneError

ARCH_CHOICES = ["cpu", "gpu", "cuda", "vulkan", "metal"]


def _summary(scene) -> str:
    from . import lattice
    lay = lattice.build(scene)
    c = lay.counts()
    d = scene.domain
    feats = lattice.features(scene, lay)
    size = " x ".join(f"{s:g}" for s in d.size)
    return "\n".join([
        f"scene: {scene.name}  ({scene.source})",
        f"  {scene.description}" if scene.description else "  (no description)",
        f"domain: {size} m, cells {list(d.cells)}, spacing {d.spacing:g} m, sides {d.sides}, "
        f"fixed layers {list(d.fixed_layers) or 'none'}",
        f"time: dt {scene.time.dt:g} s x {scene.time.substeps} substeps, integrator {scene.time.integrator}",
        f"air particles: {sum(c.values())} (free {c['free']}, fixed {c['fixed']}, "
        f"building {c['building']}, mover {c['mover']})",
        f"snow particles: {scene.snow.count}",
        f"features: {', '.join(feats)}",
    ])


def cmd_check(args) -> int:
    scene = Scene.load(args.scene)
    print(_summary(scene))
    return 0


def _prepare(args):
    """The scene with --integrator, --quality or --budget-ms applied, and the precision to use."""
    scene = Scene.load(args.scene)
    if getattr(args, "integrator", None):
        scene = scene.replace(**{"time.integrator": args.integrator})
    if getattr(args, "quality", None):
        scene = scene.replace(quality=args.quality)
    precision = "f32"
    if getattr(args, "budget_ms", None):
        from .presets import pick_for_budget
        scene, precision = pick_for_budget(scene.replace(quality=None), args.budget_ms, arch=args.arch,
                                           say=lambda m: print(m, file=sys.stderr))
    return scene, precision


def cmd_simulate(args) -> int:
    scene, precision = _prepare(args)
    from .simulation import Simulation
    sim = Simulation(scene, arch=args.arch, seed=args.seed, precision=precision)
    if args.export:
        from .export import write_frame
        write_frame(sim.snapshot(), args.export, 0, args.format)
        for k in range(1, args.steps + 1):
            sim.step(1)
            if k % args.every == 0 or k == args.steps:
                write_frame(sim.snapshot(), args.export, k, args.format)
    elif args.steps > 1:
        sim.step(1)          # the first step compiles; time the rest apart
        sim.step(args.steps - 1)
    elif args.steps == 1:
        sim.step(1)
    stats = sim.stats()
    if args.out:
        np.savez(args.out, **sim.snapshot())
    if args.json:
        print(json.dumps(stats))
    else:
        v = stats["snow_mean_velocity"]
        print(f"{scene.name}: {stats['steps']} steps, {stats['sim_time_s']:.2f} s simulated on {stats['arch']}, "
              f"{stats['wall_ms_per_step']:.2f} ms/step")
        print(f"  snow mean velocity ({v[0]:+.3f}, {v[1]:+.3f}, {v[2]:+.3f}) m/s, respawned "
              f"{stats['snow_respawned_ground']} at the ground, {stats['snow_respawned_collision']} by collision")
        print(f"  air max speed {stats['air_max_speed']:.3f} m/s, finite {stats['finite']}")
    return 0 if stats["finite"] else 3


def _size(text):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
        if w < 16 or h < 16:
            raise ValueError
        return w, h
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 1280x720, got {text!r}")


def _positive(text):
    v = int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def default_scene() -> str:
    return str(Path(__file__).resolve().parent / "scenes" / "building.yaml")


def _options(args):
    from .canvas import RenderOptions
    return RenderOptions(show_air=args.air, show_vectors=args.vectors)


def _render(scene, frames, out, video, every, renderer, size, arch, options, progress=True, precision="f32"):
    from .camera import Camera
    from .render import render_run
    from .simulation import Simulation
    if not isinstance(scene, Scene):
        scene = Scene.load(scene)
    sim = Simulation(scene, arch=arch, precision=precision)
    name, n = render_run(sim, Camera.for_scene(scene), options, frames, out_png=out, video=video, every=every,
                         renderer=renderer, size=size, say=lambda m: print(m, file=sys.stderr), progress=progress)
    return name, n, sim


def cmd_render(args) -> int:
    out = args.out or (None if args.video else f"{Path(args.scene).stem}.png")
    name, n, _ = _render(args.scene, args.frames, out, args.video, args.every, args.renderer, args.size,
                         args.arch, _options(args))
    if out:
        print(f"wrote {out} ({name})")
    if args.video:
        print(f"wrote {args.video}: {n} frames ({name})")
    return 0


def cmd_screenshots(args) -> int:
    paths = sorted(Path(args.scenes).glob("*.yaml"))
    for p in paths:
        out = Path(args.dir) / f"{p.stem}.png"
        name, _, _ = _render(str(p), args.frames, str(out), None, 1, args.renderer, args.size, args.arch,
                             _options(args))
        print(f"wrote {out} ({name}, {args.frames} steps)")
    return 0


def cmd_run(args) -> int:
    from .app import display_available
    scene, precision = _prepare(args)   # a bad scene fails here, before any window
    reason = None if display_available() else "no display (DISPLAY is not set)"
    if reason is None:
        from .render import vulkan_available
        if not vulkan_available():
            reason = "no Vulkan device for the GGUI window"
    if reason is None:
        from .app import Demo
        Demo(args.scene, arch=args.arch, size=args.size, first=scene, precision=precision).run(
            max_frames=args.max_frames, screenshot=args.screenshot)
        if args.screenshot:
            print(f"wrote {args.screenshot}")
        return 0
    out = args.screenshot or str(Path("screenshots") / f"{scene.name}.png")
    print(f"{reason}: rendering {args.scene} headless instead", file=sys.stderr)
    _render(scene, args.max_frames or HEADLESS_FRAMES, out, None, 1, "auto", args.size, args.arch,
            _options(args), progress=False, precision=precision)
    print(f"wrote {out}")
    return 0


def cmd_bench(args) -> int:
    if args.which == "trade":
        from .bench import trade
        _, table = trade.run(json_path=args.json, plot_path=args.plot, md_path=args.md, seconds=args.seconds,
                             say=lambda m: print(m, file=sys.stderr))
        print(table)
    elif args.which == "features":
        from .bench import features
        _, table = features.run(json_path=args.json, md_path=args.md, say=lambda m: print(m, file=sys.stderr))
        print(table)
    elif args.which == "stability":
        from .bench import stability
        stability.run(json_path=args.json, plot_path=args.plot, say=lambda m: print(m, file=sys.stderr))
    else:
        from .bench import speed
        _, table = speed.run(json_path=args.json, plot_path=args.plot, md_path=args.md, quick=args.quick,
                             arch=args.arch, say=lambda m: print(m, file=sys.stderr))
        print(table)
    return 0


HEADLESS_FRAMES = 480   # 20 s of snow at the seed's 24 steps/s: long enough for each scene's effect


def tuning(q):
    q.add_argument("--integrator", choices=["paper", "stable"], help="override time.integrator")
    q.add_argument("--quality", choices=["fast", "balanced", "accurate"], help="a measured preset")
    q.add_argument("--budget-ms", type=float, help="pick the most accurate measured setting that fits")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="taichi-snow", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("check", help="validate a scene and print a summary")
    c.add_argument("scene")
    c.set_defaults(func=cmd_check)
    s = sub.add_parser("simulate", help="run a scene headless")
    s.add_argument("scene")
    s.add_argument("--steps", type=int, default=240)
    s.add_argument("--arch", choices=ARCH_CHOICES, default="cpu")
    s.add_argument("--seed", type=int, default=None)
    s.add_argument("--json", action="store_true", help="print one JSON object of statistics")
    s.add_argument("--out", help="write the final state to this .npz file")
    tuning(s)
    s.add_argument("--export", metavar="DIR", help="write particle frames (kind, velocity) to DIR")
    s.add_argument("--format", choices=["ply", "npz"], default="ply")
    s.add_argument("--every", type=_positive, default=1, help="export every K steps")
    s.set_defaults(func=cmd_simulate)

    def view_flags(q):
        q.add_argument("--arch", choices=ARCH_CHOICES, default="cpu")
        q.add_argument("--size", type=_size, default=(1280, 720), help="WIDTHxHEIGHT, default 1280x720")
        q.add_argument("--air", action="store_true", help="show the air particles")
        q.add_argument("--vectors", action="store_true", help="show snow velocity vectors")

    r = sub.add_parser("run", help="the interactive demo (headless screenshot where there is no display)")
    r.add_argument("scene", nargs="?", default=default_scene())
    r.add_argument("--max-frames", type=_positive, default=None, help="quit after N frames")
    r.add_argument("--screenshot", help="save the last frame to this PNG")
    view_flags(r)
    tuning(r)
    r.set_defaults(func=cmd_run)
    d = sub.add_parser("render", help="render frames headless to PNG, GIF or MP4")
    d.add_argument("scene")
    d.add_argument("--frames", type=int, default=240, help="simulation steps to run")
    d.add_argument("--out", help="PNG of the last frame")
    d.add_argument("--video", help="FILE.gif or FILE.mp4")
    d.add_argument("--every", type=_positive, default=1, help="a video frame every K steps")
    d.add_argument("--renderer", choices=["auto", "ggui", "canvas"], default="auto")
    view_flags(d)
    d.set_defaults(func=cmd_render)
    c = sub.add_parser("screenshots", help="regenerate screenshots/<scene>.png for every scene")
    c.add_argument("--scenes", default=str(Path(__file__).resolve().parent / "scenes"))
    c.add_argument("--dir", default="screenshots")
    c.add_argument("--frames", type=int, default=HEADLESS_FRAMES)
    c.add_argument("--renderer", choices=["auto", "ggui", "canvas"], default="auto")
    view_flags(c)
    c.set_defaults(func=cmd_screenshots)
    b = sub.add_parser("bench", help="benchmarks: trade (speed/accuracy), stability (map), speed")
    b.add_argument("which", choices=["trade", "stability", "features", "speed"])
    b.add_argument("--json", help="write the results as JSON")
    b.add_argument("--plot", help="write the plot as PNG")
    b.add_argument("--md", help="write the table as Markdown")
    b.add_argument("--seconds", type=float, default=20.0, help="trade: simulated seconds sampled per scene")
    b.add_argument("--quick", action="store_true", help="speed: smaller sizes only")
    b.add_argument("--arch", default="cpu", choices=ARCH_CHOICES,
                   help="speed: the Taichi backend (a GPU adds 10M flakes)")
    b.set_defaults(func=cmd_bench)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except SceneError as e:
        print(str(e), file=sys.stderr)
        return 2
    except Exception as e:   # the watchdog: one line, exit 3
        from .watchdog import SimulationDiverged
        if isinstance(e, SimulationDiverged):
            print(f"{args.scene}: {e}", file=sys.stderr)
            return 3
        raise


if __name__ == "__main__":
    sys.exit(main())
